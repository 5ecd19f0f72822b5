"""Hard hand scenes (synth.hand_hard): each element is drawn where it should be; plain scenes stay as they were."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from wheelintent.synth.hand_hard import SKIN_LIKE, HandHard
from wheelintent.synth.hand_render import render_hand, render_hand_skin
from wheelintent.synth.scene import SceneConfig
from wheelintent.synth.subjects import make_subject

pytestmark = pytest.mark.slow


def _scene() -> SceneConfig:
    return SceneConfig.random(np.random.default_rng(12), (288, 384), "hand")


def _subject():
    return dataclasses.replace(make_subject(7, 0, "hand"), sleeve=False)


def test_hand_hard_refuses_bad_values() -> None:
    with pytest.raises(ValueError, match="behind"):
        HandHard(behind="sofa")
    with pytest.raises(ValueError, match="window"):
        HandHard(window=1.5)
    with pytest.raises(ValueError, match="window_side"):
        HandHard(window_side=0)
    with pytest.raises(ValueError, match="other_hand"):
        HandHard(other_hand=-0.1)


def test_random_styles_cover_skin_like_colours_and_every_backdrop() -> None:
    rng = np.random.default_rng(0)
    styles = [HandHard.random(rng) for _ in range(200)]
    assert {s.behind for s in styles} == {"room", "lap", "floor"}
    near_skin = [
        min(np.abs(np.subtract(s.armrest_srgb, c)).max() for c in SKIN_LIKE) <= 30 for s in styles
    ]
    assert 0.3 < np.mean(near_skin) < 0.8
    assert 0.1 < np.mean([s.other_hand > 0 for s in styles]) < 0.4
    assert 0.3 < np.mean([s.window > 0 for s in styles]) < 0.7


def test_the_plain_default_is_unchanged() -> None:
    a, ta = render_hand(_subject(), 5.0, 5.0, _scene(), np.random.default_rng(1))
    b, tb = render_hand(_subject(), 5.0, 5.0, _scene(), np.random.default_rng(1), hard=None)
    np.testing.assert_array_equal(a, b)
    assert ta == tb


def test_the_other_hand_enters_from_the_right_and_is_skin() -> None:
    s, sc = _subject(), _scene()
    _, t0, skin0 = render_hand_skin(
        s, 0.0, 0.0, sc, np.random.default_rng(0), noise=False, hard=HandHard()
    )
    _, t1, skin1 = render_hand_skin(
        s, 0.0, 0.0, sc, np.random.default_rng(0), noise=False, hard=HandHard(other_hand=1.0)
    )
    assert t0 == t1  # the truth is the right hand's
    extra = skin1 & ~skin0
    assert extra.sum() > 1500
    cols = np.flatnonzero(extra.any(axis=0))
    assert (
        cols.max() == skin1.shape[1] - 1 and cols.min() > skin1.shape[1] // 3
    )  # in from the right edge
    _, _, half = render_hand_skin(
        s, 0.0, 0.0, sc, np.random.default_rng(0), noise=False, hard=HandHard(other_hand=0.4)
    )
    assert 0 < (half & ~skin0).sum() < extra.sum()  # partly in view


def test_skin_like_armrest_sleeve_and_lap_are_drawn_and_are_not_skin() -> None:
    s, sc = _subject(), _scene()  # a bare forearm in the plain scene
    wood = (150, 100, 62)
    plain, _, skin_p = render_hand_skin(
        s, 0.0, 0.0, sc, np.random.default_rng(0), noise=False, hard=HandHard()
    )
    f, _, skin = render_hand_skin(
        s,
        0.0,
        0.0,
        sc,
        np.random.default_rng(0),
        noise=False,
        hard=HandHard(
            armrest_srgb=wood, sleeve_srgb=wood, behind="lap", behind_srgb=(236, 188, 156), seed=3
        ),
    )
    changed = np.abs(f.astype(int) - plain.astype(int)).sum(axis=2) > 30
    assert changed[~skin].mean() > 0.3  # the room behind changed (the lap, the armrest)
    # a sleeve is always worn with sleeve_srgb: it hides forearm skin, and it has the sleeve's colour
    sleeve = skin_p & ~skin
    assert sleeve.sum() > 500 and not skin[:, :3].any()
    bgr = f[sleeve].astype(float).mean(axis=0)
    assert bgr[2] > bgr[1] > bgr[0]  # wood: red > green > blue
    assert (
        np.abs(bgr - f[skin_p & skin].astype(float).mean(axis=0)).max() > 10
    )  # not the skin's colour


def test_window_light_brightens_its_side() -> None:
    s, sc = _subject(), _scene()
    dark, _, _ = render_hand_skin(
        s, 0.0, 0.0, sc, np.random.default_rng(0), noise=False, hard=HandHard()
    )
    lit, _, _ = render_hand_skin(
        s,
        0.0,
        0.0,
        sc,
        np.random.default_rng(0),
        noise=False,
        hard=HandHard(window=1.0, window_side=1),
    )
    gain = lit.astype(float).mean(axis=(0, 2)) / np.maximum(dark.astype(float).mean(axis=(0, 2)), 1)
    assert gain[-40:].mean() > 1.3 and gain[:40].mean() < 1.1
