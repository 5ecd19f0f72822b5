"""Byte-exact test vectors (firmware_link/vectors.json, docs/PROTOCOL.md section 7): build, write, load."""

from __future__ import annotations

import json
from dataclasses import fields
from enum import Enum
from pathlib import Path
from typing import Any

from .cobs import cobs_encode
from .codec import encode_frame
from .crc import CHECK, crc16
from .messages import (
    MESSAGE_CLASSES,
    PROTOCOL_VERSION,
    Ack,
    Caps,
    Config,
    Direction,
    Heartbeat,
    Hello,
    Intent,
    McuState,
    Message,
    MsgType,
    Nack,
    NackReason,
    Speed,
    Status,
    Stop,
)

VECTORS_PATH = Path(__file__).with_name("vectors.json")
_ENUM_FIELDS: dict[str, type[Enum]] = {
    "direction": Direction,
    "speed": Speed,
    "reason": NackReason,
    "state": McuState,
}


def message_fields(msg: Message) -> dict[str, Any]:
    """The fields of ``msg`` as JSON values: enums by lower-case name, the rest as wire values."""
    out: dict[str, Any] = {}
    for f in fields(msg):
        value = getattr(msg, f.name)
        if isinstance(value, Enum) and f.name in _ENUM_FIELDS:
            value = value.name.lower()
        elif isinstance(value, bool):
            value = int(value)
        out[f.name] = value
    return out


def message_from_fields(type_name: str, values: dict[str, Any]) -> Message:
    """Rebuild a message from its type name (e.g. "INTENT") and JSON fields; KeyError names a bad key."""
    cls = MESSAGE_CLASSES[MsgType[type_name]]
    kwargs: dict[str, Any] = {}
    for f in fields(cls):
        value = values[f.name]
        if f.name in _ENUM_FIELDS and isinstance(value, str) and cls is not Stop:
            value = _ENUM_FIELDS[f.name][value.upper()]
        if f.name == "tracking":
            value = bool(value)
        kwargs[f.name] = value
    return cls(**kwargs)


def _raw_frame(
    version: int,
    msg_type: int,
    seq: int,
    payload: bytes,
    length: int | None = None,
    crc: int | None = None,
) -> bytes:
    raw = bytes([version, msg_type, seq, len(payload) if length is None else length]) + payload
    raw += (crc16(raw) if crc is None else crc).to_bytes(2, "little")
    return cobs_encode(raw) + b"\x00"


def build_vectors() -> dict[str, Any]:
    """Every vector: one or more per message type, the edge values, and frames a receiver must drop."""
    valid: list[tuple[str, Message, int]] = [
        ("hello", Hello(1, 1, 7, 1000), 0),
        ("hello_wrap_time", Hello(1, 3, 0, 0xFFFFFFFF), 255),
        ("heartbeat_tracking", Heartbeat(True, 3000, 123456), 1),
        ("heartbeat_lost", Heartbeat(False, 0, 0), 2),
        ("intent_left_faster", Intent(Direction.LEFT, Speed.FASTER, 8000, 123400, "turn_left"), 3),
        ("intent_straight_keep_noclass", Intent(Direction.STRAIGHT, Speed.KEEP, 0, 0), 4),
        (
            "intent_right_slower_max",
            Intent(Direction.RIGHT, Speed.SLOWER, 10000, 0xFFFFFFFF, "x" * 16),
            5,
        ),
        ("stop_empty", Stop(""), 6),
        ("stop_reason", Stop("user"), 7),
        ("config_default", Config(), 8),
        ("config_edges", Config(1, 0, 1000, 1, 5000, 10000, 10000, 20, 2000, 10000, 12000), 9),
        ("caps", Caps(0, 1, 1, 1, 7, 5, 300, 1), 0),
        ("caps_no_common_version", Caps(200, 0, 2, 3, 7, 5, 300, 2), 1),
        ("ack", Ack(3, MsgType.INTENT), 2),
        ("nack_stale", Nack(3, MsgType.INTENT, NackReason.STALE), 3),
        ("status_driving", Status(McuState.DRIVING, 2, 5, 400, -500, 0, 1, 1234, 5, 3, 987654), 4),
        (
            "status_stopping",
            Status(McuState.STOPPING, 0, 5, 1000, 1000, 9, 65535, 65535, 65535, 255, 0xFFFFFFFF),
            5,
        ),
        ("all_zero_payload_bytes", Heartbeat(False, 0, 0x01000000), 0),
    ]
    good_intent = encode_frame(Intent(Direction.LEFT, Speed.FASTER, 8000, 123400, "turn_left"), 3)
    hb_payload = bytes([1]) + (3000).to_bytes(2, "little") + (123456).to_bytes(4, "little")
    flipped = bytearray(good_intent)
    flipped[6] ^= 0x04
    invalid = [
        ("bad_crc", _raw_frame(1, 0x02, 1, hb_payload, crc=0x1234), "crc"),
        ("bit_flip", bytes(flipped), "crc"),
        ("bad_version", _raw_frame(2, 0x02, 1, hb_payload), "version"),
        ("unknown_type", _raw_frame(1, 0x7F, 1, hb_payload), "type"),
        ("len_field_too_big", _raw_frame(1, 0x02, 1, hb_payload, length=8), "length"),
        ("len_field_over_max", _raw_frame(1, 0x04, 1, b"a" * 7, length=200), "length"),
        ("too_short", cobs_encode(b"\x01\x02\x03\x00") + b"\x00", "length"),
        ("heartbeat_short_payload", _raw_frame(1, 0x02, 1, hb_payload[:6]), "payload"),
        (
            "intent_direction_out_of_range",
            _raw_frame(1, 0x03, 1, bytes([3, 0, 0, 0, 0, 0, 0, 0])),
            "payload",
        ),
        (
            "intent_confidence_over",
            _raw_frame(1, 0x03, 1, bytes([0, 0, 0x11, 0x27, 0, 0, 0, 0])),
            "payload",
        ),
        (
            "config_watchdog_over_500",
            _raw_frame(1, 0x05, 1, bytes.fromhex("05e803f40190015802d007d007f501f401e803f401")),
            "payload",
        ),
        ("truncated_cobs", bytes.fromhex("0c0103071101") + b"\x00", "cobs"),
        ("oversize_run", bytes([0xFF] * 60) + b"\x00", "length"),
    ]
    return {
        "protocol_version": PROTOCOL_VERSION,
        "crc": {
            "variant": "CRC-16/IBM-3740 (CCITT-FALSE): poly 0x1021, init 0xFFFF, refin false, "
            "refout false, xorout 0x0000, sent little-endian",
            "check_input": "123456789",
            "check": f"{CHECK:04x}",
        },
        "valid": [
            {
                "name": name,
                "type": msg.TYPE.name,
                "version": PROTOCOL_VERSION,
                "seq": seq,
                "fields": message_fields(msg),
                "hex": encode_frame(msg, seq).hex(),
            }
            for name, msg, seq in valid
        ],
        "invalid": [{"name": name, "hex": data.hex(), "error": err} for name, data, err in invalid],
    }


def load_vectors(path: Path = VECTORS_PATH) -> dict[str, Any]:
    """The shipped vectors.json."""
    return json.loads(Path(path).read_text(encoding="utf-8"))


def write_vectors(path: Path = VECTORS_PATH) -> None:
    """Regenerate vectors.json (run ``python -m wheelintent.firmware_link.vectors``)."""
    Path(path).write_text(json.dumps(build_vectors(), indent=1) + "\n", encoding="utf-8")


if __name__ == "__main__":  # pragma: no cover
    write_vectors()
    print(f"wrote {VECTORS_PATH}")
