"""Per-frame speed of the head pipeline on one core: skin, localisation, features (issue 3 goal <= 1.8 ms).

Usage::

    .venv/bin/python benchmarks/bench_head_frame.py [--data DIR | --synth] [--frames 40] [--repeats 5]
        [--mediapipe-python /work/mpvenv/bin/python] [--json OUT.json]

One core: the process pins itself to one CPU (``os.sched_setaffinity``), OpenCV runs with
``cv2.setNumThreads(1)`` and the BLAS/OpenMP pools are limited to one thread by environment
variables set below *before* numpy is imported. Stages (each timed on its own, medians over
every frame and repeat):

- ``skin``: area-downscale to ``HeadParams.seg_width`` and ``core.skin.skin_mask`` (default rule);
- ``localisation``: erosion, dilation, components, largest region, face box, normalised crop
  and the eigenface reconstruction distance (``core.face`` + ``core.eigenspace``);
- ``features``: ``core.features.head_frame_features`` (symmetry curve, COG, intercept, three
  per-pose distances, face distance);
- ``total``: ``core.face.observe_head`` + ``head_frame_features`` end to end, first with a
  full-frame search (no track) and then tracking (the search window of the last face).

The eigenspaces have the thesis's sizes (15 eigenfaces, 3 x 10 per pose) and are fitted by
SVD on the benchmark's own crops: their values do not change the timing. Also timed: the
Jia and Hu pipeline (``training/jia_hu.py``; Haar detection on the whole frame, and CamShift +
second-layer cascades when tracking), and MediaPipe FaceMesh on the same frames when a Python
with ``mediapipe`` is given (it runs as a sidecar process pinned to one core with ``taskset``
semantics, see ``--mediapipe-python``; mediapipe is not a project dependency).
"""

from __future__ import annotations

import os

for _v in (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "NUMEXPR_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
    "BLIS_NUM_THREADS",
):
    os.environ[_v] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from wheelintent.core.eigenspace import Eigenspace, reconstruction_distance  # noqa: E402
from wheelintent.core.face import (  # noqa: E402
    HeadParams,
    cut_crop,
    face_box_from_region,
    largest_skin_region,
    observe_head,
)
from wheelintent.core.features import HeadFeatureModel, head_frame_features, scaled_k  # noqa: E402
from wheelintent.core.skin import default_skin_model, skin_mask  # noqa: E402

GOAL_MS = 1.8
FRAME_SHAPE = (576, 768)

MEDIAPIPE_SIDECAR = r"""
import json, os, sys, time
for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "TF_NUM_INTRAOP_THREADS",
          "TF_NUM_INTEROP_THREADS"):
    os.environ[v] = "1"
os.sched_setaffinity(0, {int(sys.argv[3])})
import cv2
cv2.setNumThreads(1)
import mediapipe as mp
paths = sorted(p for p in os.listdir(sys.argv[1]) if p.endswith(".png"))
frames = [cv2.cvtColor(cv2.imread(os.path.join(sys.argv[1], p)), cv2.COLOR_BGR2RGB) for p in paths]
repeats = int(sys.argv[2])
out = {"version": mp.__version__}
for mode, static in (("tracking", False), ("static", True)):
    times, found = [], 0
    with mp.solutions.face_mesh.FaceMesh(static_image_mode=static, max_num_faces=1,
                                         refine_landmarks=False) as fm:
        fm.process(frames[0])
        for _ in range(repeats):
            for f in frames:
                t = time.perf_counter()
                r = fm.process(f)
                times.append(time.perf_counter() - t)
                found += r.multi_face_landmarks is not None
    times.sort()
    out[mode] = {"median_ms": 1000 * times[len(times) // 2], "found": found, "n": len(times)}
print(json.dumps(out))
"""


def pin_one_core() -> int:
    """Pin this process to one CPU of those it may use and single-thread OpenCV; return the CPU."""
    cpu = min(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpu})
    cv2.setNumThreads(1)
    return cpu


def drawn_frames(n: int, seed: int = 0) -> list[np.ndarray]:
    """Fallback frames: a skin-coloured head with eyes, nose and mouth over a textured background."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        f = rng.integers(40, 120, size=(*FRAME_SHAPE, 3), dtype=np.uint8)
        f = cv2.GaussianBlur(f, (0, 0), 6)
        cx, cy = 384 + int(20 * np.sin(i / 3)), 260
        cv2.rectangle(f, (cx - 150, cy + 130), (cx + 150, 576), (90, 60, 50), -1)  # shirt
        cv2.ellipse(f, (cx, cy + 120), (45, 60), 0, 0, 360, (120, 150, 200), -1)  # neck
        cv2.ellipse(f, (cx, cy), (85, 110), 0, 0, 360, (125, 155, 210), -1)  # face, YCrCb skin
        for ex in (-35, 35):
            cv2.ellipse(f, (cx + ex, cy - 25), (14, 7), 0, 0, 360, (50, 50, 60), -1)
        cv2.line(f, (cx, cy - 15), (cx - 6 + i % 5, cy + 25), (90, 110, 160), 4)
        cv2.ellipse(f, (cx, cy + 55), (28, 8), 0, 0, 360, (80, 80, 150), -1)
        cv2.ellipse(f, (cx, cy - 95), (90, 40), 0, 180, 360, (30, 30, 40), -1)  # hair
        out.append(f)
    return out


def dataset_frames(root: str, n: int) -> list[np.ndarray]:
    """Up to n colour 576x768 frames of a dataset: consecutive window frames from sequences.csv
    (so that tracking sees real motion), else frames.csv images (resized if needed)."""
    from wheelintent.dataset import load_dataset, read_image, read_window

    ds = load_dataset(root)
    if ds.sequences:
        step = max(1, len(ds.sequences) // max(1, -(-n // 10)))
        images = [im for s in ds.sequences[::step] for im in read_window(s.frames)][:n]
    elif ds.frames:
        step = max(1, len(ds.frames) // n)
        images = [read_image(fr.path) for fr in ds.frames[::step][:n]]
    else:
        raise SystemExit(f"{root}: neither sequences.csv nor frames.csv has frames to time")
    out = []
    for im in images:
        if im.ndim == 2:
            im = cv2.cvtColor(im, cv2.COLOR_GRAY2BGR)
        if im.shape[:2] != FRAME_SHAPE:
            im = cv2.resize(im, FRAME_SHAPE[::-1], interpolation=cv2.INTER_LINEAR)
        out.append(im)
    return out


def synth_frames(n: int) -> tuple[list[np.ndarray], str]:
    """Frames from wheelintent.synth.generate_dataset (one subject, every pose), or drawn ones."""
    try:
        from wheelintent.synth import generate_dataset
    except ImportError as e:
        return drawn_frames(
            n
        ), f"drawn frames (wheelintent.synth.generate_dataset unavailable: {e})"
    tmp = tempfile.mkdtemp(prefix="bench_synth_")
    per_pose = max(1, -(-n // 5))
    generate_dataset(
        Path(tmp),
        subjects=2,
        seed=0,
        frames_per_pose=max(1, -(-per_pose // 2)),
        sequences_per_class=0,
        clips=0,
    )
    return dataset_frames(tmp, n), f"wheelintent.synth.generate_dataset, 2 subjects ({tmp})"


def fit_spaces(crops: list[np.ndarray], size: int) -> tuple[Eigenspace, tuple[Eigenspace, ...]]:
    """Eigenspaces of the thesis's sizes (15; 3 x 10) from the crops, by SVD (timing only)."""
    rng = np.random.default_rng(1)
    x = np.stack([c.reshape(-1) for c in crops]).astype(np.float32)
    if len(x) < 16:  # pad with jittered copies so there are enough components
        x = np.concatenate(
            [
                x,
                x[rng.integers(0, len(x), 16 - len(x) + 8)]
                + rng.normal(0, 0.1, (16 - len(x) + 8, x.shape[1])).astype(np.float32),
            ]
        )

    def space(rows: np.ndarray, k: int) -> Eigenspace:
        mean = rows.mean(axis=0)
        _, _, vt = np.linalg.svd(rows - mean, full_matrices=False)
        return Eigenspace(mean.astype(np.float32), np.ascontiguousarray(vt[:k], dtype=np.float32))

    return space(x, 15), tuple(
        space(x + rng.normal(0, 0.05, x.shape).astype(np.float32), 10) for _ in range(3)
    )


def median_ms(fn, items: list, repeats: int) -> tuple[float, list]:
    """Median wall time of fn(item) in ms over every item and repeat, and the last results."""
    times, last = [], []
    for r in range(repeats):
        res = []
        for it in items:
            t = time.perf_counter()
            res.append(fn(it))
            times.append(time.perf_counter() - t)
        if r == repeats - 1:
            last = res
    return 1000.0 * float(np.median(times)), last


def bench_core(frames: list[np.ndarray], repeats: int) -> dict:
    """Per-stage medians of the core head pipeline."""
    params = HeadParams()
    skin = default_skin_model()
    H, W = frames[0].shape[:2]
    scale = W / params.seg_width
    sh = int(round(H / scale))

    def stage_skin(f: np.ndarray) -> np.ndarray:
        return skin_mask(cv2.resize(f, (params.seg_width, sh), interpolation=cv2.INTER_AREA), skin)

    t_skin, masks = median_ms(stage_skin, frames, repeats)
    boxes = []
    crops = []
    for f, m in zip(frames, masks, strict=True):
        found = largest_skin_region(m, params)
        box = face_box_from_region(found[0], scale, params.box_aspect) if found else None
        crop = cut_crop(f, box, params.crop_size) if box else None
        boxes.append(box)
        if crop is not None:
            crops.append(crop)
    if not crops:
        raise SystemExit("no frame gave a skin region: cannot time localisation and features")
    face_space, vertical = fit_spaces(crops, params.crop_size)
    model = HeadFeatureModel(params.crop_size, scaled_k(params.crop_size), face_space, vertical)

    def dist(c: np.ndarray) -> float:
        return reconstruction_distance(c, face_space)

    def stage_loc(item: tuple[np.ndarray, np.ndarray]) -> np.ndarray | None:
        f, m = item
        found = largest_skin_region(m, params)
        if found is None:
            return None
        box = face_box_from_region(found[0], scale, params.box_aspect)
        crop = cut_crop(f, box, params.crop_size)
        if crop is not None:
            dist(crop)
        return crop

    t_loc, loc_crops = median_ms(stage_loc, list(zip(frames, masks, strict=True)), repeats)
    good = [c for c in loc_crops if c is not None]
    t_feat, _ = median_ms(lambda c: head_frame_features(c, model), good, repeats)

    def total_full(f: np.ndarray) -> bool:
        obs, _ = observe_head(f, params, None, dist, skin)
        if obs.ok:
            head_frame_features(obs.crop, model)
        return obs.ok

    t_total, oks = median_ms(total_full, frames, repeats)

    # tracking: each frame searched in the window of the previous frame's face
    states = []
    st = None
    for f in frames:
        obs, st = observe_head(f, params, None, dist, skin)
        states.append(st)
    tracked_items = list(zip(frames[1:], states[:-1], strict=True)) or [(frames[0], states[0])]

    def total_tracked(item) -> bool:
        f, s = item
        obs, _ = observe_head(f, params, s, dist, skin)
        if obs.ok:
            head_frame_features(obs.crop, model)
        return obs.ok

    t_tracked, _ = median_ms(total_tracked, tracked_items, repeats)
    return {
        "skin_ms": t_skin,
        "localisation_ms": t_loc,
        "features_ms": t_feat,
        "stages_sum_ms": t_skin + t_loc + t_feat,
        "total_full_search_ms": t_total,
        "total_tracked_ms": t_tracked,
        "faces_found": int(sum(oks)),
        "frames": len(frames),
    }


def bench_jia_hu(frames: list[np.ndarray], repeats: int) -> dict:
    """Jia and Hu per frame: whole-frame Haar detection, and CamShift + second layer when tracking."""
    from wheelintent.training.jia_hu import JiaHuParams, JiaHuTracker

    tr = JiaHuTracker(JiaHuParams())

    def detect(f: np.ndarray) -> bool:
        tr.reset()
        return tr.step(f).ok

    t_detect, found = median_ms(detect, frames, repeats)
    times = []
    n_ok = 0
    for _ in range(repeats):
        tr.reset()
        tr.step(frames[0])
        for f in frames[1:]:
            t = time.perf_counter()
            n_ok += tr.step(f).ok
            times.append(time.perf_counter() - t)
    return {
        "detect_full_frame_ms": t_detect,
        "faces_found": int(sum(found)),
        "tracked_step_ms": 1000.0 * float(np.median(times)) if times else float("nan"),
        "tracked_ok": n_ok,
        "tracked_n": len(times),
    }


def bench_mediapipe(frames: list[np.ndarray], repeats: int, python: str | None, cpu: int) -> dict:
    """MediaPipe FaceMesh in a sidecar Python on the same frames, or why it was skipped."""
    if python is None:
        try:
            import mediapipe  # noqa: F401

            python = sys.executable
        except ImportError:
            return {
                "skipped": "mediapipe is not importable here and no --mediapipe-python was given"
            }
    if not Path(python).exists():
        return {"skipped": f"--mediapipe-python {python} does not exist"}
    with tempfile.TemporaryDirectory(prefix="bench_mp_") as d:
        for i, f in enumerate(frames):
            cv2.imwrite(os.path.join(d, f"{i:04d}.png"), f)
        try:
            r = subprocess.run(
                [python, "-c", MEDIAPIPE_SIDECAR, d, str(repeats), str(cpu)],
                capture_output=True,
                text=True,
                timeout=600,
            )
        except (OSError, subprocess.TimeoutExpired) as e:
            return {"skipped": f"sidecar failed: {e}"}
    if r.returncode != 0:
        tail = (r.stderr or "").strip().splitlines()[-1:] or ["no message"]
        return {"skipped": f"sidecar exited {r.returncode}: {tail[0]}"}
    try:
        return json.loads(r.stdout.strip().splitlines()[-1])
    except (ValueError, IndexError):
        return {"skipped": f"sidecar printed no result: {r.stdout[-200:]!r}"}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    src = ap.add_mutually_exclusive_group()
    src.add_argument("--data", help="a dataset (docs/DATASET.md) whose frames.csv images are timed")
    src.add_argument(
        "--synth",
        action="store_true",
        help="generate a small synthetic set (default when no --data)",
    )
    src.add_argument("--drawn", action="store_true", help="use simple drawn frames (no synth)")
    ap.add_argument("--frames", type=int, default=40, help="number of frames (default 40)")
    ap.add_argument(
        "--repeats", type=int, default=5, help="passes over the frames per stage (default 5)"
    )
    ap.add_argument(
        "--mediapipe-python",
        default=None,
        help="a Python with mediapipe installed (e.g. /work/mpvenv/bin/python) to time FaceMesh",
    )
    ap.add_argument("--no-jia-hu", action="store_true", help="skip timing the Jia and Hu pipeline")
    ap.add_argument("--json", default=None, help="also write the results to this JSON file")
    args = ap.parse_args(argv)
    if args.frames < 2 or args.repeats < 1:
        ap.error("--frames must be >= 2 and --repeats >= 1")
    cpu = pin_one_core()
    if args.data:
        frames, source = dataset_frames(args.data, args.frames), f"dataset {args.data}"
    elif args.drawn:
        frames, source = drawn_frames(args.frames), "drawn frames"
    else:
        frames, source = synth_frames(args.frames)
    print(
        f"{len(frames)} frames {frames[0].shape[1]}x{frames[0].shape[0]} from {source}; "
        f"pinned to CPU {cpu}, cv2 threads {cv2.getNumThreads()}, {args.repeats} repeats; "
        f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs (other work inflates every time)",
        flush=True,
    )
    res = {
        "source": source,
        "cpu": cpu,
        "load_average": os.getloadavg()[0],
        "core": bench_core(frames, args.repeats),
    }
    c = res["core"]
    print("core head pipeline, median ms per frame:")
    for k in (
        "skin_ms",
        "localisation_ms",
        "features_ms",
        "stages_sum_ms",
        "total_full_search_ms",
        "total_tracked_ms",
    ):
        print(f"  {k:22s} {c[k]:7.3f}")
    print(
        f"  faces found {c['faces_found']}/{c['frames']}; goal <= {GOAL_MS} ms: "
        f"{'met' if c['total_full_search_ms'] <= GOAL_MS else 'NOT met'} (full search), "
        f"{'met' if c['total_tracked_ms'] <= GOAL_MS else 'NOT met'} (tracking)"
    )
    if not args.no_jia_hu:
        j = res["jia_hu"] = bench_jia_hu(frames, max(1, args.repeats // 2))
        print(
            f"Jia and Hu: full-frame detection {j['detect_full_frame_ms']:.2f} ms "
            f"(face in {j['faces_found']}/{len(frames)}), tracked step {j['tracked_step_ms']:.2f} ms "
            f"(ok {j['tracked_ok']}/{j['tracked_n']})"
        )
    m = res["mediapipe"] = bench_mediapipe(frames, args.repeats, args.mediapipe_python, cpu)
    if "skipped" in m:
        print(f"MediaPipe FaceMesh: skipped ({m['skipped']})")
    else:
        print(
            f"MediaPipe FaceMesh {m['version']}: tracking {m['tracking']['median_ms']:.2f} ms "
            f"(face in {m['tracking']['found']}/{m['tracking']['n']}), static {m['static']['median_ms']:.2f} ms "
            f"(face in {m['static']['found']}/{m['static']['n']})"
        )
        print(
            f"  core pipeline / FaceMesh tracking = {c['total_tracked_ms'] / m['tracking']['median_ms']:.2f}"
        )
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
