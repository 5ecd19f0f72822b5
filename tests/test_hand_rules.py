"""Hand window rules (4-28..4-31, rebuilt 3-50 / 4-35 / 4-39), the 4.1 decision order, the three classifiers."""

from __future__ import annotations

import numpy as np
import pytest

from wheelintent.core.hand_decision import (
    best_score_pose,
    decide_hand,
    ellipse_intent,
    ellipse_pose,
    majority_vote,
    score_curve_intent,
    two_curve_rotation,
)
from wheelintent.training.hand_recogniser import (
    classify_frames,
    fit_kmeans,
    fit_mlp,
    fit_svm,
    standardise,
)

ROT_CLASSES = ["centre", "centre_to_right", "centre_to_left", "right_to_centre", "left_to_centre"]


def _rule(kind: str = "mean", lam: float = 0.6) -> dict:
    # class means of delta: centre 0, away -2, back +2 (the printed rule's signs)
    return {
        "kind": kind,
        "tendency": "printed",
        "lambda": lam,
        "sign": 1.0,
        "scale": 1.0,
        "classes": ROT_CLASSES,
        "mu": [0.0, -2.0, -2.0, 2.0, 2.0],
        "sigma": [0.3, 0.5, 0.5, 0.5, 0.5],
    }


def test_majority_vote() -> None:
    poses = ("centre", "right", "left")
    assert majority_vote(["right"] * 6 + ["centre"] * 4, poses) == "right"
    assert majority_vote(["left", "left", None, "centre"], poses) == "left"
    assert majority_vote([None, None], poses) is None
    assert majority_vote(["left", "right"], poses) is None  # a tie decides nothing


@pytest.mark.parametrize("kind", ["mean", "gauss"])
def test_two_curve_rule_rows(kind: str) -> None:
    rule = _rule(kind)
    rising = np.linspace(0.0, 2.0, 10)  # delta = V(1) - V(10) = -2: away from the centre
    falling = rising[::-1]  # delta = +2: back to the centre
    flat = np.full(10, 1.0)
    assert two_curve_rotation(flat, ["centre"] * 10, rule)[0] == "centre"
    assert two_curve_rotation(rising, ["right"] * 7 + ["centre"] * 3, rule)[0] == "centre_to_right"
    assert two_curve_rotation(rising, ["left"] * 7 + ["centre"] * 3, rule)[0] == "centre_to_left"
    assert two_curve_rotation(falling, ["right"] * 6 + ["centre"] * 4, rule)[0] == "right_to_centre"
    assert two_curve_rotation(falling, ["left"] * 6 + ["centre"] * 4, rule)[0] == "left_to_centre"
    # no row holds: majority centre but a large tendency -> undecided (hold), never a guess
    assert two_curve_rotation(rising, ["centre"] * 10, rule)[0] is None
    # the row holds but the nearest class mean of delta is another class -> undecided
    small = np.linspace(0.0, 0.1, 10)  # delta = -0.1: nearest mean is centre's
    assert two_curve_rotation(small, ["right"] * 10, rule)[0] is None
    assert two_curve_rotation(np.array([np.nan] * 10), ["centre"] * 10, rule)[0] is None


def test_two_curve_rule_sign_and_scale() -> None:
    rule = {**_rule(), "sign": -1.0, "scale": 2.0}
    falling = np.linspace(4.0, 0.0, 10)  # raw delta 4, scaled 2, signed -2: away
    assert two_curve_rotation(falling, ["right"] * 10, rule)[0] == "centre_to_right"


def test_score_curve_rule_rotation_and_vertical() -> None:
    rule = {"kind": "towards", "tendency": "printed", "lambda": 0.2}
    n = 10
    up = np.linspace(0, 1, n)
    s = np.stack([1 - up, up, np.zeros(n)], axis=1)  # centre score falls, side A rises
    assert score_curve_intent(s, "vertical", rule)[0] == "centre_to_up"
    assert score_curve_intent(s, "rotation", rule)[0] == "centre_to_right"
    back = s[::-1]
    assert score_curve_intent(back, "rotation", rule)[0] == "right_to_centre"
    b = np.stack([up, np.zeros(n), 1 - up], axis=1)  # side B falls, centre rises
    assert score_curve_intent(b, "vertical", rule)[0] == "down_to_centre"
    assert score_curve_intent(np.ones((n, 3)), "vertical", rule)[0] == "centre"
    assert score_curve_intent(np.ones((n, 2)), "vertical", rule)[0] is None


def test_best_score_pose() -> None:
    assert best_score_pose(np.array([0.2, 0.9, 0.1]), "rotation") == "right"
    assert best_score_pose(np.array([0.2, 0.3, 0.6]), "vertical") == "down"
    assert best_score_pose(np.array([0.2, 0.3, 0.4]), "vertical", threshold=0.5) is None


def test_ellipse_rules() -> None:
    rule = {"centre_level": 0.1, "lambda1": 0.05, "lambda2": 0.3, "tendency": "printed"}
    assert ellipse_pose(0.12, rule) == "centre"
    assert ellipse_pose(0.3, rule) == "up"
    assert ellipse_pose(-0.1, rule) == "down"
    assert ellipse_pose(0.3, rule, neutral=0.3) == "centre"
    rise = np.linspace(0.1, 0.5, 10)  # from the centre up
    assert ellipse_intent(rise, rule)[0] == "centre_to_up"
    assert ellipse_intent(rise[::-1], rule)[0] == "up_to_centre"
    fall = np.linspace(0.1, -0.3, 10)
    assert ellipse_intent(fall, rule)[0] == "centre_to_down"
    assert ellipse_intent(fall[::-1], rule)[0] == "down_to_centre"
    assert ellipse_intent(np.full(10, 0.1) + 0.01 * np.sin(np.arange(10)), rule)[0] == "centre"
    assert ellipse_intent(np.array([0.1] * 9 + [np.nan]), rule)[0] is None
    robust = {**rule, "tendency": "robust"}
    spike = np.full(10, 0.1)
    spike[0] = 0.6  # one bad first frame: the printed rule sees a fall, the robust one hardly
    assert ellipse_intent(spike, rule)[0] != "centre"
    assert ellipse_intent(spike, robust)[0] == "centre"


def test_decision_order_is_vertical_first() -> None:
    calls = []

    def rot():
        calls.append("rotation")
        return "centre_to_left", 0.9

    d = decide_hand(lambda: ("centre_to_down", 0.8), rot)
    assert d.motion_class == "centre_to_down" and d.speed == "faster" and calls == []
    d = decide_hand(lambda: ("centre", 0.8), rot)
    assert d.motion_class == "centre_to_left" and d.direction == "left" and calls == ["rotation"]
    d = decide_hand(lambda: (None, 0.0), rot)
    assert d.motion_class is None and d.direction is None and d.reason == "vertical_undecided"
    d = decide_hand(lambda: ("centre", 0.9), lambda: (None, 0.0))
    assert d.motion_class is None and d.reason == "rotation_undecided"
    d = decide_hand(lambda: ("centre", 0.9), lambda: ("centre", 0.7))
    assert (d.direction, d.speed) == ("straight", "keep")


def _blobs(seed: int = 0, n: int = 60) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    centres = np.array([[0.0, 0.0], [3.0, 3.0], [-3.0, 3.0]])
    x = np.concatenate([c + 0.4 * rng.standard_normal((n, 2)) for c in centres])
    return x, np.repeat(np.arange(3), n)


def _state(x: np.ndarray, y: np.ndarray) -> dict:
    scaler = {"mean": x.mean(axis=0).tolist(), "std": x.std(axis=0).tolist()}
    z = standardise(x, scaler)
    return {
        "scaler": scaler,
        "mlp": fit_mlp(z, y, 10, 600, 0),
        "svm": fit_svm(z, y, 1.0),
        "kmeans": fit_kmeans(z, y, 0),
    }


def test_three_classifiers_fit_and_predict_held_out_blobs() -> None:
    x, y = _blobs(0)
    state = _state(x, y)
    xt, yt = _blobs(1)
    poses = ("centre", "right", "left")
    for kind in ("mlp", "svm", "kmeans"):
        pred = classify_frames(xt, kind, state)
        acc = np.mean([p == poses[t] for p, t in zip(pred, yt, strict=True)])
        assert acc > 0.95, (kind, acc)
    assert classify_frames(np.array([[np.nan, 0.0]]), "svm", state) == [None]
    with pytest.raises(ValueError):
        classify_frames(xt, "tree", state)


def test_svm_folded_to_linear_pairs_equals_scikit_learn() -> None:
    from sklearn.svm import SVC

    rng = np.random.default_rng(3)
    x = rng.standard_normal((150, 2))
    y = (x[:, 0] + 0.5 * rng.standard_normal(150) > 0).astype(int) + (x[:, 1] > 0.8).astype(int)
    state = {"scaler": {"mean": [0.0, 0.0], "std": [1.0, 1.0]}, "svm": fit_svm(x, y, 1.0)}
    ref = SVC(
        kernel="poly", degree=1, gamma=1.0, coef0=1.0, C=1.0, decision_function_shape="ovo"
    ).fit(x, y)
    xt = rng.standard_normal((300, 2))
    poses = ("centre", "right", "left")
    ours = classify_frames(xt, "svm", state)
    theirs = [poses[int(v)] for v in ref.predict(xt)]
    assert np.mean([a == b for a, b in zip(ours, theirs, strict=True)]) > 0.99


def test_kmeans_maps_clusters_to_the_training_classes() -> None:
    x, y = _blobs(0)
    z = standardise(x, {"mean": x.mean(axis=0).tolist(), "std": x.std(axis=0).tolist()})
    km = fit_kmeans(z, y, 0)
    assert sorted(km["labels"]) == ["centre", "left", "right"]
