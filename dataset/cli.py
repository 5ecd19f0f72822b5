"""``wheelintent data check DIR``: validate a dataset, report every bad row."""

from __future__ import annotations

import argparse
import sys


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "data",
        help="inspect labelled datasets",
        description="Inspect labelled datasets (docs/DATASET.md).",
    )
    dsub = p.add_subparsers(dest="data_command", metavar="ACTION", required=True)
    c = dsub.add_parser(
        "check",
        help="validate a dataset",
        description="Validate a dataset against docs/DATASET.md. Prints every bad row as "
        "'file:line: what is wrong' and exits 1; exits 0 with counts per subject and label when clean.",
    )
    c.add_argument("dir", help="dataset root (the folder holding dataset.json)")
    c.add_argument(
        "--no-files",
        action="store_true",
        help="check the CSVs only, not that every named file exists",
    )
    c.set_defaults(func=_check)


def _check(args: argparse.Namespace) -> int:
    from wheelintent.dataset.format import scan_dataset

    ds, problems = scan_dataset(args.dir, check_files=not args.no_files)
    if problems:
        for p in problems:
            print(p)
        print(f"{len(problems)} problem(s) in {args.dir}", file=sys.stderr)
        return 1
    assert ds is not None
    print(
        f"{ds.name}: ok; {len(ds.subjects)} subject(s), {len(ds.frames)} frame(s), "
        f"{len(ds.sequences)} sequence(s), {len(ds.clips)} clip(s); frame_rate {ds.frame_rate}"
    )
    for table, per in ds.summary().items():
        print(f"{table}:")
        for subject in sorted(per):
            counts = ", ".join(f"{k} {v}" for k, v in sorted(per[subject].items()))
            print(f"  {subject}: {counts}")
    return 0
