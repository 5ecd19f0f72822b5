"""Render held-out hand data with a skin-coloured armrest (wood / skin-like plastic) under the forearm.

A stopgap until synth/ renders hard hand scenes itself (`wheelintent synth --indicator hand` renders
plain scenes only: a dark armrest pad). The same generator (``wheelintent.synth.generate_dataset``),
the same subjects and motions; only the armrest pad of ``synth.hand_render._hand_base`` takes a
skin-like colour (hue 8-32 degrees, saturation 0.3-0.65, value 0.45-0.9: inside the fixed Chai & Ngan
skin rule for most draws), drawn per scene. Used to measure the skin calibration box
(docs/HAND_METHODS.md "Runtime"):

    .venv/bin/python benchmarks/hand_hard_scenes.py --out out/hand/hard --subjects 3 --seed 23 --subject-offset 100
    wheelintent evaluate --bundle models/hand-default --data out/hand/hard --report out/hand/report_hard
"""

from __future__ import annotations

import argparse
from functools import lru_cache

import cv2
import numpy as np


def skin_like_armrest(rng: np.random.Generator) -> tuple[float, float, float]:
    """A BGR colour of wood or skin-coloured plastic."""
    hsv = np.array(
        [[[rng.uniform(8, 32) / 2, rng.uniform(0.3, 0.65) * 255, rng.uniform(0.45, 0.9) * 255]]],
        np.float32,
    ).astype(np.uint8)
    b, g, r = cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)[0, 0]
    return float(b), float(g), float(r)


def patch_armrest() -> None:
    """Make ``synth.hand_render`` draw a skin-like armrest pad (same geometry as its dark pad)."""
    from wheelintent.synth import hand_render
    from wheelintent.synth.scene import background

    @lru_cache(maxsize=8)
    def hard_base(scene):  # noqa: ANN001 - synth's SceneConfig
        bg = background(scene).copy()
        rng = np.random.default_rng([scene.seed, 23])
        h, w = scene.size
        colour = skin_like_armrest(np.random.default_rng([scene.seed, 77]))
        rng.uniform(0, 1)  # the same draws as the plain pad for its geometry
        y = int(h * rng.uniform(0.55, 0.7))
        cv2.rectangle(
            bg,
            (-10, y),
            (int(w * rng.uniform(0.35, 0.55)), y + int(h * 0.35)),
            colour,
            -1,
            cv2.LINE_AA,
        )
        return cv2.GaussianBlur(bg, (0, 0), 1.5)

    hand_render._hand_base = hard_base


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True)
    p.add_argument("--subjects", type=int, default=3)
    p.add_argument("--seed", type=int, default=23)
    p.add_argument("--subject-offset", type=int, default=100)
    p.add_argument("--size", default="288x384")
    p.add_argument("--sequences-per-class", type=int, default=8)
    p.add_argument("--frames-per-pose", type=int, default=20)
    p.add_argument("--clips", type=int, default=2)
    a = p.parse_args(argv)
    patch_armrest()
    from wheelintent.synth import generate_dataset

    h, w = (int(v) for v in a.size.split("x"))
    from pathlib import Path

    generate_dataset(
        Path(a.out),
        indicator="hand",
        subjects=a.subjects,
        seed=a.seed,
        subject_offset=a.subject_offset,
        frames_per_pose=a.frames_per_pose,
        sequences_per_class=a.sequences_per_class,
        clips=a.clips,
        clip_seconds=8.0,
        size=(h, w),
        progress=True,
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
