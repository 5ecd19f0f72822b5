"""Pure codec: message objects <-> framed bytes (docs/PROTOCOL.md section 2), plus a stream decoder."""

from __future__ import annotations

import struct
from collections.abc import Iterable
from dataclasses import dataclass
from enum import Enum

from .cobs import CobsError, cobs_decode, cobs_encode
from .crc import crc16
from .messages import (
    ALL_TYPES,
    CONFIG_FIELDS,
    MAX_ENCODED,
    MAX_MOTION_CLASS,
    MAX_PAYLOAD,
    MIN_RAW,
    PROTOCOL_VERSION,
    SUPPORTED_VERSIONS,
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


class DropReason(str, Enum):
    """Why a receiver dropped a frame (PROTOCOL.md section 2, receiver checks)."""

    COBS = "cobs"
    LENGTH = "length"
    CRC = "crc"
    VERSION = "version"
    TYPE = "type"
    PAYLOAD = "payload"


@dataclass(slots=True)
class Frame:
    """A frame that passed every receiver check."""

    version: int
    seq: int
    msg: Message
    crc: int


@dataclass(slots=True)
class BadFrame:
    """A dropped frame: the reason, a human detail, and the header when the CRC vouched for it."""

    reason: DropReason
    detail: str
    raw: bytes
    version: int | None = None
    type: int | None = None
    seq: int | None = None


class PayloadError(ValueError):
    """A payload has the wrong size or a field out of range for its message type."""


_HEADER = struct.Struct("<BBBB")
_CRC = struct.Struct("<H")
_HELLO = struct.Struct("<BBHI")
_HEARTBEAT = struct.Struct("<BHI")
_INTENT = struct.Struct("<BBHI")
_CONFIG = struct.Struct("<" + "".join(code for _n, code, *_ in CONFIG_FIELDS))
_CAPS = struct.Struct("<BBBBHBHH")
_ACK = struct.Struct("<BB")
_NACK = struct.Struct("<BBB")
_STATUS = struct.Struct("<BBBhhHHHHBI")
_U32 = 0xFFFFFFFF


def _check_motion_class(text: str) -> bytes:
    data = text.encode("ascii", "strict") if text.isascii() else None
    if data is None or len(data) > MAX_MOTION_CLASS or any(b < 0x20 or b > 0x7E for b in data):
        raise PayloadError(
            f"motion_class {text!r}: must be 0..{MAX_MOTION_CLASS} printable ASCII characters"
        )
    return data


def encode_payload(msg: Message) -> bytes:
    """The payload bytes of ``msg``; raise PayloadError naming the field if a value is out of range."""
    try:
        if isinstance(msg, Intent):
            if msg.direction not in (0, 1, 2):
                raise PayloadError(f"direction {msg.direction!r}: must be straight/left/right")
            if msg.speed not in (0, 1, 2):
                raise PayloadError(f"speed {msg.speed!r}: must be keep/faster/slower")
            if not 0 <= msg.confidence_e4 <= 10000:
                raise PayloadError(f"confidence_e4 {msg.confidence_e4}: must be 0..10000")
            return _INTENT.pack(
                int(msg.direction),
                int(msg.speed),
                msg.confidence_e4,
                msg.window_timestamp_ms & _U32,
            ) + _check_motion_class(msg.motion_class)
        if isinstance(msg, Heartbeat):
            return _HEARTBEAT.pack(
                1 if msg.tracking else 0, msg.frame_rate_cfps, msg.host_time_ms & _U32
            )
        if isinstance(msg, Stop):
            data = msg.reason.encode("utf-8")[:MAX_PAYLOAD]
            return data.decode("utf-8", "ignore").encode("utf-8")  # never cut a character in half
        if isinstance(msg, Status):
            return _STATUS.pack(
                int(msg.state),
                msg.speed_level,
                msg.max_level,
                msg.speed_pm,
                msg.steering_pm,
                msg.faults,
                msg.watchdog_trips & 0xFFFF,
                msg.rx_ok & 0xFFFF,
                msg.rx_dropped & 0xFFFF,
                msg.last_seq,
                msg.uptime_ms & _U32,
            )
        if isinstance(msg, Ack):
            return _ACK.pack(msg.acked_seq, msg.acked_type)
        if isinstance(msg, Nack):
            if msg.reason not in NackReason._value2member_map_:
                raise PayloadError(f"reason {msg.reason!r}: unknown NACK reason")
            return _NACK.pack(msg.acked_seq, msg.acked_type, int(msg.reason))
        if isinstance(msg, Config):
            problems = msg.problems()
            if problems:
                raise PayloadError("; ".join(problems))
            return _CONFIG.pack(*(getattr(msg, name) for name, *_ in CONFIG_FIELDS))
        if isinstance(msg, Hello):
            return _HELLO.pack(
                msg.min_version, msg.max_version, msg.capabilities, msg.host_time_ms & _U32
            )
        if isinstance(msg, Caps):
            return _CAPS.pack(
                msg.hello_seq,
                msg.version,
                msg.min_version,
                msg.max_version,
                msg.capabilities,
                msg.max_level,
                msg.watchdog_ms,
                msg.firmware,
            )
    except struct.error as exc:
        raise PayloadError(
            f"{type(msg).__name__}: a field does not fit its wire type ({exc})"
        ) from exc
    raise PayloadError(f"not a protocol message: {msg!r}")


def _exact(payload: bytes, size: int, name: str) -> None:
    if len(payload) != size:
        raise PayloadError(f"{name} payload is {len(payload)} bytes, must be {size}")


_DIRECTIONS = tuple(Direction)
_SPEEDS = tuple(Speed)
_STATES = tuple(McuState)
_PRINTABLE = bytes(range(0x20, 0x7F))


def _d_intent(payload: bytes) -> Message:
    if not 8 <= len(payload) <= 8 + MAX_MOTION_CLASS:
        raise PayloadError(
            f"INTENT payload is {len(payload)} bytes, must be 8..{8 + MAX_MOTION_CLASS}"
        )
    direction, speed, conf, ts = _INTENT.unpack_from(payload)
    if direction > 2:
        raise PayloadError(f"INTENT direction {direction} is not 0..2")
    if speed > 2:
        raise PayloadError(f"INTENT speed {speed} is not 0..2")
    if conf > 10000:
        raise PayloadError(f"INTENT confidence_e4 {conf} is above 10000")
    cls = payload[8:]
    if cls.translate(None, _PRINTABLE):
        raise PayloadError("INTENT motion_class is not printable ASCII")
    return Intent(_DIRECTIONS[direction], _SPEEDS[speed], conf, ts, cls.decode("ascii"))


def _d_heartbeat(payload: bytes) -> Message:
    _exact(payload, _HEARTBEAT.size, "HEARTBEAT")
    flags, cfps, ts = _HEARTBEAT.unpack(payload)
    if flags & 0xFE:
        raise PayloadError(f"HEARTBEAT flags 0x{flags:02x} has reserved bits set")
    return Heartbeat(flags == 1, cfps, ts)


def _d_stop(payload: bytes) -> Message:
    return Stop(payload.decode("utf-8", "replace"))


def _d_status(payload: bytes) -> Message:
    _exact(payload, _STATUS.size, "STATUS")
    values = _STATUS.unpack(payload)
    if values[0] > 3:
        raise PayloadError(f"STATUS state {values[0]} is not 0..3")
    return Status(_STATES[values[0]], *values[1:])


def _d_ack(payload: bytes) -> Message:
    _exact(payload, _ACK.size, "ACK")
    return Ack(*_ACK.unpack(payload))


def _d_nack(payload: bytes) -> Message:
    _exact(payload, _NACK.size, "NACK")
    seq, typ, reason = _NACK.unpack(payload)
    if reason not in NackReason._value2member_map_:
        raise PayloadError(f"NACK reason {reason} is unknown")
    return Nack(seq, typ, NackReason(reason))


def _d_config(payload: bytes) -> Message:
    _exact(payload, _CONFIG.size, "CONFIG")
    cfg = Config(*_CONFIG.unpack(payload))
    problems = cfg.problems()
    if problems:
        raise PayloadError("CONFIG " + "; ".join(problems))
    return cfg


def _d_hello(payload: bytes) -> Message:
    _exact(payload, _HELLO.size, "HELLO")
    return Hello(*_HELLO.unpack(payload))


def _d_caps(payload: bytes) -> Message:
    _exact(payload, _CAPS.size, "CAPS")
    return Caps(*_CAPS.unpack(payload))


_DECODERS = {
    int(MsgType.INTENT): _d_intent,
    int(MsgType.HEARTBEAT): _d_heartbeat,
    int(MsgType.STOP): _d_stop,
    int(MsgType.STATUS): _d_status,
    int(MsgType.ACK): _d_ack,
    int(MsgType.NACK): _d_nack,
    int(MsgType.CONFIG): _d_config,
    int(MsgType.HELLO): _d_hello,
    int(MsgType.CAPS): _d_caps,
}


def decode_payload(msg_type: int, payload: bytes) -> Message:
    """The message of type ``msg_type`` in ``payload``; raise PayloadError if size or a field is wrong."""
    decoder = _DECODERS.get(msg_type)
    if decoder is None:
        raise PayloadError(f"unknown message type 0x{msg_type:02x}")
    return decoder(payload)


def encode_frame(msg: Message, seq: int, version: int = PROTOCOL_VERSION) -> bytes:
    """The wire bytes of one frame: COBS(header + payload + CRC16-LE) followed by 0x00."""
    if not 0 <= seq <= 255:
        raise PayloadError(f"seq {seq}: must be 0..255")
    payload = encode_payload(msg)
    raw = _HEADER.pack(version, int(msg.TYPE), seq, len(payload)) + payload
    raw += _CRC.pack(crc16(raw))
    return cobs_encode(raw) + b"\x00"


def decode_frame(
    encoded: bytes,
    *,
    versions: frozenset[int] = SUPPORTED_VERSIONS,
    accept: frozenset[int] = ALL_TYPES,
) -> Frame | BadFrame:
    """Check and decode one COBS-encoded frame (without its delimiter), in PROTOCOL.md check order."""
    if len(encoded) > MAX_ENCODED:
        return BadFrame(
            DropReason.LENGTH, f"{len(encoded)} encoded bytes, at most {MAX_ENCODED}", encoded
        )
    try:
        raw = cobs_decode(encoded)
    except CobsError as exc:
        return BadFrame(DropReason.COBS, str(exc), encoded)
    n = len(raw)
    if n < MIN_RAW:
        return BadFrame(DropReason.LENGTH, f"frame of {n} bytes is shorter than {MIN_RAW}", encoded)
    length = raw[3]
    if length > MAX_PAYLOAD or length != n - MIN_RAW:
        return BadFrame(
            DropReason.LENGTH, f"len field {length} but {n - MIN_RAW} payload bytes", encoded
        )
    (crc,) = _CRC.unpack_from(raw, n - 2)
    if crc16(raw[: n - 2]) != crc:
        return BadFrame(DropReason.CRC, "CRC mismatch", encoded)
    version, msg_type, seq = raw[0], raw[1], raw[2]
    if version not in versions:
        return BadFrame(
            DropReason.VERSION, f"version {version} not supported", encoded, version, msg_type, seq
        )
    if msg_type not in accept:
        return BadFrame(
            DropReason.TYPE,
            f"type 0x{msg_type:02x} not accepted here",
            encoded,
            version,
            msg_type,
            seq,
        )
    try:
        msg = decode_payload(msg_type, raw[4 : n - 2])
    except PayloadError as exc:
        return BadFrame(DropReason.PAYLOAD, str(exc), encoded, version, msg_type, seq)
    return Frame(version, seq, msg, crc)


class FrameDecoder:
    """Stream decoder: feed any chunks of bytes, get whole frames and bad frames; resyncs on 0x00."""

    def __init__(
        self,
        *,
        versions: frozenset[int] = SUPPORTED_VERSIONS,
        accept: frozenset[int] = ALL_TYPES,
    ) -> None:
        self.versions = versions
        self.accept = accept
        self._buf = b""
        self._overflow = False

    def feed(self, data: bytes | bytearray) -> list[Frame | BadFrame]:
        """Decode every frame completed by ``data``; an over-long run is reported once as LENGTH."""
        out: list[Frame | BadFrame] = []
        buf = self._buf + bytes(data)
        parts = buf.split(b"\x00")
        self._buf = parts.pop()
        for part in parts:
            if self._overflow:
                self._overflow = False
                out.append(BadFrame(DropReason.LENGTH, "over-long run without a delimiter", b""))
                continue
            if part:
                out.append(decode_frame(part, versions=self.versions, accept=self.accept))
        if len(self._buf) > MAX_ENCODED:
            self._buf = b""
            self._overflow = True
        return out

    def pending(self) -> int:
        """Bytes held waiting for a delimiter."""
        return len(self._buf)


def encode_frames(items: Iterable[tuple[Message, int]]) -> bytes:
    """Concatenated wire bytes of several (message, seq) pairs."""
    return b"".join(encode_frame(m, s) for m, s in items)
