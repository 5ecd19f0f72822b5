"""The learned curve classifier predicts with its own arrays: the same numbers as scikit-learn, no sklearn to load."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from onnx_graphs import learned_graph_probabilities
from test_curve_classifier import NAMES, rotation_curves

from wheelintent.training.curve_classifier import CurveClassifier, curve_descriptors

pytest.importorskip("sklearn")


def _sklearn_reference(
    clf: CurveClassifier, x: np.ndarray, y: list[str], g: list[str]
) -> np.ndarray:
    """predict_proba of scikit-learn's own pipeline, refitted as fit() does (best C, temperature folded in)."""
    from sklearn.linear_model import LogisticRegression
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    d = curve_descriptors(x, clf.feature_idx)
    ok = np.all(np.isfinite(d), axis=1)
    labels = np.asarray(y)[ok]
    target = np.array([clf.classes_.index(v) for v in labels])
    model = make_pipeline(StandardScaler(), LogisticRegression(C=clf.C_, max_iter=2000)).fit(
        d[ok], target
    )
    model[-1].coef_ = model[-1].coef_ / clf.temperature_
    model[-1].intercept_ = model[-1].intercept_ / clf.temperature_
    return model.predict_proba(d)


@pytest.mark.parametrize(
    "keep", [None, ("centre", "centre_to_right")], ids=["five_classes", "two_classes"]
)
def test_numpy_probabilities_equal_sklearn_and_survive_the_state(
    keep: tuple[str, ...] | None,
) -> None:
    x, y, g = rotation_curves(8, [f"s{i}" for i in range(4)], seed=6)
    if keep is not None:  # a binary model: scikit-learn keeps one coefficient row and a sigmoid
        sel = [i for i, lbl in enumerate(y) if lbl in keep]
        x, y, g = x[sel], [y[i] for i in sel], [g[i] for i in sel]
    clf = CurveClassifier("head_rotation", NAMES).fit(x, y, g)
    probs = clf.predict_proba(x)
    reference = _sklearn_reference(clf, x, y, g)
    if keep is None:  # the same arithmetic as scikit-learn's softmax: identical numbers
        np.testing.assert_array_equal(probs, reference)
    else:  # softmax([0, z]) against scikit-learn's sigmoid(z): equal to rounding
        np.testing.assert_allclose(probs, reference, rtol=0, atol=1e-12)
    back = CurveClassifier.from_state(json.loads(json.dumps(clf.to_state())))
    np.testing.assert_array_equal(back.predict_proba(x), probs)
    assert back.predict(list(x)) == clf.predict(list(x))
    np.testing.assert_allclose(learned_graph_probabilities(back.to_state(), x), probs, atol=1e-4)


def test_a_saved_classifier_predicts_without_scikit_learn(tmp_path) -> None:  # noqa: ANN001
    x, y, g = rotation_curves(6, [f"s{i}" for i in range(3)], seed=2)
    clf = CurveClassifier("head_rotation", NAMES).fit(x, y, g)
    (tmp_path / "state.json").write_text(json.dumps(clf.to_state()))
    np.save(tmp_path / "x.npy", x)
    np.save(tmp_path / "p.npy", clf.predict_proba(x))
    code = (
        "import json, sys\n"
        "for m in ('sklearn', 'skl2onnx'): sys.modules[m] = None\n"
        "import numpy as np\n"
        "from wheelintent.training.curve_classifier import CurveClassifier\n"
        f"d = {str(tmp_path)!r}\n"
        "clf = CurveClassifier.from_state(json.load(open(d + '/state.json')))\n"
        "np.testing.assert_array_equal(clf.predict_proba(np.load(d + '/x.npy')), np.load(d + '/p.npy'))\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
