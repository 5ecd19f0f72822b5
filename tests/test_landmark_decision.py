"""core.landmark_decision: the angle rules, then the travel checks; a refused turn lets the nod be read."""

from __future__ import annotations

import numpy as np

from wheelintent.core.decision import Decision
from wheelintent.core.features import FEATURE_INDEX, HEAD_FEATURE_NAMES
from wheelintent.core.landmark_decision import (
    TRANSLATED,
    UNLIFTED,
    UNTRAVELLED,
    TravelBounds,
    TravelCurves,
    decide_travelled,
)
from wheelintent.core.landmark_pose import travel_ratio

ROT = {
    "kind": "angle",
    "family": "rotation",
    "feature": "yaw",
    "tendency": "robust",
    "tau": 3.0,
    "centre_level": 0.0,
    "n_end": 2,
    "other_feature": "pitch",
    "dominance": 0.5,
}
VER = dict(ROT, family="vertical", feature="pitch", other_feature="yaw", tau=4.0)
RULES = {"rotation": ROT, "vertical": VER}
N = 10
STILL = np.full(N, 0.5)
EYE_D = np.full(N, 0.1)


def _window(yaw: np.ndarray, pitch: np.ndarray) -> np.ndarray:
    w = np.full((N, len(HEAD_FEATURE_NAMES)), np.nan)
    w[:, FEATURE_INDEX["yaw"]], w[:, FEATURE_INDEX["pitch"]] = yaw, pitch
    return w


def _decide(
    yaw: np.ndarray,
    pitch: np.ndarray,
    eye_x: np.ndarray,
    eye_y: np.ndarray,
    turn: float = 0.5,
    nod: float = 0.3,
    turn_max: float = 0.0,
    nod_max: float = 0.0,
) -> Decision:
    curves = TravelCurves(yaw, pitch, eye_x, eye_y, EYE_D)
    bounds = TravelBounds(turn, nod, turn_max, nod_max)
    return decide_travelled(_window(yaw, pitch), RULES, None, curves, bounds)


# a nod up by 14 degrees whose landmarks also swung the yaw by 10 (the rotation rule reads a turn first:
# 10 >= dominance 0.5 x 14); the eye line rises 0.2 eye distances with the nod, the eyes do not travel sideways
PITCH_UP = np.linspace(0.0, 14.0, N)
YAW_SWING = np.linspace(0.0, 10.0, N)
EYES_RISE = 0.5 - np.linspace(0.0, 0.02, N)


def test_a_nod_whose_landmarks_swung_the_yaw_is_read_as_the_nod() -> None:
    d = _decide(YAW_SWING, PITCH_UP, STILL, EYES_RISE)
    assert (d.family, d.speed) == ("vertical", "slower")
    assert d.confidence > 0


def test_without_the_turn_check_the_same_window_is_a_turn() -> None:
    """The rule order itself is unchanged: with no turn check, the swung yaw decides first (thesis 3.1)."""
    d = _decide(YAW_SWING, PITCH_UP, STILL, EYES_RISE, turn=0.0)
    assert d.family == "rotation" and d.direction == "right"


def test_a_refused_turn_with_a_still_pitch_holds_as_untravelled() -> None:
    """The yaw moved and nothing explains it (no nod): unsure, not a still head."""
    d = _decide(YAW_SWING, np.zeros(N), STILL, STILL)
    assert d.motion_class is None and d.reason == UNTRAVELLED


def test_a_refused_turn_with_an_unlifted_nod_holds() -> None:
    """A hand over the face moves nose and mouth landmarks: yaw and pitch swing, the eyes stay. Both checks refuse."""
    d = _decide(YAW_SWING, PITCH_UP, STILL, STILL)
    assert d.motion_class is None and d.reason == UNTRAVELLED


def test_a_travelled_turn_is_kept() -> None:
    eyes_left = 0.5 - np.linspace(0.0, 0.03, N)  # the eyes travel 0.3 eye distances with the turn
    d = _decide(YAW_SWING, np.zeros(N), eyes_left, STILL)
    assert d.family == "rotation" and d.direction == "right"


def test_a_nod_alone_without_lift_is_refused_as_unlifted() -> None:
    d = _decide(np.zeros(N), PITCH_UP, STILL, STILL)
    assert d.motion_class is None and d.reason == UNLIFTED


def test_a_refused_turn_does_not_stand_against_the_nod() -> None:
    """With dominance 1 both ways a yaw swing larger than the pitch change would make the vertical rule answer
    centre; once the swing is refused as a turn it is no evidence against the nod."""
    rules = {
        "rotation": dict(ROT, dominance=1.0),
        "vertical": dict(VER, dominance=1.0),
    }
    yaw = np.linspace(0.0, 16.0, N)
    curves = TravelCurves(yaw, PITCH_UP, STILL, EYES_RISE, EYE_D)
    d = decide_travelled(_window(yaw, PITCH_UP), rules, None, curves, TravelBounds(0.5, 0.3))
    assert (d.family, d.speed) == ("vertical", "slower")


def test_a_head_carried_across_the_view_is_no_turn() -> None:
    """Leaving the view: the face slides 0.9 eye distances sideways (about 52 degrees of eye travel) while the yaw
    read on the way moves 6 degrees. A pivot about the neck carries the eyes 0.6-2.4 degrees per degree of yaw;
    this is the body carrying the head, and the window holds (without the maximum it is a turn)."""
    yaw = np.linspace(0.0, 6.0, N)
    sliding = 0.5 - np.linspace(0.0, 0.09, N)
    assert travel_ratio(yaw, sliding, EYE_D) > 8
    d = _decide(yaw, np.zeros(N), sliding, STILL, turn_max=3.0)
    assert d.motion_class is None and d.reason == TRANSLATED
    assert _decide(yaw, np.zeros(N), sliding, STILL).direction == "right"
    # a turn whose eyes travel 1.5 degrees per degree passes both bounds
    pivot = 0.5 - np.linspace(0.0, 0.1 * np.radians(1.5 * 6.0), N)
    assert 1.4 < travel_ratio(yaw, pivot, EYE_D) < 1.6
    assert _decide(yaw, np.zeros(N), pivot, STILL, turn_max=3.0).direction == "right"


def test_a_nod_carried_by_the_body_is_no_nod() -> None:
    """Leaning forward: the eye line sinks 0.9 eye distances while the pitch moves 14 degrees."""
    sinking = 0.5 + np.linspace(0.0, 0.09, N)
    pitch_down = -PITCH_UP
    d = _decide(np.zeros(N), pitch_down, STILL, sinking, nod_max=3.0)
    assert d.motion_class is None and d.reason == TRANSLATED
    assert _decide(np.zeros(N), pitch_down, STILL, sinking).speed == "faster"
