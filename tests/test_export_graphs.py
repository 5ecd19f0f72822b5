"""The ONNX graphs compute what the numpy reference (wheelintent.core) computes."""

from __future__ import annotations

import numpy as np
import pytest

onnx = pytest.importorskip("onnx")
ort = pytest.importorskip("onnxruntime")

from onnx_graphs import sklearn_graph, template_match_graph  # noqa: E402

from wheelintent.core.eigenspace import reconstruction_distance  # noqa: E402
from wheelintent.core.features import HeadFeatureModel, head_frame_features, symmetry_curve  # noqa: E402
from wheelintent.core.ncc import best_match  # noqa: E402
from wheelintent.export import graphs  # noqa: E402
from wheelintent.export.bundle_writer import FEATURE_TOLERANCE  # noqa: E402
from wheelintent.export.handmade import handmade_head_state  # noqa: E402
from wheelintent.runtime.onnxinfo import opset_imports  # noqa: E402
from wheelintent.runtime.schema import ONNX_OPSET  # noqa: E402


def _run(model, **inputs):
    sess = ort.InferenceSession(model.SerializeToString(), providers=["CPUExecutionProvider"])
    return sess.run(None, inputs)


def _crops(n: int, size: int, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        c = rng.normal(size=(size, size)).astype(np.float32)
        c[:, : size // 3] += 1.5  # asymmetric, like a turned face
        out.append(((c - c.mean()) / c.std()).astype(np.float32))
    return out


def test_symmetry_matrix_gives_eq_3_17_exactly() -> None:
    crop = _crops(1, 20)[0]
    k = 3
    m = graphs.symmetry_matrix(20, k)
    diffs = crop @ m  # (rows, k * n)
    n = 20 - 2 * k
    manual = np.abs(diffs).sum(axis=0).reshape(k, n).sum(axis=0) / (20 * k)
    np.testing.assert_allclose(manual, symmetry_curve(crop, k), rtol=1e-6)


@pytest.mark.parametrize(
    "size,vertical,face", [(32, True, True), (24, False, True), (40, True, False)]
)
def test_head_features_graph_matches_numpy(size: int, vertical: bool, face: bool) -> None:
    st = handmade_head_state(crop_size=size, vertical=vertical, face_threshold=None)
    fm = st.features if face else HeadFeatureModel(size, st.features.k, None, st.features.vertical)
    model = graphs.head_features_graph(fm)
    assert opset_imports(model.SerializeToString()) == {"": ONNX_OPSET}
    for crop in _crops(6, size):
        full = head_frame_features(crop, fm)
        ref = full[
            :7
        ]  # the thesis's features; yaw, pitch come from the pose_net graph (NaN without one)
        assert np.isnan(full[7:]).all()
        (got,) = _run(model, crop=crop)
        assert got.shape == ref.shape == (7,)
        np.testing.assert_array_equal(np.isnan(got), np.isnan(ref))
        ok = ~np.isnan(ref)
        err = np.abs(got[ok] - ref[ok]) / np.maximum(1.0, np.abs(ref[ok]))
        assert err.max() <= FEATURE_TOLERANCE


def test_cog_falls_back_to_mean_position_on_a_flat_curve() -> None:
    st = handmade_head_state(crop_size=24)
    flat = np.zeros((24, 24), np.float32)
    (got,) = _run(graphs.head_features_graph(st.features), crop=flat)
    ref = head_frame_features(flat, st.features)
    assert got[0] == pytest.approx(ref[0], abs=1e-6)


def test_face_distance_graph_matches_numpy() -> None:
    st = handmade_head_state(crop_size=32)
    model = graphs.face_distance_graph(st.features.face, 32)
    for crop in _crops(4, 32, seed=3):
        (got,) = _run(model, crop=crop)
        assert got.shape == (1,)
        assert got[0] == pytest.approx(reconstruction_distance(crop, st.features.face), rel=1e-4)


def test_template_match_graph_matches_core_ncc() -> None:
    rng = np.random.default_rng(5)
    crop = _crops(1, 32, seed=5)[0]
    templates = [crop[4:16, 6:20].copy(), rng.normal(size=(12, 14)).astype(np.float32)]
    (got,) = _run(template_match_graph(templates, 32), crop=crop)
    ref = [best_match(crop, t)[0] for t in templates]
    np.testing.assert_allclose(got, ref, atol=1e-4)
    assert got[0] == pytest.approx(1.0, abs=1e-4)  # the template cut from the crop matches itself


def test_template_match_refuses_bad_templates() -> None:
    with pytest.raises(ValueError, match="flat"):
        template_match_graph([np.ones((4, 4), np.float32)], 16)
    with pytest.raises(ValueError, match="larger"):
        template_match_graph([np.eye(20, dtype=np.float32)], 16)


def _points(seed: int = 0):
    rng = np.random.default_rng(seed)
    centres = np.array([[0, 0], [3, 0], [0, 3]], float)
    x = np.concatenate([c + rng.normal(scale=0.6, size=(40, 2)) for c in centres]).astype(
        np.float32
    )
    y = np.repeat(np.array(["centre", "left", "right"]), 40)
    return x, y


@pytest.mark.parametrize("kind", ["mlp", "svm", "kmeans"])
def test_sklearn_graphs_match_sklearn(kind: str) -> None:
    pytest.importorskip("skl2onnx")
    from sklearn.cluster import KMeans
    from sklearn.neural_network import MLPClassifier
    from sklearn.svm import SVC

    x, y = _points()
    if kind == "mlp":  # thesis 4.3: 2-10-3 with sigmoid units
        est = MLPClassifier(
            hidden_layer_sizes=(10,), activation="logistic", max_iter=2000, random_state=0
        ).fit(x, y)
    elif kind == "svm":  # polynomial kernel (1 + x.y)^d, d = 1, one-against-one
        est = SVC(kernel="poly", degree=1, coef0=1.0, gamma=1.0, decision_function_shape="ovo").fit(
            x, y
        )
    else:
        est = KMeans(n_clusters=3, n_init=4, random_state=0).fit(x)
    model = sklearn_graph(est, 2, name=kind)
    data = model.SerializeToString()
    assert opset_imports(data)[""] == ONNX_OPSET
    assert [o.name for o in model.graph.output] == ["label", "scores"]
    label, scores = _run(model, features=x)
    if kind == "kmeans":
        np.testing.assert_array_equal(label, est.predict(x))
        np.testing.assert_allclose(scores, est.transform(x), rtol=1e-4, atol=1e-4)
    else:
        np.testing.assert_array_equal(label, est.predict(x))
        if kind == "mlp":
            np.testing.assert_allclose(scores, est.predict_proba(x), atol=1e-5)
