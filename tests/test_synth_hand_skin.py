"""The hand renderer's skin truth (render_hand_skin): bare hand and forearm pixels, the sleeve excluded."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest

from wheelintent.synth.hand_render import render_hand, render_hand_skin
from wheelintent.synth.head_render import Expression
from wheelintent.synth.scene import SceneConfig
from wheelintent.synth.subjects import make_subject

pytestmark = pytest.mark.slow


def _scene(seed: int) -> SceneConfig:
    return SceneConfig.random(np.random.default_rng(seed), (288, 384), "hand")


def test_render_hand_skin_gives_render_hands_frame() -> None:
    s = make_subject(3, 0, "hand")
    f1, t1 = render_hand(s, 10.0, -5.0, _scene(1), np.random.default_rng(9))
    f2, t2, skin = render_hand_skin(s, 10.0, -5.0, _scene(1), np.random.default_rng(9))
    np.testing.assert_array_equal(f1, f2)
    assert t1 == t2
    assert skin.dtype == bool and skin.shape == f1.shape[:2]


def test_the_skin_truth_covers_the_hand_and_not_the_sleeve() -> None:
    base = make_subject(4, 0, "hand")
    bare = dataclasses.replace(base, sleeve=False)
    sleeved = dataclasses.replace(base, sleeve=True)
    _, t, skin_bare = render_hand_skin(
        bare, 0.0, 0.0, _scene(2), np.random.default_rng(0), noise=False
    )
    _, _, skin_sleeve = render_hand_skin(
        sleeved, 0.0, 0.0, _scene(2), np.random.default_rng(0), noise=False
    )
    x, y, w, h = t.box
    # the visible hand's box is mostly skin; outside the hand and arm nothing is
    assert skin_bare[y : y + h, x : x + w].mean() > 0.5
    assert not skin_bare[:, x + w + 2 :].any()
    # the sleeve hides forearm skin: fewer skin pixels, all of them skin without the sleeve too
    assert skin_sleeve.sum() < 0.95 * skin_bare.sum()
    assert (skin_sleeve & ~skin_bare).sum() <= 0.01 * skin_sleeve.sum()
    cols = np.flatnonzero(skin_sleeve.any(axis=0))
    assert (
        cols.min() > 0 and np.flatnonzero(skin_bare.any(axis=0)).min() == 0
    )  # the bare arm reaches the edge


def test_the_skin_truth_is_where_the_frame_shows_the_hand() -> None:
    s = dataclasses.replace(make_subject(5, 0, "hand"), sleeve=False)
    frame, _, skin = render_hand_skin(s, 0.0, 0.0, _scene(3), np.random.default_rng(0), noise=False)
    empty, _, none = render_hand_skin(
        s,
        0.0,
        0.0,
        _scene(3),
        np.random.default_rng(0),
        Expression(shift_cm=(-60.0, 0.0, 0.0)),
        noise=False,
    )
    assert not none.any()
    inner = cv2.erode(skin.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    outer = cv2.dilate(skin.astype(np.uint8), np.ones((5, 5), np.uint8)) == 0
    # the rendered hand changed the pixels inside the mask, and not those well outside it
    diff = np.abs(frame.astype(int) - empty.astype(int)).sum(axis=2)
    assert (diff[inner] > 6).mean() > 0.95
    assert (diff[outer] == 0).mean() > 0.99
