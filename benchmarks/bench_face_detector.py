"""The MTCNN face detector and landmark stage: cost per frame, and what it finds on real and rendered faces.

Usage::

    .venv/bin/python benchmarks/bench_face_detector.py speed --synth DIR [--frames 100]
        [--mediapipe-python PY] [--json OUT] [--compare REF [--rounds 3]]
    .venv/bin/python benchmarks/bench_face_detector.py profile --synth DIR [--frames 60]
        [--sizes 576x768,720x1280] [--compare REF [--rounds 3]]
    .venv/bin/python benchmarks/bench_face_detector.py accuracy [--aws DIR] [--cmu DIR] [--synth DIR]

``speed`` (one core: the process pins itself to one CPU, onnxruntime and OpenCV single-threaded)
runs ``runtime.landmark_stage.LandmarkStage`` over the frames of a rendered set's clips and
prints medians of an *acquisition* frame (the full MTCNN pyramid: P-, R-, O-Net, then one
tracking pass) and of a *tracked* frame (O-Net alone on the last box, ``track_crops`` views,
plus the landmark pose), each as the stage's ``observe`` measures it end to end; the peak
resident memory of this process; and, with ``--mediapipe-python`` (a Python with mediapipe
0.10.x, which still has ``solutions.face_mesh``), FaceMesh on the same frames through the
sidecar of ``benchmarks/bench_head_frame.py`` (mediapipe is not a project dependency).

``profile`` runs the default bundle (``models/head-default``) through the runtime's own objects
(``load_bundle``, ``OnnxRecogniser``, ``Runtime``: the loop of ``wheelintent run``) over the same
frames at each ``--sizes`` (HxW; a size other than the set's own is the frame scaled to the new height
and padded sideways by replicating its border, so the face grows with the frame), and splits each
*tracked* frame into its stages (medians, ms): ``crop`` (cut and resize to 48x48, normalise),
``onet`` (the O-Net session), ``refine_rest`` (the rest of ``refine_faces``: square, regression,
landmarks in the frame), ``tracker_rest`` (``DriverTracker.step`` without the refine: plausibility,
driver checks, the border rule), ``pose`` (``LandmarkStage.features_of``: the landmark pose and the
feature vector), ``observe`` (the stage end to end), ``decide`` (window, rules, gate), ``loop_rest``
(the rest of ``Runtime.process``: the record, a null sink) and ``frame`` (all of ``Runtime.process``).

``--compare REF`` (``speed`` and ``profile``): the same measurement in child processes, alternately
on the package at git ``REF`` (``benchmarks/bench_face_ref.py``) and on this tree, ``--rounds`` times
each, with the same Python, libraries and model files; for ``speed`` FaceMesh runs once per round on
the same frames, and the table gives OLD and NEW against it.

``accuracy`` prints, for each data set given:

- aws-photos-dev (colour photos): the photos with a face found; yaw and pitch relative to the
  neutral (the median of the ``centre`` photos, as the runtime's neutral is the user's own
  resting pose); the 3-way (centre / left / right, on the centre, left, right photos) and
  5-way (centre / left / right / up / down) pose by a fixed rule: centre if both relative
  angles are within ``--pose-deg`` (15), else the larger one's side;
- cmu-faces-dev (32x30 grey): faces found per pose at ``--cmu-upscale`` (4x, cubic); and how
  often a face tracked from the subject's straight image (O-Net on its box) holds on the
  turned or raised image of the same subject and expression, which is what the runtime does
  when a user turns from the neutral pose; the 4-way pose of the found faces, same rule,
  neutral = the subject's straight images (leave-subject-out needs nothing more: nothing is
  fitted);
- a rendered set (``wheelintent synth``): the share of frames.csv poses with a face found, the
  MAE of yaw and pitch relative to each subject's centre poses, and, through the stage over
  every clip frame whose head is fully in view, the share observed and the MAE of the angles
  relative to the clip's first second; and the 3-intent accuracy per family of its labelled
  10-frame windows (sequences.csv) through the stage and ``core.decision.decide`` with fixed
  angle rules (:data:`SEQ_RULES`, nothing learned; neutral = the subject's centre poses;
  undecided counts as wrong).
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

import argparse  # noqa: E402
import collections  # noqa: E402
import csv  # noqa: E402
import json  # noqa: E402
import resource  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from wheelintent.core.face_detect import DetectParams  # noqa: E402
from wheelintent.core.landmark_pose import landmark_pose  # noqa: E402
from wheelintent.runtime.face_detector import FaceDetector  # noqa: E402
from wheelintent.runtime.landmark_stage import LandmarkStage  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_face_ref import child_env, imported_from, ref_tree  # noqa: E402
from bench_runtime import _peak_mb  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def pin_one_core() -> int:
    cpu = min(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpu})
    cv2.setNumThreads(1)
    return cpu


def peak_mb() -> float:
    """Peak resident memory of this process image (bench_runtime's measure)."""
    return _peak_mb(resource)


def clip_frames(root: Path, limit: int | None = None):
    """(clip path, frame index, BGR frame, truth row) of every clip frame of a rendered set."""
    truth = {r["ref"]: r for r in csv.DictReader(open(root / "truth.csv"))}
    for c in csv.DictReader(open(root / "clips.csv")):
        cap = cv2.VideoCapture(str(root / c["path"]))
        i = 0
        while True:
            ok, im = cap.read()
            if not ok:
                break
            yield c, i, im, truth.get(f"{c['path']}#{i}")
            i += 1
            if limit is not None and i >= limit:
                break
        cap.release()


def bench_speed(args) -> dict:
    cpu = pin_one_core()
    det = FaceDetector.from_dir(params=DetectParams(acquire=args.acquire))
    stage = LandmarkStage.from_parts(det)
    acq, trk = [], []
    cur, shape = None, None
    for c, _i, im, _t in clip_frames(
        Path(args.synth), args.frames
    ):  # streamed: memory is the stage's
        if c["path"] != cur:
            cur = c["path"]
            stage.forget_driver()
        shape = im.shape
        t = time.perf_counter()
        stage.observe(im)
        dt = time.perf_counter() - t
        (acq if stage.last.acquired else trk).append(dt)
    peak = peak_mb()
    frames = [im for _, _, im, _ in clip_frames(Path(args.synth), args.frames)]
    full = []
    for f in frames[:: max(1, len(frames) // 40)]:
        t = time.perf_counter()
        det.detect(f)
        full.append(time.perf_counter() - t)
    res = {
        "cpu": cpu,
        "frames": len(acq) + len(trk),
        "frame_shape": list(shape),
        "acquisition_frame_ms": 1000 * float(np.median(acq)),
        "acquisition_frames": len(acq),
        "tracked_frame_ms": 1000 * float(np.median(trk)),
        "tracked_frames": len(trk),
        "detect_only_ms": 1000 * float(np.median(full)),
        "mean_frame_ms": 1000 * float(np.mean(acq + trk)),
        "peak_rss_mb_streaming": peak,
        "acquire": det.params.acquire,
        "track_crops": det.params.track_crops,
        "redetect_every": stage.tracker.params.redetect_every,
        "imported_from": imported_from(),
    }
    if args.mediapipe_python:
        from bench_head_frame import bench_mediapipe  # the one FaceMesh sidecar of the benchmarks

        res["mediapipe"] = bench_mediapipe(frames, 1, args.mediapipe_python, cpu)
    return res


def sized(im: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """The frame at (H, W): scaled to height H, then padded (border replicated) or cut sideways to width W."""
    H, W = size
    if im.shape[:2] == (H, W):
        return im
    w = int(round(im.shape[1] * H / im.shape[0]))
    im = cv2.resize(
        im, (w, H), interpolation=cv2.INTER_AREA if H < im.shape[0] else cv2.INTER_LINEAR
    )
    if w >= W:
        x = (w - W) // 2
        return np.ascontiguousarray(im[:, x : x + W])
    left = (W - w) // 2
    return cv2.copyMakeBorder(im, 0, 0, left, W - w - left, cv2.BORDER_REPLICATE)


PROFILE_STAGES = (
    "crop",
    "onet",
    "refine_rest",
    "tracker_rest",
    "pose",
    "observe",
    "decide",
    "loop_rest",
    "frame",
)


def bench_profile(args) -> dict:
    """The stages of a tracked frame through the runtime's own objects (module docstring, ``profile``)."""
    from dataclasses import replace

    from wheelintent.core import face_detect
    from wheelintent.runtime.bundle import load_bundle
    from wheelintent.runtime.capture import Frame
    from wheelintent.runtime.loop import Runtime
    from wheelintent.runtime.recogniser import OnnxRecogniser
    from wheelintent.runtime.safety import Policy

    cpu = pin_one_core()
    rec = OnnxRecogniser(load_bundle(args.bundle, threads=1))
    stage = rec.stage
    spent: dict[str, float] = collections.defaultdict(float)

    def timed(name, fn):
        def run(*a, **k):
            t = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                spent[name] += time.perf_counter() - t

        return run

    face_detect.crop_patches = timed("crop", face_detect.crop_patches)
    stage.detector.nets["onet"] = timed("onet", stage.detector.nets["onet"])
    stage.tracker.refine = timed("refine", stage.tracker.refine)
    stage.features_of = timed("pose", stage.features_of)
    policy = replace(Policy.from_dict(rec.bundle.policy), neutral_seconds=0.0)
    out: dict = {"cpu": cpu, "imported_from": imported_from(), "sizes": {}}
    for size in args.sizes:
        rows: dict[str, list[float]] = {k: [] for k in PROFILE_STAGES}
        acq = []
        for _rep in range(args.repeats):
            cur, rt, n = None, None, 0
            for c, _i, im, _t in clip_frames(Path(args.synth), args.frames):
                if c["path"] != cur:
                    cur = c["path"]
                    rec.recentre()
                    rt = Runtime(rec, [], policy=policy, source_rate=25.0)
                img = sized(im, size)
                spent.clear()
                t = time.perf_counter()
                r = rt.process(Frame(n, n / 25.0, img))
                wall = time.perf_counter() - t
                n += 1
                last = stage.last
                if last is None or last.face is None:
                    continue
                ms = {k: 1e3 * v for k, v in spent.items()}
                tm = r["timing"]
                if last.acquired:
                    acq.append(tm["observe_ms"])
                    continue
                if not last.ok or "refine" not in ms or r["raw"] is None:
                    continue  # a tracked frame whose window was decided
                rows["crop"].append(ms["crop"])
                rows["onet"].append(ms["onet"])
                rows["refine_rest"].append(ms["refine"] - ms["crop"] - ms["onet"])
                rows["pose"].append(ms.get("pose", 0.0))
                rows["tracker_rest"].append(tm["observe_ms"] - ms["refine"] - ms.get("pose", 0.0))
                rows["observe"].append(tm["observe_ms"])
                rows["decide"].append(tm["decide_ms"])
                rows["loop_rest"].append(1e3 * wall - tm["observe_ms"] - tm["decide_ms"])
                rows["frame"].append(1e3 * wall)
        out["sizes"]["x".join(map(str, size))] = {
            "tracked_frames": len(rows["frame"]),
            "acquisition_frames": len(acq),
            "acquisition_ms": float(np.median(acq)) if acq else None,
            "median_ms": {k: float(np.median(v)) if v else None for k, v in rows.items()},
        }
    out["peak_mb"] = peak_mb()
    return out


def run_child(argv: list[str], tree: Path | None) -> dict:
    """This script in a child process (on the package in ``tree``, or this one), its JSON result."""
    with tempfile.TemporaryDirectory(prefix="bench_face_child_") as d:
        out = Path(d) / "res.json"
        proc = subprocess.run(
            [sys.executable, __file__, *argv, "--json", str(out)],
            env=child_env(tree),
            capture_output=True,
            text=True,
        )
        if proc.returncode != 0:
            raise SystemExit(f"child {argv[0]} failed:\n{proc.stderr[-2000:]}")
        return json.loads(out.read_text())


def compare(args, argv: list[str]) -> dict:
    """OLD (git ``args.compare``) and NEW (this tree) alternately in child processes, ``args.rounds`` times."""
    tree = ref_tree(args.compare)
    frames = None
    if args.cmd == "speed" and args.mediapipe_python:
        frames = [im for _, _, im, _ in clip_frames(Path(args.synth), args.frames)]
    rounds = []
    for k in range(args.rounds):
        got = {}
        for label, t in (
            (("old", tree), ("new", None)) if k % 2 == 0 else (("new", None), ("old", tree))
        ):
            got[label] = run_child(argv, t)
            where = got[label]["imported_from"]
            if (t is None) != where.startswith(str(ROOT)):
                raise SystemExit(f"{label} child imported wheelintent from {where}")
        if frames is not None:
            from bench_head_frame import bench_mediapipe

            got["mediapipe"] = bench_mediapipe(
                frames, 1, args.mediapipe_python, min(os.sched_getaffinity(0))
            )
        got["load"] = os.getloadavg()[0]
        rounds.append(got)
        print_round(args, k, got)
    return {"compare": args.compare, "rounds": rounds}


def print_round(args, k: int, got: dict) -> None:
    """One round of ``--compare`` as table rows (stderr, so that stdout stays the JSON)."""
    if args.cmd == "speed":
        mp = got.get("mediapipe", {}).get("tracking", {}).get("median_ms")
        for label in ("old", "new"):
            r = got[label]
            ratio = f"{r['tracked_frame_ms'] / mp:.3f}" if mp else "-"
            print(
                f"round {k + 1} {label}: acquisition {r['acquisition_frame_ms']:.2f} ms "
                f"({r['acquisition_frames']}), tracked {r['tracked_frame_ms']:.3f} ms, FaceMesh tracked "
                f"{mp if mp is None else round(mp, 3)} ms, tracked / FaceMesh {ratio}, "
                f"peak {r['peak_rss_mb_streaming']:.1f} MB (load {got['load']:.1f})",
                file=sys.stderr,
            )
        return
    for size in got["new"]["sizes"]:
        print(f"round {k + 1} {size} (load {got['load']:.1f}):", file=sys.stderr)
        for stage in (*PROFILE_STAGES, "acquisition_ms"):
            vals = []
            for label in ("old", "new"):
                s = got[label]["sizes"][size]
                v = s["acquisition_ms"] if stage == "acquisition_ms" else s["median_ms"][stage]
                vals.append("-" if v is None else f"{v:7.3f}")
            print(f"  {stage:14s} old {vals[0]}  new {vals[1]}", file=sys.stderr)


def _rule(dy: float, dp: float, deg: float) -> str:
    """The fixed pose rule: centre within deg on both axes, else the larger relative angle's side."""
    if max(abs(dy), abs(dp)) < deg:
        return "centre"
    if abs(dy) >= abs(dp):
        return "right" if dy > 0 else "left"
    return "up" if dp > 0 else "down"


def acc_aws(root: Path, det: FaceDetector, deg: float) -> dict:
    rows = list(csv.DictReader(open(root / "frames.csv")))
    est = []
    for r in rows:
        im = cv2.imread(str(root / r["path"]))
        faces = det.detect(im)
        if faces:  # the tracker's measuring pass: O-Net on the detected box
            (f,) = det.refine(im, [faces[0].box])
            f = f or faces[0]
            est.append(landmark_pose(f.landmarks, im.shape)[:2])
        else:
            est.append((np.nan, np.nan))
    est = np.array(est)
    centre = [i for i, r in enumerate(rows) if r["pose"] == "centre"]
    neutral = np.nanmedian(est[centre], axis=0)
    out = {
        "photos": len(rows),
        "found": int(np.isfinite(est[:, 0]).sum()),
        "neutral": neutral.round(1).tolist(),
    }
    per = []
    c3 = n3 = c5 = 0
    for r, e in zip(rows, est, strict=True):
        d = e - neutral
        pred = _rule(d[0], d[1], deg) if np.all(np.isfinite(d)) else None
        per.append(
            (
                Path(r["path"]).name,
                r["pose"],
                float(r["yaw_deg"]),
                float(r["pitch_deg"]),
                round(float(d[0]), 1),
                round(float(d[1]), 1),
                pred,
            )
        )
        c5 += pred == r["pose"]
        if r["pose"] in ("centre", "left", "right"):
            n3 += 1
            c3 += (
                (pred if pred in ("centre", "left", "right") else "centre") == r["pose"]
                if pred
                else 0
            )
    out.update(
        {
            "pose3_correct": c3,
            "pose3_n": n3,
            "pose5_correct": c5,
            "pose5_n": len(rows),
            "per_photo": per,
        }
    )
    return out


def acc_cmu(root: Path, det_params_upscale: int, deg: float) -> dict:
    det = FaceDetector.from_dir(params=DetectParams(min_face_frac=0.2))
    rows = list(csv.DictReader(open(root / "frames.csv")))
    up = det_params_upscale

    def load(path: str) -> np.ndarray:
        g = cv2.imread(str(root / path), cv2.IMREAD_GRAYSCALE)
        return cv2.resize(g, (g.shape[1] * up, g.shape[0] * up), interpolation=cv2.INTER_CUBIC)

    found, total = collections.Counter(), collections.Counter()
    tracked, ttotal = collections.Counter(), collections.Counter()
    straight = {}
    for r in rows:
        if r["pose"] == "centre":
            im = load(r["path"])
            faces = det.detect(im)
            key = Path(r["path"]).name.replace("_straight_", "_")
            straight[key] = faces[0] if faces else None
    poses: dict[str, list] = collections.defaultdict(list)
    for r in rows:
        im = load(r["path"])
        faces = det.detect(im)
        total[r["pose"]] += 1
        found[r["pose"]] += bool(faces)
        subj = r["subject"]
        face = None
        if r["pose"] != "centre":
            key = Path(r["path"]).name.replace(f"_{Path(r['path']).name.split('_')[1]}_", "_")
            s = straight.get(key)
            if s is not None:
                ttotal[r["pose"]] += 1
                (t,) = det.refine(im, [s.box])
                tracked[r["pose"]] += t is not None
                face = t
        else:
            face = straight.get(Path(r["path"]).name.replace("_straight_", "_"))
        if face is None and faces:
            face = faces[0]
        yp = landmark_pose(face.landmarks, im.shape)[:2] if face is not None else (np.nan, np.nan)
        poses[subj].append((r["pose"], yp))
    right = n = 0
    conf = collections.Counter()
    for _subj, items in poses.items():
        cen = np.array([yp for p, yp in items if p == "centre" and np.isfinite(yp[0])])
        if not len(cen):
            n += len(items)
            continue
        neutral = np.median(cen, axis=0)
        for p, yp in items:
            n += 1
            pred = (
                _rule(yp[0] - neutral[0], yp[1] - neutral[1], deg) if np.isfinite(yp[0]) else None
            )
            right += pred == p
            conf[(p, pred)] += 1
    return {
        "upscale": up,
        "found": dict(found),
        "total": dict(total),
        "tracked_from_straight": dict(tracked),
        "tracked_n": dict(ttotal),
        "pose4_correct": right,
        "pose4_n": n,
        "confusion": {f"{a}->{b}": v for (a, b), v in sorted(conf.items(), key=str)},
    }


def acc_synth(root: Path, det: FaceDetector) -> dict:
    rows = list(csv.DictReader(open(root / "frames.csv")))
    est, truth, subj = [], [], []
    for r in rows:
        im = cv2.imread(str(root / r["path"]))
        faces = det.detect(im)
        if not faces:
            continue
        (f,) = det.refine(im, [faces[0].box])
        f = f or faces[0]
        est.append(landmark_pose(f.landmarks, im.shape)[:2])
        truth.append((float(r["yaw_deg"]), float(r["pitch_deg"])))
        subj.append((r["subject"], r["pose"]))
    est, truth = np.array(est), np.array(truth)
    rel, trel = est.copy(), truth.copy()
    for s in {a for a, _ in subj}:
        idx = [i for i, (a, _) in enumerate(subj) if a == s]
        cen = [i for i in idx if subj[i][1] == "centre"]
        rel[idx] -= np.median(est[cen], axis=0)
        trel[idx] -= np.median(truth[cen], axis=0)
    out = {
        "poses": len(rows),
        "found": len(est),
        "pose_mae_yaw": float(np.abs(rel - trel)[:, 0].mean()),
        "pose_mae_pitch": float(np.abs(rel - trel)[:, 1].mean()),
    }
    stage = LandmarkStage.from_parts(det)
    seen = n = 0
    reasons = collections.Counter()
    errs = []
    cur = None
    first: list = []
    for c, _i, im, t in clip_frames(root):
        if c["path"] != cur:
            cur = c["path"]
            stage.forget_driver()
            first = []
        ok, reason, _, feats = stage.observe(im)
        reasons[reason] += 1
        if t is None or not t["visible"] or float(t["visible"]) < 0.999:
            continue
        n += 1
        seen += ok
        if ok:
            y = np.array([feats[0], feats[1], float(t["yaw_deg"]), float(t["pitch_deg"])])
            if len(first) < 25:
                first.append(y)
            base = np.median(np.array(first), axis=0)
            errs.append(np.abs((y[:2] - base[:2]) - (y[2:] - base[2:])))
    e = np.array(errs)
    out.update(
        {
            "clip_frames_in_view": n,
            "clip_observed": seen,
            "clip_reasons": dict(reasons),
            "clip_mae_yaw": float(e[:, 0].mean()),
            "clip_mae_pitch": float(e[:, 1].mean()),
        }
    )
    return out


#: the fixed angle rules of the sequence check (not learned: tau 6 degrees, floor 4, cross-talk guard 1x)
SEQ_RULES = {
    "rotation": {
        "kind": "angle",
        "family": "rotation",
        "feature": "yaw",
        "tau": 6.0,
        "tau_floor": 4.0,
        "n_end": 3,
        "centre_level": 0.0,
        "pose_threshold": 10.0,
        "other_feature": "pitch",
        "dominance": 1.0,
    },
    "vertical": {
        "kind": "angle",
        "family": "vertical",
        "feature": "pitch",
        "tau": 6.0,
        "tau_floor": 4.0,
        "n_end": 3,
        "centre_level": 0.0,
        "pose_threshold": 10.0,
    },
}


def acc_sequences(root: Path, det: FaceDetector) -> dict:
    """3-intent accuracy per family on sequences.csv through the stage (undecided = wrong), fixed rules."""
    from wheelintent.core.intents import DIRECTION, SPEED

    intent_of = {
        "rotation": DIRECTION,
        "vertical": SPEED,
    }  # motion class -> its command, per family
    stage = LandmarkStage.from_parts(det)
    neutral = {}
    for r in csv.DictReader(open(root / "frames.csv")):
        if r["pose"] == "centre":
            stage.forget_driver()
            ok, _, _, f = stage.observe(cv2.imread(str(root / r["path"])))
            if ok:
                neutral.setdefault(r["subject"], []).append(f)
    neutral = {k: np.median(np.array(v), axis=0) for k, v in neutral.items()}
    right, n = collections.Counter(), collections.Counter()
    for r in csv.DictReader(open(root / "sequences.csv")):
        stage.forget_driver()
        feats = []
        for path in r["frames"].split():
            ok, _, _, f = stage.observe(cv2.imread(str(root / path)))
            feats.append(f if ok else np.full(len(stage.names), np.nan, np.float32))
        fam = r["family"]
        want = intent_of[fam][r["label"]]
        d = stage.decide(np.array(feats), SEQ_RULES, neutral.get(r["subject"]))
        got = None
        if d.motion_class is not None:
            fam_d = d.family or fam
            got = intent_of[fam_d].get(d.motion_class)
            if d.family not in (None, fam):
                got = "other_family"
        n[fam] += 1
        right[fam] += got == want
    return {f: {"correct": right[f], "n": n[f]} for f in n}


def acc_haar(sets: dict[str, Path]) -> dict:
    """The fallback without weights: OpenCV's frontal Haar cascade, faces found and median time per image."""
    cascade = cv2.CascadeClassifier(cv2.data.haarcascades + "haarcascade_frontalface_default.xml")
    out = {}
    for name, root in sets.items():
        found = n = 0
        times = []
        for r in csv.DictReader(open(root / "frames.csv")):
            g = cv2.imread(str(root / r["path"]), cv2.IMREAD_GRAYSCALE)
            if name == "cmu":
                g = cv2.resize(g, (g.shape[1] * 4, g.shape[0] * 4), interpolation=cv2.INTER_CUBIC)
            t = time.perf_counter()
            faces = cascade.detectMultiScale(g, 1.1, 4, minSize=(max(24, g.shape[0] // 12),) * 2)
            times.append(time.perf_counter() - t)
            n += 1
            found += len(faces) > 0
        out[name] = {"found": found, "n": n, "median_ms": 1000 * float(np.median(times))}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("speed")
    s.add_argument(
        "--synth", required=True, help="a rendered set (wheelintent synth) whose clips are timed"
    )
    s.add_argument("--frames", type=int, default=100, help="frames per clip")
    s.add_argument("--mediapipe-python", default=None)
    s.add_argument("--json", default=None)
    s.add_argument(
        "--acquire",
        choices=["centerface", "mtcnn"],
        default="centerface",
        help="the acquisition search",
    )
    for q in (s,):
        q.add_argument(
            "--compare", default=None, metavar="REF", help="OLD = this git ref, NEW = this tree"
        )
        q.add_argument("--rounds", type=int, default=3, help="rounds of --compare")
    pr = sub.add_parser("profile")
    pr.add_argument("--synth", required=True, help="a rendered set whose clips are run")
    pr.add_argument("--frames", type=int, default=60, help="frames per clip")
    pr.add_argument("--sizes", default="576x768,720x1280", help="frame sizes HxW, comma-separated")
    pr.add_argument("--repeats", type=int, default=1, help="passes over the frames per size")
    pr.add_argument("--bundle", default=str(ROOT / "models" / "head-default"))
    pr.add_argument("--json", default=None)
    pr.add_argument(
        "--compare", default=None, metavar="REF", help="OLD = this git ref, NEW = this tree"
    )
    pr.add_argument("--rounds", type=int, default=3, help="rounds of --compare")
    a = sub.add_parser("accuracy")
    a.add_argument("--aws", default=None)
    a.add_argument("--cmu", default=None)
    a.add_argument("--cmu-upscale", type=int, default=4)
    a.add_argument("--synth", default=None)
    a.add_argument("--pose-deg", type=float, default=15.0)
    a.add_argument(
        "--haar", action="store_true", help="also OpenCV's Haar cascade on the same images"
    )
    a.add_argument("--json", default=None)
    a.add_argument(
        "--acquire",
        choices=["centerface", "mtcnn"],
        default="centerface",
        help="the acquisition search",
    )
    argv = list(sys.argv[1:] if argv is None else argv)
    args = ap.parse_args(argv)
    if args.cmd == "profile":
        args.sizes = [tuple(int(v) for v in z.split("x")) for z in args.sizes.split(",")]
    if getattr(args, "compare", None):
        child_argv = []
        skip = {"--compare": 1, "--rounds": 1, "--json": 1, "--mediapipe-python": 1}
        it = iter(argv)
        for a_ in it:
            key = a_.split("=")[0]
            if key in skip:
                if "=" not in a_:
                    next(it, None)
                continue
            child_argv.append(a_)
        res = compare(args, child_argv)
    elif args.cmd == "profile":
        res = bench_profile(args)
    elif args.cmd == "speed":
        res = bench_speed(args)
    else:
        det = FaceDetector.from_dir(params=DetectParams(acquire=args.acquire))
        res = {}
        if args.aws:
            res["aws"] = acc_aws(Path(args.aws), det, args.pose_deg)
        if args.cmu:
            res["cmu"] = acc_cmu(Path(args.cmu), args.cmu_upscale, args.pose_deg)
        if args.synth:
            res["synth"] = acc_synth(Path(args.synth), det)
            if (Path(args.synth) / "sequences.csv").exists():
                res["synth"]["sequences"] = acc_sequences(Path(args.synth), det)
        if args.haar:
            res["haar"] = acc_haar(
                {
                    k: Path(v)
                    for k, v in (("aws", args.aws), ("cmu", args.cmu), ("synth", args.synth))
                    if v
                }
            )
    text = json.dumps(res, indent=1, default=float)
    print(text)
    if args.json:
        Path(args.json).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
