"""A hand-made fitted hand recogniser (no training) and rendered hand frames, for the hand runtime tests.

The rules are set from the geometry of the exporter's own self-test hands (still, turned, tilted),
so the exported bundle passes its self-test: what the tests then check is the runtime around it.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np

from wheelintent.core.hand import HandParams
from wheelintent.core.hand_features import HandFeatureModel

SIZE = (288, 384)


def handmade_hand_recogniser(size: tuple[int, int] = SIZE) -> Any:
    """An object with what ``export.hand_bundle.write_hand_bundle`` reads of a fitted HandRecogniser."""
    from wheelintent.core.hand import arm_cut, dilation_size, hand_points, skin_regions
    from wheelintent.export.hand_bundle import numpy_geometry, selftest_masks

    params = HandParams(hand_length_frac=0.56)
    masks = selftest_masks(params, size)
    hp = params.hand_length_frac * params.seg_width
    geo = []
    for m in masks:
        labels, areas = skin_regions(m, dilation_size(params))
        region = (labels == int(np.argmax(areas[1:]) + 1)).astype(np.uint8)
        geo.append(numpy_geometry(hand_points(region, arm_cut(region, hp), hp), 0.45))
    g = np.array(geo)  # rows: still_a..d, right, left, down, up; columns phi, hand_height
    still_phi, still_h = float(np.median(g[:4, 0])), float(np.median(g[:4, 1]))
    sign = 1.0 if g[4, 1] > still_h else -1.0
    turn = min(abs(g[4, 1] - still_h), abs(g[5, 1] - still_h))
    tilt = min(abs(g[6, 0] - still_phi), abs(g[7, 0] - still_phi))
    rot = {
        "kind": "angle",
        "family": "rotation",
        "feature": "hand_height",
        "sign": sign,
        "centre_level": sign * still_h,
        "tau": 0.35 * turn,
        "tau_floor": 0.0,
        "pose_threshold": 0.5 * turn,
        "n_end": 3,
    }
    ver = {
        "kind": "ellipse",
        "centre_level": still_phi,
        "lambda1": 0.5 * tilt,
        "lambda2": 0.5 * tilt,
        "tendency": "robust",
    }
    return SimpleNamespace(
        hand_params_=params,
        feature_model_=HandFeatureModel(k=4),
        summary_={"training_subjects": ["synth-hand-s000"], "image_sizes": [list(size)]},
        rules_={"rotation_intent": {"height": rot}, "vertical_intent": {"ellipse_robust": ver}},
        geometry=g,
    )


def render_hands(
    poses: list[tuple[float, float]],
    *,
    size: tuple[int, int] = SIZE,
    subject: int = 977,
    seed: int = 7,
) -> list[np.ndarray]:
    """BGR frames of the subject's hand at each (rotation, flexion) in degrees."""
    from wheelintent.synth import SceneConfig, make_subject
    from wheelintent.synth.hand_render import render_hand

    scene = SceneConfig(size=size, seed=seed)
    subj = make_subject(subject, seed)
    rng = np.random.default_rng(seed)
    return [render_hand(subj, y, p, scene, rng)[0] for y, p in poses]


def render_sliding(
    shifts_cm: list[float],
    *,
    size: tuple[int, int] = SIZE,
    subject: int = 977,
    seed: int = 7,
    jitter_deg: float = 0.5,
) -> list[np.ndarray]:
    """BGR frames of a still hand (a little sway) moved sideways by each shift (cm; < 0 to the left)."""
    from wheelintent.synth import SceneConfig, make_subject
    from wheelintent.synth.hand_render import render_hand
    from wheelintent.synth.head_render import Expression

    scene = SceneConfig(size=size, seed=seed)
    subj = make_subject(subject, seed)
    rng = np.random.default_rng(seed)
    return [
        render_hand(
            subj,
            float(rng.normal(0, jitter_deg)),
            float(rng.normal(0, jitter_deg)),
            scene,
            rng,
            Expression(shift_cm=(float(dx), 0.0, 0.0)),
        )[0]
        for dx in shifts_cm
    ]
