"""``wheelintent demo``: the quick-start job."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="run the quick-start demo",
                       description="Generate a small synthetic labelled set and check it.")
    p.add_argument("--out", default="out/demo", help="where to write the demo's data (default: out/demo)")
    p.add_argument("--seed", type=int, default=1)
    p.set_defaults(func=_demo)


def _demo(args: argparse.Namespace) -> int:
    from wheelintent.cli import main as cli_main

    status = cli_main(["synth", "--indicator", "head", "--subjects", "2", "--seed", str(args.seed),
                       "--out", args.out, "--small"])
    if status:
        return status
    return cli_main(["data", "check", args.out])
