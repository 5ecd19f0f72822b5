"""The console command: `--help` on the command and every subcommand explains itself."""

from __future__ import annotations

import argparse
import subprocess
import sys

import pytest

from wheelintent.cli import build_parser, main


def _all_paths(
    parser: argparse.ArgumentParser, prefix: tuple[str, ...] = ()
) -> list[tuple[str, ...]]:
    out = [prefix]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                out.extend(_all_paths(sub, prefix + (name,)))
    return out


PATHS = _all_paths(build_parser())


@pytest.mark.parametrize("path", PATHS, ids=[" ".join(p) or "wheelintent" for p in PATHS])
def test_every_command_has_help(path: tuple[str, ...], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as done:
        main([*path, "--help"])
    assert done.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: wheelintent")
    # a description or a list of subcommands, not just a usage line
    assert len(out.strip().splitlines()) > 3


def test_expected_commands_are_registered() -> None:
    top = {p[0] for p in PATHS if p}
    assert {"data", "demo"} <= top


def test_console_script_runs() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "wheelintent", "--version"], capture_output=True, text=True
    )
    assert done.returncode == 0 and done.stdout.startswith("wheelintent ")


def test_no_command_prints_help_and_fails(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([]) == 2
    assert "usage:" in capsys.readouterr().out


@pytest.mark.parametrize("entry", ["wheelintent", "wheelintent.cli"])
def test_a_command_error_is_one_line_under_either_entry_point(entry: str, tmp_path) -> None:  # noqa: ANN001
    """A refused bundle is one `error:` line and exit 1, also when the command runs as ``-m wheelintent.cli``."""
    done = subprocess.run(
        [sys.executable, "-m", entry, "run", "--bundle", str(tmp_path / "none"), "--source", "0"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 1
    assert "Traceback" not in done.stderr
    assert done.stderr.strip().splitlines() == [
        f"wheelintent run: error: bundle refused: {tmp_path / 'none'}: is not a bundle directory"
    ]


def test_no_subpackage_imports_the_console_command() -> None:
    """Subpackages raise ``wheelintent.errors.CliError``; only the top package imports ``wheelintent.cli``."""
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    offenders = []
    for folder in (
        "core",
        "dataset",
        "synth",
        "training",
        "export",
        "runtime",
        "firmware_link",
        "models",
    ):
        for path in sorted((root / folder).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text())):
                names = (
                    [node.module or ""]
                    if isinstance(node, ast.ImportFrom)
                    else ([a.name for a in node.names] if isinstance(node, ast.Import) else [])
                )
                if any(n == "wheelintent.cli" or n.startswith("wheelintent.cli.") for n in names):
                    offenders.append(f"{path.relative_to(root)}:{node.lineno}")
    assert offenders == []


def test_train_dominance_takes_auto_or_a_number() -> None:
    from wheelintent.errors import CliError
    from wheelintent.training.cli import dominance_arg

    assert dominance_arg("auto") == "auto" and dominance_arg("1") == 1.0
    for bad in ("-0.5", "nan", "lots"):
        with pytest.raises(CliError, match="--dominance"):
            dominance_arg(bad)
