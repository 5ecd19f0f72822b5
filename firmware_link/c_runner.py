"""Build and drive the C reference codec's line runner (firmware_link/c/wil_runner.c) from Python."""

from __future__ import annotations

import shutil
import subprocess
import sys
from dataclasses import fields
from pathlib import Path
from typing import Any

from .codec import BadFrame, Frame
from .messages import Intent, Message
from .vectors import load_vectors, message_from_fields

C_DIR = Path(__file__).with_name("c")
CFLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2")


def find_compiler() -> str | None:
    """Path of gcc (or cc) when one is installed."""
    return shutil.which("gcc") or shutil.which("cc")


def build_runner(out_dir: Path, cc: str | None = None) -> Path:
    """Compile wil_runner with the CI flags into ``out_dir``; RuntimeError carries the compiler output."""
    cc = cc or find_compiler()
    if cc is None:
        raise RuntimeError("no C compiler (gcc/cc) on PATH")
    exe = Path(out_dir) / "wil_runner"
    cmd = [
        cc,
        *CFLAGS,
        "-o",
        str(exe),
        str(C_DIR / "wil_runner.c"),
        str(C_DIR / "wheelintent_link.c"),
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stdout}{proc.stderr}")
    return exe


def _text_hex(text: str, encoding: str) -> str:
    data = text.encode(encoding)
    return data.hex() if data else "-"


def field_words(msg: Message) -> list[str]:
    """The runner's words for ``msg``'s fields: decimal integers, text as hex ('-' when empty)."""
    words = []
    for f in fields(msg):
        value = getattr(msg, f.name)
        if isinstance(value, str):
            words.append(_text_hex(value, "ascii" if isinstance(msg, Intent) else "utf-8"))
        else:
            words.append(str(int(value)))
    return words


def canonical(result: Frame | BadFrame) -> str:
    """The line the C runner prints for a decode result, as the Python decoder sees it."""
    if isinstance(result, Frame):
        return " ".join(
            [
                "OK",
                str(result.version),
                str(int(result.msg.TYPE)),
                str(result.seq),
                *field_words(result.msg),
            ]
        )
    if result.version is not None:
        return f"ERR {result.reason.value} {result.version} {result.type} {result.seq}"
    return f"ERR {result.reason.value}"


class CRunner:
    """A running wil_runner process, one request per line."""

    def __init__(self, exe: Path) -> None:
        self._proc = subprocess.Popen(
            [str(Path(exe).resolve())],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            bufsize=1,
        )

    def _ask(self, line: str) -> str:
        assert self._proc.stdin is not None and self._proc.stdout is not None
        self._proc.stdin.write(line + "\n")
        self._proc.stdin.flush()
        reply = self._proc.stdout.readline()
        if not reply:
            raise RuntimeError(f"wil_runner exited (status {self._proc.poll()}) on: {line[:80]}")
        return reply.rstrip("\n")

    def decode(self, data: bytes) -> list[str]:
        """Feed ``data`` to a fresh C stream decoder; one line per frame result."""
        out = []
        reply = self._ask("D " + (data.hex() or "-"))
        while reply != "END":
            out.append(reply)
            reply = self._ask_more()
        return out

    def _ask_more(self) -> str:
        assert self._proc.stdout is not None
        reply = self._proc.stdout.readline()
        if not reply:
            raise RuntimeError(f"wil_runner exited (status {self._proc.poll()})")
        return reply.rstrip("\n")

    def encode(self, msg: Message, seq: int, version: int = 1) -> bytes | None:
        """The C encoder's wire bytes for ``msg``, or None when it refuses a field."""
        reply = self._ask(
            " ".join(["E", str(version), str(int(msg.TYPE)), str(seq), *field_words(msg)])
        )
        if reply.startswith("HEX "):
            return bytes.fromhex(reply[4:])
        return None

    def crc(self, data: bytes) -> int:
        """The C CRC-16 of ``data``."""
        return int(self._ask("C " + data.hex()).split()[1], 16)

    def close(self) -> None:
        """End the process."""
        if self._proc.stdin:
            self._proc.stdin.close()
        self._proc.wait(timeout=5)

    def __enter__(self) -> CRunner:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def check_vectors(runner: CRunner, vectors: dict[str, Any]) -> list[str]:
    """Every disagreement between the C codec and vectors.json, as 'vector: problem' lines."""
    problems = []
    if runner.crc(vectors["crc"]["check_input"].encode()) != int(vectors["crc"]["check"], 16):
        problems.append("crc: check value differs")
    for vec in vectors["valid"]:
        msg = message_from_fields(vec["type"], vec["fields"])
        wire = bytes.fromhex(vec["hex"])
        encoded = runner.encode(msg, vec["seq"], vec["version"])
        if encoded != wire:
            problems.append(
                f"{vec['name']}: C encodes {encoded.hex() if encoded else None}, vector {vec['hex']}"
            )
        want = " ".join(
            ["OK", str(vec["version"]), str(int(msg.TYPE)), str(vec["seq"]), *field_words(msg)]
        )
        got = runner.decode(wire)
        if got != [want]:
            problems.append(f"{vec['name']}: C decodes {got}, expected [{want!r}]")
    for vec in vectors["invalid"]:
        got = runner.decode(bytes.fromhex(vec["hex"]))
        if len(got) != 1 or not got[0].startswith(f"ERR {vec['error']}"):
            problems.append(f"{vec['name']}: C gives {got}, expected ERR {vec['error']}")

    return problems


def main(argv: list[str]) -> int:
    """``python -m wheelintent.firmware_link.c_runner RUNNER [VECTORS]``: check every vector."""
    exe = Path(argv[0])
    vectors = load_vectors(Path(argv[1])) if len(argv) > 1 else load_vectors()
    with CRunner(exe) as runner:
        problems = check_vectors(runner, vectors)
    for p in problems:
        print(p)
    n = len(vectors["valid"]) + len(vectors["invalid"])
    print(f"{n - len(problems)}/{n} vectors ok" if not problems else f"{len(problems)} problem(s)")
    return 1 if problems else 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main(sys.argv[1:]))
