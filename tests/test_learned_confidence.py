"""Issue 11 item 13: the learned curve classifier's min_confidence means the same in training and at run time."""

from __future__ import annotations

import numpy as np
import pytest

from wheelintent.core.intents import ROTATION_CLASSES, VERTICAL_CLASSES, learned_choice

pytest.importorskip("sklearn")

from wheelintent.runtime.recogniser import HeadStage  # noqa: E402
from wheelintent.training.curve_classifier import CurveClassifier  # noqa: E402


def _runtime_choice(p: np.ndarray, classes, min_conf: float):
    stage = HeadStage.__new__(HeadStage)  # only the learned-graph path: the graph returns p
    stage._learned = {"rotation": lambda w: p.astype(np.float32)}
    return stage._learned_class(
        "rotation", np.zeros((10, 9)), rule={"classes": list(classes), "min_confidence": min_conf}
    )


def _training_choice(p: np.ndarray, classes, min_conf: float):
    clf = CurveClassifier("head_rotation", ("cog", "intercept", "slope"), min_confidence=min_conf)
    clf.classes_ = tuple(classes)
    clf.predict_proba = lambda curves: p[None, :].astype(np.float64)  # type: ignore[method-assign]
    return clf.predict([np.zeros((10, 3))])[0]


def test_the_intent_group_is_what_must_be_sure() -> None:
    classes = ROTATION_CLASSES  # centre, c->r, c->l, r->c, l->c
    p = np.array([0.10, 0.40, 0.15, 0.05, 0.30])  # arg-max c->right 0.40; its intent "right" 0.70
    assert learned_choice(p, classes, 0.6) == ("centre_to_right", pytest.approx(0.70))
    assert learned_choice(p, classes, 0.75) == (None, 0.0)
    assert learned_choice([np.nan, 1, 0, 0, 0], classes, 0.0) == (None, 0.0)
    # before: the runtime held (0.40 < 0.6) where training decided centre_to_right
    assert (
        _runtime_choice(p, classes, 0.6)[0]
        == _training_choice(p, classes, 0.6)
        == "centre_to_right"
    )


def test_training_and_runtime_agree_on_random_probabilities() -> None:
    rng = np.random.default_rng(0)
    for classes in (ROTATION_CLASSES, VERTICAL_CLASSES, ROTATION_CLASSES[:3]):
        for _ in range(300):
            p = rng.dirichlet(np.full(len(classes), 0.7))
            m = float(rng.uniform(0.2, 0.9))
            rt = _runtime_choice(p, classes, m)[0]
            assert rt == _training_choice(p, classes, m) == learned_choice(p, classes, m)[0]
