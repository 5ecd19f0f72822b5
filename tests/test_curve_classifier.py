"""The learned intention-curve classifier: held-out accuracy, still curves, state, ONNX export."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from onnx_graphs import learned_graph_probabilities

from wheelintent.training.curve_classifier import (
    CurveClassifier,
    CurveClassifierError,
    LearnedCurveMethod,
    curve_descriptors,
    descriptor_weights,
    load_learned_methods,
)

NAMES = ("cog", "intercept", "slope", "d_centre", "d_up", "d_down", "face_dist")
ROT_LEVEL = {"centre": 0.5, "right": 0.44, "left": 0.56}
ROT = {
    "centre": ("centre", "centre"),
    "centre_to_right": ("centre", "right"),
    "centre_to_left": ("centre", "left"),
    "right_to_centre": ("right", "centre"),
    "left_to_centre": ("left", "centre"),
}


def rotation_curves(n_per_class: int, subjects: list[str], seed: int, noise: float = 0.006):
    """Fake (N, 10, 7) windows: COG moving between pose levels (intercept opposite), per-subject offset."""
    rng = np.random.default_rng(seed)
    curves, labels, groups = [], [], []
    for s in subjects:
        off = rng.normal(0, 0.008)
        for lbl, (a, b) in ROT.items():
            for _ in range(n_per_class):
                t = np.clip((np.arange(10) - rng.uniform(1, 3)) / rng.uniform(4, 7), 0, 1)
                cog = (
                    off
                    + ROT_LEVEL[a]
                    + (ROT_LEVEL[b] - ROT_LEVEL[a]) * t
                    + rng.normal(0, noise, 10)
                )
                c = np.zeros((10, 7))
                c[:, 0] = cog
                c[:, 1] = 2.0 - 3.0 * cog + rng.normal(0, noise, 10)
                c[:, 2] = rng.normal(0, 0.01, 10)
                c[:, 3:] = rng.normal(1.0, 0.05, (10, 4))
                curves.append(c)
                labels.append(lbl)
                groups.append(s)
    return np.stack(curves), labels, groups


def test_descriptor_is_linear_and_matches_the_tendencies() -> None:
    from wheelintent.core.curves import tendency_printed, tendency_robust

    rng = np.random.default_rng(0)
    c = rng.normal(size=(4, 10, 7))
    d = curve_descriptors(c, [0, 3]).reshape(4, 2, 6)
    v = c[2, :, 3]
    assert d[2, 1, 0] == pytest.approx(v[:3].mean()) and d[2, 1, 1] == pytest.approx(v[-3:].mean())
    assert d[2, 1, 4] == pytest.approx(tendency_printed(v)) and d[2, 1, 5] == pytest.approx(
        tendency_robust(v)
    )
    np.testing.assert_allclose(d[:, 0], c[:, :, 0] @ descriptor_weights())


def test_held_out_accuracy_and_still_curves() -> None:
    x, y, g = rotation_curves(12, [f"s{i}" for i in range(6)], seed=1)
    clf = CurveClassifier("head_rotation", NAMES).fit(x, y, g)
    xt, yt, _ = rotation_curves(10, ["t1", "t2"], seed=2)
    pred = clf.predict(list(xt))
    acc = np.mean([p == t for p, t in zip(pred, yt, strict=True)])
    assert acc > 0.85
    p = clf.predict_proba(xt)
    assert np.allclose(p.sum(axis=1), 1.0)
    # a perfectly still curve at the centre level is confidently "centre"
    still = np.zeros((1, 10, 7))
    still[0, :, 0] = 0.5
    still[0, :, 1] = 0.5
    still[0, :, 3:] = 1.0
    assert clf.predict(list(still)) == ["centre"]
    assert clf.predict([None, xt[0] * np.nan]) == [None, None]
    # an impossible confidence bar makes everything unsure
    clf.min_confidence = 1.01
    assert set(clf.predict(list(xt[:5]))) == {None}


def test_calibration_is_not_wildly_overconfident() -> None:
    x, y, g = rotation_curves(10, [f"s{i}" for i in range(6)], seed=3, noise=0.02)
    clf = CurveClassifier("head_rotation", NAMES).fit(x, y, g)
    xt, yt, _ = rotation_curves(20, ["t1", "t2", "t3"], seed=4, noise=0.02)
    p = clf.predict_proba(xt)
    conf = p.max(axis=1)
    correct = np.array([clf.classes_[i] == t for i, t in zip(p.argmax(axis=1), yt, strict=True)])
    # mean confidence within 0.15 of the accuracy (expected calibration in the large)
    assert abs(conf.mean() - correct.mean()) < 0.15
    assert clf.temperature_ > 0


def test_refuses_training_without_centre_or_features() -> None:
    x, y, g = rotation_curves(3, ["s1", "s2"], seed=5)
    keep = [i for i, lbl in enumerate(y) if lbl != "centre"]
    with pytest.raises(CurveClassifierError, match="centre"):
        CurveClassifier("head_rotation", NAMES).fit(
            x[keep], [y[i] for i in keep], [g[i] for i in keep]
        )
    assert CurveClassifier("head_rotation", (*NAMES, "yaw", "pitch")).features == (
        "cog",
        "intercept",
        "slope",
        "yaw",
    )
    assert CurveClassifier("head_vertical", NAMES).features == ("d_centre", "d_up", "d_down")
    # an optional feature that is not measured (NaN) is dropped at fit time
    x9 = np.concatenate([x, np.full((len(x), 10, 2), np.nan)], axis=2)
    clf = CurveClassifier("head_rotation", (*NAMES, "yaw", "pitch")).fit(x9, y, g)
    assert (
        clf.features == ("cog", "intercept", "slope") and clf.predict(list(x9[:2]))[0] is not None
    )
    with pytest.raises(CurveClassifierError, match="cog"):
        CurveClassifier("head_rotation", ("d_centre", "d_up", "d_down"))
    with pytest.raises(CurveClassifierError, match="not rotation classes"):
        CurveClassifier("head_rotation", NAMES).fit(x, ["centre_to_up"] * len(x), g)


def test_state_round_trip_and_onnx_export() -> None:
    x, y, g = rotation_curves(8, [f"s{i}" for i in range(4)], seed=6)
    clf = CurveClassifier("head_rotation", NAMES).fit(x, y, g)
    state = json.loads(json.dumps(clf.to_state()))
    back = CurveClassifier.from_state(state)
    np.testing.assert_allclose(back.predict_proba(x), clf.predict_proba(x), atol=1e-12)
    with pytest.raises(CurveClassifierError):
        CurveClassifier.from_state({**state, "format": "other"})

    # the exporter's one builder of the learned-curve graph computes the same probabilities
    np.testing.assert_allclose(
        learned_graph_probabilities(state, x), clf.predict_proba(x), atol=1e-4
    )


class CurveSource:
    """A stand-in for a head method: the 'frames' of a window are already feature vectors."""

    name = "src"
    task = "head_rotation"
    feature_names = NAMES

    def intent_curves(self, windows):  # noqa: ANN001, ANN201
        return [np.asarray(w, dtype=float) for w in windows]


def test_learned_method_save_and_load(tmp_path: Path) -> None:
    from wheelintent.training.evaluate import score
    from wheelintent.training.methods import WindowSample

    x, y, g = rotation_curves(8, [f"s{i}" for i in range(4)], seed=7)
    src = CurveSource()
    m = LearnedCurveMethod(src, "head_rotation").fit(
        [], [WindowSample(list(c), s, "rotation", lbl) for c, s, lbl in zip(x, g, y, strict=True)]
    )
    assert m.name == "learned_rotation" and m.curve_source is src and m.levels == ("intent",)
    m.save(tmp_path)
    anyway = m.always_deciding()
    assert anyway.name == "learned_rotation_any" and m.classifier_.min_confidence == 0.5
    xt0, _, _ = rotation_curves(3, ["t0"], seed=9, noise=0.03)
    assert None not in anyway.predict_intent(list(xt0))
    (loaded,) = load_learned_methods(tmp_path, [src])
    xt, yt, _ = rotation_curves(6, ["t1"], seed=8)
    assert loaded.predict_intent(list(xt)) == m.predict_intent(list(xt))
    r = score(
        loaded.name,
        "head_rotation",
        "intent",
        yt,
        loaded.predict_intent(list(xt)),
        ("centre", "centre_to_right", "centre_to_left", "right_to_centre", "left_to_centre"),
    )
    assert r["accuracy"] > 0.8
