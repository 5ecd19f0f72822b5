"""The C99 reference codec: builds warning-free with the strict CI flags and passes every vector."""

from __future__ import annotations

import shutil
import subprocess

import pytest

from wheelintent.firmware_link.c_runner import (
    C_DIR,
    CFLAGS,
    CRunner,
    build_runner,
    check_vectors,
    find_compiler,
)
from wheelintent.firmware_link.vectors import load_vectors

pytestmark = pytest.mark.skipif(
    find_compiler() is None, reason="gcc/cc not installed: C codec not built"
)


def test_library_compiles_standalone_with_strict_flags_and_only_allowed_headers(tmp_path):
    cc = find_compiler()
    obj = tmp_path / "wheelintent_link.o"
    proc = subprocess.run(
        [cc, *CFLAGS, "-ffreestanding", "-c", "-o", str(obj), str(C_DIR / "wheelintent_link.c")],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    includes = [
        line.strip()
        for name in ("wheelintent_link.c", "wheelintent_link.h")
        for line in (C_DIR / name).read_text().splitlines()
        if line.startswith("#include")
    ]
    assert set(includes) <= {
        '#include "wheelintent_link.h"',
        "#include <stdint.h>",
        "#include <stddef.h>",
        "#include <string.h>",
    }, includes
    source = (C_DIR / "wheelintent_link.c").read_text()
    for banned in ("malloc", "calloc", "realloc", "free(", "static uint8_t", "printf"):
        assert banned not in source, f"{banned} in the reference codec"
    if shutil.which("nm") is None:
        return
    nm = subprocess.run(["nm", "-u", str(obj)], capture_output=True, text=True)
    if nm.returncode == 0:
        undefined = {line.split()[-1] for line in nm.stdout.splitlines() if line.strip()}
        assert undefined <= {"memcpy", "memset"}, undefined


def test_c_runner_passes_every_vector(tmp_path):
    vectors = load_vectors()
    with CRunner(build_runner(tmp_path)) as runner:
        problems = check_vectors(runner, vectors)
    n = len(vectors["valid"]) + len(vectors["invalid"])
    print(f"\nC codec: {n - len(problems)}/{n} vectors ok")
    assert problems == []
    assert n >= 30


def test_c_runner_catches_a_wrong_vector(tmp_path):
    """The checker can fail: a vector with one altered byte is reported."""
    vectors = load_vectors()
    vec = vectors["valid"][4]
    wire = bytearray.fromhex(vec["hex"])
    wire[5] ^= 0x01
    vec["hex"] = wire.hex()
    with CRunner(build_runner(tmp_path)) as runner:
        problems = check_vectors(runner, vectors)
    assert any(vec["name"] in p for p in problems)
