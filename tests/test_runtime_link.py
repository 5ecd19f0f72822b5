"""The runtime's link sink drives the simulated motor microcontroller over an in-process line."""

from __future__ import annotations

import time

import pytest

from wheelintent.firmware_link import HostLink, McuSim, new_line
from wheelintent.runtime.safety import Command
from wheelintent.runtime.sinks import LinkSink


def wait_for(predicate, timeout: float = 2.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.005)
    return predicate()


@pytest.fixture
def link_and_sim():
    line = new_line()
    sim = McuSim(line.port("b")).start()
    link = HostLink.open(f"vline://{line.name}?end=a", ack_timeout=0.1, handshake_timeout=2.0)
    yield link, sim
    sim.close()


def frames(sink, n: int = 3) -> None:
    """A few frames 40 ms apart: heartbeats report the measured rate, so a first frame alone says 0 fps."""
    for _ in range(n):
        sink.window({"observation": {"ok": True}}, Command("none", "no_intent"), time.monotonic())
        time.sleep(0.04)


def test_intent_heartbeat_and_stop_reach_the_mcu(link_and_sim) -> None:
    link, sim = link_and_sim
    sink = LinkSink(link, 25.0)
    ok = {"observation": {"ok": True}}
    frames(sink)
    sink.window(
        ok,
        Command("drive", "confirmed", "centre_to_down", "straight", "faster", 0.9, 2),
        time.monotonic(),
    )
    assert wait_for(lambda: sim.snapshot()["level"] == 1)
    assert sink.failures == 0
    for _ in range(5):  # heartbeats keep the MCU's watchdog fed
        sink.window(ok, Command("none", "no_intent"), time.monotonic())
        time.sleep(0.04)
    assert sim.snapshot()["watchdog_trips"] == 0 and sim.snapshot()["level"] == 1
    sink.window({"observation": {"ok": False}}, Command("stop", "lost"), time.monotonic())
    assert wait_for(lambda: sim.snapshot()["level"] == 0)
    assert wait_for(
        lambda: link.stats["stop_acked"] >= 1
    )  # the confirmation, from the sender thread
    n = sink.stops
    sink.window({"observation": {"ok": False}}, Command("stop", "lost"), time.monotonic())
    assert sink.stops == n  # STOP is sent when stopping starts, not on every window
    n = link.stats["stop_acked"]
    sink.close()
    assert link.stats["stop_acked"] >= n + 1  # closing the sink stops the chair


def test_watchdog_stop_goes_over_the_link(link_and_sim) -> None:
    link, sim = link_and_sim
    sink = LinkSink(link, 25.0)
    ok = {"observation": {"ok": True}}
    frames(sink)
    sink.window(
        ok,
        Command("drive", "confirmed", "up_to_centre", "straight", "faster", 0.9, 2),
        time.monotonic(),
    )
    assert wait_for(lambda: sim.snapshot()["level"] == 1)
    before = link.stats["stop_acked"]
    sink.stop("frame_timeout")
    assert link.stats["stop_sent"] >= 1  # written before stop() returned
    assert wait_for(lambda: link.stats["stop_acked"] == before + 1)
    assert wait_for(lambda: sim.snapshot()["level"] == 0)
    sink.close()
