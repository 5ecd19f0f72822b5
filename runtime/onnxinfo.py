"""ONNX without the ``onnx`` package: a model file's opset imports, and the onnxruntime session options
of the runtime's small per-frame graphs (one home for the bundle loader and the face detector).

The runtime may not import ``onnx`` (a training extra), and onnxruntime does not report a
model's opset. A ModelProto is a protobuf message; its field 8 (``opset_import``) is a
repeated OperatorSetIdProto (field 1 ``domain``: string, field 2 ``version``: int64). This
walks the top-level fields only, skipping everything else by its wire type.
"""

from __future__ import annotations

import onnxruntime as ort


class OnnxFormatError(ValueError):
    """The bytes are not a well-formed protobuf message."""


def _varint(buf: bytes, pos: int) -> tuple[int, int]:
    result = shift = 0
    while True:
        if pos >= len(buf):
            raise OnnxFormatError("truncated varint")
        b = buf[pos]
        pos += 1
        result |= (b & 0x7F) << shift
        if not b & 0x80:
            return result, pos
        shift += 7
        if shift > 63:
            raise OnnxFormatError("varint longer than 10 bytes")


def _fields(buf: bytes):
    """Yield (field number, wire type, value) of a protobuf message; value bytes for wire type 2."""
    pos = 0
    while pos < len(buf):
        key, pos = _varint(buf, pos)
        number, wire = key >> 3, key & 7
        value: int | bytes
        if wire == 0:
            value, pos = _varint(buf, pos)
        elif wire == 1:
            value, pos = buf[pos : pos + 8], pos + 8
        elif wire == 2:
            n, pos = _varint(buf, pos)
            value, pos = buf[pos : pos + n], pos + n
        elif wire == 5:
            value, pos = buf[pos : pos + 4], pos + 4
        else:
            raise OnnxFormatError(f"unsupported protobuf wire type {wire}")
        if pos > len(buf):
            raise OnnxFormatError("truncated field")
        yield number, wire, value


def opset_imports(model_bytes: bytes) -> dict[str, int]:
    """The model's opset imports as ``{domain: version}`` (``""`` is the default ONNX domain)."""
    out: dict[str, int] = {}
    for number, wire, value in _fields(model_bytes):
        if number == 8 and wire == 2:
            domain, version = "", 0
            for n2, w2, v2 in _fields(value):
                if n2 == 1 and w2 == 2:
                    domain = v2.decode("utf-8")
                elif n2 == 2 and w2 == 0:
                    version = v2
            out[domain] = version
    return out


def session_options(threads: int = 1) -> ort.SessionOptions:
    """onnxruntime options for small per-frame graphs: ``threads`` intra-op threads, sequential."""
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    # no memory pattern: it plans one block for a run's intermediates per input shape and keeps it; the
    # CenterFace acquisition graph then held 28 MB after its runs instead of 17 MB, at the same speed
    # (12.9 vs 13.1 ms a 320x256 run, one core; docs/FACE_DETECTOR.md)
    opts.enable_mem_pattern = False
    opts.log_severity_level = 3
    return opts
