"""Intention curves, tendencies, class rules, decision order and intents (core/curves.py, decision.py, intents.py)."""

from __future__ import annotations

import numpy as np
import pytest

from wheelintent.core.curves import (
    end_levels,
    intention_curve,
    tendency,
    tendency_printed,
    tendency_robust,
)
from wheelintent.core.decision import (
    classify_rotation_intent,
    classify_rotation_pose,
    classify_vertical_intent,
    classify_vertical_pose,
    decide,
    vertical_scores,
)
from wheelintent.core.features import FEATURE_INDEX, HEAD_FEATURE_NAMES
from wheelintent.core.intents import command_for

# a COG rule: centre 0.50, the subject's right pose at 0.45 (COG falls when turning right)
CENTRE, RIGHT, LEFT = 0.50, 0.45, 0.55
DEADBAND = {
    "feature": "cog",
    "kind": "deadband",
    "tendency": "robust",
    "deadband": 0.01,
    "right_sign": 1.0,
    "centre_level": CENTRE,
}
MEAN = {
    "feature": "cog",
    "kind": "mean",
    "tendency": "printed",
    "groups": ["straight", "right", "left"],
    "mu": [0.0, 0.05, -0.05],
    "sigma": [0.003, 0.01, 0.01],
    "centre_level": CENTRE,
}
GAUSS = {**MEAN, "kind": "gauss"}
VERT = {"kind": "towards", "tendency": "robust", "lambda": 0.02}


def ramp(a: float, b: float, n: int = 10) -> np.ndarray:
    s = np.clip((np.arange(n) - 2) / 5.0, 0, 1)
    return a + (b - a) * (3 * s**2 - 2 * s**3)


def test_printed_tendency_telescopes_and_robust_has_the_same_sign() -> None:
    v = np.random.default_rng(0).random(10)
    assert tendency_printed(v) == pytest.approx(v[0] - v[-1])
    assert tendency_robust(np.linspace(1, 0, 10)) == pytest.approx(1.0)
    assert tendency(ramp(0, 1), "robust") < 0 and tendency(ramp(0, 1), "printed") < 0
    # an outlier at the last frame flips the printed tendency but not the robust one
    spike = np.zeros(10)
    spike[-1] = 1.0
    ramp_down = ramp(0.5, 0.3) + spike * 0.5
    assert tendency_printed(ramp_down) < 0 < tendency_robust(ramp_down)
    assert end_levels(np.arange(10.0)) == (1.0, 8.0)
    with pytest.raises(ValueError):
        tendency(v, "magic")


@pytest.mark.parametrize("rule", [DEADBAND, MEAN, GAUSS])
def test_rotation_rules_five_classes(rule: dict) -> None:
    assert classify_rotation_intent(np.full(10, CENTRE), rule)[0] == "centre"
    assert classify_rotation_intent(ramp(CENTRE, RIGHT), rule)[0] == "centre_to_right"
    assert classify_rotation_intent(ramp(CENTRE, LEFT), rule)[0] == "centre_to_left"
    assert classify_rotation_intent(ramp(RIGHT, CENTRE), rule)[0] == "right_to_centre"
    assert classify_rotation_intent(ramp(LEFT, CENTRE), rule)[0] == "left_to_centre"
    nan = np.full(10, CENTRE)
    nan[4] = np.nan
    assert classify_rotation_intent(nan, rule) == (None, 0.0)


def test_still_head_with_sway_fires_nothing_under_the_dead_band() -> None:
    rng = np.random.default_rng(1)
    for _ in range(200):
        sway = (
            CENTRE
            + 0.002 * np.sin(np.linspace(0, 2, 10) + rng.uniform(0, 6))
            + rng.normal(0, 0.001, 10)
        )
        assert classify_rotation_intent(sway, DEADBAND)[0] == "centre"


def test_neutral_level_decides_away_or_back() -> None:
    # a user whose neutral COG is 0.47: a fall from 0.47 to 0.42 is centre->right for them
    curve = ramp(0.47, 0.42)
    assert classify_rotation_intent(curve, DEADBAND, centre_level=0.47)[0] == "centre_to_right"


def test_rotation_pose_rules() -> None:
    rule = {
        "kind": "mean",
        "classes": ["centre", "left", "right"],
        "mu": [0.5, 0.55, 0.45],
        "sigma": [0.01, 0.01, 0.01],
    }
    assert classify_rotation_pose(0.548, rule)[0] == "left"
    assert classify_rotation_pose(0.44, {**rule, "kind": "gauss"})[0] == "right"
    assert classify_rotation_pose(float("nan"), rule)[0] is None


def _dcurves(start: str, end: str) -> np.ndarray:
    """Distance curves d_centre, d_up, d_down for a motion from pose start to pose end."""
    level = {
        "centre": {"centre": 0.1, "up": 0.4, "down": 0.4},
        "up": {"centre": 0.4, "up": 0.1, "down": 0.6},
        "down": {"centre": 0.4, "up": 0.6, "down": 0.1},
    }
    return np.stack(
        [ramp(level[start][p], level[end][p]) for p in ("centre", "up", "down")], axis=1
    )


@pytest.mark.parametrize(
    "start,end,label",
    [
        ("centre", "centre", "centre"),
        ("centre", "up", "centre_to_up"),
        ("centre", "down", "centre_to_down"),
        ("up", "centre", "up_to_centre"),
        ("down", "centre", "down_to_centre"),
    ],
)
def test_rebuilt_vertical_rule(start: str, end: str, label: str) -> None:
    assert classify_vertical_intent(_dcurves(start, end), VERT)[0] == label


def test_vertical_scores_and_pose() -> None:
    s = vertical_scores(np.array([-0.3, 0.3, -0.1]))  # away from centre, towards up
    assert np.argmax(s) == 0 and s[0] == pytest.approx(0.3)
    assert classify_vertical_pose(np.array([0.5, 0.2, 0.6]), {"lambda": 0.8})[0] == "up"
    assert classify_vertical_pose(np.array([0.9, 0.95, 0.99]), {"lambda": 0.8})[0] is None


def _window(cog: np.ndarray, d: np.ndarray) -> np.ndarray:
    w = np.zeros((10, len(HEAD_FEATURE_NAMES)))
    w[:, FEATURE_INDEX["cog"]] = cog
    w[:, 3:6] = d
    return w


def test_decision_order_rotation_first() -> None:
    rules = {"rotation": DEADBAND, "vertical": VERT}
    # a turn and (spuriously) a nod at once: the turn wins, vertical is not consulted
    d = decide(_window(ramp(CENTRE, RIGHT), _dcurves("centre", "down")), rules)
    assert (d.motion_class, d.family, d.direction, d.speed) == (
        "centre_to_right",
        "rotation",
        "right",
        "keep",
    )
    d = decide(_window(np.full(10, CENTRE), _dcurves("centre", "down")), rules)
    assert (d.motion_class, d.family, d.direction, d.speed) == (
        "centre_to_down",
        "vertical",
        "straight",
        "faster",
    )
    d = decide(_window(np.full(10, CENTRE), _dcurves("centre", "centre")), rules)
    assert (d.motion_class, d.direction, d.speed) == ("centre", "straight", "keep")
    assert 0.0 <= d.confidence <= 1.0
    lost = _window(np.full(10, CENTRE), _dcurves("centre", "centre"))
    lost[3, :] = np.nan
    d = decide(lost, rules)
    assert d.motion_class is None and d.direction is None and d.speed is None
    with pytest.raises(ValueError):
        decide(np.zeros((10, 2)), rules)


def test_intents_back_motion_is_the_opposite() -> None:
    assert command_for("rotation", "right_to_centre") == ("left", "keep")
    assert command_for("rotation", "left_to_centre") == ("right", "keep")
    assert command_for("vertical", "up_to_centre") == ("straight", "faster")
    assert command_for("vertical", "down_to_centre") == ("straight", "slower")
    assert command_for("vertical", "centre_to_up") == ("straight", "slower")
    assert command_for(None, None) == (None, None)
    with pytest.raises(ValueError):
        command_for("rotation", "centre_to_up")
    assert intention_curve(np.zeros((10, len(HEAD_FEATURE_NAMES))), "cog").shape == (10,)
