"""Issue 11 item 2: every number of bundle.json is finite, typed and in range; the rules are typed per kind."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

pytest.importorskip("onnx")

from wheelintent.export.bundle_writer import ExportError, HeadState, write_head_bundle  # noqa: E402
from wheelintent.export.handmade import handmade_head_state  # noqa: E402
from wheelintent.runtime.bundle import BundleError, load_bundle  # noqa: E402
from wheelintent.runtime.jsoncheck import StrictJSONError, loads_strict  # noqa: E402
from wheelintent.runtime.recogniser import OnnxRecogniser  # noqa: E402
from wheelintent.runtime.trust import Trust  # noqa: E402

DEV = Trust(
    allow_unsigned=True
)  # these bundles are tampered on purpose: the signature is not what is tested
DEFAULT = Path(__file__).resolve().parents[1] / "models" / "head-skin"  # the skin / pose-CNN bundle


@pytest.fixture(scope="module")
def pristine(tmp_path_factory) -> Path:
    return write_head_bundle(
        handmade_head_state(crop_size=24), tmp_path_factory.mktemp("b") / "b", provenance={}
    )


@pytest.fixture
def bundle(pristine: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(pristine, tmp_path / "b"))


def _text_edit(b: Path, old: str, new: str) -> None:
    text = (b / "bundle.json").read_text()
    assert old in text, old
    (b / "bundle.json").write_text(text.replace(old, new, 1))


def _refused(b: Path) -> str:
    with pytest.raises(BundleError) as info:
        OnnxRecogniser(load_bundle(b, trust=DEV))
    return info.value.problem


def test_strict_parse_refuses_nan_infinity_and_overflow() -> None:
    for text in ('{"a": NaN}', '{"a": Infinity}', '{"a": -Infinity}', '{"a": 1e999}', "[-1e400]"):
        with pytest.raises(StrictJSONError):
            loads_strict(text)
    assert loads_strict('{"a": 1.5, "b": [1, 2]}') == {"a": 1.5, "b": [1, 2]}


@pytest.mark.parametrize(
    "old,new",
    [
        ('"frame_timeout_s": 0.5', '"frame_timeout_s": NaN'),
        ('"frame_timeout_s": 0.5', '"frame_timeout_s": Infinity'),
        ('"frame_timeout_s": 0.5', '"frame_timeout_s": 1e999'),
        ('"deadband": 0.02', '"deadband": NaN'),
        ('"min_confidence": 0.1', '"min_confidence": -Infinity'),
    ],
)
def test_nan_and_infinity_are_refused_at_parse(bundle: Path, old: str, new: str) -> None:
    _text_edit(bundle, old, new)
    problem = _refused(bundle)
    assert "NaN" in problem or "infinit" in problem.lower()


@pytest.mark.parametrize(
    "path,value,say",
    [
        (("policy", "frame_timeout_s"), "3.0", "not of type number"),
        (("policy", "confirm_windows"), 2.0, "not of type integer"),
        (("policy", "confirm_windows"), True, "not of type integer"),
        (("policy", "min_confidence"), False, "not of type number"),
        (("frames", "window"), "10", "not of type integer"),
        (("frames", "nominal_frame_rate"), 1e300, "greater than"),
        (("policy", "neutral_seconds"), -1, "less than"),
        (("policy", "frame_timeout_s"), 1e6, "greater than"),
        (("stage", "params", "head", "box_aspect"), -2.0, "not greater than"),
        (("stage", "params", "head", "crop_size"), 24.0, "not of type integer"),
        (("decision", "rules", "rotation", "deadband"), 0, "not greater than"),
        (("decision", "rules", "rotation", "right_sign"), True, "not of type number"),
        (("decision", "rules", "rotation", "right_sign"), 0.5, "is not one of"),
        (("decision", "rules", "vertical", "lambda"), "0.05", "not of type number"),
    ],
)
def test_numbers_of_the_wrong_type_or_range_are_refused(
    bundle: Path, path, value, say: str
) -> None:
    meta = json.loads((bundle / "bundle.json").read_text())
    obj = meta
    for k in path[:-1]:
        obj = obj[k]
    obj[path[-1]] = value
    (bundle / "bundle.json").write_text(json.dumps(meta))
    problem = _refused(bundle)
    assert say in problem and path[-1] in problem


def test_a_rule_missing_a_key_is_refused_at_load_naming_it(bundle: Path) -> None:
    meta = json.loads((bundle / "bundle.json").read_text())
    del meta["decision"]["rules"]["rotation"]["right_sign"]
    (bundle / "bundle.json").write_text(json.dumps(meta))
    problem = _refused(bundle)
    assert "decision.rules.rotation" in problem and "right_sign" in problem


def test_rules_are_typed_per_kind(bundle: Path) -> None:
    meta = json.loads((bundle / "bundle.json").read_text())
    meta["decision"]["rules"]["rotation"] = {
        "kind": "angle",
        "family": "rotation",
        "feature": "yaw",
        "centre_level": 0.0,
    }
    (bundle / "bundle.json").write_text(json.dumps(meta))
    assert "'tau'" in _refused(bundle)
    meta["decision"]["rules"]["rotation"] = {
        "kind": "gauss",
        "feature": "cog",
        "tendency": "robust",
        "groups": ["straight", "right", "left"],
        "mu": [0, 1, 2],
        "sigma": [1, 1],
        "centre_level": 0.5,
        "n_end": 3,
    }
    (bundle / "bundle.json").write_text(json.dumps(meta))
    assert "sigma" in _refused(bundle)
    meta["decision"]["rules"]["rotation"] = {"kind": "oracle", "feature": "cog"}
    (bundle / "bundle.json").write_text(json.dumps(meta))
    assert "oracle" in _refused(bundle)


def test_rules_are_checked_at_export(tmp_path: Path) -> None:
    st = handmade_head_state(crop_size=24)
    for drop, say in (("right_sign", "right_sign"), ("deadband", "deadband")):
        rules = {
            **st.rules,
            "rotation": {k: v for k, v in st.rules["rotation"].items() if k != drop},
        }
        fields = {k: getattr(st, k) for k in HeadState.__dataclass_fields__} | {"rules": rules}
        with pytest.raises(ExportError, match=say):
            write_head_bundle(HeadState(**fields), tmp_path / drop, provenance={})
    rules = {**st.rules, "rotation": {**st.rules["rotation"], "deadband": float("nan")}}
    fields = {k: getattr(st, k) for k in HeadState.__dataclass_fields__} | {"rules": rules}
    with pytest.raises(ExportError, match="deadband"):
        write_head_bundle(HeadState(**fields), tmp_path / "nan", provenance={})
    assert not (tmp_path / "nan").exists()


@pytest.mark.skipif(not (DEFAULT / "bundle.json").is_file(), reason="models/head-skin is not built")
def test_default_bundle_tau_nan_or_zero_is_refused(tmp_path: Path) -> None:
    """Before: "tau": NaN loaded, and a still head then drove the chair."""
    b = Path(shutil.copytree(DEFAULT, tmp_path / "b"))
    _text_edit(b, '"tau": 3.0', '"tau": NaN')
    assert "NaN" in _refused(b)
    _text_edit(b, '"tau": NaN', '"tau": 0')
    assert "tau" in _refused(b)
