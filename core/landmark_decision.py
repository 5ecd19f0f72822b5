"""The landmark stage's window decision: the angle rules, then the travel checks (beyond the thesis).

One home for what ``runtime.landmark_stage.LandmarkStage.decide`` does and what
``training.landmark_recogniser`` scores its rules by (docs/FACE_DETECTOR.md):

1. ``core.decision.decide`` on the window (rotation first, vertical only if there is no
   rotation, thesis 3.1), its confidence replaced by the bundle's table where it has one;
2. a head motion pivots about the neck, so the eyes travel with it: a turn whose eyes did not
   travel sideways (``core.landmark_pose.turn_travels``) or a nod whose eye line did not rise or
   sink (``nod_travels``) is refused; so is one whose eyes travelled far more than a pivot about
   the neck carries them (``TravelBounds`` maxima, ``core.landmark_pose.travel_ratio``): the body
   carried the head across the view (leaning, leaving), and the yaw or pitch read on the way is no
   intent (``head_translating``);
3. a turn refused for want of eye travel is no turn: the landmarks of a nod (or of a hand over the face) can swing the
   yaw, so the vertical rule then reads the window as if no turn had been seen. Its nod must pass
   its own check; a still answer, or a refused nod, holds with the turn's reason (the yaw moved
   and nothing explains it, so the window stays unsure). A translated head holds at once.

Every function is pure.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from wheelintent.core.decision import Decision, calibrate_decision, decide
from wheelintent.core.landmark_pose import nod_travels, travel_ratio, turn_travels

#: the decision's reason when a turn's eyes did not travel with it
UNTRAVELLED = "turn_without_travel"
#: the reason of a nod whose eye line did not rise or sink with it
UNLIFTED = "nod_without_lift"
#: the reason of a motion whose eyes travelled far more than the head's pivot carries them
TRANSLATED = "head_translating"


@dataclass(frozen=True)
class TravelBounds:
    """The eye travel per degree a turn and a nod must show (minima) and may show (maxima); 0 = no check."""

    turn_min: float = 0.0
    nod_min: float = 0.0
    turn_max: float = 0.0
    nod_max: float = 0.0


@dataclass(frozen=True)
class TravelCurves:
    """One window's curves the travel checks read: yaw, the rule's (lifted) pitch, the eye midpoint's x, the eye
    line's y and the eye distance (one unit for the last three)."""

    yaw: np.ndarray
    pitch: np.ndarray
    eye_x: np.ndarray
    eye_y: np.ndarray
    eye_d: np.ndarray


def travel_refusal(d: Decision, curves: TravelCurves, bounds: TravelBounds) -> str | None:
    """Why a decided motion is refused (its eyes did not travel with it, or travelled as a body carries the head
    across the view); None if it travelled as a head motion does, is still, or its family has no check."""
    if d.motion_class in (None, "centre"):
        return None
    c, b = curves, bounds
    if d.family == "rotation":
        lo, hi, angle, eye, short = b.turn_min, b.turn_max, c.yaw, c.eye_x, UNTRAVELLED
    elif d.family == "vertical":
        lo, hi, angle, eye, short = b.nod_min, b.nod_max, c.pitch, c.eye_y, UNLIFTED
    else:
        return None
    if lo > 0:
        travels = turn_travels if d.family == "rotation" else nod_travels
        if not travels(angle, eye, c.eye_d, lo):
            return short
    if hi > 0 and not travel_ratio(angle, eye, c.eye_d) <= hi:
        return TRANSLATED
    return None


def _no_turn(window: np.ndarray) -> tuple[str, float]:
    """The rotation family's answer once its turn is refused: none (full margin: the vertical rule decides)."""
    return "centre", 1.0


def decide_travelled(
    window: np.ndarray,
    rules: dict[str, Any],
    neutral: np.ndarray | None,
    curves: TravelCurves,
    bounds: TravelBounds,
    table: dict[str, Any] | None = None,
) -> Decision:
    """The decision of an (N, F) head-layout window (module docstring, steps 1-3); motion_class None = hold."""
    d = calibrate_decision(decide(window, rules, neutral), table)
    refused = travel_refusal(d, curves, bounds)
    if refused is None:
        return d
    if refused == UNTRAVELLED and rules.get("vertical"):
        # the yaw swing is no turn, so it cannot stand against the nod either: no dominance guard
        unguarded = dict(rules, vertical=dict(rules["vertical"], dominance=0.0))
        v = calibrate_decision(decide(window, unguarded, neutral, {"rotation": _no_turn}), table)
        if v.family == "vertical" and travel_refusal(v, curves, bounds) is None:
            return v
    return Decision(None, d.family, 0.0, None, None, refused)
