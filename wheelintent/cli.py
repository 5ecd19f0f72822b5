"""The ``wheelintent`` console command: one entry point, one subcommand per job.

Each subpackage that offers commands has a ``cli`` module with a ``register(subparsers)``
function that adds its subcommands and sets ``func`` on them. Heavy imports (torch,
scikit-learn) happen inside the command handlers, never at registration, so that
``wheelintent --help`` and the runtime's commands work on a base install.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from wheelintent import __version__
from wheelintent.errors import CliError

#: Modules whose ``register`` adds subcommands, in the order ``--help`` lists them.
COMMAND_MODULES = (
    "wheelintent.demo",
    "wheelintent.dataset.cli",
    "wheelintent.synth.cli",
    "wheelintent.training.cli",
    "wheelintent.export.cli",
    "wheelintent.runtime.cli",
    "wheelintent.firmware_link.cli",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="wheelintent",
        description=(
            "Drive a powered wheelchair with small head or hand motions seen by a camera. "
            "Make or check labelled data, train and evaluate recognisers, run the edge "
            "runtime on a camera or a video, and talk to the motor microcontroller."
        ),
    )
    parser.add_argument("--version", action="version", version=f"wheelintent {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            # A subpackage that is not written yet, or whose optional extra is missing.
            if exc.name and (exc.name == name or name.startswith(exc.name + ".")):
                continue
            raise
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return 2
    try:
        return int(func(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except CliError as exc:
        print(f"wheelintent {args.command}: error: {exc}", file=sys.stderr)
        return exc.status


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
