"""Load a bundle directory and verify it before anything runs on it.

A bundle is ``bundle.json`` plus the ONNX graphs it lists (docs/BUNDLE.md). Loading
refuses, with a :class:`BundleError` naming the file and the problem: a missing file, a
graph whose SHA-256 differs from the JSON, an unknown schema version, a ``bundle.json``
that breaks the schema, a graph written with another opset, or a graph whose inputs or
outputs (names, element types, shapes) differ from what the JSON says. Each graph's
bytes are hashed and then handed to onnxruntime from memory, so the file checked is the
file run.

Before any of that, the exact bytes of ``bundle.json`` must be trusted (``runtime/trust.py``:
signed by a key the chair trusts, or a shipped bundle pinned by its SHA-256), and they are
parsed once, refusing NaN and infinities; the parsed object is what runs.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import onnxruntime as ort

from wheelintent.core.features import POSE_FEATURE_NAMES
from wheelintent.runtime.jsoncheck import StrictJSONError, check, loads_strict
from wheelintent.runtime.onnxinfo import OnnxFormatError, opset_imports, session_options
from wheelintent.runtime.schema import BUNDLE_SCHEMA, FEATURE_STAGES, ONNX_OPSET, SCHEMA_VERSION
from wheelintent.runtime.trust import Trust, TrustError, Verdict

BUNDLE_JSON = "bundle.json"

#: onnxruntime's type strings -> the bundle's dtype names.
_ORT_DTYPES = {
    "tensor(float)": "float32",
    "tensor(double)": "float64",
    "tensor(int64)": "int64",
    "tensor(int32)": "int32",
    "tensor(uint8)": "uint8",
    "tensor(bool)": "bool",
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
    #: how the bundle is trusted (runtime/trust.py); ``trust.warning`` is set under the development flag
    trust: Verdict | None = None

    @property
    def warning(self) -> str | None:
        """The untrusted-bundle warning every output record must carry, or None."""
        return self.trust.warning if self.trust else None

    @property
    def min_face_px(self) -> int:
        """The smallest face box side, in pixels, the bundle measures."""
        return int(self.meta["frames"]["min_face_px"])

    @property
    def frame_size_range(self) -> tuple[tuple[int, int], tuple[int, int]]:
        """((min height, min width), (max height, max width)) of the frames the bundle supports."""
        fs = self.meta["frames"]["frame_size"]
        return (int(fs["min"][0]), int(fs["min"][1])), (int(fs["max"][0]), int(fs["max"][1]))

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
    for kind, stated, actual in (
        ("input", spec.inputs, session.get_inputs()),
        ("output", spec.outputs, session.get_outputs()),
    ):
        stated_names = [t.name for t in stated]
        actual_names = [a.name for a in actual]
        if stated_names != actual_names:
            raise BundleError(
                spec.file, f"graph {kind}s are {actual_names}, bundle.json says {stated_names}"
            )
        for t, a in zip(stated, actual, strict=True):
            dtype = _ORT_DTYPES.get(a.type, a.type)
            if dtype != t.dtype:
                raise BundleError(
                    spec.file, f"{kind} {t.name!r} has type {dtype}, bundle.json says {t.dtype}"
                )
            if not _dims_match(t.shape, list(a.shape)):
                raise BundleError(
                    spec.file,
                    f"{kind} {t.name!r} has shape {list(a.shape)}, "
                    f"bundle.json says {list(t.shape)}",
                )


def _cross_check(meta: dict, graphs: dict[str, GraphSpec]) -> None:
    files = [g.file for g in graphs.values()]
    if len(graphs) != len(meta["graphs"]):
        raise BundleError(BUNDLE_JSON, "graphs: two graphs share a name")
    if len(set(files)) != len(files):
        raise BundleError(BUNDLE_JSON, "graphs: two graphs share a file")
    if (
        meta["stage"]["name"] in FEATURE_STAGES
    ):  # the stage computes features.names itself: no feature graph
        for key in ("graph", "pose_graph"):
            if meta["features"].get(key) is not None:
                raise BundleError(
                    BUNDLE_JSON,
                    f"features.{key}: stage {meta['stage']['name']!r} computes the "
                    "features itself and runs no feature graph",
                )
        _common_checks(meta, graphs)
        return
    fname = meta["features"].get("graph")
    if fname is None:
        raise BundleError(
            BUNDLE_JSON,
            f"features.graph: stage {meta['stage']['name']!r} needs a frame_features graph",
        )
    if fname not in graphs:
        raise BundleError(BUNDLE_JSON, f"features.graph {fname!r} is not a graph of the bundle")
    fgraph = graphs[fname]
    if fgraph.role != "frame_features":
        raise BundleError(
            BUNDLE_JSON,
            f"features.graph {fname!r} has role {fgraph.role!r}, expected 'frame_features'",
        )
    width = fgraph.outputs[0].shape[-1] if fgraph.outputs[0].shape else None
    pname = meta["features"].get("pose_graph")
    if (
        pname is not None
    ):  # the learned pose estimator's outputs follow the frame features in features.names
        if pname not in graphs:
            raise BundleError(
                BUNDLE_JSON, f"features.pose_graph {pname!r} is not a graph of the bundle"
            )
        if graphs[pname].role != "pose_net":
            raise BundleError(
                BUNDLE_JSON,
                f"features.pose_graph {pname!r} has role {graphs[pname].role!r}, "
                "expected 'pose_net'",
            )
        pwidth = graphs[pname].outputs[0].shape[-1] if graphs[pname].outputs[0].shape else None
        if not isinstance(pwidth, int):
            raise BundleError(
                graphs[pname].file, f"output {graphs[pname].outputs[0].name!r} has no fixed width"
            )
        if isinstance(width, int):
            width += pwidth
    names = list(meta["features"]["names"])
    # without a pose graph, the pose estimator's names (yaw, pitch) may follow unfilled (NaN at run time)
    unfilled = names[width:] if isinstance(width, int) and pname is None else []
    if isinstance(width, int) and width != len(names) and unfilled != list(POSE_FEATURE_NAMES):
        raise BundleError(
            BUNDLE_JSON,
            f"features.names has {len(names)} names, graph {fname!r}"
            + (f" and {pname!r}" if pname else "")
            + f" output {width} features",
        )
    dist = meta["stage"].get("face_distance_graph")
    if dist is not None:
        if dist not in graphs:
            raise BundleError(
                BUNDLE_JSON, f"stage.face_distance_graph {dist!r} is not a graph of the bundle"
            )
        if graphs[dist].role != "face_distance":
            raise BundleError(
                BUNDLE_JSON,
                f"stage.face_distance_graph {dist!r} has role "
                f"{graphs[dist].role!r}, expected 'face_distance'",
            )
    _common_checks(meta, graphs)


def _common_checks(meta: dict, graphs: dict[str, GraphSpec]) -> None:
    """The checks every stage's bundle must pass: window, frame sizes, rule consistency."""
    if meta["frames"]["window"] < 2:
        raise BundleError(BUNDLE_JSON, "frames.window must be at least 2")
    problem = frames_problem(
        meta["frames"], meta["stage"]["params"].get("head", {}).get("crop_size")
    )
    if problem:
        raise BundleError(BUNDLE_JSON, problem)
    problem = rules_problem(meta["decision"]["rules"])
    if problem:
        raise BundleError(BUNDLE_JSON, problem)


def frames_problem(frames: dict[str, Any], crop_size: int | None) -> str | None:
    """What is inconsistent in a schema-valid ``frames`` block (sizes, smallest face), or None."""
    lo, hi = frames["frame_size"]["min"], frames["frame_size"]["max"]
    if lo[0] > hi[0] or lo[1] > hi[1]:
        return f"frames.frame_size: min {lo} is larger than max {hi}"
    img = frames["image_size"]
    if not (lo[0] <= img[0] <= hi[0] and lo[1] <= img[1] <= hi[1]):
        return f"frames.frame_size [{lo}, {hi}] does not hold the training image_size {img}"
    if frames["min_face_px"] > min(lo):
        return f"frames.min_face_px {frames['min_face_px']} is larger than the smallest frame {lo}"
    if crop_size is not None and frames["min_face_px"] < crop_size // 2:
        return (
            f"frames.min_face_px {frames['min_face_px']} is under half the crop size {crop_size}: "
            "the crop would invent detail the face does not have"
        )
    return None


def rules_problem(rules: dict[str, Any]) -> str | None:
    """What is inconsistent between the fields of schema-valid decision rules (list lengths), or None."""
    rot = rules["rotation"]
    if rot["kind"] in ("mean", "gauss"):
        n = len(rot["groups"])
        for key in ("mu", "sigma"):
            if key in rot and len(rot[key]) != n:
                return f"decision.rules.rotation.{key} has {len(rot[key])} values for {n} groups"
        if len(set(rot["groups"])) != n:
            return "decision.rules.rotation.groups names a group twice"
    ver = rules.get("vertical")
    if isinstance(ver, dict) and ver["kind"] == "mean" and len(ver["mu"]) != len(ver["classes"]):
        return f"decision.rules.vertical.mu has {len(ver['mu'])} rows for {len(ver['classes'])} classes"
    for fam, rule in (("rotation", rot), ("vertical", ver)):
        if (
            isinstance(rule, dict)
            and "classes" in rule
            and len(set(rule["classes"])) != len(rule["classes"])
        ):
            return f"decision.rules.{fam}.classes names a class twice"
    return None


def read_meta_bytes(root: str | Path) -> bytes:
    """The exact bytes of ``root/bundle.json`` (what a signature covers)."""
    root = Path(root)
    if not root.is_dir():
        raise BundleError(root, "is not a bundle directory")
    path = root / BUNDLE_JSON
    if not path.is_file():
        raise BundleError(path, "missing")
    try:
        return path.read_bytes()
    except OSError as exc:
        raise BundleError(path, f"cannot be read: {exc.strerror or exc}") from None


def parse_meta(data: bytes, path: str | Path = BUNDLE_JSON) -> dict[str, Any]:
    """Parse and check the bytes of a ``bundle.json`` (strict JSON, schema version, then the whole schema)."""
    try:
        meta = loads_strict(data.decode("utf-8"))
    except StrictJSONError as exc:
        raise BundleError(path, f"not valid bundle JSON: {exc}") from None
    except (ValueError, UnicodeDecodeError, RecursionError) as exc:
        raise BundleError(path, f"not valid JSON: {exc}") from None
    if not isinstance(meta, dict):
        raise BundleError(path, "top level is not a JSON object")
    version = meta.get("schema")
    if version != SCHEMA_VERSION:
        raise BundleError(
            path, f"unknown schema version {version!r}: this runtime reads {SCHEMA_VERSION!r}"
        )
    errors = check(meta, BUNDLE_SCHEMA)
    if errors:
        more = f" (and {len(errors) - 5} more)" if len(errors) > 5 else ""
        raise BundleError(path, "does not follow the schema: " + "; ".join(errors[:5]) + more)
    return meta


def read_meta(root: str | Path) -> dict[str, Any]:
    """Read and check ``bundle.json`` (strict JSON, schema version, then the whole schema); no graphs opened.

    No trust check: for tools that inspect a bundle. Anything that runs one uses :func:`load_bundle`.
    """
    return parse_meta(read_meta_bytes(root), Path(root) / BUNDLE_JSON)


def load_bundle(root: str | Path, *, threads: int = 1, trust: Trust | None = None) -> Bundle:
    """Load and verify a bundle directory; raise :class:`BundleError` naming the file and problem.

    ``trust`` (default: only the pinned shipped bundles) decides whether the exact bytes of
    bundle.json may run at all (runtime/trust.py); they are then parsed once and checked.
    """
    root = Path(root)
    data = read_meta_bytes(root)
    try:
        verdict = (trust if trust is not None else Trust()).verify(root, data)
    except TrustError as exc:
        raise BundleError(exc.file, exc.problem) from None
    meta = parse_meta(data, root / BUNDLE_JSON)
    graphs: dict[str, GraphSpec] = {}
    for g in meta["graphs"]:
        graphs[g["name"]] = GraphSpec(
            g["name"],
            g["file"],
            g["sha256"],
            g["role"],
            tuple(_tensor(t) for t in g["inputs"]),
            tuple(_tensor(t) for t in g["outputs"]),
        )
    _cross_check(meta, graphs)
    bundle = Bundle(root=root, meta=meta, graphs=graphs, trust=verdict)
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
            session = ort.InferenceSession(
                data, sess_options=opts, providers=["CPUExecutionProvider"]
            )
        except Exception as exc:  # onnxruntime raises its own exception types
            raise BundleError(path, f"onnxruntime cannot load it: {exc}") from None
        _check_io(spec, session)
        bundle.sessions[spec.name] = session
    return bundle
