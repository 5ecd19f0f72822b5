"""Hypothesis strategies for the serial-protocol tests (messages with in-range fields)."""

from __future__ import annotations

from hypothesis import strategies as st

from wheelintent.firmware_link.messages import (
    CONFIG_FIELDS,
    Ack,
    Caps,
    Config,
    Direction,
    Heartbeat,
    Hello,
    Intent,
    McuState,
    Nack,
    NackReason,
    Speed,
    Status,
    Stop,
)

u8 = st.integers(0, 0xFF)
u16 = st.integers(0, 0xFFFF)
u32 = st.integers(0, 0xFFFFFFFF)
i16 = st.integers(-0x8000, 0x7FFF)
printable = st.text(st.characters(min_codepoint=0x20, max_codepoint=0x7E), max_size=16)


@st.composite
def configs(draw):
    values = {name: draw(st.integers(lo, hi)) for name, _c, lo, hi, _d in CONFIG_FIELDS}
    values["stop_decel_pm_s"] = max(values["stop_decel_pm_s"], values["decel_pm_s"])
    return Config(**values)


def messages():
    """Any valid protocol message."""
    return st.one_of(
        st.builds(Hello, u8, u8, u16, u32),
        st.builds(Heartbeat, st.booleans(), u16, u32),
        st.builds(
            Intent,
            st.sampled_from(Direction),
            st.sampled_from(Speed),
            st.integers(0, 10000),
            u32,
            printable,
        ),
        st.builds(Stop, st.text(max_size=12)),
        configs(),
        st.builds(Caps, u8, u8, u8, u8, u16, u8, u16, u16),
        st.builds(Ack, u8, u8),
        st.builds(Nack, u8, u8, st.sampled_from(NackReason)),
        st.builds(Status, st.sampled_from(McuState), u8, u8, i16, i16, u16, u16, u16, u16, u8, u32),
    )
