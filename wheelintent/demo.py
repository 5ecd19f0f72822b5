"""``wheelintent demo``: the quick-start job: the shipped default bundle on freshly rendered clips.

It renders a few long clips of one synthetic subject that no bundle was trained on (a still
head, turns, nods, and a mix), runs the edge runtime on each exactly as on a camera, and
prints the intents that fired: a still head must fire none. Then the same with the shipped hand
bundle (models/hand-default) on three clips of a new synthetic hand (still, turns, tilts): a still
hand must fire none either.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

from wheelintent.errors import CliError

#: Subject index far from those the default bundle was trained and evaluated on.
DEMO_SUBJECT_OFFSET = 900


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo",
        help="run the quick-start demo (default bundle on rendered clips)",
        description="Render long clips of a new synthetic subject (still, turning, nodding, mixed), run the "
        "shipped default head bundle on each as the edge runtime would on a camera, and print the intents "
        "that fired. Writes the clips and one JSON-lines log per clip under --out.",
    )
    p.add_argument(
        "--out", default="out/demo", help="where to write the clips and logs (default: out/demo)"
    )
    p.add_argument(
        "--seed", type=int, default=1, help="seed of the rendered subject and scene (default: 1)"
    )
    p.add_argument("--seconds", type=float, default=8.0, help="length of each clip (default: 8)")
    p.add_argument(
        "--bundle", default=None, help="bundle directory (default: the shipped models/head-default)"
    )
    p.add_argument(
        "--hand-bundle",
        default=None,
        help="hand bundle directory (default: the shipped models/hand-default; 'none' skips the hand)",
    )
    p.set_defaults(func=_demo)


def _hand_bundle(arg: str | None) -> Path | None:
    """The hand bundle the demo runs: the given one, else the shipped models/hand-default if installed."""
    if arg == "none":
        return None
    if arg:
        return Path(arg)
    import wheelintent.models as models

    path = Path(models.__file__).parent / "hand-default"
    return path if (path / "bundle.json").is_file() else None


def _demo(args: argparse.Namespace) -> int:
    from wheelintent.runtime.cli import default_bundle
    from wheelintent.synth import generate_dataset

    bundle = Path(args.bundle) if args.bundle else default_bundle()
    if bundle is None:
        raise CliError(
            "no default bundle installed (models/head-default); build it with scripts/build_default_bundle.sh"
        )
    out = Path(args.out)
    print(
        f"rendering 4 clips of {args.seconds:g} s of a new synthetic subject into {out} ...",
        flush=True,
    )
    generate_dataset(
        out,
        indicator="head",
        subjects=1,
        seed=args.seed,
        frames_per_pose=0,
        sequences_per_class=0,
        clips=4,
        clip_seconds=args.seconds,
        subject_offset=DEMO_SUBJECT_OFFSET,
        progress=True,
    )
    status = _run_clips(out, bundle, "head")
    hand = _hand_bundle(args.hand_bundle)
    if status or hand is None:
        return status
    hand_out = out.parent / f"{out.name}-hand"
    print(
        f"\nrendering 3 clips of {args.seconds:g} s of a new synthetic hand into {hand_out} ...",
        flush=True,
    )
    generate_dataset(
        hand_out,
        indicator="hand",
        subjects=1,
        seed=args.seed,
        frames_per_pose=0,
        sequences_per_class=0,
        clips=3,
        clip_seconds=args.seconds,
        size=(288, 384),
        subject_offset=DEMO_SUBJECT_OFFSET,
        progress=True,
    )
    print(
        "the hand bundle first learns the hand's skin colour from the calibration box (the hand held still in "
        "it), then the neutral hand pose: the chair is stopped meanwhile",
        flush=True,
    )
    return _run_clips(hand_out, hand, "hand")


def _run_clips(out: Path, bundle: Path, indicator: str) -> int:
    """Run the bundle on every clip of the rendered set ``out``; print what fired."""
    from wheelintent.cli import main as cli_main

    status = cli_main(["data", "check", str(out)])
    if status:
        return status
    with (out / "clips.csv").open(newline="") as fh:
        clips = list(csv.DictReader(fh))
    print(f"\nbundle: {bundle}")
    total_still = 0
    for n, clip in enumerate(clips, start=1):
        video = out / clip["path"]
        log = video.with_suffix(".jsonl")
        print(
            f"running the bundle on clip {n}/{len(clips)} ({video.name}) ...",
            file=sys.stderr,
            flush=True,
        )
        status = cli_main(
            ["run", "--bundle", str(bundle), "--source", str(video), "--out", str(log)]
        )
        if status:
            return status
        rows = [json.loads(line) for line in log.read_text().splitlines() if line.strip()]
        fired = [r for r in rows if r.get("fired")]
        stops = sum(1 for r in rows if r["command"]["action"] == "stop")
        print(
            f"\n{video.name} (content: {clip['content']}): {len(rows)} frames, {len(fired)} intent(s) fired, "
            f"{stops} frame(s) with the chair stopped (calibration, no {'face' if indicator == 'head' else 'hand'}, "
            "or unsure)"
        )
        for r in fired:
            c = r["command"]
            print(
                f"  t={r['t']:6.2f} s  {c['motion_class']:<16} -> direction {c['direction']}, speed {c['speed']}"
                f"  (confidence {r['raw']['confidence']:.2f})"
            )
        if clip["content"] == "stationary":
            total_still += len(fired)
    print(f"\nintents fired on still-{indicator} clips: {total_still} (goal: 0)")
    print(f"per-frame logs: {out}/clips/*.jsonl")
    return 0
