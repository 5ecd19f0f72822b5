"""bundle.json's JSON Schema is valid Draft 2020-12, and the runtime's own checker agrees with jsonschema."""

from __future__ import annotations

import copy
import json

import pytest

jsonschema = pytest.importorskip("jsonschema")
pytest.importorskip("onnx")

from wheelintent.export.bundle_writer import write_head_bundle  # noqa: E402
from wheelintent.export.handmade import handmade_head_state  # noqa: E402
from wheelintent.runtime.jsoncheck import check  # noqa: E402
from wheelintent.runtime.schema import BUNDLE_SCHEMA, ONNX_OPSET, SCHEMA_VERSION  # noqa: E402


@pytest.fixture(scope="module")
def meta(tmp_path_factory) -> dict:
    out = write_head_bundle(
        handmade_head_state(crop_size=24),
        tmp_path_factory.mktemp("b") / "b",
        provenance={"training_data": [{"name": "x", "sha256": "0" * 64}]},
        evaluation={"rotation_intent_accuracy": 0.9},
    )
    return json.loads((out / "bundle.json").read_text())


def test_schema_is_valid_draft_2020_12() -> None:
    jsonschema.Draft202012Validator.check_schema(BUNDLE_SCHEMA)
    assert BUNDLE_SCHEMA["properties"]["schema"]["const"] == SCHEMA_VERSION
    assert BUNDLE_SCHEMA["properties"]["onnx_opset"]["const"] == ONNX_OPSET == 17


def test_written_bundle_follows_the_schema(meta: dict) -> None:
    jsonschema.validate(meta, BUNDLE_SCHEMA)
    assert check(meta, BUNDLE_SCHEMA) == []
    assert meta["provenance"]["evaluation"] == {"rotation_intent_accuracy": 0.9}


MUTATIONS = [
    ("schema", lambda m: m.update(schema="wheelintent.bundle/0")),
    ("indicator", lambda m: m.update(indicator="foot")),
    ("opset", lambda m: m.update(onnx_opset=18)),
    ("missing policy", lambda m: m.pop("policy")),
    ("extra top-level", lambda m: m.update(surprise=1)),
    ("window", lambda m: m["frames"].update(window=1)),
    ("rate", lambda m: m["frames"].update(nominal_frame_rate=0)),
    ("image size", lambda m: m["frames"].update(image_size=[576])),
    ("hash", lambda m: m["graphs"][0].update(sha256="xyz")),
    ("role", lambda m: m["graphs"][0].update(role="oracle")),
    ("file", lambda m: m["graphs"][0].update(file="../evil.onnx")),
    ("no inputs", lambda m: m["graphs"][0].update(inputs=[])),
    ("dtype", lambda m: m["graphs"][0]["inputs"][0].update(dtype="complex")),
    (
        "command",
        lambda m: m["decision"]["commands"].update(centre={"direction": "up", "speed": "keep"}),
    ),
    ("order", lambda m: m["decision"].update(order=["sideways"])),
    ("confidence", lambda m: m["policy"].update(min_confidence=1.5)),
    ("hold/stop", lambda m: m["policy"].update(on_low_confidence="guess")),
    ("timeout", lambda m: m["policy"].update(frame_timeout_s=0)),
    ("bool is not int", lambda m: m["policy"].update(confirm_windows=True)),
    ("provenance", lambda m: m["provenance"].pop("created")),
    ("fine", lambda m: m["provenance"].update(note="free text is allowed here")),
]


@pytest.mark.parametrize("name,mutate", MUTATIONS, ids=[m[0] for m in MUTATIONS])
def test_own_checker_agrees_with_jsonschema(meta: dict, name: str, mutate) -> None:
    m = copy.deepcopy(meta)
    mutate(m)
    theirs = not jsonschema.Draft202012Validator(BUNDLE_SCHEMA).is_valid(m)
    ours = bool(check(m, BUNDLE_SCHEMA))
    assert ours == theirs
    assert ours == (name != "fine")


def test_checker_refuses_a_keyword_it_does_not_implement() -> None:
    with pytest.raises(ValueError, match="unsupported keyword"):
        check({}, {"type": "object", "oneOf": []})
