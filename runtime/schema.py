"""The versioned JSON Schema of ``bundle.json`` ("wheelintent.bundle/2"), as plain data.

This module is pure Python data so that the runtime (which may not import the ``onnx``
package, torch or scikit-learn) can read it: ``wheelintent.runtime.jsoncheck`` checks a
bundle against it with a small validator of the subset of JSON Schema used here, and the
test suite checks with ``jsonschema`` (a dev dependency) that the schema itself is valid
Draft 2020-12 and that both validators agree. docs/BUNDLE.md describes every field.

One schema for both indicators: the bundle *names* its indicator, its per-frame stage,
its graphs (with their roles, inputs and outputs), its feature names, its rules and its
decision order, so the hand recogniser slots in without a schema change.

Every number has a type (``integer`` refuses 3.0 and booleans, ``number`` refuses strings
and booleans) and a range; every object lists its fields; the decision rules are typed
per kind (the kinds and keys ``wheelintent.core.decision`` reads). The runtime refuses
NaN and infinities when it parses the file, before this schema is consulted.
"""

from __future__ import annotations

from wheelintent.core.hand_orientation import CAMERA_ROTATIONS, HANDS
from wheelintent.core.intents import ROTATION_CLASSES, VERTICAL_CLASSES

#: The schema version this package writes and the only one its runtime accepts.
SCHEMA_VERSION = "wheelintent.bundle/2"

#: The ONNX opset every graph of a bundle is written with (and the runtime checks).
ONNX_OPSET = 17
#: The ONNX IR version written with it (IR 8 is the one of opset 17; onnxruntime >= 1.14 reads it).
ONNX_IR_VERSION = 8

#: Graph roles the runtime knows. A role says what a graph is *for*; its name is free.
GRAPH_ROLES = (
    "face_distance",  # crop -> scalar distance from face space (eigenface verification, 3.2.3)
    "frame_features",  # crop -> the per-frame feature vector (features.names, in order)
    "pose_net",  # crop -> (yaw_deg, pitch_deg), the learned pose estimator (features.pose_graph)
    "pose_classifier",  # feature vector -> class label / scores (MLP, SVM, k-means: 4.3)
    "curve_classifier",  # intention curve -> class scores (a learned curve classifier)
    "template_match",  # crop -> NCC scores against stored templates (3.5, 4.3.6)
    "face_pnet",  # MTCNN P-Net: image pyramid level -> face box proposals (stage observe_landmarks)
    "face_rnet",  # MTCNN R-Net: 24x24 candidates -> kept boxes
    "face_onet",  # MTCNN O-Net: 48x48 candidates -> boxes, 5 landmarks, face probability
    "face_centerface",  # CenterFace: frame -> face heatmap, sizes, offsets, 5 landmarks (acquisition)
)

#: Per-frame stages the runtime knows (each a function of wheelintent.core).
STAGES = ("observe_head", "observe_hand", "observe_landmarks")
#: stages that compute the whole feature vector themselves (no frame_features graph)
FEATURE_STAGES = ("observe_landmarks",)

#: The largest frame side (pixels) any bundle may state.
MAX_SIDE = 16384

_SHA256 = {"type": "string", "pattern": "^[0-9a-f]{64}$"}
_NAME = {"type": "string", "pattern": "^[A-Za-z_][A-Za-z0-9_.:-]*$"}
_DIM = {"type": ["integer", "string", "null"], "minimum": 0}  # a size, a symbolic name, or unknown
_SIZE = {
    "type": "array",
    "minItems": 2,
    "maxItems": 2,
    "items": {"type": "integer", "minimum": 1, "maximum": MAX_SIDE},
}


def _num(
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
) -> dict:
    """A finite number schema within [lo, hi] (open ends where asked)."""
    s: dict = {"type": "number"}
    if lo is not None:
        s["exclusiveMinimum" if lo_open else "minimum"] = lo
    if hi is not None:
        s["exclusiveMaximum" if hi_open else "maximum"] = hi
    return s


def _int(lo: int, hi: int) -> dict:
    return {"type": "integer", "minimum": lo, "maximum": hi}


def _nums(item: dict, lo: int = 1, hi: int = 64) -> dict:
    return {"type": "array", "minItems": lo, "maxItems": hi, "items": item}


_TENSOR = {
    "type": "object",
    "required": ["name", "dtype", "shape"],
    "additionalProperties": False,
    "properties": {
        "name": {"type": "string", "minLength": 1},
        "dtype": {"enum": ["float32", "float64", "int64", "int32", "uint8", "bool", "string"]},
        "shape": {"type": "array", "maxItems": 8, "items": _DIM},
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

#: the motion classes of core.intents (commands and learned classes name them)
ROTATION_MOTIONS = ROTATION_CLASSES
VERTICAL_MOTIONS = VERTICAL_CLASSES
MOTION_CLASSES = tuple(dict.fromkeys(ROTATION_MOTIONS + VERTICAL_MOTIONS))

# ---------------------------------------------------------------- stage parameters
_HEAD_PARAMS = {
    "type": "object",
    "additionalProperties": False,
    # every field: a missing one would silently become core.face.HeadParams's default and change the crops
    "required": [
        "crop_size",
        "seg_width",
        "erode_ref",
        "dilate_ref",
        "ref_width",
        "min_area_frac",
        "box_aspect",
        "face_threshold",
        "scan_shift",
        "track_margin",
        "localise",
        "illumination",
        "box_smoothing",
        "edge_margin",
    ],
    "properties": {  # core.face.HeadParams
        "crop_size": _int(8, 512),
        "seg_width": _int(16, MAX_SIDE),
        "erode_ref": _int(0, 256),
        "dilate_ref": _int(0, 256),
        "ref_width": _int(16, MAX_SIDE),
        "min_area_frac": _num(0, 1, lo_open=True, hi_open=True),
        "box_aspect": _num(0, 10, lo_open=True),
        "face_threshold": {"type": ["number", "null"], "exclusiveMinimum": 0, "maximum": 1e12},
        "scan_shift": _num(0, 1),
        "track_margin": _num(0, 10),
        "localise": {"enum": ["skin", "none"]},
        "illumination": {"enum": ["none", "log_highpass"]},
        "box_smoothing": _num(0, 1, hi_open=True),
        "edge_margin": _num(0, 0.5, hi_open=True),
    },
}
#: the stage parameter schemas by name (tests check they require every field of their dataclasses)
HEAD_PARAMS = _HEAD_PARAMS
_LEVEL = _num(0, 255)
_PROB = _num(0, 1)
#: DetectParams fields a bundle may leave out, all together (the acquisition search of session 5): MTCNN then
DETECTOR_OPTIONAL = ("acquire", "acquire_side", "acquire_threshold", "acquire_box", "acquire_onet")
#: stage observe_landmarks: core.face_detect.DetectParams, core.driver.DriverParams, core.landmark_pose method
LANDMARK_PARAMS = {
    "type": "object",
    "additionalProperties": False,
    "required": ["detector", "driver", "pose_method"],
    # every field: a missing one would silently become the dataclass default
    "properties": {
        "detector": {
            "type": "object",
            "additionalProperties": False,
            "required": [
                "min_face_frac",
                "min_face_px",
                "factor",
                "thresholds",
                "track_threshold",
                "track_crops",
                "track_jitter",
                "equalise_retry",
            ],
            "properties": {
                "min_face_frac": _num(0, 1, lo_open=True),
                "min_face_px": _num(12, MAX_SIDE),
                "factor": _num(0, 1, lo_open=True, hi_open=True),
                "thresholds": _nums(_PROB, 3, 3),
                "track_threshold": _PROB,
                "track_crops": _int(1, 7),
                "track_jitter": _num(0, 0.5),
                "equalise_retry": {"type": "boolean"},
                # optional (a bundle without them: the MTCNN cascade, as before they existed); all or none
                "acquire": {"enum": ["mtcnn", "centerface"]},
                "acquire_side": _int(32, 4096),
                "acquire_threshold": _PROB,
                "acquire_box": _nums(_num(-2, 2), 3, 3),
                "acquire_onet": _PROB,
            },
            "if": {"required": ["acquire"]},
            "then": {"required": list(DETECTOR_OPTIONAL)},
        },
        "driver": {
            "type": "object",
            "additionalProperties": False,
            "required": [
                "redetect_every",
                "calib_frames",
                "max_shift",
                "max_size_ratio",
                "max_step_ratio",
                "max_step_shift",
                "dominance",
                "edge_margin",
                "reanchor_iou",
                "min_driver_frac",
            ],
            "properties": {
                "redetect_every": _int(0, 100000),
                "calib_frames": _int(1, 1000),
                "max_shift": _num(0, 100, lo_open=True),
                "max_size_ratio": _num(1, 100),
                "max_step_ratio": _num(1, 100),
                "max_step_shift": _num(0, 100, lo_open=True),
                "dominance": _num(1, 100),
                "edge_margin": _num(-1, 0.5),
                "reanchor_iou": _PROB,
                "min_driver_frac": _num(0, 1),
            },
        },
        "pose_method": {"enum": ["ratio", "eyes", "pnp"]},
        # optional (a bundle without it: pitch alone): the eye line's lift added to the pitch curve
        "lift_gain": _num(0, 5),
        # optional (without it: no check): a turn whose eyes travel less than this x its yaw change is unsure
        "turn_travel_ratio": _num(0, 5),
        # optional (without it: no check): a nod whose eye line travels less than this x its pitch change is unsure
        "nod_travel_ratio": _num(0, 5),
        # optional (without it: no check): a turn (nod) whose eyes travel more than this x its angle change is the
        # body carrying the head across the view, not a head motion
        "turn_travel_max": _num(0, 50),
        "nod_travel_max": _num(0, 50),
        # optional (without it: 0, off): the yaw about the camera's axis, focal length = this x the longer side
        "bearing_focal": _num(0, 5),
    },
}


#: stage observe_hand: core.hand.HandParams (every field: a missing one would become the dataclass default)
HAND_PARAMS = {
    "type": "object",
    "additionalProperties": False,
    "required": [
        "seg_width",
        "dilate_ref",
        "ref_width",
        "hand_length_frac",
        "min_area_frac",
        "second_frac",
        "crop_width_frac",
        "crop_height_frac",
        "crop_size",
        "track_margin",
        "edge_margin",
    ],
    "properties": {
        "seg_width": _int(32, MAX_SIDE),
        "dilate_ref": _int(0, 256),
        "ref_width": _int(16, MAX_SIDE),
        "hand_length_frac": _num(0.02, 1),
        "min_area_frac": _num(0, 1, lo_open=True, hi_open=True),
        "second_frac": _num(0, 1, lo_open=True),
        "crop_width_frac": _num(0, 10, lo_open=True),
        "crop_height_frac": _num(0, 10, lo_open=True),
        "crop_size": _nums(_int(16, 512), 2, 2),
        "track_margin": _num(0, 10),
        "edge_margin": _num(0, 0.5, hi_open=True),
    },
}
#: stage observe_hand: core.skin_calibration.CalibrationParams (the user's skin colour from a box at start-up)
CALIBRATION_PARAMS = {
    "type": "object",
    "additionalProperties": False,
    "required": [
        "enabled",
        "box",
        "seconds",
        "bins",
        "ratio",
        "smooth",
        "y_range",
        "min_box_share",
        "max_outside_share",
        "adapt_rate",
        "adapt_every",
        "max_adapt",
    ],
    "properties": {
        "enabled": {"type": "boolean"},
        "box": _nums(_num(0, 1), 4, 4),
        "seconds": _num(0, 60, lo_open=True),
        "bins": _int(8, 256),
        "ratio": _num(0, 1000, lo_open=True),
        "smooth": _num(0, 16),
        "y_range": _nums(_num(0, 255), 2, 2),
        "min_box_share": _num(0, 1),
        "max_outside_share": _num(0, 1),
        "adapt_rate": _num(0, 1),
        "adapt_every": _int(1, 100000),
        "max_adapt": _num(0, 1),
    },
}


#: stage observe_hand: runtime/hand_stage.py's size-jump limit (absent in older bundles: its default)
STABILITY_PARAMS = {
    "type": "object",
    "additionalProperties": False,
    "required": ["max_size_step"],
    "properties": {"max_size_step": _num(0, 10, lo_open=True)},
}


#: stage observe_hand: core.hand_orientation.Orientation, which hand and how the camera is turned
#: (absent in older bundles: right, 0)
ORIENTATION_PARAMS = {
    "type": "object",
    "additionalProperties": False,
    "required": ["hand", "camera_rotation"],
    "properties": {
        "hand": {"enum": list(HANDS)},
        "camera_rotation": {"enum": list(CAMERA_ROTATIONS)},
    },
}


def _when(key: str, value: str, then: dict) -> dict:
    """``if`` the object's ``key`` is ``value`` ``then`` it follows ``then``."""
    return {
        "if": {"type": "object", "required": [key], "properties": {key: {"const": value}}},
        "then": then,
    }


def _obj(required: list[str], props: dict) -> dict:
    return {
        "type": "object",
        "required": required,
        "additionalProperties": False,
        "properties": props,
    }


_SKIN = {
    "type": ["object", "null"],
    "required": ["kind", "params"],
    "additionalProperties": False,
    "properties": {
        "kind": {"enum": ["ycrcb_rule", "hsv_hist", "adaboost"]},
        "params": {"type": "object"},
    },
    "allOf": [
        _when(
            "kind",
            "ycrcb_rule",
            {
                "properties": {
                    "params": _obj(
                        ["cr_min", "cr_max", "cb_min", "cb_max"],
                        {"cr_min": _LEVEL, "cr_max": _LEVEL, "cb_min": _LEVEL, "cb_max": _LEVEL},
                    )
                }
            },
        ),
        _when(
            "kind",
            "hsv_hist",
            {
                "properties": {
                    "params": _obj(
                        ["bins", "h_freq", "s_freq", "threshold"],
                        {
                            "bins": _int(1, 256),
                            "h_freq": _nums(_num(0), 1, 256),
                            "s_freq": _nums(_num(0), 1, 256),
                            "threshold": _num(0),
                        },
                    )
                }
            },
        ),
        _when(
            "kind",
            "adaboost",
            {
                "properties": {
                    "params": _obj(
                        ["intervals"],
                        {
                            "intervals": _nums(
                                _obj(
                                    ["y_min", "y_max", "discs", "alpha"],
                                    {
                                        "y_min": _num(0, 256),
                                        "y_max": _num(0, 256),
                                        "discs": _nums(_nums(_num(-1e6, 1e6), 3, 3), 0, 4096),
                                        "alpha": _nums(_num(-1e6, 1e6), 0, 4096),
                                    },
                                ),
                                0,
                                256,
                            )
                        },
                    )
                }
            },
        ),
    ],
}

# ---------------------------------------------------------------- decision rules (core.decision)
_TENDENCY = {"enum": ["printed", "robust"]}
_N_END = _int(1, 50)
_FEATURE_LEVEL = _num(-1e6, 1e6)
_DEG = _num(-180, 180)
_TAU = _num(0, 90, lo_open=True)  # degrees; 0 would make every jitter a motion


def _angle_rule(family: str, feature: str, other: str | None) -> dict:
    props = {
        "kind": {"const": "angle"},
        "family": {"const": family},
        "feature": {"const": feature},
        "tendency": {"const": "robust"},
        "tau": _TAU,
        "tau_learned": _num(0, 90),
        "tau_floor": _num(0, 90),
        "centre_level": _DEG,
        "n_end": _N_END,
        "pose_threshold": _num(0, 90, lo_open=True),
    }
    if other:
        props.update(other_feature={"enum": [other, None]}, dominance=_num(0, 10))
    return _obj(["kind", "family", "feature", "tau", "tau_floor", "centre_level", "n_end"], props)


#: the hand's rotation rule (stage observe_hand): the angle rule on the hand-height curve, times its learned sign
#: (core.hand_decision, docs/HAND_METHODS.md "height"); tau and levels in units of Hp, not degrees
_HAND_HEIGHT_RULE = _obj(
    ["kind", "family", "feature", "sign", "tau", "tau_floor", "centre_level", "n_end"],
    {
        "kind": {"const": "angle"},
        "family": {"const": "rotation"},
        "feature": {"const": "hand_height"},
        "sign": {"type": "number", "enum": [1, -1]},
        "tendency": {"const": "robust"},
        "tau": _num(0, 10, lo_open=True),
        "tau_floor": _num(0, 10),
        "centre_level": _num(-10, 10),
        "n_end": _N_END,
        "pose_threshold": _num(0, 10, lo_open=True),
    },
)
#: the hand's vertical rule: the ellipse mask (eq 4-33) and the rebuilt rule 4-35 on phi (radians)
_ELLIPSE_RULE = _obj(
    ["kind", "centre_level", "lambda1", "lambda2", "tendency"],
    {
        "kind": {"const": "ellipse"},
        "centre_level": _num(-1.6, 1.6),
        "lambda1": _num(0, 1.6),
        "lambda2": _num(0, 1.6, lo_open=True),
        "tendency": _TENDENCY,
        "dominance": _num(0, 100),
    },
)


def _learned_rule(classes: tuple[str, ...]) -> dict:
    return _obj(
        ["kind", "graph", "classes", "min_confidence"],
        {
            "kind": {"const": "learned"},
            "graph": _NAME,
            "classes": {
                "type": "array",
                "minItems": 2,
                "maxItems": len(classes),
                "items": {"enum": list(classes)},
            },
            "min_confidence": _num(0, 1),
        },
    )


_ROT_COMMON = {
    "feature": {"enum": ["cog", "intercept"]},
    "tendency": _TENDENCY,
    "centre_level": _FEATURE_LEVEL,
    "n_end": _N_END,
}
ROTATION_RULE = {
    "type": "object",
    "required": ["kind"],
    "properties": {"kind": {"enum": ["mean", "gauss", "deadband", "angle", "learned"]}},
    "allOf": [
        _when(
            "kind",
            "mean",
            _obj(
                ["kind", "feature", "tendency", "groups", "mu", "centre_level", "n_end"],
                {
                    **_ROT_COMMON,
                    "kind": {"const": "mean"},
                    "groups": _nums({"enum": ["straight", "right", "left"]}, 2, 3),
                    "mu": _nums(_FEATURE_LEVEL, 2, 3),
                    "sigma": _nums(_num(0, 1e6), 2, 3),
                },
            ),
        ),
        _when(
            "kind",
            "gauss",
            _obj(
                ["kind", "feature", "tendency", "groups", "mu", "sigma", "centre_level", "n_end"],
                {
                    **_ROT_COMMON,
                    "kind": {"const": "gauss"},
                    "groups": _nums({"enum": ["straight", "right", "left"]}, 2, 3),
                    "mu": _nums(_FEATURE_LEVEL, 2, 3),
                    "sigma": _nums(_num(0, 1e6, lo_open=True), 2, 3),
                },
            ),
        ),
        _when(
            "kind",
            "deadband",
            _obj(
                ["kind", "feature", "tendency", "deadband", "right_sign", "centre_level", "n_end"],
                {
                    **_ROT_COMMON,
                    "kind": {"const": "deadband"},
                    "deadband": _num(0, 1e6, lo_open=True),
                    "right_sign": {"type": "number", "enum": [1, -1]},
                },
            ),
        ),
        _when(
            "kind",
            "angle",
            {
                "type": "object",
                "required": ["feature"],
                "properties": {"feature": {"enum": ["yaw", "hand_height"]}},
                "allOf": [
                    _when("feature", "yaw", _angle_rule("rotation", "yaw", "pitch")),
                    _when("feature", "hand_height", _HAND_HEIGHT_RULE),
                ],
            },
        ),
        _when("kind", "learned", _learned_rule(ROTATION_MOTIONS)),
    ],
}
VERTICAL_RULE = {
    "type": ["object", "null"],
    "required": ["kind"],
    "properties": {"kind": {"enum": ["towards", "mean", "angle", "learned", "ellipse"]}},
    "allOf": [
        _when(
            "kind",
            "towards",
            _obj(
                ["kind", "tendency", "lambda"],
                {
                    "kind": {"const": "towards"},
                    "tendency": _TENDENCY,
                    "lambda": _num(0, 1e6, lo_open=True),
                },
            ),
        ),
        _when(
            "kind",
            "mean",
            _obj(
                ["kind", "tendency", "classes", "mu", "scale"],
                {
                    "kind": {"const": "mean"},
                    "tendency": _TENDENCY,
                    "classes": _nums({"enum": list(VERTICAL_MOTIONS)}, 2, 5),
                    "mu": _nums(_nums(_FEATURE_LEVEL, 3, 3), 2, 5),
                    "scale": _nums(_num(0, 1e6), 3, 3),
                },
            ),
        ),
        _when("kind", "angle", _angle_rule("vertical", "pitch", "yaw")),
        _when("kind", "learned", _learned_rule(VERTICAL_MOTIONS)),
        _when("kind", "ellipse", _ELLIPSE_RULE),
    ],
}
#: the confidence table (hand and landmark head bundles; core.decision.calibrated_confidence): logistic per kind
_COEF = _nums(_num(-100, 100), 2, 2)
CONFIDENCE_TABLE = {
    "type": "object",
    "additionalProperties": False,
    "required": [
        "still"
    ],  # a kind left out keeps its rule's margin (core.decision.calibrate_decision)
    "properties": {
        "still": _COEF,
        "rotation": _COEF,
        "vertical": _COEF,
        "fitted_on": {"type": "string"},
    },
}
_RULES = _obj(
    ["rotation"],
    {
        "rotation": ROTATION_RULE,
        "vertical": VERTICAL_RULE,
        "confidence": CONFIDENCE_TABLE,
        "chosen": {
            "type": "object",
            "additionalProperties": False,
            "properties": {
                "rotation": {"type": ["string", "null"]},
                "vertical": {"type": ["string", "null"]},
            },
        },
    },
)

# ---------------------------------------------------------------- behavioural self-test
SELFTEST_SCHEMA = _obj(
    ["crops", "windows"],
    {
        "description": {"type": "string"},
        "source": {"type": "string"},
        "crops": _obj(
            ["dtype", "shape", "data"],
            {
                "dtype": {"enum": ["float16", "uint8"]},
                "shape": _nums(_int(1, 512), 3, 4),
                "data": {"type": "string", "pattern": "^[A-Za-z0-9+/]*={0,2}$"},
            },
        ),
        "windows": {
            "type": "array",
            "minItems": 3,
            "maxItems": 32,
            "items": _obj(
                ["name", "frames", "expect"],
                {
                    "name": {"type": "string", "minLength": 1},
                    "frames": _nums(_int(0, 1023), 2, 1000),
                    "expect": _COMMAND,
                },
            ),
        },
    },
)

BUNDLE_SCHEMA: dict = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "$id": "https://wheelintent.invalid/schemas/bundle-2.json",
    "title": "wheelintent bundle.json",
    "type": "object",
    "required": [
        "schema",
        "indicator",
        "onnx_opset",
        "frames",
        "stage",
        "graphs",
        "features",
        "decision",
        "policy",
        "selftest",
        "provenance",
    ],
    "additionalProperties": False,
    "properties": {
        "schema": {"const": SCHEMA_VERSION},
        "indicator": {"enum": ["head", "hand"]},
        "onnx_opset": {"const": ONNX_OPSET},
        "frames": {
            "type": "object",
            "required": ["nominal_frame_rate", "window", "image_size", "min_face_px", "frame_size"],
            "additionalProperties": False,
            "properties": {
                "nominal_frame_rate": _num(0, 1000, lo_open=True),
                "window": _int(2, 1000),
                "image_size": {**_SIZE, "description": "[height, width] of the training frames"},
                "min_face_px": {
                    **_int(1, MAX_SIDE),
                    "description": "the smallest face box side (pixels) the bundle measures",
                },
                "frame_size": _obj(["min", "max"], {"min": _SIZE, "max": _SIZE}),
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
            "allOf": [
                _when(
                    "name",
                    "observe_head",
                    {
                        "properties": {
                            "params": _obj(["head"], {"head": _HEAD_PARAMS, "skin": _SKIN})
                        }
                    },
                ),
                _when(
                    "name",
                    "observe_hand",
                    {
                        "properties": {
                            "params": _obj(
                                ["hand", "calibration"],
                                {
                                    "hand": HAND_PARAMS,
                                    "skin": _SKIN,
                                    "calibration": CALIBRATION_PARAMS,
                                    "stability": STABILITY_PARAMS,
                                    "orientation": ORIENTATION_PARAMS,
                                },
                            )
                        }
                    },
                ),
                _when("name", "observe_landmarks", {"properties": {"params": LANDMARK_PARAMS}}),
            ],
        },
        "graphs": {"type": "array", "minItems": 1, "maxItems": 32, "items": _GRAPH},
        "features": {
            "type": "object",
            "required": ["names"],
            "additionalProperties": False,
            "properties": {
                "graph": {
                    **_NAME,
                    "description": "the frame_features graph; absent for a stage that computes "
                    "the features itself (FEATURE_STAGES)",
                },
                "pose_graph": {
                    "type": ["string", "null"],
                    "pattern": _NAME["pattern"],
                    "description": "a pose_net graph whose outputs follow the frame_features graph's "
                    "in features.names; null = those names are NaN",
                },
                "names": {
                    "type": "array",
                    "minItems": 1,
                    "items": {"type": "string", "minLength": 1},
                },
                "tolerance": _num(0, 1),
            },
        },
        "decision": {
            "type": "object",
            "required": ["order", "rules", "commands"],
            "additionalProperties": False,
            "properties": {
                "order": {
                    "type": "array",
                    "minItems": 1,
                    "maxItems": 2,
                    "items": {"enum": ["rotation", "vertical"]},
                },
                "rules": _RULES,
                "commands": _obj(list(MOTION_CLASSES), {c: _COMMAND for c in MOTION_CLASSES}),
            },
        },
        "policy": {
            "type": "object",
            "required": [
                "on_no_observation",
                "on_low_confidence",
                "min_confidence",
                "confirm_windows",
                "frame_timeout_s",
                "neutral_seconds",
            ],
            "additionalProperties": False,
            "properties": {
                "on_no_observation": {"enum": ["stop", "hold"]},
                "on_low_confidence": {"enum": ["stop", "hold"]},
                "min_confidence": _num(0, 1),
                "confirm_windows": _int(1, 100),
                "frame_timeout_s": _num(0, 10, lo_open=True),
                "neutral_seconds": _num(0, 60),
                "refractory_windows": _int(0, 1000),
                "max_box_drift": _num(0, 10, lo_open=True),
            },
        },
        "selftest": SELFTEST_SCHEMA,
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
                "upgraded": {"type": "string"},
            },
        },
    },
}
