"""The runtime refuses a tampered bundle, naming the file and the problem (issue 5)."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("onnx")

from wheelintent.export.bundle_writer import write_head_bundle  # noqa: E402
from wheelintent.export.handmade import handmade_head_state  # noqa: E402
from wheelintent.runtime.bundle import BundleError, load_bundle  # noqa: E402
from wheelintent.runtime.trust import Trust  # noqa: E402

#: bundles this module writes itself are unsigned: load them under the development flag
DEV = Trust(allow_unsigned=True)


@pytest.fixture(scope="module")
def pristine(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("bundle") / "b"
    return write_head_bundle(
        handmade_head_state(crop_size=24), out, provenance={"training_data": []}
    )


@pytest.fixture
def bundle(pristine: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "b"
    shutil.copytree(pristine, dst)
    return dst


def _meta(b: Path) -> dict:
    return json.loads((b / "bundle.json").read_text())


def _save(b: Path, meta: dict) -> None:
    (b / "bundle.json").write_text(json.dumps(meta))


def _refused(b: Path) -> BundleError:
    with pytest.raises(BundleError) as info:
        load_bundle(b, trust=DEV)
    return info.value


def test_pristine_bundle_loads(bundle: Path) -> None:
    b = load_bundle(bundle, trust=DEV)
    assert set(b.sessions) == {"head_features", "face_distance"}
    assert b.indicator == "head" and b.stage == "observe_head" and b.window == 10


def test_missing_bundle_json(bundle: Path) -> None:
    (bundle / "bundle.json").unlink()
    err = _refused(bundle)
    assert err.file.endswith("bundle.json") and "missing" in err.problem


def test_missing_graph_file(bundle: Path) -> None:
    (bundle / "face_distance.onnx").unlink()
    err = _refused(bundle)
    assert err.file.endswith("face_distance.onnx") and "missing" in err.problem


def test_wrong_hash(bundle: Path) -> None:
    path = bundle / "head_features.onnx"
    data = bytearray(path.read_bytes())
    data[-1] ^= 0x01  # flip one bit of the weights
    path.write_bytes(bytes(data))
    err = _refused(bundle)
    assert err.file.endswith("head_features.onnx") and "SHA-256" in err.problem


def test_unknown_schema_version(bundle: Path) -> None:
    meta = _meta(bundle)
    meta["schema"] = "wheelintent.bundle/9"
    _save(bundle, meta)
    err = _refused(bundle)
    assert err.file.endswith("bundle.json") and "unknown schema version" in err.problem
    assert "wheelintent.bundle/9" in str(err)


def test_input_name_differs(bundle: Path) -> None:
    meta = _meta(bundle)
    meta["graphs"][0]["inputs"][0]["name"] = "image"
    _save(bundle, meta)
    err = _refused(bundle)
    assert (
        err.file.endswith(meta["graphs"][0]["file"])
        and "inputs" in err.problem
        and "image" in err.problem
    )


def test_input_shape_differs(bundle: Path) -> None:
    meta = _meta(bundle)
    meta["graphs"][0]["inputs"][0]["shape"] = [32, 32]
    _save(bundle, meta)
    err = _refused(bundle)
    assert err.file.endswith(meta["graphs"][0]["file"]) and "shape" in err.problem


def test_input_dtype_differs(bundle: Path) -> None:
    meta = _meta(bundle)
    meta["graphs"][1]["inputs"][0]["dtype"] = "float64"
    _save(bundle, meta)
    err = _refused(bundle)
    assert err.file.endswith(meta["graphs"][1]["file"]) and "type" in err.problem


def test_output_differs(bundle: Path) -> None:
    meta = _meta(bundle)
    meta["graphs"][0]["outputs"][0]["name"] = "feats"
    _save(bundle, meta)
    err = _refused(bundle)
    assert "outputs" in err.problem


def test_schema_violation_names_the_field(bundle: Path) -> None:
    meta = _meta(bundle)
    meta["policy"]["confirm_windows"] = 0
    meta["policy"]["on_no_observation"] = "guess"
    _save(bundle, meta)
    err = _refused(bundle)
    assert err.file.endswith("bundle.json")
    assert "policy.confirm_windows" in err.problem and "policy.on_no_observation" in err.problem


def test_feature_graph_with_wrong_role(bundle: Path) -> None:
    meta = _meta(bundle)
    meta["features"]["graph"] = "face_distance"
    _save(bundle, meta)
    assert "role" in _refused(bundle).problem


def test_wrong_opset_is_refused(bundle: Path) -> None:
    import onnx

    path = bundle / "face_distance.onnx"
    model = onnx.load(path)
    model.opset_import[0].version = 18
    data = model.SerializeToString()
    path.write_bytes(data)
    meta = _meta(bundle)
    for g in meta["graphs"]:
        if g["file"] == path.name:
            g["sha256"] = hashlib.sha256(data).hexdigest()
    _save(bundle, meta)
    err = _refused(bundle)
    assert err.file.endswith("face_distance.onnx") and "opset 18" in err.problem


def test_not_json(bundle: Path) -> None:
    (bundle / "bundle.json").write_text("{not json")
    assert "not valid JSON" in _refused(bundle).problem


def test_pristine_bundle_runs(bundle: Path) -> None:
    from wheelintent.runtime.recogniser import OnnxRecogniser

    rec = OnnxRecogniser(load_bundle(bundle, trust=DEV))
    crop = np.random.default_rng(0).normal(size=(24, 24)).astype(np.float32)
    got = rec.features_of_crop(crop)
    assert got.shape == (
        9,
    )  # 7 thesis features + yaw, pitch (NaN: this bundle has no pose_net graph)
    assert np.isfinite(got[:7]).all() and np.isnan(got[7:]).all()


def test_unknown_stage_parameter_is_refused(bundle: Path) -> None:
    from wheelintent.runtime.recogniser import OnnxRecogniser

    meta = _meta(bundle)
    meta["stage"]["params"]["head"]["warp_drive"] = 9
    _save(bundle, meta)
    with pytest.raises(BundleError, match="warp_drive"):
        OnnxRecogniser(load_bundle(bundle, trust=DEV))


def test_malformed_rule_is_refused_at_load(bundle: Path) -> None:
    from wheelintent.runtime.recogniser import OnnxRecogniser

    meta = _meta(bundle)
    meta["decision"]["rules"]["rotation"]["kind"] = "astrology"
    _save(bundle, meta)
    with pytest.raises(BundleError, match="decision.rules"):
        OnnxRecogniser(load_bundle(bundle, trust=DEV))
