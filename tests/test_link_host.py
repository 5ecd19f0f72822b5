"""HostLink against the simulated microcontroller over a pty pair and over an in-process line;
plus loop://. Real time, generous bounds: the measured figures are printed (run with -s)."""

from __future__ import annotations

import math
import time

import pytest

from wheelintent.firmware_link import HostLink, LinkError, McuSim, PtyPort, new_line
from wheelintent.firmware_link.codec import FrameDecoder
from wheelintent.firmware_link.faults import FaultModel, FaultyPort
from wheelintent.firmware_link.messages import (
    Ack,
    Config,
    Fault,
    Heartbeat,
    Intent,
    McuState,
    MsgType,
    Stop,
)

FAST = {"ack_timeout": 0.1, "retries": 3, "handshake_timeout": 2.0}


def wait_for(predicate, timeout=2.0, step=0.005):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(step)
    return predicate()


class Transport:
    """A started McuSim and the URL a host opens to reach it; ``set_mcu_faults`` spoils what the
    MCU sends (a FaultyPort on the pty, the line's own fault model on a vline)."""

    def __init__(self, kind: str, **sim_kwargs) -> None:
        self.kind = kind
        self.line = None
        self.pty = None
        if kind == "pty":
            self.pty = PtyPort()
            self.faulty = FaultyPort(self.pty, FaultModel(active=False))
            self.sim = McuSim(self.faulty, **sim_kwargs).start()
            self.url = self.pty.slave_path
        else:
            self.line = new_line()
            self.sim = McuSim(self.line.port("b"), **sim_kwargs).start()
            self.url = f"vline://{self.line.name}?end=a"

    def set_mcu_faults(self, model):
        if self.line is not None:
            self.line.set_faults("b", model)
        else:
            self.faulty.model = model or FaultModel(active=False)

    def close(self) -> None:
        self.sim.close()
        if self.pty:
            self.pty.close()
        if self.line:
            self.line.close()

    def applied(self, kind):
        with self.sim._lock:
            return [m for _t, _s, m in self.sim.applied if isinstance(m, kind)]


@pytest.fixture(params=["pty", "vline"])
def transport(request):
    t = Transport(request.param)
    yield t
    t.close()


@pytest.fixture
def vline():
    t = Transport("vline")
    yield t
    t.close()


def test_handshake_and_every_message(transport):
    with HostLink.open(transport.url, **FAST) as link:
        assert link.is_up and link.down_reason == ""
        assert transport.sim.session
        assert link.send_config(max_level=3, watchdog_ms=400)
        assert transport.sim.config.max_level == 3 and transport.sim.config.watchdog_ms == 400
        assert link.config.max_level == 3
        link.heartbeat(True, 29.97)
        assert wait_for(lambda: transport.applied(Heartbeat))
        assert transport.applied(Heartbeat)[-1].frame_rate_cfps == 2997
        now = time.monotonic()
        assert link.send_intent("left", "faster", 0.87, "turn_left", now - 0.04)
        [intent] = transport.applied(Intent)
        assert (intent.direction.name, intent.speed.name, intent.confidence_e4, intent.motion_class) == (
            "LEFT", "FASTER", 8700, "turn_left")
        assert intent.window_timestamp_ms == int(round((now - 0.04) * 1000)) & 0xFFFFFFFF
        assert transport.sim.level == 1
        status = link.wait_status(1.0)
        assert wait_for(lambda: link.last_status is not None and link.last_status.speed_level == 1)
        assert status is not None and link.last_status.state is McuState.DRIVING
        link.stop("test")
        assert transport.sim.level == 0 and transport.sim.faults & Fault.STOPPED
        assert transport.applied(Stop)[-1] == Stop("test")
        assert link.stats["stop_acked"] == 1
    assert wait_for(lambda: transport.applied(Stop)[-1] == Stop("host closing"))


def test_loop_url_has_no_microcontroller_and_says_so():
    t0 = time.monotonic()
    with pytest.raises(LinkError, match="no answer to HELLO on loop://") as err:
        HostLink.open("loop://", handshake_timeout=0.3)
    assert time.monotonic() - t0 < 2.0
    assert "bad: {'type'" in str(err.value)  # it heard its own HELLOs echoed: host types are refused


def test_open_reports_a_missing_port_clearly():
    with pytest.raises(LinkError, match="cannot open serial port '/dev/nonexistent-wheelintent'"):
        HostLink.open("/dev/nonexistent-wheelintent")


def test_no_common_version_is_a_clear_link_error():
    t = Transport("vline", min_version=2, max_version=3)
    try:
        with pytest.raises(LinkError, match=r"no common protocol version: host speaks 1..1, MCU 2..3"):
            HostLink.open(t.url, **FAST)
    finally:
        t.close()


class DropAcks(FaultModel):
    """Drops the next ``count`` ACK frames of ``acked_type`` (then passes everything)."""

    def __init__(self, count: int, acked_type: MsgType = MsgType.INTENT) -> None:
        super().__init__()
        self.count = count
        self.acked_type = acked_type
        self.decoder = FrameDecoder()

    def apply(self, data, now):
        for r in self.decoder.feed(data):
            msg = getattr(r, "msg", None)
            if self.count and isinstance(msg, Ack) and msg.acked_type == self.acked_type:
                self.count -= 1
                self.injected["drop"] += 1
                return []
        return [(now, data)]


def test_lost_acks_are_retried_with_the_same_seq_and_applied_once(transport):
    with HostLink.open(transport.url, **FAST) as link:
        link.heartbeat(True, 30)
        transport.set_mcu_faults(DropAcks(2))
        t0 = time.perf_counter()
        assert link.send_intent("straight", "faster", 0.9, "nod", time.monotonic())
        took = time.perf_counter() - t0
        print(f"\nINTENT ACKed on the 3rd attempt after {took * 1000:.0f} ms (ack_timeout 100 ms)")
        assert link.stats["retries"] >= 2  # more only if an ACK took > 100 ms on a loaded machine
        assert wait_for(lambda: transport.sim.ignored["duplicate"] == link.stats["retries"])
        assert len(transport.applied(Intent)) == 1 and transport.sim.level == 1
        assert 0.15 <= took < 1.0


def test_config_is_retried_too_and_applies_only_once_acked(transport):
    with HostLink.open(transport.url, **FAST) as link:
        transport.set_mcu_faults(DropAcks(1, MsgType.CONFIG))
        assert link.send_config(max_level=4)
        assert link.stats["retries"] >= 1 and len(transport.applied(Config)) == 1
        transport.set_mcu_faults(DropAcks(10, MsgType.CONFIG))
        assert not link.send_config(max_level=2)
        assert link.config.max_level == 4  # the host does not believe an un-ACKed CONFIG
        assert not link.is_up


def test_retries_exhausted_send_stop_mark_down_then_recover(transport):
    with HostLink.open(transport.url, **FAST) as link:
        link.heartbeat(True, 30)
        assert link.send_intent("straight", "faster", 0.9, "nod", time.monotonic())
        transport.set_mcu_faults(FaultModel(drop=1.0))  # the MCU is heard no more
        time.sleep(0.01)
        t0 = time.perf_counter()
        assert not link.send_intent("straight", "faster", 0.9, "nod", time.monotonic())
        took = time.perf_counter() - t0
        print(f"\nINTENT given up after {took * 1000:.0f} ms (4 attempts x 100 ms), link: {link.down_reason}")
        assert not link.is_up and "no ACK for INTENT after 4 attempt(s)" in link.down_reason
        assert 0.35 <= took < 2.0
        assert wait_for(lambda: transport.applied(Stop) and transport.applied(Stop)[-1] == Stop("link down"))
        assert transport.sim.level == 0
        assert not link.send_intent("straight", "faster", 0.9, "nod", time.monotonic())  # refused, no wait
        transport.set_mcu_faults(None)  # the line heals
        t0 = time.monotonic()
        assert wait_for(lambda: (link.heartbeat(True, 30), link.is_up)[1], timeout=3.0, step=0.02)
        print(f"link back up {time.monotonic() - t0:.2f} s after the line healed")
        assert link.stats["reconnects"] == 1 and transport.sim.level == 0
        time.sleep(0.01)
        assert link.send_intent("straight", "faster", 0.9, "nod", time.monotonic())


def test_mcu_reset_is_detected_by_nack_not_ready_and_the_link_reconnects(vline):
    with HostLink.open(vline.url, **FAST) as link:
        with vline.sim._lock:
            vline.sim._reset_session(session=False)  # as if the microcontroller rebooted
        assert not link.send_intent("straight", "keep", 0.9, "nod", time.monotonic())
        assert link.stats["nack_not_ready"] == 1 and not link.is_up
        assert wait_for(lambda: (link.heartbeat(True, 30), link.is_up)[1], timeout=3.0, step=0.02)
        assert vline.sim.session


def test_reconnect_re_applies_the_hosts_config_before_driving(vline):
    with HostLink.open(vline.url, **FAST) as link:
        assert link.send_config(max_speed_pm=300, max_level=3)
        with vline.sim._lock:
            vline.sim._reset_session(session=False)  # reboot: the MCU is back on full-speed defaults
        assert not link.send_intent("straight", "faster", 0.9, "nod", time.monotonic())
        assert wait_for(lambda: (link.heartbeat(True, 30), link.is_up)[1], timeout=3.0, step=0.02)
        assert vline.sim.config.max_speed_pm == 300 and vline.sim.config.max_level == 3
        assert link.config == vline.sim.config


def test_silence_from_the_mcu_marks_the_link_down(vline):
    link = HostLink.open(vline.url, silence_timeout=0.4, **FAST)
    try:
        assert link.is_up
        vline.sim.close()  # stops answering and reporting STATUS
        assert wait_for(lambda: not link.is_up, timeout=3.0)
        assert "nothing received from the MCU" in link.down_reason
        t0 = time.perf_counter()
        link.stop("no answer")  # always sendable: returns, never raises
        assert time.perf_counter() - t0 < 2.0
    finally:
        link.close()


def test_bad_arguments_are_refused_with_the_field_named(vline):
    with HostLink.open(vline.url, **FAST) as link:
        now = time.monotonic()
        for kwargs, field in [
            ({"direction": "up"}, "direction"), ({"speed": "fast"}, "speed"),
            ({"confidence": 1.5}, "confidence"), ({"confidence": math.nan}, "confidence"),
            ({"motion_class": "x" * 17}, "motion_class"), ({"window_timestamp": time.time()}, "time.monotonic"),
        ]:
            args = {"direction": "left", "speed": "keep", "confidence": 0.5, "motion_class": "nod",
                    "window_timestamp": now, **kwargs}
            with pytest.raises(ValueError, match=field):
                link.send_intent(**args)
        with pytest.raises(ValueError, match="unknown CONFIG field"):
            link.send_config(top_speed=3)
        with pytest.raises(ValueError, match="watchdog_ms"):
            link.send_config(watchdog_ms=2000)
        with pytest.raises(ValueError, match="frame_rate"):
            link.heartbeat(True, -1.0)
        assert not vline.applied(Intent)


def test_a_stale_window_is_not_even_sent(vline):
    with HostLink.open(vline.url, **FAST) as link:
        assert not link.send_intent("left", "faster", 0.9, "nod", time.monotonic() - 0.8)
        assert link.stats["intent_refused_stale"] == 1
        time.sleep(0.05)
        assert not vline.applied(Intent) and link.is_up


def test_watchdog_stops_the_chair_within_its_deadline_over_a_pty():
    t = Transport("pty")
    try:
        with HostLink.open(t.url, **FAST) as link:
            assert link.config.watchdog_ms == 300
            link.heartbeat(True, 50)
            for _ in range(5):
                time.sleep(0.02)
                link.heartbeat(True, 50)
                assert link.send_intent("straight", "faster", 0.9, "nod", time.monotonic())
            end = time.monotonic() + 1.0
            while time.monotonic() < end:  # the perception loop at 50 Hz
                link.heartbeat(True, 50)
                time.sleep(0.02)
            speed = t.sim.speed
            assert t.sim.watchdog_trips == 0 and speed > 0
            last_beat = time.monotonic()
            assert wait_for(lambda: t.sim.trips and t.sim.trips[-1].standstill is not None, timeout=3.0)
            trip = t.sim.trips[-1]
            print(f"\npty: watchdog tripped {trip.trip_delay * 1000:.1f} ms after the last heartbeat "
                  f"(limit 300 ms), chair standing {trip.stop_delay * 1000:.1f} ms after it "
                  f"(from {trip.speed_at_trip:.0f} pm at 2000 pm/s)")
            assert trip.last_feed <= last_beat
            assert 0.300 <= trip.trip_delay <= 0.300 + 0.2
            assert trip.stop_delay <= 0.300 + trip.speed_at_trip / 2000 + 0.2
            assert t.sim.watchdog_trips == 1 and t.sim.level == 0
            assert wait_for(lambda: link.last_status.faults & Fault.WATCHDOG, timeout=1.0)
    finally:
        t.close()


def test_stop_goes_out_at_once_while_another_thread_waits_for_an_ack(vline):
    import threading

    with HostLink.open(vline.url, **FAST) as link:
        link.heartbeat(True, 30)
        vline.line.set_faults("b", DropAcks(100))  # INTENT ACKs never arrive: 4 x 100 ms of retries
        result = {}
        worker = threading.Thread(target=lambda: result.setdefault(
            "ok", link.send_intent("straight", "faster", 0.9, "nod", time.monotonic())))
        worker.start()
        time.sleep(0.05)
        t0 = time.perf_counter()
        link.stop("user pressed stop")
        took = time.perf_counter() - t0
        worker.join()
        print(f"\nSTOP ACKed {took * 1000:.1f} ms after stop() while an INTENT was being retried")
        assert link.stats["stop_acked"] == 1 and took < 0.15
        assert Stop("user pressed stop") in vline.applied(Stop)
        # the STOP cancels the INTENT's remaining retries (a retry after it could drive the chair again)
        assert result["ok"] is False and link.stats["intent_cancelled_by_stop"] == 1
        assert link.stats["retries"] <= 1


def test_host_over_socket_url_to_a_simulator_listening_on_tcp():
    import socket
    import threading

    from wheelintent.firmware_link.ports import SocketPort

    probe = socket.socket()
    probe.bind(("127.0.0.1", 0))
    tcp_port = probe.getsockname()[1]
    probe.close()
    sims = []
    server = threading.Thread(
        target=lambda: sims.append(McuSim(SocketPort.listen("127.0.0.1", tcp_port, accept_timeout=5.0)).start()))
    server.start()
    link = None
    deadline = time.monotonic() + 5.0
    while link is None:
        try:
            link = HostLink.open(f"socket://127.0.0.1:{tcp_port}", **FAST)
        except LinkError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.05)  # the listener is not up yet
    server.join()
    try:
        with link:
            link.heartbeat(True, 30)
            assert link.send_intent("right", "faster", 0.8, "tilt", time.monotonic())
            assert sims[0].level == 1 and sims[0].steer_target == 500
    finally:
        sims[0].close()
