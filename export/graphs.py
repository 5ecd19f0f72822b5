"""ONNX graphs (opset 17, built with ``onnx.helper``) that mirror the numpy reference maths.

Each builder returns an ``onnx.ModelProto`` whose inputs and outputs are named as
:data:`GRAPH_IO` states; ``bundle_writer`` records them in bundle.json. The graphs are
1:1 transcriptions of ``wheelintent.core``:

- :func:`head_features_graph`: ``core.features.head_frame_features`` (symmetry curve eq 3-17,
  COG eq 3-18, least-squares line eq 3-19/3-20, pose-class distances eq 3-35 in either of
  the model's ``vertical_distance`` kinds, reconstruction distance eq 3-16),
  crop (S, S) float32 -> features (7,) float32.
- :func:`pose_net_graph` (beyond the thesis): ``core.pose.pose_forward``, the learned pose CNN,
  crop (S, S) float32 -> angles (2,) float32 (yaw_deg, pitch_deg).
- :func:`face_distance_graph`: ``core.eigenspace.reconstruction_distance`` on one crop,
  the eigenface check that ``core.face.observe_head`` calls per candidate box.
- :func:`learned_curve_graph` (beyond the thesis): a learned intention-curve classifier,
  window (N, F) float32 -> probabilities (classes,) float32.

The symmetry curve is one MatMul with a fixed +1/-1 selection matrix: every column of the
product is exactly one difference I[:, x-w] - I[:, x+w] (the zero terms add nothing), so
it is bit-identical to the numpy slices; the remaining sums may differ in rounding only.
"""

from __future__ import annotations

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

from wheelintent.core.eigenspace import Eigenspace
from wheelintent.core.features import THESIS_FEATURE_NAMES, HeadFeatureModel, curve_positions
from wheelintent.core.pose import POSE_OUTPUTS, PoseNetWeights
from wheelintent.runtime.schema import ONNX_IR_VERSION, ONNX_OPSET

PRODUCER = "wheelintent.export"


class _Builder:
    """A tiny helper around onnx.helper: named constants and nodes with fresh output names."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.nodes: list[onnx.NodeProto] = []
        self.inits: list[onnx.TensorProto] = []
        self._n = 0

    def fresh(self, stem: str) -> str:
        self._n += 1
        return f"{stem}_{self._n}"

    def const(self, value: np.ndarray | float | list, stem: str = "c", dtype=np.float32) -> str:
        name = self.fresh(stem)
        self.inits.append(numpy_helper.from_array(np.asarray(value, dtype=dtype), name))
        return name

    def op(self, op_type: str, *inputs: str, out: str | None = None, **attrs) -> str:
        name = out or self.fresh(op_type.lower())
        self.nodes.append(helper.make_node(op_type, list(inputs), [name], **attrs))
        return name

    def model(
        self, inputs: list[onnx.ValueInfoProto], outputs: list[onnx.ValueInfoProto], doc: str = ""
    ) -> onnx.ModelProto:
        graph = helper.make_graph(self.nodes, self.name, inputs, outputs, initializer=self.inits)
        model = helper.make_model(
            graph,
            opset_imports=[helper.make_opsetid("", ONNX_OPSET)],
            producer_name=PRODUCER,
            doc_string=doc,
        )
        model.ir_version = ONNX_IR_VERSION
        onnx.checker.check_model(model, full_check=True)
        return model


def symmetry_matrix(width: int, k: int) -> np.ndarray:
    """The (X, k*n) +1/-1 matrix M with (I @ M)[:, (w-1)*n + j] = I[:, k+j-w] - I[:, k+j+w] (eq 3-17)."""
    n = width - 2 * k
    m = np.zeros((width, k * n), dtype=np.float32)
    for w in range(1, k + 1):
        for j in range(n):
            m[k + j - w, (w - 1) * n + j] += 1.0
            m[k + j + w, (w - 1) * n + j] -= 1.0
    return m


def _symmetry_curve(b: _Builder, crop: str, size: int, k: int) -> str:
    """Nodes of eq 3-17: mean over rows and w of |I[r, x-w] - I[r, x+w]|; output shape (n,)."""
    n = size - 2 * k
    diffs = b.op("MatMul", crop, b.const(symmetry_matrix(size, k), "sym_matrix"))
    col = b.op("ReduceSum", b.op("Abs", diffs), b.const([0], "axis0", np.int64), keepdims=0)
    per_w = b.op("Reshape", col, b.const([k, n], "shape_kn", np.int64))
    total = b.op("ReduceSum", per_w, b.const([0], "axis0", np.int64), keepdims=0)
    return b.op("Mul", total, b.const(1.0 / (size * k), "inv_rows_k"), out="symmetry_curve")


def _rms_norm(b: _Builder, vec: str, dim: int) -> str:
    """sqrt(w . w / D) as a (1,) tensor (the distances of core.eigenspace)."""
    sq = b.op("ReduceSumSquare", vec, keepdims=1)
    return b.op("Sqrt", b.op("Mul", sq, b.const(1.0 / dim, "inv_dim")))


def _class_distance(b: _Builder, flat: str, space: Eigenspace) -> str:
    """Eq 3-35: ||V_m^T (Gamma - Psi_m)|| / sqrt(D) as a (1,) tensor."""
    phi = b.op("Sub", flat, b.const(space.mean, "mean"))
    w = b.op("MatMul", b.const(space.basis, "basis"), phi)
    return _rms_norm(b, w, space.dim)


def _reconstruction_distance(b: _Builder, flat: str, space: Eigenspace) -> str:
    """Eq 3-16: sqrt(max(||phi||^2 - ||V phi||^2, 0) / D) as a (1,) tensor (same formula as numpy)."""
    phi = b.op("Sub", flat, b.const(space.mean, "mean"))
    w = b.op("MatMul", b.const(space.basis, "basis"), phi)
    r2 = b.op(
        "Sub", b.op("ReduceSumSquare", phi, keepdims=1), b.op("ReduceSumSquare", w, keepdims=1)
    )
    r2 = b.op("Max", r2, b.const([0.0], "zero"))
    return b.op("Sqrt", b.op("Mul", r2, b.const(1.0 / space.dim, "inv_dim")))


def _tensor(name: str, shape: list) -> onnx.ValueInfoProto:
    return helper.make_tensor_value_info(name, TensorProto.FLOAT, shape)


#: input and output names of each builder (bundle.json records them with their shapes)
GRAPH_IO = {
    "head_features": (("crop",), ("features",)),
    "face_distance": (("crop",), ("distance",)),
    "pose_net": (("crop",), ("angles",)),
    "learned_curve": (("window",), ("probabilities",)),
}


def head_features_graph(model: HeadFeatureModel) -> onnx.ModelProto:
    """``core.features.head_frame_features`` as ONNX: crop (S, S) -> the thesis features (len(THESIS_FEATURE_NAMES),).

    The learned angles (yaw, pitch) that complete the vector are the separate :func:`pose_net_graph`.
    """
    s, k = model.crop_size, model.k
    b = _Builder("head_features")
    curve = _symmetry_curve(b, "crop", s, k)
    u = curve_positions(s, k)
    um = float(u.mean())
    du = (u - np.float32(um)).astype(np.float32)
    # COG (eq 3-18), with the reference's fallback mean(u) when the curve sums to <= 0
    total = b.op("ReduceSum", curve, keepdims=1)
    weighted = b.op("ReduceSum", b.op("Mul", curve, b.const(u, "u")), keepdims=1)
    safe = b.op(
        "Where", b.op("Greater", total, b.const([0.0], "zero")), total, b.const([1.0], "one")
    )
    cog = b.op(
        "Where",
        b.op("Greater", total, b.const([0.0], "zero")),
        b.op("Div", weighted, safe),
        b.const([um], "u_mean"),
    )
    # least-squares line (eq 3-19/3-20): slope = sum(du (f - fm)) / sum(du^2), b1 = fm - slope um
    fm = b.op("ReduceMean", curve, axes=[0], keepdims=1)
    num = b.op("ReduceSum", b.op("Mul", b.const(du, "du"), b.op("Sub", curve, fm)), keepdims=1)
    slope = b.op("Div", num, b.const([float((du * du).sum())], "sum_du2"))
    intercept = b.op("Sub", fm, b.op("Mul", slope, b.const([um], "u_mean")))
    flat = b.op("Reshape", "crop", b.const([-1], "flat", np.int64))
    nan = [np.nan]
    parts = [cog, intercept, slope]
    if len(model.vertical) == 3:
        # d_m: eq 3-35 as printed ("in_space") or the distance from pose m's space ("residual")
        kind = getattr(model, "vertical_distance", "in_space")
        if kind == "in_space":
            parts += [_class_distance(b, flat, sp) for sp in model.vertical]
        elif kind == "residual":
            parts += [_reconstruction_distance(b, flat, sp) for sp in model.vertical]
        else:
            raise ValueError(f"head_features_graph: unknown vertical_distance {kind!r}")
    else:
        parts += [b.const(nan, "nan")] * 3
    parts.append(
        _reconstruction_distance(b, flat, model.face)
        if model.face is not None
        else b.const(nan, "nan")
    )
    b.op("Concat", *parts, axis=0, out="features")
    kind = getattr(model, "vertical_distance", "in_space")
    return b.model(
        [_tensor("crop", [s, s])],
        [_tensor("features", [len(THESIS_FEATURE_NAMES)])],
        doc=f"core.features.head_frame_features (vertical_distance={kind}): "
        + ", ".join(THESIS_FEATURE_NAMES),
    )


def pose_net_graph(weights: PoseNetWeights) -> onnx.ModelProto:
    """``core.pose.pose_forward`` as ONNX: crop (S, S) -> angles (2,) = (yaw_deg, pitch_deg) (learned pose CNN)."""
    s = weights.crop_size
    b = _Builder("pose_net")
    x = b.op("Reshape", "crop", b.const([1, 1, s, s], "nchw", np.int64))
    if weights.input_pool > 1:
        p = weights.input_pool
        x = b.op("AveragePool", x, kernel_shape=[p, p], strides=[p, p])
    for w, bias in weights.convs:
        x = b.op(
            "Conv",
            x,
            b.const(w, "conv_w"),
            b.const(bias, "conv_b"),
            kernel_shape=[3, 3],
            pads=[1, 1, 1, 1],
        )
        x = b.op("MaxPool", b.op("Relu", x), kernel_shape=[2, 2], strides=[2, 2])
    v = b.op("Reshape", x, b.const([1, -1], "row", np.int64))
    for i, (w, bias) in enumerate(weights.fcs):
        v = b.op("Gemm", v, b.const(w, "fc_w"), b.const(bias, "fc_b"), transB=1)
        if i < len(weights.fcs) - 1:
            v = b.op("Relu", v)
    b.op("Reshape", v, b.const([-1], "flat", np.int64), out="angles")
    return b.model(
        [_tensor("crop", [s, s])],
        [_tensor("angles", [len(POSE_OUTPUTS)])],
        doc=f"core.pose.pose_forward: learned pose CNN ({weights.n_params} parameters) -> "
        + ", ".join(f"{n}_deg" for n in POSE_OUTPUTS),
    )


def face_distance_graph(space: Eigenspace, crop_size: int) -> onnx.ModelProto:
    """``core.eigenspace.reconstruction_distance`` as ONNX: crop (S, S) -> distance (1,) (eq 3-16)."""
    b = _Builder("face_distance")
    flat = b.op("Reshape", "crop", b.const([-1], "flat", np.int64))
    d = _reconstruction_distance(b, flat, space)
    b.op("Identity", d, out="distance")
    return b.model(
        [_tensor("crop", [crop_size, crop_size])],
        [_tensor("distance", [1])],
        doc="core.eigenspace.reconstruction_distance (eq 3-16)",
    )


def learned_curve_graph(state: dict, n_features: int) -> onnx.ModelProto:
    """A learned intention-curve classifier (``training.curve_classifier`` JSON state) as ONNX.

    Input ``window`` (N, F) per-frame features; the descriptor (its ``descriptor_weights``
    applied to each of the state's feature columns, feature-major), the standard scaler and
    the (temperature-folded) logistic regression; output ``probabilities`` (classes,).
    """
    try:
        names = list(state["feature_names"])
        idx = [names.index(f) for f in state["features"]]
        w = np.asarray(state["descriptor_weights"], dtype=np.float32)  # (N, D)
        mean = np.asarray(state["scaler_mean"], dtype=np.float32)
        scale = np.asarray(state["scaler_scale"], dtype=np.float32)
        coef = np.asarray(state["coef"], dtype=np.float32)
        intercept = np.asarray(state["intercept"], dtype=np.float32)
        classes = list(state["classes"])
    except (KeyError, ValueError, TypeError) as exc:
        raise ValueError(f"learned curve classifier state: {exc}") from None
    length, d = w.shape
    if mean.shape != (len(idx) * d,) or coef.shape != (len(classes), mean.shape[0]):
        raise ValueError(
            f"learned curve classifier state: scaler {mean.shape} / coef {coef.shape} do not "
            f"match {len(idx)} features x {d} descriptors"
        )
    b = _Builder("learned_curve")
    sel = b.op("Gather", "window", b.const(idx, "feature_idx", np.int64), axis=1)  # (N, k)
    desc = b.op("MatMul", b.const(w.T, "descriptor_weights"), sel)  # (D, k)
    flat = b.op("Reshape", b.op("Transpose", desc, perm=[1, 0]), b.const([1, -1], "row", np.int64))
    x = b.op("Div", b.op("Sub", flat, b.const(mean, "scaler_mean")), b.const(scale, "scaler_scale"))
    logits = b.op(
        "Add", b.op("MatMul", x, b.const(coef.T, "coef_t")), b.const(intercept, "intercept")
    )
    probs = b.op("Softmax", logits, axis=1)
    b.op("Reshape", probs, b.const([-1], "flat", np.int64), out="probabilities")
    return b.model(
        [_tensor("window", [length, n_features])],
        [_tensor("probabilities", [len(classes)])],
        doc=f"training.curve_classifier {state.get('task')}: classes {', '.join(classes)}",
    )
