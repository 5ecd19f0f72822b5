"""Hand localisation (4.2) and the per-frame hand features (4.3-4.5) on constructed inputs."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from wheelintent.core.features import symmetry_curve
from wheelintent.core.hand import HandParams, HandTrack, arm_cut, hand_points, observe_hand
from wheelintent.core.hand_features import (
    HAND_FEATURE_NAMES,
    HandFeatureModel,
    curve_stats,
    ellipse_angle,
    ellipse_counts,
    finger_region,
    hand_frame_features,
    hand_height,
    hog_components,
    scaled_hand_k,
    vertical_symmetry_curve,
)
from wheelintent.core.skin import default_skin_model, skin_mask

SKIN_BGR = (110, 140, 200)  # inside the Chai & Ngan box (checked below)


def test_skin_colour_of_the_constructed_scenes_is_skin() -> None:
    img = np.full((4, 4, 3), SKIN_BGR, np.uint8)
    assert skin_mask(img, default_skin_model()).all()
    assert not skin_mask(np.full((4, 4, 3), 90, np.uint8), default_skin_model()).any()


def test_arm_cut_of_a_horizontal_region_is_exact() -> None:
    region = np.zeros((120, 260), np.uint8)
    region[50:70, 10:210] = 1  # arm + hand, x 10..209, y 50..69
    cut = arm_cut(region, hand_length=80)
    # eq 4-2/4-3 take the lowest pixel at the right limit and the highest at the left one
    assert cut.theta == pytest.approx(math.atan((69 - 50) / (209 - 10)))
    assert cut.x_cut == math.floor(209 - 80 * math.cos(cut.theta)) == 129
    assert cut.box == (129, 50, 81, 20)
    assert cut.area == 81 * 20


def test_arm_cut_follows_the_inclination_of_a_rotated_region() -> None:
    for deg in (-20.0, 12.0, 25.0):
        a = math.radians(deg)
        region = np.zeros((400, 500), np.uint8)
        x0, y0, length = 0, 200, 420
        x1, y1 = int(round(x0 + length * math.cos(a))), int(round(y0 + length * math.sin(a)))
        cv2.line(region, (x0, y0), (x1, y1), 1, thickness=3)
        cut = arm_cut(region, hand_length=100)
        assert abs(cut.theta - a) < 0.02, (deg, cut.theta)
        # eq 4-5: the cut sits Hp cos(theta) left of the right limit
        x_max = int(np.nonzero(region.any(axis=0))[0].max())
        assert cut.x_cut == math.floor(x_max - 100 * math.cos(cut.theta))
        # eq 4-6 over the hand part: its rows span about Hp sin(theta)
        assert abs(cut.box[3] - 100 * abs(math.sin(a))) <= 6


def test_arm_cut_of_an_empty_region_is_none() -> None:
    assert arm_cut(np.zeros((10, 10), np.uint8), 5) is None


def test_hand_points_are_centred_and_in_hand_lengths() -> None:
    region = np.zeros((100, 200), np.uint8)
    region[40:60, 20:180] = 1
    cut = arm_cut(region, 100)
    pts = hand_points(region, cut, 100.0)
    assert np.allclose(pts.mean(axis=0), 0.0, atol=1e-5)
    assert pts[:, 0].max() - pts[:, 0].min() == pytest.approx(1.0, abs=0.011)  # 101 columns / Hp
    assert hand_height(pts) == pytest.approx(0.19, abs=0.02)


def _scene(
    h: int = 240, w: int = 320, arm: tuple[int, int, int, int] = (0, 100, 250, 40)
) -> np.ndarray:
    img = np.full((h, w, 3), 90, np.uint8)
    x, y, ww, hh = arm
    img[y : y + hh, x : x + ww] = SKIN_BGR
    img[y + 10 : y + 14, x + ww - 70 : x + ww] = (
        80,
        100,
        150,
    )  # some texture so the crop is not flat
    return img


def test_observe_hand_cuts_the_hand_from_the_arm_at_the_scaled_hand_length() -> None:
    params = HandParams(seg_width=160, hand_length_frac=0.3)
    obs, track = observe_hand(_scene(), params)
    assert obs.ok, obs.reason
    x, y, w, h = obs.box
    hp = 0.3 * 320
    assert abs((x + w) - 250) <= 3  # the right limit: the fingertips
    assert abs(w - hp) <= 5  # Hp wide: the arm is cut off
    assert abs(y - 100) <= 3 and abs(h - 40) <= 5
    assert obs.crop.shape == (params.crop_size[1], params.crop_size[0])
    assert track.box == obs.box
    # the same scene at twice the size gives the same box in frame units (sizes scale with the image)
    big = cv2.resize(_scene(), (640, 480), interpolation=cv2.INTER_NEAREST)
    obs2, _ = observe_hand(big, params)
    assert obs2.ok
    assert np.allclose(np.array(obs2.box) / 2.0, obs.box, atol=3)


def test_observe_hand_refuses_no_skin_a_second_hand_an_edge_and_bad_frames() -> None:
    params = HandParams(seg_width=160, hand_length_frac=0.3)
    assert observe_hand(np.full((240, 320, 3), 90, np.uint8), params)[0].reason == "no_skin"
    two = _scene()
    two[20:60, 0:250] = SKIN_BGR  # the other hand / arm entering
    assert observe_hand(two, params)[0].reason == "two_regions"
    edge = _scene(arm=(0, 100, 320, 40))  # fingertips leave the view at the right
    assert observe_hand(edge, params)[0].reason == "at_edge"
    with pytest.raises(ValueError, match="uint8"):
        observe_hand(np.zeros((10, 10, 3), np.float32), params)
    with pytest.raises(ValueError, match="empty"):
        observe_hand(np.zeros((0, 0, 3), np.uint8), params)
    assert observe_hand(np.zeros((20, 20), np.uint8), params)[0].reason == "no_colour"


def test_the_hand_mask_covers_the_hand_and_not_the_arm_or_background() -> None:
    params = HandParams(
        seg_width=160, hand_length_frac=0.3, crop_width_frac=1.5, crop_height_frac=0.8
    )
    obs, _ = observe_hand(_scene(), params)
    m = obs.mask
    assert m.shape == obs.crop.shape and 0.0 <= m.min() and m.max() <= 1.0
    # crop: 1.5 Hp = 144 px wide centred on the hand box (x 154..250): x 130..274 -> 96 columns, 1.5 px each
    col = lambda x: int((x - 130) / 1.5)  # noqa: E731
    rows = slice(
        int(m.shape[0] * 0.4), int(m.shape[0] * 0.6)
    )  # the hand's rows (y 100..139 of 62..178)
    assert m[rows, col(200)].min() > 0.9  # on the hand
    assert m[rows, col(140)].max() < 0.1  # left of the arm cut: the arm is not the hand
    assert m[rows, col(268)].max() < 0.1  # right of the fingertips: background
    assert m[:3, col(200)].max() < 0.1  # above the hand: background


def test_tracking_reports_lost_when_the_hand_disappears() -> None:
    params = HandParams(seg_width=160, hand_length_frac=0.3)
    obs, track = observe_hand(_scene(), params)
    assert obs.ok
    gone, track2 = observe_hand(np.full((240, 320, 3), 90, np.uint8), params, track)
    assert gone.reason == "lost" and track2.box is None and track2.misses == 1
    again, _ = observe_hand(_scene(), params, HandTrack())
    assert again.ok


def test_vertical_symmetry_curve_is_the_transposed_eq_3_17_and_zero_on_the_axis() -> None:
    rng = np.random.default_rng(0)
    top = rng.normal(size=(20, 30)).astype(np.float32)
    img = np.concatenate([top, top[::-1][1:]], axis=0)  # symmetric about row 19
    k = 5
    curve = vertical_symmetry_curve(img, k)
    assert curve.shape == (img.shape[0] - 2 * k,)
    assert np.allclose(curve, symmetry_curve(img.T.copy(), k))
    assert curve[19 - k] == pytest.approx(0.0, abs=1e-6)
    assert int(np.argmin(curve)) == 19 - k
    m, s = curve_stats(curve)
    assert m == pytest.approx(float(curve.mean())) and s == pytest.approx(float(curve.std()))


def test_scaled_k_is_35_at_the_reference_height() -> None:
    assert scaled_hand_k(200) == 35
    assert scaled_hand_k(64) == 11


def _ellipse_points(angle: float, major: float = 1.0, minor: float = 0.4) -> np.ndarray:
    img = np.zeros((400, 400), np.uint8)
    # cv2 angles are clockwise in image coordinates (y down): -angle turns the right end up
    cv2.ellipse(
        img,
        (200, 200),
        (int(major * 150 / 2), int(minor * 150 / 2)),
        -math.degrees(angle),
        0,
        360,
        1,
        -1,
    )
    ys, xs = np.nonzero(img)
    pts = np.stack([xs, ys], axis=1).astype(np.float32)
    return (pts - pts.mean(axis=0)) / 150.0


@pytest.mark.parametrize("angle", [-0.35, -0.1, 0.0, 0.2, 0.4])
def test_ellipse_mask_finds_the_inclination(angle: float) -> None:
    phi = ellipse_angle(_ellipse_points(angle), minor=0.4)
    assert phi == pytest.approx(angle, abs=0.02)


def test_coarse_to_fine_ellipse_search_equals_the_full_search() -> None:
    rng = np.random.default_rng(2)
    for angle in rng.uniform(-0.5, 0.5, 12):
        pts = _ellipse_points(float(angle), minor=float(rng.uniform(0.3, 0.5)))
        pts = pts + rng.normal(scale=0.01, size=pts.shape).astype(np.float32)
        assert ellipse_angle(pts, coarse=10) == ellipse_angle(pts, coarse=None)


def test_ellipse_counts_peak_where_the_ellipse_lies() -> None:
    pts = _ellipse_points(0.3)
    counts = ellipse_counts(pts, np.array([-0.3, 0.0, 0.3]), 1.0, 0.4)
    assert counts[2] > counts[1] > counts[0]


def _stripes(direction: str, size: int = 64) -> np.ndarray:
    y, x = np.mgrid[0:size, 0:size]
    phase = {"horizontal": y, "vertical": x, "diagonal1": x + y, "diagonal2": x - y}[direction]
    return np.where((phase // 8) % 2 == 0, 200, 40).astype(np.uint8)


@pytest.mark.parametrize(
    "direction,index", [("horizontal", 0), ("vertical", 1), ("diagonal1", 2), ("diagonal2", 3)]
)
def test_hog_components_name_the_edge_direction(direction: str, index: int) -> None:
    h = hog_components(_stripes(direction))
    assert h.shape == (5,)
    assert h.sum() == pytest.approx(100.0)
    assert int(np.argmax(h[:4])) == index, h


def test_hog_diagonal1_is_the_edge_rising_to_the_right() -> None:
    # "/" edges: in image rows (y down) the stripe x + y = const rises towards the right
    img = np.zeros((64, 64), np.uint8)
    for c in range(0, 128, 16):
        cv2.line(
            img, (0, c), (c, 0), 255, 3
        )  # from (x=0, y=c) up to (x=c, y=0): rising to the right
    h = hog_components(img)
    assert h[2] > h[3]


def test_hog_of_a_flat_image_is_all_non_directional() -> None:
    h = hog_components(np.full((32, 32), 100, np.uint8))
    assert h[4] == pytest.approx(100.0)


def test_finger_region_is_the_right_side_of_the_crop() -> None:
    crop = np.arange(20 * 40, dtype=np.float32).reshape(20, 40)
    f = finger_region(crop, 0.5)
    assert f.shape == (20, 20) and f[0, 0] == crop[0, 20]
    with pytest.raises(ValueError):
        finger_region(crop, 1.0)


def test_hand_frame_features_fill_every_named_feature() -> None:
    params = HandParams(seg_width=160, hand_length_frac=0.3)
    obs, _ = observe_hand(_scene(), params)
    region = finger_region(obs.crop)
    t = (region[4:-4, 4:-4] - region[4:-4, 4:-4].mean()) / region[4:-4, 4:-4].std()
    model = HandFeatureModel(
        k=scaled_hand_k(obs.crop.shape[0]),
        rotation_templates=(t, t, t),
        vertical_templates=(t, t, t),
    )
    f = hand_frame_features(obs.crop, obs.points, obs.theta, model, obs.mask)
    assert f.shape == (len(HAND_FEATURE_NAMES),)
    assert np.all(np.isfinite(f))
    # the template cut from this very crop matches it perfectly
    assert f[HAND_FEATURE_NAMES.index("mr_centre")] == pytest.approx(1.0, abs=1e-4)
    no_templates = hand_frame_features(
        obs.crop, obs.points, obs.theta, HandFeatureModel(k=5), obs.mask
    )
    grey = hand_frame_features(
        obs.crop, obs.points, obs.theta, HandFeatureModel(k=5, symmetry_image="grey")
    )
    assert grey[0] != no_templates[0]
    with pytest.raises(ValueError, match="mask"):
        hand_frame_features(obs.crop, obs.points, obs.theta, HandFeatureModel(k=5))
    assert np.isnan(no_templates[HAND_FEATURE_NAMES.index("mv_up")])
