"""``wheelintent export``: turn a trained state directory into a bundle (ONNX graphs + bundle.json)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "export", help="turn a trained state directory into a bundle (ONNX graphs + bundle.json)",
        description=(
            "Write BUNDLE_DIR: one ONNX graph (opset 17) per computation on pixels or features "
            "and one bundle.json (schema wheelintent.bundle/1) with the localisation parameters, "
            "the skin model, the decision rules, the command mapping, the safety policy and the "
            "provenance (training data hashes, date, package version, evaluation figures). The "
            "bundle is verified and its ONNX features checked against the numpy reference before "
            "the command returns. `wheelintent run --bundle BUNDLE_DIR` runs it."),
    )
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--state", metavar="STATE_DIR", help="state directory written by `wheelintent train`")
    src.add_argument("--handmade", action="store_true",
                     help="a hand-made untrained state with random eigenspaces (tests and benchmarks only)")
    p.add_argument("--out", required=True, metavar="BUNDLE_DIR", help="bundle directory to write")
    p.add_argument("--data", action="append", default=[], metavar="DIR",
                   help="training dataset(s) the state was fitted on: their SHA-256 goes into the provenance")
    p.add_argument("--evaluation", metavar="FILE.json", help="evaluation figures (JSON object) to record")
    p.add_argument("--rotation-rule", default=None, help="rotation window rule name, or 'learned' for the state's learned curve classifier "
                        "(default: the state's default)")
    p.add_argument("--vertical-rule", default=None, help="vertical window rule name, or 'learned' (default: the state's default)")
    p.add_argument("--frame-rate", type=float, default=25.0, help="nominal frame rate of the training windows (default 25)")
    p.add_argument("--confirm", type=int, default=None, help="policy.confirm_windows: windows that must agree before an intent is sent (default 2)")
    p.add_argument("--on-no-observation", choices=["stop", "hold"], default=None, help="policy.on_no_observation: no face / lost / unreadable frame (default stop)")
    p.add_argument("--on-low-confidence", choices=["stop", "hold"], default=None, help="policy.on_low_confidence: undecided or unsure window (default hold)")
    p.add_argument("--min-confidence", type=float, default=None, help="policy.min_confidence in [0, 1] (default 0.1)")
    p.add_argument("--neutral-seconds", type=float, default=None, help="policy.neutral_seconds: neutral pose learned at start (default 2)")
    p.add_argument("--max-box-drift", type=float, default=None,
                   help="policy.max_box_drift: a window over which the face box moves more than this many face sizes "
                        "(the body leaning or leaving, not a head motion) fires nothing (default 0.3)")
    p.add_argument("--frame-timeout", type=float, default=None, help="policy.frame_timeout_s: no frame this long stops the chair (default 0.5)")
    p.set_defaults(func=_export)


def _export(args: argparse.Namespace) -> int:
    from wheelintent.cli import CliError

    try:
        import onnx  # noqa: F401
    except ImportError:
        raise CliError("wheelintent export needs the training extras (onnx): pip install '.[train]'") from None
    from wheelintent.export.bundle_writer import ExportError, dataset_sha256, write_bundle

    policy = {k: v for k, v in (
        ("confirm_windows", args.confirm), ("on_no_observation", args.on_no_observation),
        ("on_low_confidence", args.on_low_confidence), ("min_confidence", args.min_confidence),
        ("neutral_seconds", args.neutral_seconds), ("frame_timeout_s", args.frame_timeout),
        ("max_box_drift", args.max_box_drift)) if v is not None}
    evaluation = None
    if args.evaluation:
        try:
            evaluation = json.loads(Path(args.evaluation).read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise CliError(f"{args.evaluation}: {exc}") from None
        if not isinstance(evaluation, dict):
            raise CliError(f"{args.evaluation}: the evaluation must be a JSON object")
    data = []
    for d in args.data:
        if not Path(d).is_dir():
            raise CliError(f"--data {d}: not a directory")
        print(f"hashing {d} ...", file=sys.stderr)
        data.append({"name": Path(d).name, "sha256": dataset_sha256(d)})
    provenance = {"training_data": data, "command": _command_line(args)}
    if args.handmade:
        from wheelintent.export.handmade import handmade_head_state

        state = handmade_head_state(crop_size=32)
    else:
        if not (Path(args.state) / "state.json").is_file():
            raise CliError(f"--state {args.state}: no state.json (write one with `wheelintent train`)")
        state = args.state
    try:
        out = write_bundle(state, args.out, provenance=provenance, evaluation=evaluation, policy=policy,
                           rotation_rule=args.rotation_rule, vertical_rule=args.vertical_rule,
                           frame_rate=args.frame_rate)
    except (ExportError, KeyError, ValueError) as exc:
        raise CliError(str(exc)) from None
    meta = json.loads((out / "bundle.json").read_text(encoding="utf-8"))
    print(f"wrote {out}: {', '.join(g['file'] for g in meta['graphs'])} + bundle.json "
          f"(schema {meta['schema']}, opset {meta['onnx_opset']}, rules {meta['decision']['rules'].get('chosen')})")
    return 0


def _command_line(args: argparse.Namespace) -> str:
    """The export command that reproduces this bundle (for its provenance)."""
    parts = ["wheelintent", "export", "--handmade" if args.handmade else f"--state {args.state}",
             f"--out {args.out}"]
    parts += [f"--data {d}" for d in args.data]
    for opt in ("evaluation", "rotation_rule", "vertical_rule", "confirm", "on_no_observation",
                "on_low_confidence", "min_confidence", "neutral_seconds", "frame_timeout"):
        value = getattr(args, opt)
        if value is not None:
            parts.append(f"--{opt.replace('_', '-')} {value}")
    if args.frame_rate != 25.0:
        parts.append(f"--frame-rate {args.frame_rate}")
    return " ".join(parts)
