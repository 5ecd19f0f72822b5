"""``wheelintent run``: the edge runtime on a camera, a video file or a folder of frames."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path


def default_bundle() -> Path | None:
    """The shipped default head bundle (models/head-default), if it is installed."""
    try:
        import wheelintent.models as models
    except ImportError:  # pragma: no cover
        return None
    path = Path(models.__file__).parent / "head-default"
    return path if (path / "bundle.json").is_file() else None


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run", help="run a bundle on a camera, a video or a folder of frames; print intents",
        description=(
            "Run the edge runtime: every frame is localised and turned into features by the "
            "bundle's ONNX graphs, every new 10-frame window gives a decision, and a safety gate "
            "turns decisions into commands (an intent needs --confirm consecutive windows; no face, "
            "lost tracking or an unreadable frame stops the chair). One JSON line per window on "
            "stdout (or --out). The first seconds learn the user's neutral pose; send SIGUSR1 "
            "(kill -USR1 PID) to recentre."),
    )
    p.add_argument("--bundle", default=None,
                   help="bundle directory (bundle.json + ONNX graphs); default: the shipped models/head-default")
    p.add_argument("--source", required=True,
                   help="camera index (e.g. 0), a video file, or a folder of image frames")
    p.add_argument("--port", default=None,
                   help="serial link URL to the motor controller (e.g. /dev/ttyUSB0, loop://); "
                        "'log:' uses the logging placeholder link")
    p.add_argument("--out", default=None, help="write the JSON lines to this file instead of stdout")
    p.add_argument("--annotate", default=None, metavar="FILE.mp4",
                   help="also write the video with the box, the intention curve and the decision drawn on it")
    p.add_argument("--confirm", type=int, default=None,
                   help="consecutive windows that must agree before an intent is sent (default: the bundle's)")
    p.add_argument("--min-confidence", type=float, default=None, help="override the bundle's min_confidence")
    p.add_argument("--neutral-seconds", type=float, default=None,
                   help="seconds of neutral pose to learn at start (0 = use the training centre)")
    p.add_argument("--fps", type=float, default=None,
                   help="frame rate of the source (a folder of frames, or a video whose header lies)")
    p.add_argument("--max-frames", type=int, default=None, help="stop after this many frames")
    p.add_argument("--threads", type=int, default=1, help="onnxruntime intra-op threads (default 1)")
    p.add_argument("--stdin-commands", action="store_true",
                   help="read control lines from stdin: 'recentre' relearns the neutral pose, 'quit' ends the run "
                        "(for an accessibility switch or a helper app piping into the runtime)")
    p.add_argument("--summary", action="store_true", help="print a JSON summary of the run to stderr at the end")
    p.add_argument("-v", "--verbose", action="store_true", help="log link traffic to stderr")
    p.add_argument("--trusted-key", action="append", default=[], metavar="PUB.pem",
                   help="an Ed25519 public key whose signature (bundle.sig) the chair trusts (repeatable); "
                        "the shipped default bundle is trusted by its pinned SHA-256")
    p.add_argument("--trust-config", default=None, metavar="FILE.json",
                   help='trusted keys from a configuration file: {"trusted_keys": ["PUB.pem", ...]}')
    p.add_argument("--allow-unsigned", action="store_true",
                   help="DEVELOPMENT ONLY: run a bundle no trusted key signed; every output record then carries a warning")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from wheelintent.cli import CliError
    from wheelintent.runtime.bundle import BundleError, load_bundle
    from wheelintent.runtime.capture import CaptureError, open_source
    from wheelintent.runtime.loop import Runtime, run
    from wheelintent.runtime.recogniser import OnnxRecogniser
    from wheelintent.runtime.safety import Policy
    from wheelintent.runtime.sinks import JsonLinesSink, LinkSink, open_link

    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, stream=sys.stderr,
                        format="%(name)s: %(message)s")
    bundle_dir = Path(args.bundle) if args.bundle else default_bundle()
    if bundle_dir is None:
        raise CliError("no --bundle given and no default bundle is installed (models/head-default)")
    from wheelintent.runtime.recogniser import FrameSizeNotice
    from wheelintent.runtime.trust import Trust, TrustError, WarningSink

    try:
        trust = Trust.from_files(args.trusted_key, args.trust_config, allow_unsigned=args.allow_unsigned)
        bundle = load_bundle(bundle_dir, threads=args.threads, trust=trust)
        recogniser = OnnxRecogniser(bundle)
    except TrustError as exc:
        raise CliError(f"trust configuration refused: {exc}") from None
    except BundleError as exc:
        raise CliError(f"bundle refused: {exc}") from None
    if bundle.warning:
        print(f"wheelintent run: WARNING: {bundle.warning}: {bundle.trust.detail}", file=sys.stderr)
    try:
        policy = Policy.from_dict(bundle.policy)
        overrides = {k: v for k, v in (("confirm_windows", args.confirm), ("min_confidence", args.min_confidence),
                                       ("neutral_seconds", args.neutral_seconds)) if v is not None}
        policy = replace(policy, **overrides)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    try:
        source = open_source(args.source, frame_rate=args.fps, default_folder_rate=bundle.frame_rate)
    except CaptureError as exc:
        raise CliError(str(exc)) from None
    sinks: list = [JsonLinesSink(path=args.out) if args.out else JsonLinesSink(sys.stdout)]
    if bundle.warning:
        sinks[0] = WarningSink(sinks[0], bundle.warning)
    if args.port:
        try:
            sinks.append(LinkSink(open_link(args.port), bundle.frame_rate))
        except Exception as exc:  # serial errors come in many types
            source.close()
            raise CliError(f"--port {args.port}: {exc}") from None
    observers: list = [FrameSizeNotice(bundle, sys.stderr)]
    annotator = None
    if args.annotate:
        from wheelintent.runtime.annotate import Annotator

        annotator = Annotator(args.annotate, source.frame_rate or bundle.frame_rate, bundle.feature_names,
                              str(bundle.meta["decision"]["rules"].get("rotation", {}).get("feature", "cog")))
        observers.append(annotator)
    runtime = Runtime(recogniser, sinks, policy=policy, source_rate=source.frame_rate, observers=observers)
    if args.stdin_commands:
        _start_stdin_commands(runtime, source)
    try:
        summary = run(runtime, source, max_frames=args.max_frames, handle_signals=True)
    finally:
        source.close()
        for s in sinks:
            s.close()
        if annotator:
            annotator.close()
    if args.summary:
        extra = {"warning": bundle.warning} if bundle.warning else {}
        print(json.dumps({"summary": summary.as_dict(), **extra}), file=sys.stderr)
    return 0


def _start_stdin_commands(runtime, source) -> None:
    """A daemon thread that turns stdin lines into runtime requests ('recentre', 'quit')."""
    import threading

    def reader() -> None:
        for line in sys.stdin:
            cmd = line.strip().lower()
            if cmd == "recentre":
                runtime.recentre()
            elif cmd == "quit":
                source.close()
                return
            elif cmd:
                print(f"wheelintent run: unknown stdin command {cmd!r} (recentre, quit)", file=sys.stderr)

    threading.Thread(target=reader, name="stdin-commands", daemon=True).start()
