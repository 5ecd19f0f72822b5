"""Per-frame speed of the hand pipeline on one core, per stage, old and new side by side (issue 10: <= 3 ms at 576x768).

Usage::

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_hand_frame.py --state STATE_DIR \\
        [--frames 20] [--repeats 5] [--size 576x768] [--baseline da00dc0]

One core (``os.sched_setaffinity``, ``cv2.setNumThreads(1)``, one BLAS/OpenMP thread). Frames
are rendered synthetic hands (``synth.render_hand``) of a subject the state never saw; the
hand is tracked through them (the runtime's steady state). ``--baseline`` loads
``core/hand.py`` and ``core/hand_features.py`` of that git revision (the code before the speed
work) beside today's, and every frame goes through both in turn, so that both see the same
load. Old stages are timed on a stage-by-stage replica of the old ``observe_hand`` built from
the old module's own functions (its result is checked against the old ``observe_hand``); new
stages through ``observe_hand(lap=...)``. Medians over every frame and repeat, in ms, of wall
time (``perf_counter``) and of this thread's CPU time (``thread_time``: what the frame cost
when other processes share the core):

- ``skin``: the area downscale to ``seg_width`` and the skin lookup table;
- ``dilate``, ``components`` (8-connected, with stats), ``arm_cut`` (eq 4-1..4-6 and the
  component's pixels), ``crop`` (grey crop, the hand's points and mask);
- ``features``: ``hand_frame_features``, every feature of the state's model; its parts
  ``symmetry``, ``ellipse``, ``hog``, ``templates``, ``height`` are timed apart;
- ``total``: ``observe_hand`` + ``hand_frame_features`` end to end, tracking;
- ``total_subset`` (new only): the same with ``names=`` the features of the best rotation and
  vertical methods (``height``: hand_height; ``ellipse*``: phi; and arm_theta);
- ``detect_skin``, ``detect_total``: the skin stage and the total of a frame found from scratch
  (no track: the whole frame is downscaled).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import importlib.util  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402
from types import ModuleType  # noqa: E402
from typing import Any  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
STAGES = ("skin", "dilate", "components", "arm_cut", "crop", "features")
PARTS = ("symmetry", "ellipse", "hog", "templates", "height")
SUBSET = ("phi", "hand_height", "arm_theta")


def load_revision(rev: str, tmp: Path) -> tuple[ModuleType, ModuleType]:
    """core/hand.py and core/hand_features.py of git revision ``rev``, imported as private modules."""
    mods = []
    for name in ("hand", "hand_features"):
        src = subprocess.run(
            ["git", "-C", str(REPO), "show", f"{rev}:core/{name}.py"],
            check=True,
            capture_output=True,
            text=True,
        ).stdout
        path = tmp / f"_rev_{name}.py"
        path.write_text(src)
        spec = importlib.util.spec_from_file_location(f"_rev_{name}", path)
        assert spec is not None and spec.loader is not None
        mod = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = mod
        spec.loader.exec_module(mod)
        mods.append(mod)
    return mods[0], mods[1]


class Clock:
    """Wall and thread-CPU laps of one frame, by stage name."""

    def __init__(self, into: dict[str, list[tuple[float, float]]]) -> None:
        self.into = into
        self.reset()

    def reset(self) -> None:
        self.wall, self.cpu = time.perf_counter(), time.thread_time()

    def __call__(self, stage: str) -> None:
        w, c = time.perf_counter(), time.thread_time()
        self.into.setdefault(stage, []).append((w - self.wall, c - self.cpu))
        self.wall, self.cpu = w, c


def old_observe_staged(
    h: ModuleType, frame: np.ndarray, params: Any, track: Any, lap: Clock
) -> Any:
    """The old observe_hand (of module ``h``) step by step with laps; returns its observation (ok frames only)."""
    from wheelintent.core.skin import default_skin_model, skin_mask

    H, W = frame.shape[:2]
    wx, wy, ww, wh = (
        h._search_window(track.box, params.track_margin, frame.shape) if track.box else (0, 0, W, H)
    )
    scale = W / params.seg_width
    sw, sh = max(1, int(round(ww / scale))), max(1, int(round(wh / scale)))
    small = cv2.resize(frame[wy : wy + wh, wx : wx + ww], (sw, sh), interpolation=cv2.INTER_AREA)
    m = skin_mask(small, default_skin_model())
    lap("skin")
    d = h.dilation_size(params)
    grown = cv2.dilate(np.asarray(m, np.uint8), np.ones((d, d), np.uint8))
    lap("dilate")
    _, labels, stats, _ = cv2.connectedComponentsWithStats(grown, connectivity=8)
    areas = stats[:, cv2.CC_STAT_AREA].copy()
    lap("components")
    if len(areas) <= 1:
        return None
    best = int((np.argsort(areas[1:])[::-1] + 1)[0])
    region = (labels == best).astype(np.uint8)
    hp_seg = params.hand_length_frac * params.seg_width
    cut = h.arm_cut(region, hp_seg)
    lap("arm_cut")
    bx, by, bw, bh = cut.box
    box = (
        int(round(bx * scale)) + wx,
        int(round(by * scale)) + wy,
        max(1, int(round(bw * scale))),
        max(1, int(round(bh * scale))),
    )
    crop = h.hand_crop(frame, box, params.hand_length_frac * W, params)
    pts = h.hand_points(region, cut, hp_seg)
    hand = region.copy()
    hand[:, : cut.x_cut] = 0
    rx, ry, rw, rh = h.crop_rect(box, params.hand_length_frac * W, params)
    mask = h.region_crop(
        hand, ((rx - wx) / scale, (ry - wy) / scale, rw / scale, rh / scale), params.crop_size
    )
    lap("crop")
    return h.HandObservation(True, "ok", box, crop, pts, cut.theta, mask)


def time_parts(hf: ModuleType, obs: Any, fm: Any, clock: Clock) -> None:
    """The parts of hand_frame_features of module ``hf``, one lap each."""
    clock.reset()
    hf.vertical_symmetry_curve(obs.mask if fm.symmetry_image == "mask" else obs.crop, fm.k)
    clock("symmetry")
    hf.ellipse_angle(obs.points, fm.minor_ratio)
    clock("ellipse")
    hf.hog_components(obs.crop)
    clock("hog")
    f = hf.finger_region(obs.crop, fm.finger_from)
    if fm.rotation_templates:
        hf.template_scores(f, fm.rotation_templates)
    if fm.vertical_templates:
        hf.template_scores(f, fm.vertical_templates)
    clock("templates")
    hf.hand_height(obs.points)
    clock("height")


def timed(fn: Callable[[], Any], into: list[tuple[float, float]]) -> Any:
    w, c = time.perf_counter(), time.thread_time()
    out = fn()
    into.append((time.perf_counter() - w, time.thread_time() - c))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--state",
        required=True,
        help="a hand state directory of `wheelintent train --indicator hand`",
    )
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--size", default="576x768", help="HEIGHTxWIDTH of the rendered frames")
    ap.add_argument(
        "--baseline", default="da00dc0", help="git revision of the old code ('' = new code only)"
    )
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    cv2.setNumThreads(1)
    from wheelintent.core import hand as new_h
    from wheelintent.core import hand_features as new_f
    from wheelintent.synth.hand_render import render_hand
    from wheelintent.synth.scene import SceneConfig
    from wheelintent.synth.subjects import make_subject
    from wheelintent.training.hand_recogniser import HandRecogniser

    tmp = Path(tempfile.mkdtemp(prefix="bench_hand_"))
    old = load_revision(args.baseline, tmp) if args.baseline else None
    h, w = (int(v) for v in args.size.lower().split("x"))
    rec = HandRecogniser.load(args.state)
    fm = rec.feature_model_
    rng = np.random.default_rng(0)
    s = make_subject(900, 0, "hand")
    scene = SceneConfig.random(rng, (h, w), "hand")
    frames = [
        render_hand(s, float(y), float(p), scene, rng)[0]
        for y, p in zip(
            np.linspace(-20, 20, args.frames), np.linspace(-15, 15, args.frames), strict=True
        )
    ]
    versions: dict[str, tuple[ModuleType, ModuleType]] = {"new": (new_h, new_f)}
    if old is not None:
        versions = {"old": old, "new": (new_h, new_f)}
    laps: dict[str, dict[str, list[tuple[float, float]]]] = {v: {} for v in versions}
    found = {v: 0 for v in versions}
    for _ in range(args.repeats):
        tracks = {v: versions[v][0].HandTrack() for v in versions}
        for im in frames:
            for v, (hm, fmod) in versions.items():
                params = hm.HandParams.from_dict(rec.hand_params_.to_dict())
                into = laps[v]
                clock = Clock(into)
                # stages (tracking from the last box, as the total below)
                if v == "old":
                    obs = old_observe_staged(hm, im, params, tracks[v], clock)
                    ref, _ = hm.observe_hand(im, params, tracks[v])
                    if obs is not None and ref.ok and tuple(obs.box) != tuple(ref.box):
                        raise SystemExit(
                            "the staged replica of the old observe_hand disagrees with it"
                        )
                    obs = obs if ref.ok else None
                else:
                    o, _ = hm.observe_hand(im, params, tracks[v], lap=clock)
                    obs = o if o.ok else None
                if obs is None:
                    continue
                found[v] += 1
                timed(
                    lambda: fmod.hand_frame_features(obs.crop, obs.points, obs.theta, fm, obs.mask),  # noqa: B023
                    into.setdefault("features", []),
                )
                time_parts(fmod, obs, fm, clock)

                def total() -> Any:
                    o2, nxt = hm.observe_hand(im, params, tracks[v])  # noqa: B023
                    if o2.ok:
                        fmod.hand_frame_features(o2.crop, o2.points, o2.theta, fm, o2.mask)  # noqa: B023
                    return nxt

                tracks[v] = timed(total, into.setdefault("total", []))
                # from scratch (no track): the detection frame's skin stage and total
                det: dict[str, list[tuple[float, float]]] = {}
                if v == "old":
                    old_observe_staged(hm, im, params, hm.HandTrack(), Clock(det))
                else:
                    hm.observe_hand(im, params, lap=Clock(det))
                into.setdefault("detect_skin", []).extend(det.get("skin", []))

                def detect() -> None:
                    o4, _ = hm.observe_hand(im, params)  # noqa: B023
                    if o4.ok:
                        fmod.hand_frame_features(o4.crop, o4.points, o4.theta, fm, o4.mask)  # noqa: B023

                timed(detect, into.setdefault("detect_total", []))
                if v == "new":

                    def subset() -> None:
                        o3, _ = hm.observe_hand(im, params, tracks[v])  # noqa: B023
                        if o3.ok:
                            fmod.hand_frame_features(  # noqa: B023
                                o3.crop,
                                o3.points,
                                o3.theta,
                                fm,
                                o3.mask,  # noqa: B023
                                names=SUBSET,
                            )

                    timed(subset, into.setdefault("total_subset", []))
    n = args.frames * args.repeats
    print(
        f"hand pipeline, {h}x{w} (HxW) frames, one core, {args.frames} frames x {args.repeats} repeats, tracking; "
        f"hand found: " + ", ".join(f"{v} {found[v]}/{n}" for v in versions)
    )
    print(
        f"medians in ms; wall = perf_counter, cpu = this thread's CPU time; load average {os.getloadavg()[0]:.1f}"
    )
    head = "".join(f" {v + ' wall':>9} {v + ' cpu':>8}" for v in versions)
    print(f"  {'stage':<13}{head}")
    for k in (*STAGES, *PARTS, "total", "total_subset", "detect_skin", "detect_total"):
        cells = []
        for v in versions:
            vals = laps[v].get(k)
            if vals:
                a = np.asarray(vals) * 1000
                cells.append(f" {np.median(a[:, 0]):9.3f} {np.median(a[:, 1]):8.3f}")
            else:
                cells.append(f" {'-':>9} {'-':>8}")
        print(f"  {k:<13}{''.join(cells)}")


if __name__ == "__main__":
    main()
