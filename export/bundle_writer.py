"""Write a bundle directory: ONNX graphs + one bundle.json (docs/BUNDLE.md).

``write_bundle(state, out_dir, provenance=...)`` takes a trained ``HeadRecogniser`` (or the
directory its ``save`` wrote) and writes:

- ``head_features.onnx`` (role ``frame_features``): ``core.features.head_frame_features``,
- ``face_distance.onnx`` (role ``face_distance``): the eigenface check of ``observe_head``,
- ``learned_<task>.onnx`` (role ``curve_classifier``) for each learned curve classifier of
  the state directory (``training.curve_classifier``), used when a family's rule is "learned",
- any extra graphs given (``ExtraGraph``: name, role, ONNX model, description),
- ``bundle.json``: the frame sizes and the smallest face the bundle supports, the stage and
  its parameters (localisation, skin model), the graphs with their SHA-256, inputs, outputs
  and roles, the feature names and the parity tolerance, the decision rules, order and
  command mapping, the safety policy, the behavioural self-test (``export/selftest.py``) and
  the provenance.

Before it returns, the writer checks the rules and the whole bundle.json against the schema,
loads the bundle back through the runtime's verifier (which runs the self-test) and checks
on random crops that the ONNX features match the numpy reference within the stated
tolerance; a bundle that fails is not left behind. With ``sign_key`` it then signs
bundle.json (``runtime/trust.py``). No pickles: graphs and JSON only.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
import onnx

from wheelintent.core.face import HeadParams
from wheelintent.core.features import HEAD_FEATURE_NAMES, HeadFeatureModel, head_frame_features
from wheelintent.core.intents import DIRECTION, SPEED
from wheelintent.core.skin import SkinModel
from wheelintent.export import graphs
from wheelintent.export.selftest import (
    SELFTEST_WINDOWS,
    SelfTestError,
    numpy_observer,
    rendered_crops,
    selftest_block,
    sequence_selftest,
)
from wheelintent.runtime.safety import Policy
from wheelintent.runtime.schema import BUNDLE_SCHEMA, ONNX_OPSET, SCHEMA_VERSION

#: max |ONNX - numpy| per feature allowed, relative to max(1, |numpy|) (float32 sums in another order)
FEATURE_TOLERANCE = 1e-4

#: the safety policy a bundle gets unless the caller gives another (docs/BUNDLE.md)
DEFAULT_POLICY: dict[str, Any] = dataclasses.asdict(Policy())

_ONNX_DTYPES = {
    1: "float32",
    11: "float64",
    7: "int64",
    6: "int32",
    2: "uint8",
    9: "bool",
    8: "string",
}


class ExportError(ValueError):
    """A state that cannot be turned into a bundle (names the field and the problem)."""


@dataclass(frozen=True)
class ExtraGraph:
    """A further graph to ship: its name, role (schema GRAPH_ROLES) and model."""

    name: str
    role: str
    model: onnx.ModelProto
    description: str = ""


@dataclass(frozen=True)
class HeadState:
    """What a head bundle needs from training (plain values; see :func:`head_state_of`)."""

    params: HeadParams
    skin: SkinModel | None
    features: HeadFeatureModel
    rules: dict[str, Any]
    frame_rate: float = 25.0
    window: int = 10
    image_size: tuple[int, int] = (576, 768)
    #: learned curve classifiers (``training.curve_classifier`` JSON states) by task
    learned: dict[str, dict[str, Any]] | None = None
    #: the smallest face box side (pixels) the bundle measures; None = the crop size (:func:`default_min_face_px`)
    min_face_px: int | None = None
    #: ((min h, min w), (max h, max w)) of the supported frames; None = :func:`default_frame_size`
    frame_size: tuple[tuple[int, int], tuple[int, int]] | None = None
    #: the bundle.json ``selftest`` block; None = rendered synthetic frames (export/selftest.py)
    selftest: dict[str, Any] | None = None


def default_frame_size(image_size: tuple[int, int]) -> tuple[tuple[int, int], tuple[int, int]]:
    """Supported frames by default: from half to twice the training frame size, per side."""
    h, w = int(image_size[0]), int(image_size[1])
    return ((h + 1) // 2, (w + 1) // 2), (2 * h, 2 * w)


def default_min_face_px(crop_size: int) -> int:
    """The smallest face box side measured by default: the crop side (a smaller face would be upsampled)."""
    return int(crop_size)


def _package_version() -> str:
    from wheelintent import __version__

    return __version__


def _tensors(values) -> list[dict[str, Any]]:
    out = []
    for v in values:
        t = v.type.tensor_type
        dims = []
        for d in t.shape.dim:
            dims.append(int(d.dim_value) if d.HasField("dim_value") else (d.dim_param or None))
        out.append(
            {
                "name": v.name,
                "dtype": _ONNX_DTYPES.get(t.elem_type, str(t.elem_type)),
                "shape": dims,
            }
        )
    return out


def graph_entry(
    name: str, role: str, model: onnx.ModelProto, data: bytes, description: str = ""
) -> dict[str, Any]:
    """The bundle.json entry of one graph file: file, SHA-256 of its bytes, role, inputs, outputs."""
    entry = {
        "name": name,
        "file": f"{name}.onnx",
        "sha256": hashlib.sha256(data).hexdigest(),
        "role": role,
        "inputs": _tensors(model.graph.input),
        "outputs": _tensors(model.graph.output),
        "producer": f"{model.producer_name} {model.producer_version}".strip(),
    }
    if description:
        entry["description"] = description
    return entry


def dataset_sha256(root: str | Path) -> str:
    """SHA-256 over a dataset's dataset.json, CSVs and every file under it (sorted relative paths)."""
    root = Path(root)
    h = hashlib.sha256()
    for path in sorted(p for p in root.rglob("*") if p.is_file()):
        rel = path.relative_to(root).as_posix()
        h.update(rel.encode("utf-8") + b"\0")
        with path.open("rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                h.update(chunk)
        h.update(b"\0")
    return h.hexdigest()


def _check_rules(rules: dict[str, Any]) -> None:
    """The rules as the runtime will check them at load (schema per kind, then consistency), at export."""
    from wheelintent.runtime.bundle import rules_problem
    from wheelintent.runtime.jsoncheck import check

    if not isinstance(rules, dict) or "rotation" not in rules:
        raise ExportError("rules: a head bundle needs at least a 'rotation' rule")
    try:
        json.dumps(rules, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ExportError(f"rules: not JSON-able: {exc}") from None
    errors = check(
        rules, BUNDLE_SCHEMA["properties"]["decision"]["properties"]["rules"], "decision.rules"
    )
    if errors:
        raise ExportError("rules do not follow the schema: " + "; ".join(errors[:5]))
    problem = rules_problem(rules)
    if problem:
        raise ExportError(problem)


def _json_safe(obj: Any) -> Any:
    """numpy scalars and arrays -> plain JSON values; NaN and infinities -> null."""
    if isinstance(obj, dict):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _json_safe(obj.tolist())
    if isinstance(obj, np.generic):
        return _json_safe(obj.item())
    if isinstance(obj, float) and not np.isfinite(obj):
        return None  # JSON has no NaN / infinity (an evaluation figure that could not be measured)
    return obj


def parity_check(state: HeadState, bundle_dir: Path, n: int = 8, seed: int = 0) -> float:
    """Max relative |ONNX - numpy| of the features on ``n`` random normalised crops (raises if > tolerance)."""
    from wheelintent.runtime.bundle import BundleError, load_bundle
    from wheelintent.runtime.recogniser import OnnxRecogniser
    from wheelintent.runtime.trust import BUILDER_CHECK

    try:  # the writer's own bundle, before it is signed; the recogniser runs the self-test
        rec = OnnxRecogniser(load_bundle(bundle_dir, trust=BUILDER_CHECK))
    except BundleError as exc:
        raise ExportError(f"the written bundle is refused by the runtime: {exc.problem}") from None
    rng = np.random.default_rng(seed)
    s = state.features.crop_size
    worst = 0.0
    for _ in range(n):
        crop = rng.normal(size=(s, s)).astype(np.float32)
        crop = (crop - crop.mean()) / crop.std()
        ref = head_frame_features(crop, state.features)
        got = rec.features_of_crop(crop)
        if not np.array_equal(np.isnan(ref), np.isnan(got)):
            raise ExportError(f"parity: NaN features differ (numpy {ref}, ONNX {got})")
        ok = ~np.isnan(ref)
        err = np.abs(got[ok] - ref[ok]) / np.maximum(1.0, np.abs(ref[ok]))
        worst = max(worst, float(err.max()) if err.size else 0.0)
    if worst > FEATURE_TOLERANCE:
        raise ExportError(
            f"parity: ONNX features differ from numpy by {worst:.3g} > {FEATURE_TOLERANCE}"
        )
    return worst


def learned_probabilities(lstate: dict[str, Any], window: np.ndarray) -> np.ndarray:
    """Numpy reference of a learned curve classifier's calibrated probabilities for one (N, F) window."""
    names = list(lstate["feature_names"])
    sel = np.asarray(window, np.float64)[:, [names.index(f) for f in lstate["features"]]]
    desc = (np.asarray(lstate["descriptor_weights"]).T @ sel).T.reshape(-1)
    x = (desc - np.asarray(lstate["scaler_mean"])) / np.asarray(lstate["scaler_scale"])
    z = np.asarray(lstate["coef"]) @ x + np.asarray(lstate["intercept"])
    e = np.exp(z - z.max())
    return e / e.sum()


def learned_parity_check(state: HeadState, bundle_dir: Path, n: int = 8, seed: int = 1) -> float:
    """Max |ONNX - numpy| of the learned classifiers' probabilities on random windows (raises if > 1e-4)."""
    if not state.learned:
        return 0.0
    from wheelintent.runtime.bundle import load_bundle
    from wheelintent.runtime.trust import BUILDER_CHECK

    bundle = load_bundle(bundle_dir, trust=BUILDER_CHECK)
    rng = np.random.default_rng(seed)
    worst = 0.0
    for task, lstate in state.learned.items():
        sess = bundle.sessions[f"learned_{task}"]
        for _ in range(n):
            w = rng.normal(size=(state.window, len(HEAD_FEATURE_NAMES))).astype(np.float32)
            got = sess.run(None, {"window": w})[0]
            worst = max(worst, float(np.abs(got - learned_probabilities(lstate, w)).max()))
    if worst > FEATURE_TOLERANCE:
        raise ExportError(
            f"parity: learned classifier probabilities differ by {worst:.3g} > {FEATURE_TOLERANCE}"
        )
    return worst


def motion_commands() -> dict[str, dict[str, str]]:
    """decision.commands of a head bundle: every motion class -> its (direction, speed) (core.intents)."""
    return {
        **{c: {"direction": d, "speed": "keep"} for c, d in DIRECTION.items()},
        **{c: {"direction": "straight", "speed": s} for c, s in SPEED.items()},
    }


def write_meta(tmp: Path, meta: dict[str, Any]) -> None:
    """Check ``meta`` against the bundle schema, then write it as ``tmp/bundle.json`` (NaN refused)."""
    from wheelintent.runtime.jsoncheck import check

    errors = check(meta, BUNDLE_SCHEMA)
    if errors:
        raise ExportError("bundle.json would not follow the schema: " + "; ".join(errors[:5]))
    text = json.dumps(meta, indent=2, allow_nan=False, sort_keys=False)
    (tmp / "bundle.json").write_text(text + "\n", encoding="utf-8")


def sign_and_move(tmp: Path, out_dir: Path, sign_key: str | Path | None) -> None:
    """The last step of every exporter: sign the verified bundle in ``tmp`` (given a key), move it to ``out_dir``."""
    if sign_key is not None:
        from wheelintent.runtime.trust import TrustError, sign_bundle

        try:
            sign_bundle(tmp, sign_key)
        except TrustError as exc:
            raise ExportError(str(exc)) from None
    if out_dir.exists():
        shutil.rmtree(out_dir)
    tmp.rename(out_dir)


def new_bundle_dir(out_dir: Path) -> Path:
    """A fresh temporary directory beside ``out_dir`` (which must be absent, empty or a bundle) to write a bundle in."""
    if out_dir.exists() and any(out_dir.iterdir()) and not (out_dir / "bundle.json").is_file():
        raise ExportError(
            f"{out_dir}: exists, is not empty and is not a bundle: refusing to overwrite"
        )
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", dir=out_dir.parent))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o777 & ~umask)  # mkdtemp makes it 0700: a bundle is read by other users too
    return tmp


def provenance_block(
    provenance: dict[str, Any] | None, evaluation: dict[str, Any] | None, **known: Any
) -> dict[str, Any]:
    """bundle.json ``provenance``: creation time, package version, what the exporter ``known``s, then the caller's."""
    prov: dict[str, Any] = {
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "package_version": _package_version(),
        "training_data": [],
        "evaluation": None,
        **known,
    }
    prov.update(_json_safe(provenance or {}))
    if evaluation is not None:
        prov["evaluation"] = _json_safe(evaluation)
    return prov


def frames_block(
    frame_rate: float,
    window: int,
    image_size: tuple[int, int],
    min_face_px: int,
    frame_size: tuple[tuple[int, int], tuple[int, int]],
) -> dict[str, Any]:
    """bundle.json ``frames``: the frame rate, window, training image size, smallest face, accepted frame sizes."""
    return {
        "nominal_frame_rate": float(frame_rate),
        "window": int(window),
        "image_size": [int(image_size[0]), int(image_size[1])],
        "min_face_px": int(min_face_px),
        "frame_size": {
            "min": [int(v) for v in frame_size[0]],
            "max": [int(v) for v in frame_size[1]],
        },
    }


def _check_head_state(state: HeadState) -> None:
    """Refuse a head state whose parts disagree (rules, crop sizes, the eigenface check)."""
    _check_rules(_json_safe(state.rules))
    if state.features.crop_size != state.params.crop_size:
        raise ExportError(
            f"features.crop_size {state.features.crop_size} differs from "
            f"params.crop_size {state.params.crop_size}"
        )
    if state.params.face_threshold is not None and state.features.face is None:
        raise ExportError("params.face_threshold is set but the state has no face eigenspace")


def _head_selftest(state: HeadState, selftest_data: str | Path | None) -> dict[str, Any]:
    """The self-test block: ``state.selftest``, else from labelled sequences, else from rendered frames."""
    vertical = bool(state.rules.get("vertical"))
    if state.selftest is not None:
        return state.selftest
    try:
        if selftest_data is not None:
            return sequence_selftest(state, selftest_data, vertical=vertical)
        crops = rendered_crops(numpy_observer(state), state.image_size)
    except SelfTestError as exc:
        raise ExportError(f"selftest: {exc}") from None
    return selftest_block(
        crops,
        SELFTEST_WINDOWS,
        "wheelintent.synth rendered frames, cut by the state's numpy stage (export/selftest.py)",
        vertical=vertical,
    )


def _head_graphs(
    state: HeadState, extra_graphs: Sequence[ExtraGraph]
) -> list[tuple[str, str, onnx.ModelProto, str]]:
    """(name, role, model, description) of every graph of a head bundle; names unique."""
    vkind = getattr(state.features, "vertical_distance", "in_space")
    built: list[tuple[str, str, onnx.ModelProto, str]] = [
        (
            "head_features",
            "frame_features",
            graphs.head_features_graph(state.features),
            f"core.features.head_frame_features (vertical_distance={vkind})",
        ),
    ]
    if state.features.pose is not None:
        built.append(
            (
                "pose_net",
                "pose_net",
                graphs.pose_net_graph(state.features.pose),
                f"core.pose.pose_forward: learned yaw/pitch CNN ({state.features.pose.n_params} parameters)",
            )
        )
    if state.features.face is not None:
        built.append(
            (
                "face_distance",
                "face_distance",
                graphs.face_distance_graph(state.features.face, state.params.crop_size),
                "core.eigenspace.reconstruction_distance (eigenface check)",
            )
        )
    for task, lstate in sorted((state.learned or {}).items()):
        built.append(
            (
                f"learned_{task}",
                "curve_classifier",
                graphs.learned_curve_graph(lstate, len(HEAD_FEATURE_NAMES)),
                f"training.curve_classifier {task}: {', '.join(lstate['classes'])}",
            )
        )
    for g in extra_graphs:
        built.append((g.name, g.role, g.model, g.description))
    names = [b[0] for b in built]
    if len(set(names)) != len(names):
        raise ExportError(f"graph names must be unique, got {names}")
    return built


def _write_graphs(
    tmp: Path, built: list[tuple[str, str, onnx.ModelProto, str]]
) -> list[dict[str, Any]]:
    """Write each graph as ``tmp/NAME.onnx`` (deterministic bytes); return their bundle.json entries."""
    entries = []
    for name, role, model, desc in built:
        data = model.SerializeToString(deterministic=True)
        (tmp / f"{name}.onnx").write_bytes(data)
        entries.append(graph_entry(name, role, model, data, desc))
    return entries


def _head_meta(
    state: HeadState,
    entries: list[dict[str, Any]],
    selftest: dict[str, Any],
    prov: dict[str, Any],
    policy: dict[str, Any] | None,
) -> dict[str, Any]:
    """bundle.json of a head bundle (docs/BUNDLE.md)."""
    frame_size = state.frame_size or default_frame_size(state.image_size)
    min_face = (
        state.min_face_px
        if state.min_face_px is not None
        else default_min_face_px(state.params.crop_size)
    )
    return {
        "schema": SCHEMA_VERSION,
        "indicator": "head",
        "onnx_opset": ONNX_OPSET,
        "frames": frames_block(
            state.frame_rate, state.window, state.image_size, min_face, frame_size
        ),
        "stage": {
            "name": "observe_head",
            "params": {
                "head": state.params.to_dict(),
                "skin": state.skin.to_dict() if state.skin is not None else None,
            },
            "face_distance_graph": "face_distance" if state.features.face is not None else None,
        },
        "graphs": entries,
        "features": {
            "graph": "head_features",
            "pose_graph": "pose_net" if state.features.pose is not None else None,
            "names": list(HEAD_FEATURE_NAMES),
            "tolerance": FEATURE_TOLERANCE,
        },
        "decision": {
            "order": ["rotation", "vertical"],
            "rules": _json_safe(state.rules),
            "commands": motion_commands(),
        },
        "policy": {**DEFAULT_POLICY, **(policy or {})},
        "selftest": selftest,
        "provenance": prov,
    }


def write_head_bundle(
    state: HeadState,
    out_dir: str | Path,
    *,
    provenance: dict[str, Any],
    evaluation: dict[str, Any] | None = None,
    policy: dict[str, Any] | None = None,
    extra_graphs: Sequence[ExtraGraph] = (),
    sign_key: str | Path | None = None,
    selftest_data: str | Path | None = None,
) -> Path:
    """Write a head bundle from plain state; verify it, run its self-test, check parity; sign it with ``sign_key``.

    The self-test is ``state.selftest``, else built from the labelled sequences of ``selftest_data``
    (export/selftest.py ``sequence_selftest``), else from rendered synthetic frames.
    """
    _check_head_state(state)
    selftest = _head_selftest(state, selftest_data)
    built = _head_graphs(state, extra_graphs)
    out_dir = Path(out_dir)
    tmp = new_bundle_dir(out_dir)
    try:
        entries = _write_graphs(tmp, built)
        prov = provenance_block(provenance, evaluation)
        write_meta(tmp, _head_meta(state, entries, selftest, prov, policy))
        parity_check(state, tmp)
        learned_parity_check(state, tmp)
        sign_and_move(tmp, out_dir, sign_key)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out_dir


def head_state_of(
    recogniser: Any,
    *,
    rotation_rule: str | None = None,
    vertical_rule: str | None = None,
    frame_rate: float = 25.0,
    image_size: tuple[int, int] = (576, 768),
    learned: dict[str, dict[str, Any]] | None = None,
) -> HeadState:
    """The :class:`HeadState` of a fitted ``training.head_recogniser.HeadRecogniser``.

    The decision rules are the recogniser's ``decision_rules(rotation_rule, vertical_rule)``
    (its defaults unless named), with the chosen rule names under ``rules["chosen"]``. The
    rule name ``"learned"`` picks the learned curve classifier of that family (from
    ``learned``, by task ``head_rotation`` / ``head_vertical``): the rule then names its graph.
    """
    for attr in ("head_params_", "feature_model_", "rules_", "skin_"):
        if not hasattr(recogniser, attr):
            raise ExportError(f"the recogniser has no {attr!r}: it is not fitted")
    learned = learned or {}
    picks = {"rotation": rotation_rule, "vertical": vertical_rule}
    rules = dict(
        recogniser.decision_rules(
            None if rotation_rule == "learned" else rotation_rule,
            None if vertical_rule == "learned" else vertical_rule,
        )
    )
    default = recogniser.rules_.get("default", {})
    chosen = {fam: (picks[fam] or default.get(fam)) if rules.get(fam) else None for fam in picks}
    for fam, task in (("rotation", "head_rotation"), ("vertical", "head_vertical")):
        if picks[fam] == "learned":
            if task not in learned:
                raise ExportError(f"{fam} rule 'learned': the state has no learned_{task}.json")
            ls = learned[task]
            rules[fam] = {
                "kind": "learned",
                "graph": f"learned_{task}",
                "classes": list(ls["classes"]),
                "min_confidence": float(ls["min_confidence"]),
            }
            chosen[fam] = "learned"
    rules["chosen"] = chosen
    return HeadState(
        params=recogniser.head_params_,
        skin=recogniser.skin_,
        features=recogniser.feature_model_,
        rules=rules,
        frame_rate=frame_rate,
        image_size=image_size,
        learned=learned or None,
    )


def read_learned(state_dir: str | Path) -> dict[str, dict[str, Any]]:
    """The learned curve classifier states (``learned_<task>.json``) of a state directory."""
    out = {}
    for p in sorted(Path(state_dir).glob("learned_*.json")):
        try:
            out[p.stem[len("learned_") :]] = json.loads(p.read_text(encoding="utf-8"))
        except ValueError as exc:
            raise ExportError(f"{p}: not valid JSON: {exc}") from None
    return out


def state_sha256(state_dir: str | Path) -> str:
    """SHA-256 over a saved state directory (state.json and its arrays)."""
    return dataset_sha256(state_dir)


def write_bundle(
    state: Any,
    out_dir: str | Path,
    *,
    provenance: dict[str, Any] | None = None,
    evaluation: dict[str, Any] | None = None,
    policy: dict[str, Any] | None = None,
    rotation_rule: str | None = None,
    vertical_rule: str | None = None,
    frame_rate: float = 25.0,
    image_size: tuple[int, int] = (576, 768),
    extra_graphs: Sequence[ExtraGraph] = (),
    sign_key: str | Path | None = None,
    selftest_data: str | Path | None = None,
) -> Path:
    """Write a bundle from a ``HeadRecogniser``, its saved state directory, or a :class:`HeadState`.

    ``provenance`` may give ``training_data`` (a list of ``{"name", "sha256"}``; see
    :func:`dataset_sha256`) and ``command``; ``created`` and ``package_version`` are filled in.
    """
    prov = dict(provenance or {})
    learned = None
    if isinstance(state, (str, Path)):
        from wheelintent.training.head_recogniser import HeadRecogniser

        prov.setdefault("state_sha256", state_sha256(state))
        learned = read_learned(state)
        state = HeadRecogniser.load(state)
    if not isinstance(state, HeadState):
        state = head_state_of(
            state,
            rotation_rule=rotation_rule,
            vertical_rule=vertical_rule,
            frame_rate=frame_rate,
            image_size=image_size,
            learned=learned,
        )
    prov.setdefault("training_data", [])
    return write_head_bundle(
        state,
        out_dir,
        provenance=prov,
        evaluation=evaluation,
        policy=policy,
        extra_graphs=extra_graphs,
        sign_key=sign_key,
        selftest_data=selftest_data,
    )
