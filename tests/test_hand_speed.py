"""The fast paths of the hand pipeline compute what their definitions say (issue 10 speed work)."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from wheelintent.core import hand_features as hf
from wheelintent.core.hand import (
    HandParams,
    HandTrack,
    area_downscale,
    arm_cut,
    observe_hand,
)
from wheelintent.core.hand_features import (
    HAND_FEATURE_NAMES,
    HandFeatureModel,
    ellipse_counts,
    hand_frame_features,
)


def _inside_reference(
    points: np.ndarray, angles: np.ndarray, major: float, minor: float
) -> np.ndarray:
    """Eq 4-32 as written: turn each point into the ellipse's axes and test (u/a)^2 + (v/b)^2 <= 1."""
    p = np.asarray(points, np.float64)
    x, y_up = p[:, 0], -p[:, 1]
    out = []
    for a in angles:
        u = x * math.cos(a) + y_up * math.sin(a)
        v = -x * math.sin(a) + y_up * math.cos(a)
        out.append(int(np.count_nonzero((u / (major / 2)) ** 2 + (v / (minor / 2)) ** 2 <= 1.0)))
    return np.array(out)


@pytest.mark.parametrize("seed", range(4))
def test_ellipse_counts_equal_the_definition(seed: int) -> None:
    rng = np.random.default_rng(seed)
    angles = np.linspace(-math.pi / 6, math.pi / 6, 61)
    # hand-like grid points (shared rows) and scattered points (a row each), unsorted
    ys, xs = np.mgrid[0:50, 0:90]
    keep = rng.random(xs.shape) < 0.7
    grid = np.stack([xs[keep], ys[keep]], 1).astype(np.float32)
    grid = (grid - grid.mean(0)) / np.float32(100.0)
    scattered = rng.normal(0, 0.3, (700, 2))
    for pts in (
        grid,
        grid[rng.permutation(len(grid))],
        scattered,
    ):  # sorted by row as observe_hand gives, or not
        for major, minor in ((1.0, 0.45), (0.8, 0.6)):
            np.testing.assert_array_equal(
                ellipse_counts(pts, angles, major, minor),
                _inside_reference(pts, angles, major, minor),
            )
    assert ellipse_counts(np.zeros((0, 2)), angles).tolist() == [0] * len(angles)
    with pytest.raises(ValueError, match="positive"):
        ellipse_counts(grid, angles, 1.0, 0.0)


@pytest.mark.parametrize(
    "shape,size",
    [
        ((576, 768), (192, 144)),
        ((288, 384), (96, 72)),
        ((512, 768), (96, 64)),
        ((576, 768), (48, 36)),
        ((240, 320), (80, 60)),
        ((331, 617), (154, 83)),
    ],
)
def test_area_downscale_equals_opencv(shape: tuple[int, int], size: tuple[int, int]) -> None:
    rng = np.random.default_rng(sum(shape))
    for img in (
        rng.integers(0, 256, (*shape, 3), dtype=np.uint8),
        np.full((*shape, 3), 255, np.uint8),
        cv2.GaussianBlur(rng.integers(0, 256, (*shape, 3), dtype=np.uint8), (0, 0), 2.0),
    ):
        np.testing.assert_array_equal(
            area_downscale(img, size), cv2.resize(img, size, interpolation=cv2.INTER_AREA)
        )
    view = rng.integers(0, 256, (shape[0] + 8, shape[1] + 8, 3), dtype=np.uint8)[
        4:-4, 4:-4
    ]  # not contiguous
    np.testing.assert_array_equal(
        area_downscale(view, size), cv2.resize(view, size, interpolation=cv2.INTER_AREA)
    )


def test_arm_cut_with_an_origin_is_the_cut_of_the_whole_image() -> None:
    full = np.zeros((150, 260), np.uint8)
    cv2.line(full, (0, 120), (230, 60), 1, thickness=9)
    cv2.circle(full, (215, 62), 14, 1, -1)
    ys, xs = np.nonzero(full)
    x0, y0 = int(xs.min()), int(ys.min())
    sub = full[y0 : ys.max() + 1, x0 : xs.max() + 1]
    assert arm_cut(sub, 90.0, origin=(x0, y0)) == arm_cut(full, 90.0)
    assert arm_cut(sub, 90.0) != arm_cut(full, 90.0)  # the origin matters (x0 > 0 or y0 > 0)


def test_observe_hand_laps_every_stage_in_order() -> None:
    img = np.full((240, 320, 3), 90, np.uint8)
    cv2.rectangle(img, (0, 100), (250, 140), (110, 140, 200), -1)
    seen: list[str] = []
    obs, _ = observe_hand(img, HandParams(seg_width=160, hand_length_frac=0.4), lap=seen.append)
    assert obs.ok and seen == ["skin", "dilate", "components", "arm_cut", "crop"]
    seen.clear()
    assert (
        observe_hand(np.full((240, 320, 3), 90, np.uint8), HandParams(), lap=seen.append)[0].reason
        == "no_skin"
    )
    assert seen == ["skin", "dilate", "components"]


def test_a_feature_subset_computes_only_those_features() -> None:
    img = np.full((240, 320, 3), 90, np.uint8)
    cv2.rectangle(img, (0, 100), (250, 140), (110, 140, 200), -1)
    cv2.circle(img, (240, 118), 26, (110, 140, 200), -1)
    obs, _ = observe_hand(img, HandParams(seg_width=160, hand_length_frac=0.4))
    rng = np.random.default_rng(0)
    tpl = tuple(
        cv2.GaussianBlur(rng.standard_normal((40, 30)).astype(np.float32), (0, 0), 2)
        for _ in range(3)
    )
    model = HandFeatureModel(k=5, rotation_templates=tpl, vertical_templates=tpl)
    full = hand_frame_features(obs.crop, obs.points, obs.theta, model, obs.mask)
    assert np.isfinite(full).all()
    assert set(hf._FEATURE_GROUP) == set(HAND_FEATURE_NAMES)
    for names in (("phi", "hand_height"), ("sym_std",), ("hog_v", "mr_left"), ("mv_up",), ()):
        part = hand_frame_features(obs.crop, obs.points, obs.theta, model, obs.mask, names=names)
        groups = {hf._FEATURE_GROUP[n] for n in names}
        for j, n in enumerate(HAND_FEATURE_NAMES):
            if hf._FEATURE_GROUP[n] in groups or n == "arm_theta":
                # (not ==: with several OpenCV threads, HOG's filters differ in the last float bits run to run)
                assert part[j] == pytest.approx(full[j], rel=1e-7, abs=1e-9), n
            else:
                assert np.isnan(part[j]), n
    # the mask is needed only when the symmetry curve is asked for
    hand_frame_features(obs.crop, obs.points, obs.theta, model, None, names=("phi",))
    with pytest.raises(ValueError, match="no mask"):
        hand_frame_features(obs.crop, obs.points, obs.theta, model, None, names=("sym_mean",))
    with pytest.raises(ValueError, match="unknown feature name.*'phy'"):
        hand_frame_features(obs.crop, obs.points, obs.theta, model, obs.mask, names=("phi", "phy"))
    with pytest.raises(ValueError, match="not the string"):
        hand_frame_features(obs.crop, obs.points, obs.theta, model, obs.mask, names="phi")


def test_hand_track_type_is_unchanged() -> None:
    assert HandTrack().box is None and HandTrack().misses == 0
