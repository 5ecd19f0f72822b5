"""The landmark stage's window decision: the angle rules, then the travel checks (beyond the thesis).

One home for what ``runtime.landmark_stage.LandmarkStage.decide`` does and what
``training.landmark_recogniser`` scores its rules by (docs/FACE_DETECTOR.md):

1. ``core.decision.decide`` on the window (rotation first, vertical only if there is no
   rotation, thesis 3.1), its confidence replaced by the bundle's table where it has one;
2. a head motion pivots about the neck, so the eyes travel with it: a turn whose eyes did not
   travel sideways (``core.landmark_pose.turn_travels``) or a nod whose eye line did not rise or
   sink (``nod_travels``) is refused;
3. a refused turn is no turn: the landmarks of a nod (or of a hand over the face) can swing the
   yaw, so the vertical rule then reads the window as if no turn had been seen. Its nod must pass
   its own check; a still answer, or a refused nod, holds with the turn's reason (the yaw moved
   and nothing explains it, so the window stays unsure).

Every function is pure.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from wheelintent.core.decision import Decision, calibrate_decision, decide
from wheelintent.core.landmark_pose import nod_travels, turn_travels

#: the decision's reason when a turn's eyes did not travel with it
UNTRAVELLED = "turn_without_travel"
#: the reason of a nod whose eye line did not rise or sink with it
UNLIFTED = "nod_without_lift"


@dataclass(frozen=True)
class TravelCurves:
    """One window's curves the travel checks read: yaw, the rule's (lifted) pitch, the eye midpoint's x, the eye
    line's y and the eye distance (one unit for the last three)."""

    yaw: np.ndarray
    pitch: np.ndarray
    eye_x: np.ndarray
    eye_y: np.ndarray
    eye_d: np.ndarray


def travel_refusal(
    d: Decision, curves: TravelCurves, turn_ratio: float, nod_ratio: float
) -> str | None:
    """Why a decided motion is refused (its eyes did not travel with it); None if it travelled, is still, or its
    family has no check (ratio 0)."""
    if d.motion_class in (None, "centre"):
        return None
    c = curves
    if d.family == "rotation" and turn_ratio > 0:
        return None if turn_travels(c.yaw, c.eye_x, c.eye_d, turn_ratio) else UNTRAVELLED
    if d.family == "vertical" and nod_ratio > 0:
        return None if nod_travels(c.pitch, c.eye_y, c.eye_d, nod_ratio) else UNLIFTED
    return None


def _no_turn(window: np.ndarray) -> tuple[str, float]:
    """The rotation family's answer once its turn is refused: none (full margin: the vertical rule decides)."""
    return "centre", 1.0


def decide_travelled(
    window: np.ndarray,
    rules: dict[str, Any],
    neutral: np.ndarray | None,
    curves: TravelCurves,
    turn_ratio: float,
    nod_ratio: float,
    table: dict[str, Any] | None = None,
) -> Decision:
    """The decision of an (N, F) head-layout window (module docstring, steps 1-3); motion_class None = hold."""
    d = calibrate_decision(decide(window, rules, neutral), table)
    refused = travel_refusal(d, curves, turn_ratio, nod_ratio)
    if refused is None:
        return d
    if d.family == "rotation" and rules.get("vertical"):
        # the yaw swing is no turn, so it cannot stand against the nod either: no dominance guard
        unguarded = dict(rules, vertical=dict(rules["vertical"], dominance=0.0))
        v = calibrate_decision(decide(window, unguarded, neutral, {"rotation": _no_turn}), table)
        if v.family == "vertical" and travel_refusal(v, curves, turn_ratio, nod_ratio) is None:
            return v
    return Decision(None, d.family, 0.0, None, None, refused)
