"""The console command: `--help` on the command and every subcommand explains itself."""

from __future__ import annotations

import argparse
import subprocess
import sys

import pytest

from wheelintent.cli import build_parser, main


def _all_paths(parser: argparse.ArgumentParser, prefix: tuple[str, ...] = ()) -> list[tuple[str, ...]]:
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
    done = subprocess.run([sys.executable, "-m", "wheelintent", "--version"], capture_output=True, text=True)
    assert done.returncode == 0 and done.stdout.startswith("wheelintent ")


def test_no_command_prints_help_and_fails(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([]) == 2
    assert "usage:" in capsys.readouterr().out
