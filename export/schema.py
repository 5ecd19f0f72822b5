"""The versioned JSON Schema of ``bundle.json`` ("wheelintent.bundle/1"), as plain data.

This module is pure Python data so that the runtime (which may not import the ``onnx``
package, torch or scikit-learn) can read it: ``wheelintent.runtime.jsoncheck`` checks a
bundle against it with a small validator of the subset of JSON Schema used here, and the
test suite checks with ``jsonschema`` (a dev dependency) that the schema itself is valid
Draft 2020-12 and that both validators agree. docs/BUNDLE.md describes every field.

One schema for both indicators: the bundle *names* its indicator, its per-frame stage,
its graphs (with their roles, inputs and outputs), its feature names, its rules and its
decision order, so the hand recogniser slots in without a schema change.
"""

from __future__ import annotations

#: The schema version this package writes and the only one its runtime accepts.
SCHEMA_VERSION = "wheelintent.bundle/1"

#: The ONNX opset every graph of a bundle is written with (and the runtime checks).
ONNX_OPSET = 17
#: The ONNX IR version written with it (IR 8 is the one of opset 17; onnxruntime >= 1.14 reads it).
ONNX_IR_VERSION = 8

#: Graph roles the runtime knows. A role says what a graph is *for*; its name is free.
GRAPH_ROLES = (
    "face_distance",   # crop -> scalar distance from face space (eigenface verification, 3.2.3)
    "frame_features",  # crop -> the per-frame feature vector (features.names, in order)
    "pose_net",        # crop -> (yaw_deg, pitch_deg), the learned pose estimator (features.pose_graph)
    "pose_classifier",  # feature vector -> class label / scores (MLP, SVM, k-means: 4.3)
    "curve_classifier",  # intention curve -> class scores (a learned curve classifier)
    "template_match",  # crop -> NCC scores against stored templates (3.5, 4.3.6)
)

#: Per-frame stages the runtime knows (each a function of wheelintent.core).
STAGES = ("observe_head", "observe_hand")

_SHA256 = {"type": "string", "pattern": "^[0-9a-f]{64}$"}
_NAME = {"type": "string", "pattern": "^[A-Za-z_][A-Za-z0-9_.:-]*$"}
_DIM = {"type": ["integer", "string", "null"]}  # a size, a symbolic name, or unknown

_TENSOR = {
    "type": "object",
    "required": ["name", "dtype", "shape"],
    "additionalProperties": False,
    "properties": {
        "name": {"type": "string", "minLength": 1},
        "dtype": {"enum": ["float32", "float64", "int64", "int32", "uint8", "bool", "string"]},
        "shape": {"type": "array", "items": _DIM},
        "description": {"type": "string"},
    },
}

_GRAPH = {
    "type": "object",
    "required": ["name", "file", "sha256", "role", "inputs", "outputs"],
    "additionalProperties": False,
    "properties": {
        "name": _NAME,
        "file": {"type": "string", "pattern": "^[A-Za-z0-9_.-]+\\.onnx$"},
        "sha256": _SHA256,
        "role": {"enum": list(GRAPH_ROLES)},
        "inputs": {"type": "array", "minItems": 1, "items": _TENSOR},
        "outputs": {"type": "array", "minItems": 1, "items": _TENSOR},
        "description": {"type": "string"},
        "producer": {"type": "string"},
    },
}

_COMMAND = {
    "type": "object",
    "required": ["direction", "speed"],
    "additionalProperties": False,
    "properties": {
        "direction": {"enum": ["straight", "left", "right"]},
        "speed": {"enum": ["keep", "faster", "slower"]},
    },
}

BUNDLE_SCHEMA: dict = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "$id": "https://wheelintent.invalid/schemas/bundle-1.json",
    "title": "wheelintent bundle.json",
    "type": "object",
    "required": [
        "schema", "indicator", "onnx_opset", "frames", "stage", "graphs", "features",
        "decision", "policy", "provenance",
    ],
    "additionalProperties": False,
    "properties": {
        "schema": {"const": SCHEMA_VERSION},
        "indicator": {"enum": ["head", "hand"]},
        "onnx_opset": {"const": ONNX_OPSET},
        "frames": {
            "type": "object",
            "required": ["nominal_frame_rate", "window", "image_size"],
            "additionalProperties": False,
            "properties": {
                "nominal_frame_rate": {"type": "number", "exclusiveMinimum": 0},
                "window": {"type": "integer", "minimum": 2},
                "image_size": {
                    "type": "array", "minItems": 2, "maxItems": 2,
                    "items": {"type": "integer", "minimum": 1},
                    "description": "[height, width] of the training frames",
                },
            },
        },
        "stage": {
            "type": "object",
            "required": ["name", "params"],
            "additionalProperties": False,
            "properties": {
                "name": {"enum": list(STAGES)},
                "params": {"type": "object"},
                "face_distance_graph": {"type": ["string", "null"]},
            },
        },
        "graphs": {"type": "array", "minItems": 1, "items": _GRAPH},
        "features": {
            "type": "object",
            "required": ["graph", "names"],
            "additionalProperties": False,
            "properties": {
                "graph": _NAME,
                "pose_graph": {"type": ["string", "null"], "pattern": _NAME["pattern"],
                               "description": "a pose_net graph whose outputs follow the frame_features graph's "
                                              "in features.names; null = those names are NaN"},
                "names": {"type": "array", "minItems": 1, "items": {"type": "string", "minLength": 1}},
                "tolerance": {"type": "number", "minimum": 0},
            },
        },
        "decision": {
            "type": "object",
            "required": ["order", "rules", "commands"],
            "additionalProperties": False,
            "properties": {
                "order": {"type": "array", "minItems": 1,
                          "items": {"enum": ["rotation", "vertical"]}},
                "rules": {"type": "object"},
                "commands": {"type": "object", "additionalProperties": _COMMAND},
            },
        },
        "policy": {
            "type": "object",
            "required": ["on_no_observation", "on_low_confidence", "min_confidence",
                         "confirm_windows", "frame_timeout_s", "neutral_seconds"],
            "additionalProperties": False,
            "properties": {
                "on_no_observation": {"enum": ["stop", "hold"]},
                "on_low_confidence": {"enum": ["stop", "hold"]},
                "min_confidence": {"type": "number", "minimum": 0, "maximum": 1},
                "confirm_windows": {"type": "integer", "minimum": 1},
                "frame_timeout_s": {"type": "number", "exclusiveMinimum": 0},
                "neutral_seconds": {"type": "number", "minimum": 0},
                "refractory_windows": {"type": "integer", "minimum": 0},
                "max_box_drift": {"type": "number", "exclusiveMinimum": 0},
            },
        },
        "provenance": {
            "type": "object",
            "required": ["created", "package_version", "training_data"],
            "properties": {
                "created": {"type": "string"},
                "package_version": {"type": "string"},
                "training_data": {
                    "type": "array",
                    "items": {
                        "type": "object",
                        "required": ["name", "sha256"],
                        "properties": {"name": {"type": "string"}, "sha256": _SHA256},
                    },
                },
                "evaluation": {"type": ["object", "null"]},
                "command": {"type": "string"},
                "state_sha256": _SHA256,
            },
        },
    },
}
