"""Tests of the synthetic hand: dorsal view, forearm from the left, labels true in truth and pixels."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from wheelintent.dataset import LABELS, load_dataset, scan_dataset
from wheelintent.synth import SceneConfig, generate_dataset, make_subject
from wheelintent.synth.hand_render import render_hand

SIZE = (288, 384)


# renders or trains on synthetic data: the full suite (CI) runs it, the fast lane skips it
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def hand_set(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("synth_hand") / "set"
    return generate_dataset(
        out,
        "hand",
        subjects=2,
        seed=4,
        frames_per_pose=2,
        sequences_per_class=1,
        clips=1,
        clip_seconds=0.8,
        size=SIZE,
    )


def _truth(root: Path) -> dict[str, dict]:
    with (root / "truth.csv").open(newline="", encoding="utf-8") as fh:
        return {r["ref"]: r for r in csv.DictReader(fh)}


def test_hand_set_is_valid_and_complete(hand_set: Path) -> None:
    ds, problems = scan_dataset(hand_set)
    assert problems == [] and ds is not None
    assert {f.indicator for f in ds.frames} == {"hand"}
    assert ds.subjects == ["synth-hand-s000", "synth-hand-s001"]
    assert {(s.family, s.label) for s in ds.sequences} == {
        (f, lab) for f, labs in LABELS.items() for lab in labs
    }


def _skin_mask(img: np.ndarray, bg: np.ndarray) -> np.ndarray:
    return np.abs(img.astype(int) - bg.astype(int)).sum(axis=2) > 30


def test_forearm_enters_from_the_left_and_fingers_point_right() -> None:
    s = make_subject(0, 0, "hand")
    scene = SceneConfig(size=SIZE, indicator="hand")
    rng = np.random.default_rng(0)
    img, t = render_hand(s, 0.0, 0.0, scene, rng, noise=False)
    from wheelintent.synth.hand_render import _hand_base

    mask = _skin_mask(img, _hand_base(scene))
    cols = np.nonzero(mask.any(axis=0))[0]
    assert cols.min() == 0  # the forearm reaches the image's left edge
    assert cols.max() < SIZE[1] - 1  # the fingertips end inside the frame
    assert t.point is not None and t.box is not None
    assert t.point[0] > t.box[0] + 0.8 * t.box[2]  # the middle fingertip is the hand's right end


def test_extension_lifts_the_fingertips_and_rotation_changes_the_silhouette() -> None:
    s = make_subject(1, 0, "hand")
    scene = SceneConfig(size=SIZE, indicator="hand")
    rng = np.random.default_rng(0)
    _, flat = render_hand(s, 0.0, 0.0, scene, rng, noise=False)
    _, up = render_hand(s, 0.0, 25.0, scene, rng, noise=False)
    _, down = render_hand(s, 0.0, -25.0, scene, rng, noise=False)
    assert flat.point and up.point and down.point
    assert up.point[1] < flat.point[1] - 5 < down.point[1] - 10
    img_r, right = render_hand(s, 30.0, 0.0, scene, rng, noise=False)
    img_l, left = render_hand(s, -30.0, 0.0, scene, rng, noise=False)
    assert right.box and left.box and flat.box
    # the back of the hand turned towards the camera side (subject's right) looks taller, away flatter
    assert right.box[3] > flat.box[3] > left.box[3]


def test_hand_sequences_follow_their_labels(hand_set: Path) -> None:
    ds = load_dataset(hand_set)
    truth = _truth(hand_set)
    for seq in ds.sequences:
        key = "yaw_deg" if seq.family == "rotation" else "pitch_deg"
        v = np.array(
            [float(truth[f.path.relative_to(hand_set).as_posix()][key]) for f in seq.frames]
        )
        sign = {
            "centre_to_right": 1,
            "centre_to_up": 1,
            "centre_to_left": -1,
            "centre_to_down": -1,
            "right_to_centre": -1,
            "up_to_centre": -1,
            "left_to_centre": 1,
            "down_to_centre": 1,
        }
        if seq.label == "centre":
            assert np.ptp(v) < 5
        else:
            assert sign[seq.label] * (v[-1] - v[0]) >= 5, seq.sequence_id
