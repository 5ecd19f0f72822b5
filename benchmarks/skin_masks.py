"""Pixel precision and recall of every skin model on synthetic hand scenes with skin-truth masks (issue 10).

Usage::

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/skin_masks.py [--train-subjects 6] [--test-subjects 10] \\
        [--frames 6] [--size 288x384] [--seed 5] [--scene plain|hard]

Frames come from ``synth.hand_render.render_hand_skin`` (the hand renderer with its skin truth:
the pixels whose visible surface is the bare hand or forearm; the sleeve, the armrest and the
room are not). Random scenes and poses (rotation +-20, flexion +-15 degrees). The trained models
are fitted as ``wheelintent train`` fits them (``training.skin_fit``: pixels sampled from the
truth masks, the background as negatives) on the training subjects (ids 0..), and every model is
scored on the test subjects (ids 100.., never fitted on; one subject per Monk tone with 10):

- ``ycrcb_rule``: the default, Chai & Ngan (1999), no training;
- ``hsv_hist``: eq 3-1, threshold chosen on the training pixels' balanced accuracy;
- ``hsv_hist_thesis``: eq 3-1 with the thesis's lambda = 2000 / 69,601, skin pixels only;
- ``adaboost``: eq 3-2/3-3, table 3-1.

Two levels: ``frame`` = every pixel of the full frame through the model's lookup table;
``seg`` = the pipeline's input, the frame area-downscaled to ``seg_width`` (192) with the truth
downscaled alike (a pixel is skin when at least half of it is). Precision and recall are summed
over all test pixels; ``min recall`` / ``min precision`` are the worst test subject's (its Monk tone
in brackets).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
from dataclasses import dataclass  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402


@dataclass
class Scene:
    subject: int
    tone: int
    frame: np.ndarray
    skin: np.ndarray
    box: tuple[int, int, int, int] | None
    visible: float


def render(
    indices: range, frames: int, size: tuple[int, int], seed: int, hard: bool = False
) -> list[Scene]:
    """``frames`` random hand frames of each subject index, with their skin truth (``hard``: HandHard.random)."""
    from wheelintent.synth.hand_hard import HandHard
    from wheelintent.synth.hand_render import render_hand_skin
    from wheelintent.synth.scene import SceneConfig
    from wheelintent.synth.subjects import make_subject

    out = []
    for i in indices:
        rng = np.random.default_rng([seed, i])
        s = make_subject(i, seed, "hand")
        for _ in range(frames):
            scene = SceneConfig.random(rng, size, "hand")
            style = (
                HandHard.random(np.random.default_rng([seed, i, 99, len(out)])) if hard else None
            )
            frame, truth, skin = render_hand_skin(
                s, float(rng.uniform(-20, 20)), float(rng.uniform(-15, 15)), scene, rng, hard=style
            )
            out.append(Scene(i, s.monk_tone, frame, skin, truth.box, truth.visible))
    return out


def seg_level(sc: Scene, seg_width: int) -> tuple[np.ndarray, np.ndarray]:
    """The frame and truth at the segmentation width (area downscale, truth: at least half skin)."""
    from wheelintent.core.hand import area_downscale

    h, w = sc.frame.shape[:2]
    sw, sh = seg_width, max(1, int(round(h * seg_width / w)))
    small = area_downscale(sc.frame, (sw, sh))
    truth = cv2.resize(sc.skin.astype(np.float32), (sw, sh), interpolation=cv2.INTER_AREA) >= 0.5
    return small, truth


def counts(pred: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """(true positives, false positives, false negatives)."""
    return np.array(
        [
            np.count_nonzero(pred & truth),
            np.count_nonzero(pred & ~truth),
            np.count_nonzero(~pred & truth),
        ]
    )


def iou(a: tuple[int, int, int, int], b: tuple[int, int, int, int]) -> float:
    """Intersection over union of two (x, y, w, h) boxes."""
    ix = max(0, min(a[0] + a[2], b[0] + b[2]) - max(a[0], b[0]))
    iy = max(0, min(a[1] + a[3], b[1] + b[3]) - max(a[1], b[1]))
    inter = ix * iy
    return inter / float(a[2] * a[3] + b[2] * b[3] - inter)


def pr(c: np.ndarray) -> tuple[float, float]:
    tp, fp, fn = (float(v) for v in c)
    return (tp / (tp + fp) if tp + fp else float("nan")), (
        tp / (tp + fn) if tp + fn else float("nan")
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--train-subjects", type=int, default=6)
    ap.add_argument("--test-subjects", type=int, default=10)
    ap.add_argument("--frames", type=int, default=6, help="frames per subject")
    ap.add_argument("--size", default="288x384", help="HEIGHTxWIDTH")
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--seg-width", type=int, default=192)
    ap.add_argument(
        "--hand-length",
        type=float,
        default=0.5625,
        help="Hp as a fraction of the frame width for the pipeline table (the trained states' value)",
    )
    ap.add_argument(
        "--scene",
        choices=("plain", "hard"),
        default="plain",
        help="hard: synth.hand_hard.HandHard.random scenes (skin-like armrests and sleeves, laps, floors, "
        "window light, the other hand), for fitting and testing alike",
    )
    args = ap.parse_args()
    cv2.setNumThreads(1)
    from wheelintent.core.skin import default_skin_model, skin_mask
    from wheelintent.training.skin_fit import fit_adaboost, fit_hsv_hist, sample_pixels

    size = tuple(int(v) for v in args.size.lower().split("x"))
    hard = args.scene == "hard"
    train = render(range(args.train_subjects), args.frames, size, args.seed, hard)  # type: ignore[arg-type]
    test = render(range(100, 100 + args.test_subjects), args.frames, size, args.seed, hard)  # type: ignore[arg-type]
    skin_px, bg_px = sample_pixels(
        [s.frame for s in train], [s.skin.astype(np.uint8) for s in train], seed=args.seed
    )
    models = {
        "ycrcb_rule": default_skin_model(),
        "hsv_hist": fit_hsv_hist(skin_px, bg_px),
        "hsv_hist_thesis": fit_hsv_hist(skin_px),
        "adaboost": fit_adaboost(skin_px, bg_px, seed=args.seed),
    }
    n_truth = sum(int(s.skin.sum()) for s in test)
    n_px = sum(s.skin.size for s in test)
    print(
        f"skin models on {args.scene} synthetic hand scenes, {size[0]}x{size[1]}: "
        f"fitted on {args.train_subjects} subjects x "
        f"{args.frames} frames ({len(skin_px)} skin / {len(bg_px)} background pixels), tested on "
        f"{args.test_subjects} other subjects x {args.frames} frames ({n_truth} of {n_px} pixels skin, "
        f"{100 * n_truth / n_px:.1f}%)"
    )
    print("| model | level | precision | recall | F1 | min precision (tone) | min recall (tone) |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for name, model in models.items():
        for level in ("frame", "seg"):
            total = np.zeros(3, np.int64)
            per: dict[int, np.ndarray] = {}
            tone: dict[int, int] = {}
            for sc in test:
                img, truth = (
                    (sc.frame, sc.skin) if level == "frame" else seg_level(sc, args.seg_width)
                )
                c = counts(skin_mask(img, model) > 0, truth)
                total += c
                per[sc.subject] = per.get(sc.subject, np.zeros(3, np.int64)) + c
                tone[sc.subject] = sc.tone
            p, r = pr(total)
            f1 = 2 * p * r / (p + r) if p + r else float("nan")
            subj = {k: pr(v) for k, v in per.items()}
            wp = min(subj, key=lambda k: subj[k][0] if np.isfinite(subj[k][0]) else -1.0)
            wr = min(subj, key=lambda k: subj[k][1])
            print(
                f"| {name} | {level} | {100 * p:.1f}% | {100 * r:.1f}% | {100 * f1:.1f}% | "
                f"{100 * subj[wp][0]:.1f}% ({tone[wp]}) | {100 * subj[wr][1]:.1f}% ({tone[wr]}) |"
            )
    in_view = [sc for sc in test if sc.box is not None and sc.visible >= 0.999]
    print()
    print(
        f"the hand pipeline (core.hand.observe_hand, hand_length_frac {args.hand_length}) with each model, on the "
        f"{len(in_view)} test frames whose hand is wholly in view: found = 'ok' and its box overlaps the true "
        "hand box (IoU >= 0.5)"
    )
    print("| model | found | ok, wrong box | two_regions | no_skin | at_edge | other |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    from wheelintent.core.hand import HandParams, observe_hand

    params = HandParams(hand_length_frac=args.hand_length)
    for name, model in models.items():
        tally = {"found": 0, "wrong": 0, "two_regions": 0, "no_skin": 0, "at_edge": 0, "other": 0}
        for sc in in_view:
            obs, _ = observe_hand(sc.frame, params, skin=model)
            if obs.ok:
                tally["found" if iou(obs.box, sc.box) >= 0.5 else "wrong"] += 1  # type: ignore[arg-type]
            else:
                tally[obs.reason if obs.reason in tally else "other"] += 1
        n = max(1, len(in_view))
        print(f"| {name} | " + " | ".join(f"{100 * v / n:.1f}%" for v in tally.values()) + " |")


if __name__ == "__main__":
    main()
