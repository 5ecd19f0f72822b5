"""core.landmark_decision: the angle rules, then the travel checks; a refused turn lets the nod be read."""

from __future__ import annotations

import numpy as np

from wheelintent.core.decision import Decision
from wheelintent.core.features import FEATURE_INDEX, HEAD_FEATURE_NAMES
from wheelintent.core.landmark_decision import (
    UNLIFTED,
    UNTRAVELLED,
    TravelCurves,
    decide_travelled,
)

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
) -> Decision:
    curves = TravelCurves(yaw, pitch, eye_x, eye_y, EYE_D)
    return decide_travelled(_window(yaw, pitch), RULES, None, curves, turn, nod)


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
    d = decide_travelled(_window(yaw, PITCH_UP), rules, None, curves, 0.5, 0.3)
    assert (d.family, d.speed) == ("vertical", "slower")
