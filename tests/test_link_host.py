"""HostLink against the simulated microcontroller over a pty pair and over an in-process line;
plus loop://. Timeouts, retries and the watchdog run on an injected clock (``clock=`` of HostLink
and McuSim) that the test moves, so their deadlines are asserted exactly, whatever the load."""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections import Counter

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


class ManualClock:
    """A clock the test moves by hand; it counts the reads of each thread (to know a thread waits)."""

    def __init__(self, step: float = 0.0) -> None:
        self.t = time.monotonic()
        self.step = step  # > 0: every read moves the clock on by this much (nobody has to move it)
        self.reads: Counter[int] = Counter()
        self._lock = threading.Lock()
        self._real_since: float | None = None

    def __call__(self) -> float:
        with self._lock:
            self.reads[threading.get_ident()] += 1
            if self._real_since is not None:
                now = time.monotonic()
                self.t += now - self._real_since
                self._real_since = now
            self.t += self.step
            return self.t

    def advance(self, dt: float) -> None:
        with self._lock:
            self.t += dt

    def hold(self) -> None:
        """From now on the clock moves only by :meth:`advance` (and ``step``)."""
        self()
        with self._lock:
            self._real_since = None

    def follow_real(self) -> None:
        """From now on the clock also runs on with real time (nothing can wait on it for ever)."""
        with self._lock:
            if self._real_since is None:
                self._real_since = time.monotonic()

    @contextlib.contextmanager
    def real_at_exit(self):
        """Whatever happens inside (a failed assert too), the clock runs on in real time afterwards,
        so that closing the link (a STOP that waits for its ACK) cannot hang."""
        try:
            yield self
        finally:
            self.follow_real()


def advance_once_waiting(
    clock: ManualClock, thread: threading.Thread, dt: float, unchanged=None
) -> None:
    """Move the clock by ``dt`` once ``thread`` has read it again (so its deadline is already set).

    With ``unchanged`` (a function of the state): first move to 1 ms short of ``dt``, let the thread
    look at the clock again and check that ``unchanged()`` did not change (nothing happened early).
    """
    seen = clock.reads[thread.ident]
    assert wait_for(lambda: clock.reads[thread.ident] > seen), f"{thread.name} never read the clock"
    if unchanged is not None:
        before = unchanged()
        clock.advance(dt - 0.001)
        seen = clock.reads[thread.ident]
        assert wait_for(lambda: clock.reads[thread.ident] >= seen + 2), (
            f"{thread.name} never looked again"
        )
        assert unchanged() == before, f"{thread.name} acted before {dt:g} s of the clock"
        dt = 0.001
    clock.advance(dt)


def in_thread(fn) -> tuple[threading.Thread, dict]:
    """Start ``fn`` in a thread; its return value lands in the dict under "ok"."""
    result: dict = {}
    worker = threading.Thread(
        target=lambda: result.setdefault("ok", fn()), name="sender", daemon=True
    )
    worker.start()
    return worker, result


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


@pytest.fixture(params=["pty", "vline"])
def clocked(request):
    """A transport whose McuSim runs on a ManualClock (``clocked.clock``) that the host shares."""
    clock = ManualClock()
    clock.follow_real()
    t = Transport(request.param, clock=clock)
    t.clock = clock
    yield t
    clock.follow_real()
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
        assert (
            intent.direction.name,
            intent.speed.name,
            intent.confidence_e4,
            intent.motion_class,
        ) == ("LEFT", "FASTER", 8700, "turn_left")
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
    clock = ManualClock(step=0.01)  # time passes only as the link reads it
    t0 = clock.t
    with pytest.raises(LinkError, match="no answer to HELLO on loop://") as err:
        HostLink.open("loop://", handshake_timeout=0.3, clock=clock)
    assert (
        clock.t - t0 >= 0.3
    )  # it waited the whole handshake_timeout of its clock before giving up
    assert "bad: {'type'" in str(
        err.value
    )  # it heard its own HELLOs echoed: host types are refused


def test_open_reports_a_missing_port_clearly():
    with pytest.raises(LinkError, match="cannot open serial port '/dev/nonexistent-wheelintent'"):
        HostLink.open("/dev/nonexistent-wheelintent")


def test_no_common_version_is_a_clear_link_error():
    t = Transport("vline", min_version=2, max_version=3)
    try:
        with pytest.raises(
            LinkError, match=r"no common protocol version: host speaks 1..1, MCU 2..3"
        ):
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


def test_lost_acks_are_retried_with_the_same_seq_and_applied_once(clocked):
    clock = clocked.clock
    with HostLink.open(clocked.url, clock=clock, **FAST) as link, clock.real_at_exit():
        clock.hold()  # opened in real time (HELLO resent every 100 ms); held from here
        link.heartbeat(True, 30)
        clocked.set_mcu_faults(DropAcks(2))
        t0 = clock.t
        worker, result = in_thread(
            lambda: link.send_intent("straight", "faster", 0.9, "nod", clock())
        )
        assert wait_for(
            lambda: len(clocked.applied(Intent)) == 1
        )  # the 1st attempt, its ACK dropped
        for attempt in (1, 2):  # no ACK within ack_timeout of the clock: the same INTENT again
            advance_once_waiting(
                clock, worker, FAST["ack_timeout"], unchanged=lambda: link.stats["retries"]
            )
            assert wait_for(lambda n=attempt: link.stats["retries"] == n)
        worker.join(timeout=5)
        assert result["ok"] is True
        # exactly two retries: the clock stood still while the 3rd ACK was on its way
        assert link.stats["retries"] == 2 and clock.t - t0 == pytest.approx(2 * FAST["ack_timeout"])
        assert wait_for(lambda: clocked.sim.ignored["duplicate"] == 2)
        assert len(clocked.applied(Intent)) == 1 and clocked.sim.level == 1


def test_config_is_retried_too_and_applies_only_once_acked(transport):
    with HostLink.open(transport.url, **FAST) as link:
        transport.set_mcu_faults(DropAcks(1, MsgType.CONFIG))
        assert link.send_config(max_level=4)
        assert link.stats["retries"] >= 1 and len(transport.applied(Config)) == 1
        transport.set_mcu_faults(DropAcks(10, MsgType.CONFIG))
        assert not link.send_config(max_level=2)
        assert link.config.max_level == 4  # the host does not believe an un-ACKed CONFIG
        assert not link.is_up


def test_retries_exhausted_send_stop_mark_down_then_recover(clocked):
    clock, sim = clocked.clock, clocked.sim
    with HostLink.open(clocked.url, clock=clock, **FAST) as link, clock.real_at_exit():
        clock.hold()  # opened in real time (HELLO resent every 100 ms); held from here
        link.heartbeat(True, 30)
        assert link.send_intent("straight", "faster", 0.9, "nod", clock())
        clocked.set_mcu_faults(FaultModel(drop=1.0))  # the MCU is heard no more
        clock.advance(0.01)  # a newer window
        t0 = clock.t
        worker, result = in_thread(
            lambda: link.send_intent("straight", "faster", 0.9, "nod", clock())
        )
        assert wait_for(
            lambda: len(clocked.applied(Intent)) == 2
        )  # the 1st attempt reached the MCU
        for attempt in range(1, 5):
            advance_once_waiting(clock, worker, FAST["ack_timeout"])
            if attempt < 4:
                assert wait_for(lambda n=attempt: link.stats["retries"] == n)
                link.heartbeat(True, 30)  # the watchdog stays fed: only the STOP may stop the chair
        worker.join(timeout=5)
        assert result["ok"] is False and link.stats["retries"] == 3
        assert clock.t - t0 == pytest.approx(4 * FAST["ack_timeout"])  # 4 attempts x ack_timeout
        assert not link.is_up and "no ACK for INTENT after 4 attempt(s)" in link.down_reason
        assert wait_for(
            lambda: clocked.applied(Stop) and clocked.applied(Stop)[-1] == Stop("link down")
        )
        assert sim.level == 0 and sim.watchdog_trips == 0
        assert not link.send_intent("straight", "faster", 0.9, "nod", clock())  # refused, no wait
        clocked.set_mcu_faults(None)  # the line heals
        clock.follow_real()  # reconnecting: no timing asserted, real time as on the chair
        assert wait_for(lambda: (link.heartbeat(True, 30), link.is_up)[1], timeout=3.0, step=0.02)
        assert link.stats["reconnects"] == 1 and sim.level == 0
        time.sleep(0.01)
        assert link.send_intent("straight", "faster", 0.9, "nod", clock())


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
            vline.sim._reset_session(
                session=False
            )  # reboot: the MCU is back on full-speed defaults
        assert not link.send_intent("straight", "faster", 0.9, "nod", time.monotonic())
        assert wait_for(lambda: (link.heartbeat(True, 30), link.is_up)[1], timeout=3.0, step=0.02)
        assert vline.sim.config.max_speed_pm == 300 and vline.sim.config.max_level == 3
        assert link.config == vline.sim.config


def test_silence_from_the_mcu_marks_the_link_down(vline):
    clock = ManualClock()
    clock.follow_real()
    link = HostLink.open(vline.url, silence_timeout=0.4, clock=clock, **FAST)
    clock.hold()
    try:
        assert link.is_up
        vline.sim.close()  # stops answering and reporting STATUS
        time.sleep(0.05)  # whatever was on its way has arrived
        clock.advance(0.39)
        assert link.is_up  # heard within silence_timeout of the clock
        clock.advance(0.02)
        assert not link.is_up and "nothing received from the MCU" in link.down_reason
        t0 = clock.t
        stopper, _ = in_thread(
            lambda: link.stop("no answer")
        )  # always sendable: returns, never raises
        for _ in range(FAST["retries"] + 1):  # no ACK: it gives up after its attempts
            advance_once_waiting(clock, stopper, FAST["ack_timeout"])
        stopper.join(timeout=5)
        assert not stopper.is_alive()
        assert clock.t - t0 <= (FAST["retries"] + 1) * FAST["ack_timeout"] + 1e-9
    finally:
        clock.follow_real()
        link.close()


def test_bad_arguments_are_refused_with_the_field_named(vline):
    with HostLink.open(vline.url, **FAST) as link:
        now = time.monotonic()
        for kwargs, field in [
            ({"direction": "up"}, "direction"),
            ({"speed": "fast"}, "speed"),
            ({"confidence": 1.5}, "confidence"),
            ({"confidence": math.nan}, "confidence"),
            ({"motion_class": "x" * 17}, "motion_class"),
            ({"window_timestamp": time.time()}, "time.monotonic"),
        ]:
            args = {
                "direction": "left",
                "speed": "keep",
                "confidence": 0.5,
                "motion_class": "nod",
                "window_timestamp": now,
                **kwargs,
            }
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


def sim_steps(clock: ManualClock, sim: McuSim, n: int = 2) -> None:
    """Wait until the simulator's loop has read the clock ``n`` more times (it ran on the present time)."""
    seen = clock.reads[sim._thread.ident]
    assert wait_for(lambda: clock.reads[sim._thread.ident] >= seen + n)


def test_watchdog_stops_the_chair_within_its_deadline_over_a_pty():
    clock = ManualClock()
    clock.follow_real()
    t = Transport("pty", clock=clock)
    try:
        with HostLink.open(t.url, clock=clock, **FAST) as link, clock.real_at_exit():
            clock.hold()  # opened in real time (HELLO resent every 100 ms); held from here
            assert link.config.watchdog_ms == 300
            beats = 0

            def beat() -> (
                None
            ):  # one frame of the perception loop at 50 Hz, the MCU has it before the next
                nonlocal beats
                clock.advance(0.02)
                link.heartbeat(True, 50)
                beats += 1
                assert wait_for(lambda: len(t.applied(Heartbeat)) == beats)

            for _ in range(5):
                beat()
                assert link.send_intent("straight", "faster", 0.9, "nod", clock())
            for _ in range(50):
                beat()
            speed = t.sim.speed
            assert t.sim.watchdog_trips == 0 and speed > 0
            last_beat = clock.t
            while clock.t - last_beat < 0.29:  # just inside the deadline: still driving
                clock.advance(0.01)
                sim_steps(clock, t.sim)
            assert t.sim.watchdog_trips == 0
            while not (t.sim.trips and t.sim.trips[-1].standstill is not None):
                assert clock.t - last_beat < 2.0, "the chair never stood still"
                clock.advance(0.01)
                sim_steps(clock, t.sim)
            trip = t.sim.trips[-1]
            print(
                f"\npty: watchdog tripped {trip.trip_delay * 1000:.1f} ms after the last heartbeat "
                f"(limit 300 ms), chair standing {trip.stop_delay * 1000:.1f} ms after it "
                f"(from {trip.speed_at_trip:.0f} pm at 2000 pm/s)"
            )
            assert trip.last_feed == pytest.approx(last_beat)
            assert (
                0.300 <= trip.trip_delay <= 0.310 + 1e-9
            )  # the first 10 ms step past the deadline
            assert trip.stop_delay <= 0.300 + trip.speed_at_trip / 2000 + 0.02
            assert t.sim.watchdog_trips == 1 and t.sim.level == 0
            for _ in range(200):  # STATUS goes out on the MCU's clock
                if link.last_status is not None and link.last_status.faults & Fault.WATCHDOG:
                    break
                clock.advance(0.01)
                sim_steps(clock, t.sim)
            assert link.last_status.faults & Fault.WATCHDOG
    finally:
        clock.follow_real()
        t.close()


def test_stop_goes_out_at_once_while_another_thread_waits_for_an_ack(vline):
    clock = (
        ManualClock()
    )  # held after the handshake: the INTENT's first ACK wait would last for ever
    clock.follow_real()
    with HostLink.open(vline.url, clock=clock, **FAST) as link, clock.real_at_exit():
        clock.hold()  # opened in real time (HELLO resent every 100 ms); held from here
        link.heartbeat(True, 30)
        vline.line.set_faults("b", DropAcks(100))  # INTENT ACKs never arrive
        worker, result = in_thread(
            lambda: link.send_intent("straight", "faster", 0.9, "nod", clock())
        )
        assert wait_for(lambda: len(vline.applied(Intent)) == 1)  # the INTENT waits for its ACK
        stopper, _ = in_thread(lambda: link.stop("user pressed stop"))
        stopper.join(timeout=5)
        assert (
            not stopper.is_alive() and worker.is_alive()
        )  # STOP ACKed while the INTENT still waits
        assert link.stats["stop_acked"] == 1
        advance_once_waiting(clock, worker, FAST["ack_timeout"])  # the INTENT's ACK wait runs out
        worker.join(timeout=5)
        assert Stop("user pressed stop") in vline.applied(Stop)
        # the STOP cancels the INTENT's remaining retries (a retry after it could drive the chair again)
        assert result["ok"] is False and link.stats["intent_cancelled_by_stop"] == 1
        assert link.stats["retries"] == 0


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
        target=lambda: sims.append(
            McuSim(SocketPort.listen("127.0.0.1", tcp_port, accept_timeout=5.0)).start()
        )
    )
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
