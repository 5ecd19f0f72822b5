"""Rendered hand frames and the hand pipeline's outputs on them, frozen as tests/data/hand_pipeline_da00dc0.npz.

The fixture holds the outputs of ``core.hand.observe_hand`` and ``core.hand_features.
hand_frame_features`` as they were at commit da00dc0 (before the speed work of issue 10), on
frames rendered by the project's own synth. ``tests/test_hand_speed_parity.py`` renders the same
frames again and checks that today's code gives the same outputs. Regenerate (only on purpose,
with the code whose outputs are to be frozen checked out)::

    .venv/bin/python tests/hand_fixture.py
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from wheelintent.synth.head_render import Expression

FIXTURE = Path(__file__).parent / "data" / "hand_pipeline_da00dc0.npz"
#: (subject index, frame size, [(yaw, pitch, shift_cm x), ...]) of each tracked sequence
SEQUENCES: tuple[tuple[int, tuple[int, int], tuple[tuple[float, float, float], ...]], ...] = (
    (
        0,
        (576, 768),
        (
            (0.0, 0.0, 0.0),
            (-18.0, 0.0, 0.0),
            (18.0, 0.0, 0.0),
            (0.0, 15.0, 0.0),
            (0.0, -15.0, 0.0),
            (8.0, -6.0, 0.0),
            (0.0, 0.0, 9.0),
            (0.0, 0.0, 16.0),
            (0.0, 0.0, 0.0),
        ),
    ),
    (
        1,
        (576, 768),
        (
            (0.0, 0.0, 0.0),
            (12.0, 10.0, 0.0),
            (-12.0, -10.0, 0.0),
            (0.0, 0.0, -40.0),
            (0.0, 0.0, 0.0),
        ),
    ),
    (2, (288, 384), ((0.0, 0.0, 0.0), (-15.0, 8.0, 0.0), (15.0, -8.0, 0.0), (0.0, 0.0, 0.0))),
)
TEMPLATE_SHAPE = (52, 35)


def frames() -> Iterator[tuple[int, int, np.ndarray]]:
    """(sequence, frame index, BGR frame) of every fixture frame, rendered by synth (deterministic seeds)."""
    from wheelintent.synth.hand_render import render_hand
    from wheelintent.synth.scene import SceneConfig
    from wheelintent.synth.subjects import make_subject

    for si, (subj, size, poses) in enumerate(SEQUENCES):
        rng = np.random.default_rng([77, si])
        subject = make_subject(910 + subj, 0, "hand")
        scene = SceneConfig.random(rng, size, "hand")
        for fi, (yaw, pitch, dx) in enumerate(poses):
            frame, _ = render_hand(
                subject, yaw, pitch, scene, rng, Expression(shift_cm=(dx, 0.0, 0.0))
            )
            yield si, fi, frame


def frame_digest(frame: np.ndarray) -> str:
    """SHA-256 of a frame's bytes: the test refuses to compare if synth renders another frame."""
    return hashlib.sha256(np.ascontiguousarray(frame).tobytes()).hexdigest()


def templates(rng_seed: int = 5) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
    """Six fixed, non-flat finger templates (smooth random images) for the template features."""
    import cv2

    rng = np.random.default_rng(rng_seed)
    out = [
        cv2.GaussianBlur(rng.standard_normal(TEMPLATE_SHAPE).astype(np.float32), (0, 0), 3.0)
        for _ in range(6)
    ]
    return tuple(out[:3]), tuple(out[3:])


def outputs() -> dict[str, np.ndarray]:
    """The pipeline's outputs on every fixture frame (the arrays the .npz holds)."""
    from wheelintent.core.hand import HandParams, HandTrack, observe_hand
    from wheelintent.core.hand_features import HandFeatureModel, hand_frame_features, scaled_hand_k

    params = HandParams(hand_length_frac=0.5625)
    rot, vert = templates()
    model = HandFeatureModel(
        k=scaled_hand_k(params.crop_size[1]), rotation_templates=rot, vertical_templates=vert
    )
    grey = HandFeatureModel(k=model.k, symmetry_image="grey")
    rec: dict[str, list] = {
        k: []
        for k in (
            "seq",
            "idx",
            "digest",
            "tracked",
            "reason",
            "box",
            "theta",
            "crop",
            "mask",
            "n_points",
            "points_sorted",
            "features",
            "features_grey",
        )
    }
    track = HandTrack()
    last = -1
    for si, fi, frame in frames():
        if si != last:
            track, last = HandTrack(), si
        for tracked in (False, True):
            obs, nxt = observe_hand(frame, params, track if tracked else None)
            rec["seq"].append(si)
            rec["idx"].append(fi)
            rec["digest"].append(frame_digest(frame))
            rec["tracked"].append(tracked)
            rec["reason"].append(obs.reason)
            rec["box"].append(obs.box if obs.box is not None else (-1, -1, -1, -1))
            rec["theta"].append(np.nan if obs.theta is None else obs.theta)
            nan_img = np.full(params.crop_size[::-1], np.nan, np.float32)
            rec["crop"].append(obs.crop if obs.ok else nan_img)
            rec["mask"].append(obs.mask if obs.ok else nan_img)
            if obs.ok:
                pts = obs.points
                order = np.lexsort((pts[:, 1], pts[:, 0]))
                rec["n_points"].append(len(pts))
                # every 7th point in a fixed order: a sample small enough to store
                rec["points_sorted"].append(pts[order][::7][:600].astype(np.float32))
                rec["features"].append(
                    hand_frame_features(obs.crop, obs.points, obs.theta, model, obs.mask)
                )
                rec["features_grey"].append(
                    hand_frame_features(obs.crop, obs.points, obs.theta, grey, obs.mask)
                )
            else:
                rec["n_points"].append(0)
                rec["points_sorted"].append(np.full((600, 2), np.nan, np.float32))
                rec["features"].append(np.full(16, np.nan))
                rec["features_grey"].append(np.full(16, np.nan))
            if tracked:
                track = nxt
    out: dict[str, np.ndarray] = {}
    for k, v in rec.items():
        if k == "points_sorted":
            arr = np.full((len(v), 600, 2), np.nan, np.float32)
            for i, p in enumerate(v):
                arr[i, : len(p)] = p
            out[k] = arr
        elif k in ("crop", "mask"):
            out[k] = np.stack(v).astype(np.float16)
        else:
            out[k] = np.asarray(v)
    return out


if __name__ == "__main__":
    FIXTURE.parent.mkdir(parents=True, exist_ok=True)
    data = outputs()
    np.savez_compressed(FIXTURE, **data)
    print(
        f"wrote {FIXTURE} ({FIXTURE.stat().st_size} bytes); reasons: {sorted(set(data['reason'].tolist()))}"
    )
