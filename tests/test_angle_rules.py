"""The angle intention rules of core.decision on constructed yaw / pitch curves (beyond the thesis)."""

from __future__ import annotations

import numpy as np
import pytest

from wheelintent.core.decision import (
    angle_change,
    classify_angle_intent,
    classify_angle_pose,
    decide,
)
from wheelintent.core.features import FEATURE_INDEX, HEAD_FEATURE_NAMES

ROT = {
    "kind": "angle",
    "family": "rotation",
    "feature": "yaw",
    "tendency": "robust",
    "tau": 2.0,
    "tau_floor": 3.0,
    "centre_level": 0.0,
    "n_end": 3,
    "other_feature": "pitch",
    "dominance": 0.7,
}
VER = {
    "kind": "angle",
    "family": "vertical",
    "feature": "pitch",
    "tendency": "robust",
    "tau": 3.5,
    "tau_floor": 3.0,
    "centre_level": 0.0,
    "n_end": 3,
}
T = np.linspace(0.0, 1.0, 10)


def _move(a0: float, a1: float) -> np.ndarray:
    """A min-jerk point-to-point motion from a0 to a1 degrees over the window."""
    s = 10 * T**3 - 15 * T**4 + 6 * T**5
    return a0 + (a1 - a0) * s


def _sway(seed: int, amp: float = 1.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return amp * np.sin(
        2 * np.pi * rng.uniform(0.1, 0.6) * T * 0.4 + rng.uniform(0, 6.3)
    ) + rng.normal(0, 0.3, 10)


def _window(yaw: np.ndarray, pitch: np.ndarray) -> np.ndarray:
    w = np.zeros((10, len(HEAD_FEATURE_NAMES)))
    w[:, FEATURE_INDEX["cog"]] = 0.5
    w[:, FEATURE_INDEX["yaw"]] = yaw
    w[:, FEATURE_INDEX["pitch"]] = pitch
    return w


def test_angle_change_is_the_degrees_moved_over_a_straight_line() -> None:
    assert angle_change(np.linspace(0.0, 9.0, 10)) == pytest.approx(9.0)
    assert angle_change(np.full(10, 4.0)) == pytest.approx(0.0)


@pytest.mark.parametrize(
    "rule,cases",
    [
        (
            ROT,
            {
                "centre_to_right": (0, 12),
                "centre_to_left": (0, -12),
                "right_to_centre": (15, 1),
                "left_to_centre": (-15, -1),
            },
        ),
        (
            VER,
            {
                "centre_to_up": (0, 10),
                "centre_to_down": (0, -10),
                "up_to_centre": (14, 0),
                "down_to_centre": (-14, 0),
            },
        ),
    ],
)
def test_each_motion_class_of_a_family(rule: dict, cases: dict) -> None:
    for label, (a0, a1) in cases.items():
        got, conf = classify_angle_intent(_move(a0, a1), rule)
        assert got == label, (label, got)
        assert 0.0 < conf <= 1.0
    still, conf = classify_angle_intent(np.zeros(10), rule)
    assert still == "centre" and conf == pytest.approx(1.0)


def test_small_intended_motions_are_caught_and_sway_is_not() -> None:
    for amp in (8.0, 10.0, 15.0, 20.0):
        assert classify_angle_intent(_move(0, amp), ROT)[0] == "centre_to_right"
        assert classify_angle_intent(_move(0, -amp), VER)[0] == "centre_to_down"
    for seed in range(50):  # a couple of degrees of sway, noise and a blink-like spike: within tau
        v = _sway(seed, amp=1.0)
        v[seed % 10] += 2.0
        assert classify_angle_intent(v, ROT)[0] == "centre", seed
        assert classify_angle_intent(v, VER)[0] == "centre", seed


def test_tau_never_below_its_floor() -> None:
    rule = {**VER, "tau": 0.1}
    assert angle_change(_move(0, 2.0)) < 3.0 < angle_change(_move(0, 4.0))
    assert classify_angle_intent(_move(0, 2.0), rule)[0] == "centre"
    assert classify_angle_intent(_move(0, 4.0), rule)[0] == "centre_to_up"


def test_neutral_decides_away_or_back() -> None:
    # the same 10-degree motion to the right: away from a neutral at 0, back towards a neutral at 12
    v = _move(2.0, 12.0)
    assert classify_angle_intent(v, ROT, neutral=0.0)[0] == "centre_to_right"
    assert classify_angle_intent(v, ROT, neutral=12.0)[0] == "left_to_centre"
    assert (
        classify_angle_intent(v, ROT, neutral=float("nan"))[0] == "centre_to_right"
    )  # no neutral: training centre


def test_lost_frames_are_undecided() -> None:
    v = _move(0, 12)
    v[4] = np.nan
    assert classify_angle_intent(v, ROT) == (None, 0.0)


def test_decision_order_and_cross_talk_guard() -> None:
    still = np.zeros(10)
    # a nod with a little yaw leakage: rotation is centre (guard), the vertical rule decides
    d = decide(_window(_move(0, 4.5), _move(0, 14)), {"rotation": ROT, "vertical": VER})
    assert (d.motion_class, d.direction, d.speed) == ("centre_to_up", "straight", "slower")
    # a turn: rotation decides first even if the pitch moves a little
    d = decide(_window(_move(0, -14), _move(0, 3.5)), {"rotation": ROT, "vertical": VER})
    assert (d.motion_class, d.family, d.direction) == ("centre_to_left", "rotation", "left")
    # back motions are the opposite intent (THESIS_NOTES "Intents")
    assert (
        decide(_window(_move(15, 0), still), {"rotation": ROT, "vertical": VER}).direction == "left"
    )
    assert (
        decide(_window(still, _move(-12, 0)), {"rotation": ROT, "vertical": VER}).speed == "slower"
    )
    assert (
        decide(_window(still, _move(12, 0)), {"rotation": ROT, "vertical": VER}).speed == "faster"
    )
    d = decide(_window(_sway(1), _sway(2)), {"rotation": ROT, "vertical": VER})
    assert (d.motion_class, d.direction, d.speed) == ("centre", "straight", "keep")


def test_decide_uses_the_users_neutral_angles() -> None:
    neutral = np.zeros(len(HEAD_FEATURE_NAMES))
    neutral[FEATURE_INDEX["yaw"]] = 12.0
    d = decide(_window(_move(2.0, 12.0), np.zeros(10)), {"rotation": ROT, "vertical": VER}, neutral)
    assert d.motion_class == "left_to_centre" and d.direction == "right"


def test_single_frame_angle_pose() -> None:
    rule = {
        "kind": "angle",
        "family": "rotation",
        "feature": "yaw",
        "centre_level": 1.0,
        "pose_threshold": 6.0,
    }
    assert classify_angle_pose(3.0, rule)[0] == "centre"
    assert classify_angle_pose(20.0, rule)[0] == "right"
    assert classify_angle_pose(-20.0, rule)[0] == "left"
    assert classify_angle_pose(float("nan"), rule) == (None, 0.0)
    vrule = {**rule, "family": "vertical", "feature": "pitch"}
    assert classify_angle_pose(-15.0, vrule)[0] == "down"
