"""Learned intention-curve classifiers: exported graph == training-side probabilities; runtime uses them."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("onnx")
pytest.importorskip("sklearn")

from wheelintent.core.features import HEAD_FEATURE_NAMES, head_frame_features  # noqa: E402
from wheelintent.export.bundle_writer import HeadState, learned_probabilities, write_head_bundle  # noqa: E402
from wheelintent.export.graphs import learned_curve_graph  # noqa: E402
from wheelintent.export.handmade import handmade_head_state  # noqa: E402
from wheelintent.runtime.bundle import BundleError, load_bundle  # noqa: E402
from wheelintent.runtime.recogniser import OnnxRecogniser  # noqa: E402
from wheelintent.runtime.selftest import decode_crops  # noqa: E402
from wheelintent.runtime.trust import Trust  # noqa: E402
from wheelintent.training.curve_classifier import CurveClassifier  # noqa: E402

#: bundles this module writes itself are unsigned: load them under the development flag
DEV = Trust(allow_unsigned=True)


def _classifier(seed: int = 0) -> tuple[CurveClassifier, np.ndarray]:
    """A classifier trained on noisy copies of the hand-made state's own self-test windows (still, turns)."""
    rng = np.random.default_rng(seed)
    st = handmade_head_state(crop_size=24)
    feats = np.stack(
        [head_frame_features(c, st.features) for c in decode_crops(st.selftest["crops"])]
    )
    windows = {w["name"]: np.nan_to_num(feats[w["frames"]]) for w in st.selftest["windows"]}
    names = {
        "still": "centre",
        "turn_right": "centre_to_right",
        "turn_left": "centre_to_left",
        "nod_down": "centre",
        "nod_up": "centre",
    }  # a nod is no turn
    n = 90
    labels = np.array(list(names.values()) * (n // 5))
    base = np.stack([windows[k] for k in names] * (n // 5))
    curves = base + rng.normal(scale=0.01, size=base.shape) * np.abs(base).mean(axis=(0, 1))
    groups = np.array(["a", "b", "c"])[np.arange(n) % 3]
    # no yaw: the hand-made state has no pose net (its yaw is NaN, and a classifier reading it never decides)
    clf = CurveClassifier(
        "head_rotation", HEAD_FEATURE_NAMES, features=("cog", "intercept", "slope")
    )
    return clf.fit(curves, list(labels), list(groups)), curves


def test_learned_graph_matches_the_classifier() -> None:
    import onnxruntime as ort

    clf, curves = _classifier()
    state = clf.to_state()
    sess = ort.InferenceSession(
        learned_curve_graph(state, len(HEAD_FEATURE_NAMES)).SerializeToString()
    )
    ref = clf.predict_proba(curves[:20])
    for i in range(20):
        got = sess.run(None, {"window": curves[i].astype(np.float32)})[0]
        np.testing.assert_allclose(got, ref[i], atol=1e-5)
        np.testing.assert_allclose(learned_probabilities(state, curves[i]), ref[i], atol=1e-9)


def _learned_bundle(tmp_path: Path) -> tuple[Path, CurveClassifier, np.ndarray]:
    clf, curves = _classifier()
    st = handmade_head_state(crop_size=24)
    state = clf.to_state()
    rules = dict(st.rules)
    rules["rotation"] = {
        "kind": "learned",
        "graph": "learned_head_rotation",
        "classes": list(state["classes"]),
        "min_confidence": 0.5,
    }
    hs = HeadState(
        params=st.params,
        skin=None,
        features=st.features,
        rules=rules,
        learned={"head_rotation": state},
        selftest=st.selftest,
        frame_size=st.frame_size,
    )
    return write_head_bundle(hs, tmp_path / "b", provenance={"training_data": []}), clf, curves


def test_runtime_decides_rotation_with_the_learned_graph(tmp_path: Path) -> None:
    bundle, clf, curves = _learned_bundle(tmp_path)
    meta = json.loads((bundle / "bundle.json").read_text())
    assert any(g["role"] == "curve_classifier" for g in meta["graphs"])
    rec = OnnxRecogniser(load_bundle(bundle, trust=DEV))
    preds = clf.predict(list(curves[:30]))
    for i in range(30):
        d = rec.decide(curves[i].astype(np.float32))
        if preds[i] is None:
            assert d.motion_class is None
        elif preds[i] == "centre":
            assert d.motion_class in ("centre", None) or d.family == "vertical"
        else:
            assert d.motion_class == preds[i] and d.family == "rotation"
            assert d.direction == {"centre_to_right": "right", "centre_to_left": "left"}[preds[i]]
    assert sum(p not in (None, "centre") for p in preds) >= 5


def test_learned_rule_without_its_graph_is_refused(tmp_path: Path) -> None:
    bundle, _, _ = _learned_bundle(tmp_path)
    meta = json.loads((bundle / "bundle.json").read_text())
    meta["decision"]["rules"]["rotation"]["graph"] = "head_features"
    (bundle / "bundle.json").write_text(json.dumps(meta))
    with pytest.raises(BundleError, match="curve_classifier"):
        OnnxRecogniser(load_bundle(bundle, trust=DEV))
