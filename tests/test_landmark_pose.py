"""core.landmark_pose: yaw/pitch/roll from 5 landmarks, on projected model faces with known angles."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wheelintent.core.landmark_pose import (
    FACE_3D,
    NOSE_DEPTH,
    NOSE_HEIGHT,
    V0,
    face_frame,
    landmark_pose,
    pnp_pose,
    ratio_pose,
)


def _rot(yaw: float, pitch: float) -> np.ndarray:
    """Head rotation in model axes (x image right, y up, z towards the camera): yaw > 0 nose to image left."""
    a, b = math.radians(yaw), math.radians(pitch)
    ry = np.array([[math.cos(a), 0, -math.sin(a)], [0, 1, 0], [math.sin(a), 0, math.cos(a)]])
    rx = np.array([[1, 0, 0], [0, math.cos(b), math.sin(b)], [0, -math.sin(b), math.cos(b)]])
    return ry @ rx


def _ratio_face() -> np.ndarray:
    """The ratio model's own generic face: eye distance 1, eye-mouth distance h, nose NOSE_DEPTH in front."""
    h = NOSE_DEPTH / NOSE_HEIGHT
    return np.array(
        [[-0.5, 0, 0], [0.5, 0, 0], [0, -V0 * h, NOSE_DEPTH], [-0.4, -h, 0], [0.4, -h, 0]]
    )


def _ortho(
    pts3: np.ndarray, yaw: float, pitch: float, scale: float = 60.0, at=(200.0, 150.0)
) -> np.ndarray:
    p = pts3 @ _rot(yaw, pitch).T
    return np.column_stack([at[0] + scale * p[:, 0], at[1] - scale * p[:, 1]])


@pytest.mark.parametrize("yaw", [-40.0, -15.0, 0.0, 10.0, 35.0])
def test_ratio_model_recovers_pure_yaw_exactly(yaw: float) -> None:
    y, p, r = ratio_pose(_ortho(_ratio_face(), yaw, 0.0))
    assert y == pytest.approx(yaw, abs=1e-6)
    assert p == pytest.approx(0.0, abs=1e-6)
    assert r == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize("pitch", [-30.0, -10.0, 12.0, 30.0])
def test_ratio_model_recovers_pure_pitch_exactly(pitch: float) -> None:
    y, p, _ = ratio_pose(_ortho(_ratio_face(), 0.0, pitch))
    assert p == pytest.approx(pitch, abs=1e-6)
    assert y == pytest.approx(0.0, abs=1e-6)


def test_sign_conventions_follow_the_dataset() -> None:
    """yaw > 0: the nose moves to the image's left; pitch > 0: the nose moves up towards the eyes."""
    pts = _ortho(_ratio_face(), 0.0, 0.0)
    left = pts.copy()
    left[2, 0] -= 5
    up = pts.copy()
    up[2, 1] -= 5
    assert ratio_pose(left)[0] > 0
    assert ratio_pose(up)[1] > 0


def test_roll_scale_and_position_do_not_change_yaw_or_pitch() -> None:
    pts = _ortho(_ratio_face(), 18.0, -9.0)
    c = pts.mean(axis=0)
    a = math.radians(25.0)
    R = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    moved = (pts - c) @ R.T * 2.5 + c + (40.0, -30.0)
    y0, p0, _ = ratio_pose(pts)
    y1, p1, r1 = ratio_pose(moved)
    assert (y1, p1) == pytest.approx((y0, p0), abs=1e-6)
    assert r1 == pytest.approx(25.0, abs=1e-6)


def test_degenerate_points_give_nan() -> None:
    pts = _ortho(_ratio_face(), 0.0, 0.0)
    same_eyes = pts.copy()
    same_eyes[1] = same_eyes[0]
    mouth_up = pts.copy()
    mouth_up[3:, 1] = pts[0, 1] - 20
    bad = pts.copy()
    bad[2, 0] = np.nan
    for p in (same_eyes, mouth_up, bad):
        assert face_frame(p) is None
        assert all(math.isnan(v) for v in ratio_pose(p))
        assert all(math.isnan(v) for v in pnp_pose(p, (300, 400)))


@pytest.mark.parametrize(
    "yaw,pitch", [(0.0, 0.0), (25.0, 0.0), (-25.0, 0.0), (0.0, 20.0), (0.0, -20.0)]
)
def test_pnp_recovers_a_perspective_view_of_its_model(yaw: float, pitch: float) -> None:
    f, W, H = 640.0, 640, 480
    cam = FACE_3D @ _rot(yaw, pitch).T
    z = 600.0 - cam[:, 2]  # the face 60 cm away, facing the camera
    img = np.column_stack([W / 2 + f * cam[:, 0] / z, H / 2 - f * cam[:, 1] / z])
    y, p, _ = pnp_pose(img, (H, W))
    assert y == pytest.approx(yaw, abs=2.0)
    assert p == pytest.approx(pitch, abs=2.0)


def test_landmark_pose_dispatches_and_refuses_unknown_methods() -> None:
    pts = _ortho(_ratio_face(), 12.0, 0.0)
    assert landmark_pose(pts, (300, 400)) == ratio_pose(pts)
    assert landmark_pose(pts, (300, 400), "pnp") == pnp_pose(pts, (300, 400))
    with pytest.raises(ValueError, match="ratio"):
        landmark_pose(pts, (300, 400), "cnn")


def test_lifted_pitch_adds_the_eye_lines_rise_in_eye_distances() -> None:
    from wheelintent.core.landmark_pose import lifted_pitch

    pitch = np.zeros(10)
    d = np.full(10, 50.0)
    y = 300.0 - np.linspace(
        0.0, 10.0, 10
    )  # the eyes rise by 10 px = 0.2 eye distances over the window
    out = lifted_pitch(pitch, y, d, 1.0)
    assert out[-1] - out[0] == pytest.approx(np.degrees(0.2))
    assert abs(out.mean()) < 1e-9  # relative to the window's own mean height
    assert lifted_pitch(pitch, y, d, 0.5)[-1] == pytest.approx(0.5 * out[-1])
    # scale: the same rise at twice the size is half the lift; gain 0 is the pitch alone
    assert lifted_pitch(pitch, 300.0 - np.linspace(0, 10, 10), d * 2, 1.0)[-1] == pytest.approx(
        out[-1] / 2
    )
    assert np.array_equal(lifted_pitch(pitch + 3.0, y, d, 0.0), pitch + 3.0)


def test_lifted_pitch_refuses_what_it_cannot_measure() -> None:
    from wheelintent.core.landmark_pose import eye_line, lifted_pitch

    y, d = np.full(4, 10.0), np.full(4, 5.0)
    assert np.all(np.isnan(lifted_pitch(np.zeros(4), np.array([1.0, np.nan, 1.0, 1.0]), d, 1.0)))
    assert np.all(np.isnan(lifted_pitch(np.zeros(4), y, np.zeros(4), 1.0)))
    with pytest.raises(ValueError, match="must match"):
        lifted_pitch(np.zeros(4), y[:3], d, 1.0)
    lm = np.array([[10, 20], [30, 22], [20, 30], [12, 40], [28, 40]], np.float64)
    assert eye_line(lm) == pytest.approx((20.0, 21.0, np.hypot(20, 2)))


def test_a_turn_travels_a_hand_over_the_face_does_not() -> None:
    """A head turn pivots about the neck: the eyes travel with the yaw. Before: a hand over the face that moved
    the nose and mouth landmarks (yaw 6 degrees, the eyes still) fired turns on held-out still clips."""
    from wheelintent.core.landmark_pose import eye_travel, turn_travels

    yaw = np.linspace(0.0, 12.0, 10)
    d = np.full(10, 60.0)
    eyes_with = 300.0 - np.linspace(
        0.0, 0.3 * 60.0, 10
    )  # 0.3 eye distances = 17 degrees of travel, leftwards
    assert turn_travels(yaw, eyes_with, d, 0.5)
    assert not turn_travels(yaw, np.full(10, 300.0), d, 0.5)  # landmarks moved, the eyes did not
    assert not turn_travels(
        yaw, 300.0 + np.linspace(0.0, 18.0, 10), d, 0.5
    )  # eyes travel the other way
    assert not turn_travels(yaw, np.full(10, np.nan), d, 0.5)
    assert eye_travel(eyes_with, d)[-1] - eye_travel(eyes_with, d)[0] == pytest.approx(
        np.degrees(0.3)
    )


def test_the_yaw_is_taken_about_the_camera_axis() -> None:
    """A frontal face at the image centre reads the same with or without the bearing; the same face a fifth of a
    640-pixel frame to the left reads its bearing less (the camera sees it from its right side)."""
    import math

    from wheelintent.core.landmark_pose import bearing_deg, landmark_pose

    face = np.array(
        [[290.0, 150.0], [350.0, 150.0], [320.0, 185.0], [298.0, 215.0], [342.0, 215.0]]
    )
    shape = (360, 640, 3)
    assert bearing_deg(face, shape, 0.8) == pytest.approx(0.0, abs=1e-9)
    assert landmark_pose(face, shape, "eyes", 0.8) == pytest.approx(
        landmark_pose(face, shape, "eyes")
    )
    left = face - [128.0, 0.0]
    want = math.degrees(math.atan(-128.0 / (0.8 * 640)))
    assert bearing_deg(left, shape, 0.8) == pytest.approx(want)
    y0 = landmark_pose(left, shape, "eyes")[0]
    assert landmark_pose(left, shape, "eyes", 0.8)[0] == pytest.approx(y0 + want)
    # pnp has the camera in it: no second correction
    assert landmark_pose(left, shape, "pnp", 0.8) == landmark_pose(left, shape, "pnp")
