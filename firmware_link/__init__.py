"""The serial protocol that carries intents to the wheelchair's motor microcontroller.

See docs/PROTOCOL.md. Public API: :class:`HostLink` (host side), :class:`LinkError`,
:class:`McuSim` (simulated microcontroller, imported on first use), the codec (:func:`encode_frame`,
:func:`decode_frame`, :class:`FrameDecoder`) and the message types.
"""

from __future__ import annotations

import importlib
from typing import Any

from .codec import BadFrame, DropReason, Frame, FrameDecoder, decode_frame, encode_frame
from .host import HostLink, LinkError
from .messages import (
    PROTOCOL_VERSION,
    Ack,
    Caps,
    Config,
    Direction,
    Fault,
    Heartbeat,
    Hello,
    Intent,
    McuState,
    MsgType,
    Nack,
    NackReason,
    Speed,
    Status,
    Stop,
)
from .ports import open_port

#: names imported on first use (PEP 562), so that importing the codec or the host link loads
#: neither the simulator, the fault injector nor the POSIX-only pty module
_LAZY = {
    "McuSim": ".mcu_sim",
    "FaultModel": ".faults",
    "Line": ".faults",
    "new_line": ".faults",
    "PtyPort": ".ptyport",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "PROTOCOL_VERSION",
    "Ack",
    "BadFrame",
    "Caps",
    "Config",
    "Direction",
    "DropReason",
    "Fault",
    "FaultModel",
    "Frame",
    "FrameDecoder",
    "Heartbeat",
    "Hello",
    "HostLink",
    "Intent",
    "Line",
    "LinkError",
    "McuSim",
    "McuState",
    "MsgType",
    "Nack",
    "NackReason",
    "PtyPort",
    "Speed",
    "Status",
    "Stop",
    "decode_frame",
    "encode_frame",
    "new_line",
    "open_port",
]
