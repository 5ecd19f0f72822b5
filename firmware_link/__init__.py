"""The serial protocol that carries intents to the wheelchair's motor microcontroller.

See docs/PROTOCOL.md. Public API: :class:`HostLink` (host side), :class:`LinkError`,
:class:`McuSim` (simulated microcontroller), the codec (:func:`encode_frame`,
:func:`decode_frame`, :class:`FrameDecoder`) and the message types.
"""

from .codec import BadFrame, DropReason, Frame, FrameDecoder, decode_frame, encode_frame
from .faults import FaultModel, Line, new_line
from .host import HostLink, LinkError
from .mcu_sim import McuSim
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
from .ports import PtyPort, open_port

__all__ = [
    "PROTOCOL_VERSION", "Ack", "BadFrame", "Caps", "Config", "Direction", "DropReason", "Fault",
    "FaultModel", "Frame", "FrameDecoder", "Heartbeat", "Hello", "HostLink", "Intent", "Line",
    "LinkError", "McuSim", "McuState", "MsgType", "Nack", "NackReason", "PtyPort", "Speed", "Status",
    "Stop", "decode_frame", "encode_frame", "new_line", "open_port",
]
