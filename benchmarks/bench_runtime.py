"""Speed, latency, memory and start-up of the edge runtime (``wheelintent run``) on one core.

Usage::

    .venv/bin/python benchmarks/bench_runtime.py [--bundle DIR] [--frames 200] [--source CLIP | --drawn]
        [--compare REF [--rounds 3]]

Frames are 576x768 (the thesis's size): a stationary synthetic head clip of a new subject
rendered by ``wheelintent.synth`` (``--drawn``: simple drawn head-like frames instead), or
``--source CLIP``, written to a temporary MJPG clip and read back by the runtime's own capture.
The measurement runs in a child process that imports
only the runtime (no torch, scikit-learn, skl2onnx or onnx: checked), pinned to one CPU,
with ``cv2.setNumThreads(1)``, one onnxruntime intra-op thread and one BLAS thread.
Printed figures:

- per-stage medians (ms): ``read`` (decode one frame), ``observe`` (skin, localisation,
  tracking, the ONNX eigenface check), of which ``face_distance`` (the ONNX calls),
  ``features`` (the ONNX feature graph), ``decide`` (window, rules, gate: the latency from a
  window's last frame's features to its decision), ``sink`` (JSON line), ``frame``
  (frame in hand -> command);
- whole-loop frames per second (read + process + sink);
- peak memory of the child (``VmHWM`` from /proc/self/status: Linux's ``ru_maxrss``
  carries the parent's peak across ``exec``, so it would count the parent's torch/onnx), and at the
  end of the run its two parts: ``RssAnon`` (the process's own memory: heaps, sessions, frames) and
  ``RssFile`` (pages of the shared libraries mapped in: numpy, OpenCV, onnxruntime). The second
  depends on the library files' state in the page cache, not on the code: the same code measured
  45 MB of library pages with a venv installed hours earlier and 84 MB with one just installed
  (docs/EVALUATION.md, "Speed and memory");
- start-up: process start -> first decision, minus the time spent on the window's own 10
  frames (goal <= 0.5 s).

``--compare REF``: the same child, alternately on the package at git ``REF``
(benchmarks/bench_face_ref.py) and on this tree, ``--rounds`` times each, on the same clip and
bundle; a table of OLD and NEW.

The bundle defaults to ``models/head-default`` when it exists, else a hand-made bundle with
the thesis's sizes (64x64 crop, 15 eigenfaces, 3 x 10 per pose) written to a temp dir.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_v] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
GOALS = {"decide_ms": 1.0, "peak_mb": 150.0, "startup_s": 0.5}


def _rss_parts() -> dict[str, float]:
    """RssAnon and RssFile of this process now, MB (empty where /proc is missing)."""
    out = {}
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            key = line.split(":")[0]
            if key in ("RssAnon", "RssFile"):
                out[key] = int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return out


def _peak_mb(resource) -> float:
    """Peak resident memory of this process image: VmHWM (ru_maxrss is inherited across exec on Linux)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def child(bundle: str, clip: str, t_launch: float, max_frames: int) -> None:
    """The measured process: runtime only, one core."""
    import resource

    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    import cv2
    import numpy as np

    cv2.setNumThreads(1)
    from wheelintent.runtime.bundle import load_bundle
    from wheelintent.runtime.capture import open_source
    from wheelintent.runtime.loop import Runtime
    from wheelintent.runtime.recogniser import OnnxRecogniser
    from wheelintent.runtime.sinks import JsonLinesSink
    from wheelintent.runtime.trust import Trust

    rec = OnnxRecogniser(
        load_bundle(bundle, threads=1, trust=Trust(allow_unsigned=True))
    )  # its own hand-made bundle, or one given
    t_loaded = time.time()
    fd_times: list[float] = []
    stage = rec.stage
    if getattr(stage, "face_distance", None) is not None:
        inner = stage.face_distance

        def timed(crop):
            t = time.perf_counter()
            v = inner(crop)
            fd_times.append(time.perf_counter() - t)
            return v

        stage.face_distance = timed
    src = open_source(clip)

    class Null:
        def write(self, s: str) -> int:
            return len(s)

        def flush(self) -> None:
            pass

    sink = JsonLinesSink(Null())  # type: ignore[arg-type]
    # neutral_seconds = 0 so that the first full window gives a real decision
    from dataclasses import replace

    from wheelintent.runtime.safety import Policy

    policy = replace(Policy.from_dict(rec.bundle.policy), neutral_seconds=0.0)
    rt = Runtime(rec, [sink], policy=policy, source_rate=src.frame_rate)
    rows: dict[str, list[float]] = {
        k: [] for k in ("read", "observe", "features", "decide", "sink", "frame", "loop")
    }
    first_decision = None
    window_frames_s = 0.0
    n = 0
    t_start = time.perf_counter()
    while n < max_frames:
        t0 = time.perf_counter()
        fr = src.read()
        t1 = time.perf_counter()
        if fr is None:
            break
        rec_ = rt.process(fr)
        t2 = time.perf_counter()
        tm = rec_["timing"]
        if first_decision is None:
            window_frames_s += t2 - t0
            if rec_["raw"] is not None:
                first_decision = time.time()
        rows["read"].append((t1 - t0) * 1e3)
        rows["observe"].append(tm["observe_ms"])
        rows["features"].append(tm["features_ms"])
        rows["decide"].append(tm["decide_ms"])
        rows["frame"].append(tm["frame_ms"])
        rows["sink"].append((t2 - t1) * 1e3 - tm["frame_ms"])
        rows["loop"].append((t2 - t0) * 1e3)
        n += 1
    wall = time.perf_counter() - t_start
    banned = sorted(
        {m.split(".")[0] for m in sys.modules} & {"torch", "sklearn", "skl2onnx", "onnx"}
    )
    med = {k: float(np.median(v)) for k, v in rows.items() if v}
    p95 = {k: float(np.percentile(v, 95)) for k, v in rows.items() if v}
    out = {
        "frames": n,
        "median_ms": med,
        "p95_ms": p95,
        "face_distance_median_ms": float(np.median(fd_times) * 1e3) if fd_times else None,
        "face_distance_calls_per_frame": len(fd_times) / max(1, n),
        "fps": n / wall,
        "peak_mb": _peak_mb(resource),
        "rss_end_mb": _rss_parts(),
        "imported_from": str(Path(sys.modules["wheelintent.core"].__file__).resolve().parent),
        "startup_s": (first_decision - t_launch - window_frames_s) if first_decision else None,
        "load_s": t_loaded - t_launch,
        "observed": sum(1 for r in rows["features"] if r > 0) / max(1, n),
        "heavy_modules_loaded": banned,
        "actions": rt.summary.actions,
    }
    print(json.dumps(out))


def _synth_frames(n: int) -> tuple[list, str] | None:
    """Frames of a stationary synthetic clip (one new subject), looped to n; None if synth is missing."""
    import cv2

    try:
        from wheelintent.dataset import load_dataset
        from wheelintent.synth import generate_dataset
    except ImportError:
        return None
    tmp = Path(tempfile.mkdtemp(prefix="bench_rt_synth_"))
    print("rendering a synthetic clip (about half a minute) ...", file=sys.stderr)
    generate_dataset(
        tmp,
        "head",
        subjects=1,
        seed=5,
        frames_per_pose=1,
        sequences_per_class=1,
        clips=1,
        clip_seconds=max(2.0, n / 25.0),
        subject_offset=80,
    )
    ds = load_dataset(tmp)
    cap = cv2.VideoCapture(str(ds.clips[0].path))
    frames = []
    while len(frames) < n:
        ok, f = cap.read()
        if not ok:
            break
        frames.append(f if f.shape[:2] == (576, 768) else cv2.resize(f, (768, 576)))
    if not frames:
        return None
    while len(frames) < n:
        frames += frames[: n - len(frames)]
    return frames, f"synthetic {ds.clips[0].content} clip {ds.clips[0].path.name}"


def _drawn_frames(n: int) -> tuple[list, str]:
    import cv2
    import numpy as np

    rng = np.random.default_rng(0)
    frames = []
    for i in range(n):
        img = np.full((576, 768, 3), (70, 80, 60), np.uint8)
        img += rng.integers(0, 12, size=img.shape, dtype=np.uint8)
        cx = 384 + int(30 * np.sin(i / 15.0))
        cv2.ellipse(img, (cx, 260), (95, 125), 0, 0, 360, (110, 140, 195), -1)
        cv2.circle(img, (cx - 35, 230), 9, (40, 40, 40), -1)
        cv2.circle(img, (cx + 35, 230), 9, (40, 40, 40), -1)
        cv2.ellipse(img, (cx, 320), (30, 10), 0, 0, 180, (60, 60, 120), 3)
        frames.append(img)
    return frames, "drawn head-like frames (sideways sway)"


def run_child(args, bundle: str, clip: str, tree: Path | None) -> dict | None:
    """One measured child process (on the package in ``tree``, or this tree's); its figures."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_face_ref import child_env

    t_launch = time.time()
    proc = subprocess.run(
        [
            sys.executable,
            __file__,
            "--frames",
            str(args.frames),
            "--child",
            bundle,
            clip,
            repr(t_launch),
        ],
        capture_output=True,
        text=True,
        env=child_env(tree),
    )
    if proc.returncode != 0:
        print(proc.stderr, file=sys.stderr)
        return None
    return json.loads(proc.stdout.strip().splitlines()[-1])


def compare(args, bundle: str, clip: str, what: str, source: str) -> int:
    """OLD (git ``args.compare``) and NEW (this tree) children alternately, ``args.rounds`` times each."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_face_ref import ref_tree

    tree = ref_tree(args.compare)
    new = ref_tree(args.new_ref) if args.new_ref else None
    print(
        f"bundle: {what}\nframes: {args.frames} x 576x768 from {source}; OLD = {args.compare}, "
        f"NEW = {args.new_ref or 'this tree'}; Python {sys.executable}"
    )
    print(
        "round  code  peak MB  (anon + file at end)  first decision s  frame ms  observe ms  decide ms  load"
    )
    rows = []
    for k in range(args.rounds):
        order = (("OLD", tree), ("NEW", new)) if k % 2 == 0 else (("NEW", new), ("OLD", tree))
        for label, t in order:
            res = run_child(args, bundle, clip, t)
            if res is None:
                return 1
            want = str(ROOT) if t is None else str(t.parent)
            if not res["imported_from"].startswith(want):
                print(
                    f"{label} child imported wheelintent from {res['imported_from']}",
                    file=sys.stderr,
                )
                return 1
            parts = res["rss_end_mb"]
            med = res["median_ms"]
            print(
                f"{k + 1:5d}  {label:4s}  {res['peak_mb']:7.1f}  ({parts.get('RssAnon', 0):5.1f} + "
                f"{parts.get('RssFile', 0):5.1f})        {res['startup_s'] or float('nan'):8.3f}       "
                f"{med['frame']:7.3f}   {med['observe']:8.3f}   {med['decide']:7.3f}   {os.getloadavg()[0]:4.1f}"
            )
            rows.append({"round": k + 1, "code": label, **res})
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument(
        "--bundle",
        default=None,
        help="bundle directory (default: models/head-default or a hand-made one)",
    )
    ap.add_argument(
        "--source", default=None, help="a video clip to use instead of generated frames"
    )
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument(
        "--drawn", action="store_true", help="drawn head-like frames instead of a synthetic clip"
    )
    ap.add_argument("--json", default=None, help="also write the figures to this JSON file")
    ap.add_argument(
        "--compare", default=None, metavar="REF", help="OLD = this git ref, NEW = this tree"
    )
    ap.add_argument("--rounds", type=int, default=3, help="rounds of --compare")
    ap.add_argument(
        "--new-ref",
        default=None,
        metavar="REF",
        help="with --compare: NEW = this git ref instead of this tree (to run under another venv's Python)",
    )
    ap.add_argument(
        "--child", nargs=3, metavar=("BUNDLE", "CLIP", "T_LAUNCH"), help=argparse.SUPPRESS
    )
    args = ap.parse_args()
    if args.child:
        child(args.child[0], args.child[1], float(args.child[2]), args.frames)
        return 0
    tmp = Path(tempfile.mkdtemp(prefix="bench_runtime_"))
    bundle = args.bundle
    if bundle is None and (ROOT / "models" / "head-default" / "bundle.json").is_file():
        bundle = str(ROOT / "models" / "head-default")
    what = bundle
    if bundle is None:
        from wheelintent.export.bundle_writer import write_head_bundle
        from wheelintent.export.handmade import handmade_head_state

        bundle = str(
            write_head_bundle(
                handmade_head_state(crop_size=64, n_face=15, n_vertical=10),
                tmp / "bundle",
                provenance={"training_data": []},
            )
        )
        what = "hand-made bundle (64x64 crop, 15 eigenfaces, 3 x 10 per pose)"
    if args.source:
        clip, source = args.source, args.source
    else:
        import cv2

        got = None if args.drawn else _synth_frames(args.frames)
        frames, source = got if got is not None else _drawn_frames(args.frames)
        clip = str(tmp / "clip.avi")
        vw = cv2.VideoWriter(clip, cv2.VideoWriter_fourcc(*"MJPG"), 25.0, (768, 576))
        for f in frames:
            vw.write(f)
        vw.release()
    if args.compare:
        return compare(args, bundle, clip, what, source)
    res = run_child(args, bundle, clip, None)
    if res is None:
        return 1
    med, p95 = res["median_ms"], res["p95_ms"]
    print(f"bundle: {what}")
    print(
        f"frames: {res['frames']} x 576x768 from {source}; one core, 1 onnxruntime thread, cv2 1 thread"
    )
    print(f"face found in {100 * res['observed']:.0f}% of frames; actions {res['actions']}")
    print("per-stage medians (p95), ms:")
    for k in ("read", "observe", "features", "decide", "sink", "frame", "loop"):
        print(f"  {k:9s} {med[k]:8.3f}  ({p95[k]:.3f})")
    if res["face_distance_median_ms"] is not None:
        print(
            f"  of observe: face_distance ONNX {res['face_distance_median_ms']:.3f} ms x "
            f"{res['face_distance_calls_per_frame']:.2f} calls/frame"
        )
    print(f"whole loop: {res['fps']:.1f} frames/s")
    ok = "ok" if med["decide"] <= GOALS["decide_ms"] else "MISSED"
    print(
        f"latency, window's last frame features -> decision: {med['decide']:.3f} ms (goal <= 1 ms: {ok})"
    )
    print(f"latency, window's last frame in hand -> decision: {med['frame']:.3f} ms")
    ok = "ok" if res["peak_mb"] <= GOALS["peak_mb"] else "MISSED"
    print(
        f"peak memory (VmHWM, runtime-only process): {res['peak_mb']:.1f} MB (goal <= 150 MB: {ok})"
    )
    if res["startup_s"] is not None:
        ok = "ok" if res["startup_s"] <= GOALS["startup_s"] else "MISSED"
        print(
            f"process start -> first decision, excluding the window's 10 frames: {res['startup_s']:.3f} s "
            f"(goal <= 0.5 s: {ok}); of which imports + bundle load {res['load_s']:.3f} s"
        )
    else:
        print("no decision was made (no valid window): start-up not measured")
    parts = res["rss_end_mb"]
    if parts:
        print(
            f"  at the end: {parts['RssAnon']:.1f} MB the process's own (RssAnon) + {parts['RssFile']:.1f} MB "
            "of mapped library pages (RssFile, depends on the page cache)"
        )
    print(f"heavy modules in the runtime process: {res['heavy_modules_loaded'] or 'none'}")
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
