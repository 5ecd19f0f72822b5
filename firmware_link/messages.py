"""The message types of the wheelintent serial protocol (docs/PROTOCOL.md section 3), as values."""

from __future__ import annotations

from dataclasses import dataclass, fields
from enum import IntEnum, IntFlag
from typing import ClassVar

PROTOCOL_VERSION = 1
SUPPORTED_VERSIONS = frozenset({1})
MAX_PAYLOAD = 48
HEADER_SIZE = 4
CRC_SIZE = 2
MIN_RAW = HEADER_SIZE + CRC_SIZE
MAX_RAW = MIN_RAW + MAX_PAYLOAD
#: Longest COBS encoding of a raw frame (without the 0x00 delimiter).
MAX_ENCODED = MAX_RAW + 1
MAX_MOTION_CLASS = 16


class MsgType(IntEnum):
    HELLO = 0x01
    HEARTBEAT = 0x02
    INTENT = 0x03
    STOP = 0x04
    CONFIG = 0x05
    CAPS = 0x81
    ACK = 0x82
    NACK = 0x83
    STATUS = 0x84


HOST_TYPES = frozenset(
    {MsgType.HELLO, MsgType.HEARTBEAT, MsgType.INTENT, MsgType.STOP, MsgType.CONFIG}
)
MCU_TYPES = frozenset({MsgType.CAPS, MsgType.ACK, MsgType.NACK, MsgType.STATUS})
ALL_TYPES = HOST_TYPES | MCU_TYPES


class Direction(IntEnum):
    STRAIGHT = 0
    LEFT = 1
    RIGHT = 2


class Speed(IntEnum):
    KEEP = 0
    FASTER = 1
    SLOWER = 2


class NackReason(IntEnum):
    BAD_VALUE = 1
    NOT_READY = 2
    STALE = 3
    NOT_TRACKING = 4
    UNSUPPORTED = 5


class McuState(IntEnum):
    NO_SESSION = 0
    IDLE = 1
    DRIVING = 2
    STOPPING = 3


class Fault(IntFlag):
    NONE = 0
    WATCHDOG = 1
    TRACKING_LOST = 2
    LOW_FRAME_RATE = 4
    STOPPED = 8
    NO_SESSION = 16


class Capability(IntFlag):
    NONE = 0
    CONFIG = 1
    STATUS = 2
    TRACKING_HEARTBEAT = 4


ALL_CAPABILITIES = int(Capability.CONFIG | Capability.STATUS | Capability.TRACKING_HEARTBEAT)


@dataclass(slots=True)
class Hello:
    TYPE: ClassVar[MsgType] = MsgType.HELLO
    min_version: int = PROTOCOL_VERSION
    max_version: int = PROTOCOL_VERSION
    capabilities: int = ALL_CAPABILITIES
    host_time_ms: int = 0


@dataclass(slots=True)
class Heartbeat:
    TYPE: ClassVar[MsgType] = MsgType.HEARTBEAT
    tracking: bool
    frame_rate_cfps: int
    host_time_ms: int


@dataclass(slots=True)
class Intent:
    TYPE: ClassVar[MsgType] = MsgType.INTENT
    direction: Direction
    speed: Speed
    confidence_e4: int
    window_timestamp_ms: int
    motion_class: str = ""


@dataclass(slots=True)
class Stop:
    TYPE: ClassVar[MsgType] = MsgType.STOP
    reason: str = ""


#: CONFIG fields in wire order: (name, struct code, lowest, highest, default). PROTOCOL.md section 3.
CONFIG_FIELDS: tuple[tuple[str, str, int, int, int], ...] = (
    ("max_level", "B", 1, 10, 5),
    ("max_speed_pm", "H", 0, 1000, 1000),
    ("max_steer_pm", "H", 0, 1000, 500),
    ("accel_pm_s", "H", 1, 5000, 400),
    ("decel_pm_s", "H", 1, 5000, 600),
    ("stop_decel_pm_s", "H", 100, 10000, 2000),
    ("steer_rate_pm_s", "H", 1, 10000, 2000),
    ("watchdog_ms", "H", 20, 500, 300),
    ("intent_max_age_ms", "H", 20, 2000, 500),
    ("steer_hold_ms", "H", 50, 10000, 1000),
    ("min_frame_rate_cfps", "H", 0, 12000, 500),
)
#: each CONFIG field's default (the fifth column): the one place the Python side states them
_CONFIG_DEFAULT = {name: default for name, _code, _lo, _hi, default in CONFIG_FIELDS}


@dataclass(slots=True)
class Config:
    TYPE: ClassVar[MsgType] = MsgType.CONFIG
    max_level: int = _CONFIG_DEFAULT["max_level"]
    max_speed_pm: int = _CONFIG_DEFAULT["max_speed_pm"]
    max_steer_pm: int = _CONFIG_DEFAULT["max_steer_pm"]
    accel_pm_s: int = _CONFIG_DEFAULT["accel_pm_s"]
    decel_pm_s: int = _CONFIG_DEFAULT["decel_pm_s"]
    stop_decel_pm_s: int = _CONFIG_DEFAULT["stop_decel_pm_s"]
    steer_rate_pm_s: int = _CONFIG_DEFAULT["steer_rate_pm_s"]
    watchdog_ms: int = _CONFIG_DEFAULT["watchdog_ms"]
    intent_max_age_ms: int = _CONFIG_DEFAULT["intent_max_age_ms"]
    steer_hold_ms: int = _CONFIG_DEFAULT["steer_hold_ms"]
    min_frame_rate_cfps: int = _CONFIG_DEFAULT["min_frame_rate_cfps"]

    def problems(self) -> list[str]:
        """Every field out of its PROTOCOL.md range, as 'field: problem' strings (empty if valid)."""
        out = []
        for name, _code, lo, hi, _default in CONFIG_FIELDS:
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or not lo <= value <= hi:
                out.append(f"{name}: {value!r} is outside {lo}..{hi}")
        if not out and self.stop_decel_pm_s < self.decel_pm_s:
            out.append(
                f"stop_decel_pm_s: {self.stop_decel_pm_s} is below decel_pm_s {self.decel_pm_s}"
            )
        return out


CONFIG_NAMES = tuple(f.name for f in fields(Config))


@dataclass(slots=True)
class Caps:
    TYPE: ClassVar[MsgType] = MsgType.CAPS
    hello_seq: int
    version: int
    min_version: int = PROTOCOL_VERSION
    max_version: int = PROTOCOL_VERSION
    capabilities: int = ALL_CAPABILITIES
    max_level: int = 5
    watchdog_ms: int = 300
    firmware: int = 1


@dataclass(slots=True)
class Ack:
    TYPE: ClassVar[MsgType] = MsgType.ACK
    acked_seq: int
    acked_type: int


@dataclass(slots=True)
class Nack:
    TYPE: ClassVar[MsgType] = MsgType.NACK
    acked_seq: int
    acked_type: int
    reason: NackReason


@dataclass(slots=True)
class Status:
    TYPE: ClassVar[MsgType] = MsgType.STATUS
    state: McuState
    speed_level: int
    max_level: int
    speed_pm: int
    steering_pm: int
    faults: int
    watchdog_trips: int
    rx_ok: int
    rx_dropped: int
    last_seq: int
    uptime_ms: int


Message = Hello | Heartbeat | Intent | Stop | Config | Caps | Ack | Nack | Status
MESSAGE_CLASSES: dict[MsgType, type] = {
    cls.TYPE: cls for cls in (Hello, Heartbeat, Intent, Stop, Config, Caps, Ack, Nack, Status)
}
