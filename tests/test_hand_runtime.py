"""The hand runtime's pure parts: skin calibration from the box, bounded adaptation, the vertical-first guard.

Fast: no rendering, no bundle. The stage, the bundle and the loop on rendered hands: tests/test_hand_bundle.py.
"""

from __future__ import annotations

import numpy as np
import pytest

from wheelintent.core.decision import classify_angle_intent
from wheelintent.core.hand_decision import change_ratios, hand_window_decision
from wheelintent.core.skin import default_skin_model, skin_mask
from wheelintent.core.skin_calibration import (
    CalibrationParams,
    adapt,
    box_histograms,
    box_pixels,
    calibrate,
    calibration_problem,
    histogram,
    skin_model,
    skin_share,
    skin_table,
)

SKIN = (105, 140, 200)  # BGR of the user's hand
ARMREST = (60, 110, 190)  # BGR of a skin-coloured (wood) armrest: Chai & Ngan calls it skin too
WALL = (120, 125, 120)


def _scene(hand_in_box: bool = True, rng_seed: int = 0) -> np.ndarray:
    """A 240x320 frame: wall, a skin-coloured armrest along the bottom, the hand across the calibration box."""
    rng = np.random.default_rng(rng_seed)
    img = np.empty((240, 320, 3), np.uint8)
    img[:] = WALL
    img[170:, :200] = ARMREST
    if hand_in_box:
        img[95:150, 20:250] = (
            SKIN  # forearm + hand, the box (0.38..0.6 x 0.4..0.58 of the frame) inside it
        )
    noise = rng.normal(0, 3, img.shape)
    return np.clip(img + noise, 0, 255).astype(np.uint8)


def _colour_is_skin(model, bgr) -> bool:
    return bool(skin_mask(np.full((4, 4, 3), bgr, np.uint8), model).all())


def _calibrated(frames, params):
    fg = bg = None
    for f in frames:
        a, b = box_histograms(f, params)
        fg, bg = (a, b) if fg is None else (fg + a, bg + b)
    return calibrate(fg, bg, params)


def test_calibration_learns_the_hand_from_the_box_and_leaves_the_skin_coloured_armrest_out() -> (
    None
):
    params = CalibrationParams()
    frames = [_scene(rng_seed=i) for i in range(5)]
    assert _colour_is_skin(default_skin_model(), ARMREST), (
        "the scene must be hard: the fixed rule takes the armrest"
    )
    hists = _calibrated(frames, params)
    model = skin_model(hists, params)
    assert _colour_is_skin(model, SKIN)
    assert not _colour_is_skin(model, ARMREST)
    assert not _colour_is_skin(model, WALL)
    inside, outside = skin_share(frames[-1], model, params)
    assert inside > 0.9 and outside < 0.2
    assert calibration_problem((inside, outside), params) is None


def test_calibration_without_a_hand_in_the_box_is_refused() -> None:
    params = CalibrationParams()
    frames = [_scene(hand_in_box=False, rng_seed=i) for i in range(3)]
    hists = _calibrated(frames, params)
    problem = calibration_problem(skin_share(frames[-1], skin_model(hists, params), params), params)
    assert problem is not None and "no hand" in problem


def test_adaptation_is_bounded_it_cannot_take_in_the_armrest() -> None:
    params = CalibrationParams()
    hists = _calibrated([_scene(rng_seed=i) for i in range(5)], params)
    armrest_px = np.full((40, 40, 3), ARMREST, np.uint8)
    for _ in range(500):  # a tracker fed armrest pixels as "hand" for 500 updates, the worst case
        hists = adapt(hists, histogram(armrest_px, params), params)
    assert hists.weight == pytest.approx(params.max_adapt)
    model = skin_model(hists, params)
    assert not _colour_is_skin(model, ARMREST)
    assert _colour_is_skin(model, SKIN)
    # without the bound (the adapted histogram taking all the weight) the armrest would become skin
    unbounded = CalibrationParams(max_adapt=1.0, adapt_rate=0.05)
    h2 = _calibrated([_scene(rng_seed=i) for i in range(5)], unbounded)
    for _ in range(500):
        h2 = adapt(h2, histogram(armrest_px, unbounded), unbounded)
    assert skin_table(h2, unbounded)[tuple(_crcb_bin(ARMREST, unbounded))]


def _crcb_bin(bgr, params):
    import cv2

    ycc = cv2.cvtColor(np.array([[bgr]], np.uint8), cv2.COLOR_BGR2YCrCb)[0, 0]
    return int(ycc[1]) * params.bins >> 8, int(ycc[2]) * params.bins >> 8


def test_calibration_params_refuse_bad_values() -> None:
    with pytest.raises(ValueError, match="box"):
        CalibrationParams(box=(0.6, 0.4, 0.3, 0.5))
    with pytest.raises(ValueError, match="bins"):
        CalibrationParams(bins=4)
    assert CalibrationParams.from_dict(CalibrationParams().to_dict()) == CalibrationParams()
    assert box_pixels((100, 200, 3), (0.25, 0.5, 0.75, 1.0)) == (50, 50, 150, 100)


ROT = {
    "kind": "angle",
    "family": "rotation",
    "feature": "hand_height",
    "sign": 1.0,
    "centre_level": 0.45,
    "tau": 0.02,
    "tau_floor": 0.0,
    "pose_threshold": 0.05,
    "n_end": 3,
}
VER = {
    "kind": "ellipse",
    "centre_level": -0.1,
    "lambda1": 0.09,
    "lambda2": 0.04,
    "tendency": "robust",
}


def _step(a: float, b: float, n: int = 10) -> np.ndarray:
    return np.r_[np.full(n // 2, a), np.full(n - n // 2, b)]


def test_a_turn_that_also_moves_phi_a_little_is_a_turn_with_the_guard_and_a_tilt_without() -> None:
    phi = _step(-0.1, -0.05)  # the ellipse angle moves a little as the hand turns
    height = _step(0.45, 0.55)  # the hand height moves a lot: a turn to the right
    guarded = hand_window_decision(phi, height, ROT, {**VER, "dominance": 1.0})
    assert guarded.family == "rotation" and guarded.motion_class == "centre_to_right"
    assert guarded.direction == "right"
    unguarded = hand_window_decision(phi, height, ROT, VER)
    assert unguarded.family == "vertical"  # the thesis's order alone reads it as a tilt
    rv, rh = change_ratios(phi, height, VER, ROT)
    assert rv > 1 and rh > 3 * rv


def test_a_tilt_stays_a_tilt_a_still_hand_is_centre_and_the_neutral_moves_the_centre() -> None:
    tilt = hand_window_decision(_step(-0.1, 0.1), _step(0.45, 0.46), ROT, {**VER, "dominance": 1.0})
    assert tilt.motion_class == "centre_to_up" and tilt.speed == "slower"
    still = hand_window_decision(
        np.full(10, -0.1), np.full(10, 0.45), ROT, {**VER, "dominance": 1.0}
    )
    assert still.motion_class == "centre" and still.direction == "straight"
    # a hand whose own rest height is 0.55 (the user's neutral) that comes down to 0.45: back from the right?
    back = hand_window_decision(np.full(10, -0.1), _step(0.55, 0.45), ROT, VER, None, 0.55)
    away = hand_window_decision(np.full(10, -0.1), _step(0.55, 0.45), ROT, VER, None, None)
    assert back.motion_class == "centre_to_left" and away.motion_class == "right_to_centre"
    assert classify_angle_intent(_step(0.45, 0.55), ROT)[0] == "centre_to_right"


def test_undecidable_hand_windows_hold() -> None:
    nan = np.full(10, np.nan)
    assert hand_window_decision(nan, np.full(10, 0.45), ROT, VER).motion_class is None
    assert hand_window_decision(np.full(10, -0.1), nan, ROT, VER).motion_class is None


def test_the_hand_stage_schema_requires_every_field_and_refuses_foreign_rule_kinds() -> None:
    from wheelintent.core.hand import HandParams
    from wheelintent.runtime.jsoncheck import check
    from wheelintent.runtime.schema import BUNDLE_SCHEMA, CALIBRATION_PARAMS, HAND_PARAMS

    for schema, cls in ((HAND_PARAMS, HandParams), (CALIBRATION_PARAMS, CalibrationParams)):
        assert set(schema["required"]) == set(schema["properties"]) == set(cls.__dataclass_fields__)
    assert check(HandParams().to_dict(), HAND_PARAMS) == []
    assert check(CalibrationParams().to_dict(), CALIBRATION_PARAMS) == []
    rules = BUNDLE_SCHEMA["properties"]["decision"]["properties"]["rules"]
    ok = {"rotation": ROT, "vertical": {**VER, "dominance": 0.9}}
    assert check(ok, rules) == []
    assert check({"rotation": {**ROT, "sign": 2}, "vertical": VER}, rules)  # sign is +-1
    assert check(
        {"rotation": {k: v for k, v in ROT.items() if k != "sign"}}, rules
    )  # sign required
    assert check(
        {"rotation": ROT, "vertical": {**VER, "lambda2": 0}}, rules
    )  # a zero dead band fires on jitter
    assert check(
        {"rotation": {**ROT, "feature": "yaw", "sign": 1}}, rules
    )  # the head's angle rule has no sign


def test_a_hand_at_the_left_border_or_jumping_in_size_cannot_be_read() -> None:
    """Issue 10: the stage's view check (runtime/hand_stage.py view_problem) on boxes and sizes."""
    from wheelintent.runtime.hand_stage import HAND_UNSTABLE, size_step, view_problem

    still, hp, tilt = (218.0, 104.0, 3800.0), 216.0, np.radians(12.0)

    def problem(box, size, prev, theta=0.0):  # noqa: ANN001, ANN202
        return view_problem(box, 384, 0.005, hp, theta, size, prev, 0.25)

    assert problem((80, 90, 218, 104), still, still) is None
    # the hand slides out to the left: its cut region shrinks against the border
    assert problem((0, 90, 150, 104), (150.0, 104.0, 2600.0), None) == "at_edge"
    # a whole hand (Hp cos theta wide) whose wrist is at the border is read
    assert problem((0, 108, 212, 100), (212.0, 100.0, 3700.0), None, theta=tilt) is None
    # a turn changes the hand's height smoothly: under 0.17 per frame on every training window
    assert problem((80, 90, 218, 112), (218.0, 112.0, 3900.0), still) is None
    # the region takes in a skin-coloured armrest under the hand: its height jumps 104 -> 180 px
    jumped = (218.0, 180.0, 6000.0)
    assert size_step(still, jumped) == pytest.approx(76 / 104)
    assert problem((80, 90, 218, 180), jumped, still) == HAND_UNSTABLE
    assert problem((80, 90, 218, 104), still, jumped) == HAND_UNSTABLE  # and back
    assert problem((80, 90, 218, 180), jumped, None) is None  # nothing to compare with


def test_the_confidence_table_turns_each_margin_into_the_training_share_right() -> None:
    """Issue 10 part 2: the window confidence as the logistic share right per kind (core.hand_decision)."""
    from wheelintent.core.decision import Decision, calibrate_decision, calibrated_confidence
    from wheelintent.export.confidence_table import fit_logistic, fit_table

    rng = np.random.default_rng(0)
    x = rng.uniform(0, 1, 4000)
    y = rng.uniform(0, 1, 4000) < 1 / (1 + np.exp(-(-1.0 + 6.0 * x)))
    a, b = fit_logistic(x, y)
    assert a == pytest.approx(-1.0, abs=0.3) and b == pytest.approx(6.0, abs=0.8)
    # a larger margin is never less sure: a falling fit becomes the share right of all
    a, b = fit_logistic([0.1, 0.2, 0.8, 0.9], [True, True, False, True])
    assert b == 0.0 and calibrated_confidence(0.5, (a, b)) == pytest.approx(0.75, abs=0.01)
    table = {"still": [-1.4, 7.7], "rotation": [-2.0, 6.0], "vertical": [-0.9, 4.4]}
    still = Decision("centre", None, 0.45, "straight", "keep", "still")
    got = calibrate_decision(still, table)
    assert got.motion_class == "centre" and got.confidence == pytest.approx(
        1 / (1 + np.exp(1.4 - 7.7 * 0.45))
    )
    assert (
        got.confidence > 0.85
    )  # half-way in its still band: the training still windows there were right
    tilt = Decision("centre_to_up", "vertical", 0.05, "straight", "slower", "vertical")
    assert calibrate_decision(tilt, table).confidence < 0.5  # a tilt just over lambda2: a coin toss
    assert (
        calibrate_decision(Decision(None, None, 0.0, None, None, "x"), table).motion_class is None
    )
    assert calibrate_decision(still, None) == still
    commands = {
        "centre_to_right": {"direction": "right", "speed": "keep"},
        "left_to_centre": {"direction": "right", "speed": "keep"},
        "centre_to_up": {"direction": "straight", "speed": "slower"},
    }
    rows = (
        [{"decided": "centre", "label": "centre", "window": "ok", "confidence": 0.8}] * 5
        + [{"decided": "centre", "label": "centre_to_up", "window": "ok", "confidence": 0.1}] * 5
        + [
            {
                "decided": "left_to_centre",
                "label": "centre_to_right",
                "window": "ok",
                "confidence": 1.0,
            }
        ]
        * 4
        + [{"decided": "centre_to_right", "label": "centre", "window": "ok", "confidence": 0.1}] * 3
        + [{"decided": None, "label": "centre", "window": "ok", "confidence": 0.0}]
    )
    t = fit_table(rows, commands, "test")
    assert set(t) == {"still", "rotation", "fitted_on"}  # no vertical decision: no vertical entry
    # too few wrong rotations to learn where the margin stops being sure: rotation keeps its margin
    sure = [r for r in rows if r["decided"] != "centre_to_right"] + [
        {
            "decided": "centre_to_right",
            "label": "centre_to_right",
            "window": "ok",
            "confidence": 0.2,
        }
    ]
    flat = fit_table(sure, commands, "test")
    assert "rotation" not in flat and flat["fitted_on"] == "test; rotation kept the margin"
    assert (
        calibrated_confidence(0.8, t["still"]) > 0.9 > 0.1 > calibrated_confidence(0.1, t["still"])
    )
    # the same intent (right) counts as right: left->centre commands what centre->right does
    assert (
        calibrated_confidence(1.0, t["rotation"]) > 0.7 > calibrated_confidence(0.1, t["rotation"])
    )
