"""ONNX graph builders that only the tests use, kept beside the tests rather than shipped in export/.

- :func:`template_match_graph`: best normalised cross-correlation (eq 3-45/3-46,
  ``core.ncc.best_match``) of the crop with each stored template.
- :func:`sklearn_graph`: a fitted scikit-learn classifier or k-means through skl2onnx,
  ``zipmap`` off, so the outputs are plain tensors (label, scores).

They use the exporter's own builder (``export.graphs``), so that they stay what a bundle
would carry if a method needed them.
"""

from __future__ import annotations

import numpy as np
import onnx
from onnx import helper

from wheelintent.export.graphs import _Builder, _tensor
from wheelintent.runtime.schema import ONNX_IR_VERSION, ONNX_OPSET


def template_match_graph(templates: list[np.ndarray], crop_size: int) -> onnx.ModelProto:
    """Best NCC (eq 3-45/3-46) of the crop with each template: crop (S, S) -> scores (T,).

    Correlation coefficient at each placement: sum t' I / sqrt(sum t'^2 (sum I^2 - (sum I)^2 / n)),
    with t' the mean-removed template (so sum t' Ibar = 0); the three sums are convolutions.
    Flat image regions (variance ~ 0) score 0, as in ``core.ncc.ncc_map_reference``.
    """
    if not templates:
        raise ValueError("template_match_graph needs at least one template")
    shapes = {t.shape for t in templates}
    if len(shapes) != 1:
        raise ValueError(f"template_match_graph: templates differ in shape: {sorted(shapes)}")
    h, w = templates[0].shape
    if h > crop_size or w > crop_size:
        raise ValueError(f"template {h}x{w} is larger than the crop {crop_size}x{crop_size}")
    tc = np.stack([t.astype(np.float64) - t.astype(np.float64).mean() for t in templates])
    t_energy = (tc * tc).sum(axis=(1, 2))
    if np.any(t_energy < 1e-12):
        raise ValueError("template_match_graph: a template is flat (zero variance)")
    n = h * w
    b = _Builder("template_match")
    img = b.op("Reshape", "crop", b.const([1, 1, crop_size, crop_size], "nchw", np.int64))
    num = b.op("Conv", img, b.const(tc[:, None].astype(np.float32), "templates"))  # (1, T, H', W')
    ones = b.const(np.ones((1, 1, h, w), np.float32), "box")
    s1 = b.op("Conv", img, ones)
    s2 = b.op("Conv", b.op("Mul", img, img), ones)
    var = b.op(
        "Sub", s2, b.op("Mul", b.op("Mul", s1, s1), b.const(1.0 / n, "inv_n"))
    )  # (1, 1, H', W')
    var = b.op("Max", var, b.const(0.0, "zero"))
    den = b.op(
        "Sqrt",
        b.op("Mul", var, b.const(t_energy.reshape(1, -1, 1, 1).astype(np.float32), "t_energy")),
    )
    ok = b.op("Greater", var, b.const(1e-6 * n, "flat_eps"))
    ncc = b.op(
        "Where",
        ok,
        b.op("Div", num, b.op("Max", den, b.const(1e-12, "tiny"))),
        b.const(0.0, "zero"),
    )
    best = b.op("ReduceMax", ncc, axes=[2, 3], keepdims=0)  # (1, T)
    b.op("Reshape", best, b.const([-1], "flat", np.int64), out="scores")
    return b.model(
        [_tensor("crop", [crop_size, crop_size])],
        [_tensor("scores", [len(templates)])],
        doc="core.ncc.best_match per template (eq 3-45/3-46)",
    )


def sklearn_graph(estimator, n_features: int, name: str = "classifier") -> onnx.ModelProto:
    """A fitted scikit-learn classifier or KMeans through skl2onnx, zipmap off (opset 17, ai.onnx.ml 3).

    Input ``features`` (N, n_features) float32; outputs ``label`` (N,) and ``scores``
    (N, classes) for classifiers (probabilities when the estimator has them), or
    ``label`` and ``scores`` (distances to the centres) for k-means.
    """
    from skl2onnx import convert_sklearn
    from skl2onnx.common.data_types import FloatTensorType

    options = None
    if hasattr(estimator, "classes_"):
        options = {id(estimator): {"zipmap": False}}
    model = convert_sklearn(
        estimator,
        name=name,
        initial_types=[("features", FloatTensorType([None, n_features]))],
        target_opset={"": ONNX_OPSET, "ai.onnx.ml": 3},
        options=options,
        final_types=None,
    )
    # expose the outputs under the bundle's convention (label, scores) through Identity nodes
    outs = [o.name for o in model.graph.output]
    if len(outs) != 2:
        raise ValueError(
            f"skl2onnx gave {len(outs)} outputs {outs} for {type(estimator).__name__}, expected 2"
        )
    for old, new in zip(outs, ("label", "scores"), strict=True):
        if old == new:
            continue
        model.graph.node.append(helper.make_node("Identity", [old], [new]))
        for o in model.graph.output:
            if o.name == old:
                o.name = new
    # skl2onnx writes the lowest opset its operators need; bring the default domain up to the
    # bundle's pinned opset with onnx's version converter (it rewrites changed operators)
    default = next((o.version for o in model.opset_import if o.domain in ("", "ai.onnx")), None)
    if default is not None and default != ONNX_OPSET:
        from onnx import version_converter

        model = version_converter.convert_version(model, ONNX_OPSET)
    model.ir_version = ONNX_IR_VERSION
    onnx.checker.check_model(model)
    return model


def learned_graph_probabilities(state: dict, windows: np.ndarray) -> np.ndarray:
    """``export.graphs.learned_curve_graph`` of a classifier state run by onnxruntime on each (10, F) window."""
    import onnxruntime as ort

    from wheelintent.export.graphs import learned_curve_graph

    windows = np.asarray(windows, dtype=np.float32)
    graph = learned_curve_graph(state, windows.shape[2])
    sess = ort.InferenceSession(graph.SerializeToString(), providers=["CPUExecutionProvider"])
    return np.stack([sess.run(None, {"window": w})[0] for w in windows])
