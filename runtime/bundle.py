"""Load a bundle directory and verify it before anything runs on it.

A bundle is ``bundle.json`` plus the ONNX graphs it lists (docs/BUNDLE.md). Loading
refuses, with a :class:`BundleError` naming the file and the problem: a missing file, a
graph whose SHA-256 differs from the JSON, an unknown schema version, a ``bundle.json``
that breaks the schema, a graph written with another opset, or a graph whose inputs or
outputs (names, element types, shapes) differ from what the JSON says. Each graph's
bytes are hashed and then handed to onnxruntime from memory, so the file checked is the
file run.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import onnxruntime as ort

from wheelintent.core.features import POSE_FEATURE_NAMES
from wheelintent.export.schema import BUNDLE_SCHEMA, ONNX_OPSET, SCHEMA_VERSION
from wheelintent.runtime.jsoncheck import check
from wheelintent.runtime.onnxinfo import OnnxFormatError, opset_imports

BUNDLE_JSON = "bundle.json"

#: onnxruntime's type strings -> the bundle's dtype names.
_ORT_DTYPES = {
    "tensor(float)": "float32", "tensor(double)": "float64", "tensor(int64)": "int64",
    "tensor(int32)": "int32", "tensor(uint8)": "uint8", "tensor(bool)": "bool",
    "tensor(string)": "string",
}


class BundleError(ValueError):
    """A bundle the runtime refuses; ``file`` is the bundle file at fault."""

    def __init__(self, file: str | Path, problem: str) -> None:
        self.file = str(file)
        self.problem = problem
        super().__init__(f"{self.file}: {problem}")


@dataclass(frozen=True)
class TensorSpec:
    """One graph input or output as bundle.json states it."""

    name: str
    dtype: str
    shape: tuple[int | str | None, ...]


@dataclass(frozen=True)
class GraphSpec:
    """One graph entry of bundle.json."""

    name: str
    file: str
    sha256: str
    role: str
    inputs: tuple[TensorSpec, ...]
    outputs: tuple[TensorSpec, ...]


@dataclass
class Bundle:
    """A verified bundle: its JSON, its graph entries and one onnxruntime session per graph."""

    root: Path
    meta: dict[str, Any]
    graphs: dict[str, GraphSpec]
    sessions: dict[str, ort.InferenceSession] = field(default_factory=dict, repr=False)

    @property
    def indicator(self) -> str:
        return str(self.meta["indicator"])

    @property
    def stage(self) -> str:
        return str(self.meta["stage"]["name"])

    @property
    def frame_rate(self) -> float:
        return float(self.meta["frames"]["nominal_frame_rate"])

    @property
    def window(self) -> int:
        return int(self.meta["frames"]["window"])

    @property
    def feature_names(self) -> tuple[str, ...]:
        return tuple(self.meta["features"]["names"])

    @property
    def policy(self) -> dict[str, Any]:
        return dict(self.meta["policy"])

    def graph_for_role(self, role: str) -> GraphSpec | None:
        """The first graph with this role, or None."""
        return next((g for g in self.graphs.values() if g.role == role), None)


def sha256_file(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def session_options(threads: int = 1) -> ort.SessionOptions:
    """onnxruntime options for small per-frame graphs: ``threads`` intra-op threads, sequential."""
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    opts.log_severity_level = 3
    return opts


def _tensor(d: dict) -> TensorSpec:
    return TensorSpec(d["name"], d["dtype"], tuple(d["shape"]))


def _dims_match(stated: tuple, actual: list) -> bool:
    if len(stated) != len(actual):
        return False
    for s, a in zip(stated, actual, strict=True):
        if isinstance(s, int) or isinstance(a, int):
            if s != a:
                return False
    return True


def _check_io(spec: GraphSpec, session: ort.InferenceSession) -> None:
    for kind, stated, actual in (("input", spec.inputs, session.get_inputs()),
                                 ("output", spec.outputs, session.get_outputs())):
        stated_names = [t.name for t in stated]
        actual_names = [a.name for a in actual]
        if stated_names != actual_names:
            raise BundleError(spec.file, f"graph {kind}s are {actual_names}, bundle.json says {stated_names}")
        for t, a in zip(stated, actual, strict=True):
            dtype = _ORT_DTYPES.get(a.type, a.type)
            if dtype != t.dtype:
                raise BundleError(spec.file, f"{kind} {t.name!r} has type {dtype}, bundle.json says {t.dtype}")
            if not _dims_match(t.shape, list(a.shape)):
                raise BundleError(spec.file, f"{kind} {t.name!r} has shape {list(a.shape)}, "
                                             f"bundle.json says {list(t.shape)}")


def _cross_check(meta: dict, graphs: dict[str, GraphSpec]) -> None:
    files = [g.file for g in graphs.values()]
    if len(graphs) != len(meta["graphs"]):
        raise BundleError(BUNDLE_JSON, "graphs: two graphs share a name")
    if len(set(files)) != len(files):
        raise BundleError(BUNDLE_JSON, "graphs: two graphs share a file")
    fname = meta["features"]["graph"]
    if fname not in graphs:
        raise BundleError(BUNDLE_JSON, f"features.graph {fname!r} is not a graph of the bundle")
    fgraph = graphs[fname]
    if fgraph.role != "frame_features":
        raise BundleError(BUNDLE_JSON, f"features.graph {fname!r} has role {fgraph.role!r}, "
                                       "expected 'frame_features'")
    width = fgraph.outputs[0].shape[-1] if fgraph.outputs[0].shape else None
    pname = meta["features"].get("pose_graph")
    if pname is not None:  # the learned pose estimator's outputs follow the frame features in features.names
        if pname not in graphs:
            raise BundleError(BUNDLE_JSON, f"features.pose_graph {pname!r} is not a graph of the bundle")
        if graphs[pname].role != "pose_net":
            raise BundleError(BUNDLE_JSON, f"features.pose_graph {pname!r} has role {graphs[pname].role!r}, "
                                           "expected 'pose_net'")
        pwidth = graphs[pname].outputs[0].shape[-1] if graphs[pname].outputs[0].shape else None
        if not isinstance(pwidth, int):
            raise BundleError(graphs[pname].file, f"output {graphs[pname].outputs[0].name!r} has no fixed width")
        if isinstance(width, int):
            width += pwidth
    names = list(meta["features"]["names"])
    # without a pose graph, the pose estimator's names (yaw, pitch) may follow unfilled (NaN at run time)
    unfilled = names[width:] if isinstance(width, int) and pname is None else []
    if isinstance(width, int) and width != len(names) and unfilled != list(POSE_FEATURE_NAMES):
        raise BundleError(BUNDLE_JSON, f"features.names has {len(names)} names, graph {fname!r}"
                                       + (f" and {pname!r}" if pname else "") + f" output {width} features")
    dist = meta["stage"].get("face_distance_graph")
    if dist is not None:
        if dist not in graphs:
            raise BundleError(BUNDLE_JSON, f"stage.face_distance_graph {dist!r} is not a graph of the bundle")
        if graphs[dist].role != "face_distance":
            raise BundleError(BUNDLE_JSON, f"stage.face_distance_graph {dist!r} has role "
                                           f"{graphs[dist].role!r}, expected 'face_distance'")
    if meta["frames"]["window"] < 2:
        raise BundleError(BUNDLE_JSON, "frames.window must be at least 2")


def read_meta(root: str | Path) -> dict[str, Any]:
    """Read and check ``bundle.json`` (schema version, then the whole schema); no graphs opened."""
    root = Path(root)
    if not root.is_dir():
        raise BundleError(root, "is not a bundle directory")
    path = root / BUNDLE_JSON
    if not path.is_file():
        raise BundleError(path, "missing")
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError) as exc:
        raise BundleError(path, f"not valid JSON: {exc}") from None
    if not isinstance(meta, dict):
        raise BundleError(path, "top level is not a JSON object")
    version = meta.get("schema")
    if version != SCHEMA_VERSION:
        raise BundleError(path, f"unknown schema version {version!r}: this runtime reads {SCHEMA_VERSION!r}")
    errors = check(meta, BUNDLE_SCHEMA)
    if errors:
        more = f" (and {len(errors) - 5} more)" if len(errors) > 5 else ""
        raise BundleError(path, "does not follow the schema: " + "; ".join(errors[:5]) + more)
    return meta


def load_bundle(root: str | Path, *, threads: int = 1) -> Bundle:
    """Load and verify a bundle directory; raise :class:`BundleError` naming the file and problem."""
    root = Path(root)
    meta = read_meta(root)
    graphs: dict[str, GraphSpec] = {}
    for g in meta["graphs"]:
        graphs[g["name"]] = GraphSpec(g["name"], g["file"], g["sha256"], g["role"],
                                      tuple(_tensor(t) for t in g["inputs"]),
                                      tuple(_tensor(t) for t in g["outputs"]))
    _cross_check(meta, graphs)
    bundle = Bundle(root=root, meta=meta, graphs=graphs)
    opts = session_options(threads)
    for spec in graphs.values():
        path = root / spec.file
        if not path.is_file():
            raise BundleError(path, f"missing (graph {spec.name!r} of bundle.json)")
        data = path.read_bytes()
        digest = hashlib.sha256(data).hexdigest()
        if digest != spec.sha256:
            raise BundleError(path, f"wrong SHA-256 {digest}, bundle.json says {spec.sha256}")
        try:
            imports = opset_imports(data)
            opset = imports.get("", imports.get("ai.onnx"))
        except OnnxFormatError as exc:
            raise BundleError(path, f"not an ONNX model: {exc}") from None
        if opset != ONNX_OPSET:
            raise BundleError(path, f"uses ONNX opset {opset}, bundle.json states {ONNX_OPSET}")
        try:
            session = ort.InferenceSession(data, sess_options=opts, providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own exception types
            raise BundleError(path, f"onnxruntime cannot load it: {exc}") from None
        _check_io(spec, session)
        bundle.sessions[spec.name] = session
    return bundle
