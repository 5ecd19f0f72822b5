"""Per-frame speed of the hand pipeline on one core, per stage (issue 10 goal: <= 3 ms for a 576x768 frame).

Usage::

    .venv/bin/python benchmarks/bench_hand_frame.py --state STATE_DIR [--frames 20] [--repeats 3] [--size 576x768]

One core (``os.sched_setaffinity``, ``cv2.setNumThreads(1)``, one BLAS/OpenMP thread). Frames
are rendered synthetic hands (``synth.render_hand``) of a subject the state never saw. Stages,
medians over every frame and repeat:

- ``localisation``: ``core.hand.observe_hand`` (skin, dilation, components, arm cut, crop, mask);
- ``symmetry``, ``ellipse``, ``hog``, ``templates``: the parts of ``core.hand_features``;
- ``total``: ``observe_hand`` + ``hand_frame_features`` end to end, tracking.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import time  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--state", required=True, help="a hand state directory of `wheelintent train --indicator hand`")
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--size", default="576x768")
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    cv2.setNumThreads(1)
    from wheelintent.core.hand import HandParams, HandTrack, observe_hand
    from wheelintent.core.hand_features import (
        ellipse_angle,
        finger_region,
        hand_frame_features,
        hog_components,
        template_scores,
        vertical_symmetry_curve,
    )
    from wheelintent.synth.hand_render import render_hand
    from wheelintent.synth.scene import SceneConfig
    from wheelintent.synth.subjects import make_subject
    from wheelintent.training.hand_recogniser import HandRecogniser

    h, w = (int(v) for v in args.size.lower().split("x"))
    rec = HandRecogniser.load(args.state)
    params = HandParams.from_dict(rec.hand_params_.to_dict())
    fm = rec.feature_model_
    rng = np.random.default_rng(0)
    s = make_subject(900, 0, "hand")
    scene = SceneConfig.random(rng, (h, w), "hand")
    frames = [render_hand(s, float(y), float(p), scene, rng)[0]
              for y, p in zip(np.linspace(-20, 20, args.frames), np.linspace(-15, 15, args.frames), strict=True)]
    t: dict[str, list[float]] = {k: [] for k in ("localisation", "symmetry", "ellipse", "hog", "templates", "total")}
    found = 0
    for _ in range(args.repeats):
        track = HandTrack()
        for im in frames:
            a = time.perf_counter()
            obs, _ = observe_hand(im, params)
            b = time.perf_counter()
            t["localisation"].append(b - a)
            if not obs.ok:
                continue
            found += 1
            a = time.perf_counter()
            vertical_symmetry_curve(obs.mask if fm.symmetry_image == "mask" else obs.crop, fm.k)
            b = time.perf_counter()
            ellipse_angle(obs.points, fm.minor_ratio)
            c = time.perf_counter()
            hog_components(obs.crop)
            d = time.perf_counter()
            f = finger_region(obs.crop, fm.finger_from)
            template_scores(f, fm.rotation_templates)
            template_scores(f, fm.vertical_templates)
            e = time.perf_counter()
            t["symmetry"].append(b - a)
            t["ellipse"].append(c - b)
            t["hog"].append(d - c)
            t["templates"].append(e - d)
            a = time.perf_counter()
            o2, track = observe_hand(im, params, track)
            if o2.ok:
                hand_frame_features(o2.crop, o2.points, o2.theta, fm, o2.mask)
            t["total"].append(time.perf_counter() - a)
    print(f"hand pipeline, {w}x{h}, one core, {args.frames} frames x {args.repeats} repeats "
          f"(hand found in {found} of {args.frames * args.repeats}); medians in ms:")
    for k, v in t.items():
        print(f"  {k:<13} {1000 * float(np.median(v)) if v else float('nan'):7.2f}")


if __name__ == "__main__":
    main()
