"""The package as it was at an older git commit, importable by a benchmark's child process (``--compare REF``).

``ref_tree(ref)`` extracts ``git archive REF`` into a temporary folder and lays it out as
pyproject.toml's ``package-dir`` map does (``wheelintent.core`` = ``core/``, ...). A child run
with ``PYTHONPATH`` set to the returned folder imports that ``wheelintent`` instead of the
editable install (the path finder comes before setuptools' editable finder on ``sys.meta_path``);
:func:`child_env` builds that environment and :func:`imported_from` tells a child which tree it
imported. The same Python, the same installed libraries and the same model files
then run the old and the new code side by side, alternately, in one benchmark run.
"""

from __future__ import annotations

import io
import os
import re
import shutil
import subprocess
import tarfile
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def ref_tree(ref: str, root: Path = ROOT) -> Path:
    """A folder to put first on PYTHONPATH so that ``import wheelintent`` is the package at git ``ref``."""
    got = subprocess.run(["git", "-C", str(root), "archive", ref], capture_output=True)
    if got.returncode != 0:
        raise SystemExit(f"git archive {ref}: {got.stderr.decode(errors='replace').strip()}")
    out = Path(tempfile.mkdtemp(prefix="wheelintent_ref_"))
    src = out / "src"
    with tarfile.open(fileobj=io.BytesIO(got.stdout)) as tar:
        tar.extractall(src, filter="data")
    mapping = package_dirs((src / "pyproject.toml").read_text())
    pkg = out / "pkg"
    shutil.copytree(src / mapping["wheelintent"], pkg / "wheelintent")
    for name, folder in mapping.items():
        if name != "wheelintent":
            (pkg / Path(*name.split("."))).symlink_to(src / folder, target_is_directory=True)
    return pkg


def package_dirs(pyproject: str) -> dict[str, str]:
    """pyproject.toml's ``[tool.setuptools.package-dir]`` map (its ``"name" = "folder"`` lines; no tomllib on 3.10)."""
    part = pyproject.split("[tool.setuptools.package-dir]", 1)[1].split("\n[", 1)[0]
    return dict(re.findall(r'^"([\w.]+)"\s*=\s*"([\w./-]+)"', part, re.M))


def child_env(tree: Path | None) -> dict[str, str]:
    """The environment of a child process: this one's, with ``tree`` (from :func:`ref_tree`) first on the path."""
    env = dict(os.environ)
    if tree is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(tree), *filter(None, [env.get("PYTHONPATH")])])
    return env


def imported_from() -> str:
    """The folder the running process imported ``wheelintent.core`` from (to check a child's tree)."""
    import wheelintent.core

    return str(Path(wheelintent.core.__file__).resolve().parent)
