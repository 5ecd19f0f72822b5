"""The simulated microcontroller's state machine (docs/PROTOCOL.md section 4), on a fake clock."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wheelintent.firmware_link.cobs import cobs_decode, cobs_encode
from wheelintent.firmware_link.codec import Frame, FrameDecoder, encode_frame
from wheelintent.firmware_link.crc import crc16
from wheelintent.firmware_link.faults import new_line
from wheelintent.firmware_link.mcu_sim import McuSim, ramp, wrap_diff
from wheelintent.firmware_link.messages import (
    MCU_TYPES,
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


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


class Rig:
    """A host end written by hand and a McuSim stepped on a fake clock."""

    def __init__(self, **sim_kwargs) -> None:
        self.clock = Clock()
        self.line = new_line()
        self.host = self.line.port("a", timeout=0)
        self.sim = McuSim(self.line.port("b", timeout=0), clock=self.clock, tick=0, **sim_kwargs)
        self.decoder = FrameDecoder(accept=MCU_TYPES)
        self.seq = 0
        self.host_ms = 5000

    def send(self, msg, seq=None, version=1):
        if seq is None:
            seq, self.seq = self.seq, (self.seq + 1) & 0xFF
        self.host.write(encode_frame(msg, seq, version))
        return seq

    def advance(self, seconds: float, step: float = 0.01) -> None:
        end = self.clock.t + seconds
        while self.clock.t < end - 1e-9:
            self.clock.t = min(end, self.clock.t + step)
            self.host_ms += int(round(step * 1000))
            self.sim.step()

    def drive(self, seconds: float) -> None:
        """Advance with a heartbeat every 50 ms, as a healthy perception loop would."""
        for _ in range(int(round(seconds / 0.05))):
            self.advance(0.05)
            self.heartbeat()

    def replies(self, kind=None):
        self.sim.step()
        out = [
            r.msg
            for r in self.decoder.feed(
                self.host.read(self.host.in_waiting or 1) if self.host.in_waiting else b""
            )
            if isinstance(r, Frame)
        ]
        return [m for m in out if kind is None or isinstance(m, kind)]

    def hello(self):
        seq = self.send(Hello(1, 1, 7, self.host_ms))
        caps = self.replies(Caps)
        assert caps and caps[-1].hello_seq == seq and caps[-1].version == 1
        return caps[-1]

    def heartbeat(self, tracking=True, cfps=3000):
        self.send(Heartbeat(tracking, cfps, self.host_ms))
        self.sim.step()

    def intent(self, direction=Direction.STRAIGHT, speed=Speed.KEEP, ts=None, seq=None):
        s = self.send(
            Intent(direction, speed, 9000, self.host_ms - 20 if ts is None else ts, "test"), seq
        )
        answers = [m for m in self.replies((Ack, Nack)) if m.acked_seq == s]
        assert len(answers) == 1, answers
        return answers[0]


@pytest.fixture
def rig():
    r = Rig()
    yield r
    r.sim.close()
    r.line.close()


def test_pure_helpers():
    assert wrap_diff(5, 0xFFFFFFFF) == 6 and wrap_diff(0xFFFFFFFF, 5) == -6
    assert ramp(0.0, 100.0, 50.0, 10.0, 0.5) == 25.0
    assert ramp(100.0, 0.0, 50.0, 10.0, 0.5) == 95.0
    assert ramp(99.0, 100.0, 50.0, 10.0, 1.0) == 100.0


def test_before_the_handshake_only_hello_and_stop_are_accepted(rig):
    assert rig.sim.state is McuState.NO_SESSION
    nack = rig.intent(speed=Speed.FASTER)
    assert isinstance(nack, Nack) and nack.reason is NackReason.NOT_READY
    seq = rig.send(Config(max_level=3))
    assert rig.replies(Nack)[-1] == Nack(seq, MsgType.CONFIG, NackReason.NOT_READY)
    rig.heartbeat()
    assert rig.sim.ignored["no_session"] == 1
    seq = rig.send(Stop("any state"))
    assert Ack(seq, MsgType.STOP) in rig.replies(Ack)
    assert rig.sim.level == 0 and rig.sim.speed == 0


def test_handshake_negotiates_the_highest_common_version():
    r = Rig(min_version=1, max_version=3)
    r.send(Hello(1, 2, 7, 0))
    caps = r.replies(Caps)[-1]
    assert (caps.version, caps.min_version, caps.max_version) == (2, 1, 3)
    assert r.sim.session and r.sim.version == 2
    r.send(Heartbeat(True, 3000, 10), version=1)  # wrong version inside a v2 session: dropped
    r.sim.step()
    assert r.sim.dropped["version"] == 1
    r.sim.close()


def test_handshake_without_a_common_version_answers_version_zero_and_stays_closed():
    r = Rig(min_version=2, max_version=3)
    r.send(Hello(1, 1, 7, 0))
    caps = r.replies(Caps)[-1]
    assert caps.version == 0 and (caps.min_version, caps.max_version) == (2, 3)
    assert not r.sim.session
    assert isinstance(r.intent(speed=Speed.FASTER), Nack)
    r.sim.close()


def test_intent_levels_steering_ramp_and_steer_hold(rig):
    rig.hello()
    rig.heartbeat()
    for expected in (1, 2):
        rig.advance(0.05)
        assert isinstance(rig.intent(Direction.LEFT, Speed.FASTER), Ack)
        assert rig.sim.level == expected
    rig.drive(0.5)
    assert rig.sim.state is McuState.DRIVING
    assert 0 < rig.sim.speed <= 400  # level 2 of 5 at 1000 pm full speed, ramping at 400 pm/s
    assert rig.sim.steering == pytest.approx(-500)  # max_steer_pm to the user's left
    assert rig.sim.steer_target == -500
    rig.drive(0.6)
    assert rig.sim.steer_target == 0  # 1 s after the last left: back to straight
    assert isinstance(rig.intent(Direction.RIGHT, Speed.SLOWER), Ack)
    assert rig.sim.level == 1 and rig.sim.steer_target == 500
    status = rig.replies(Status)
    rig.advance(0.11)
    status = rig.replies(Status)[-1]
    assert status.speed_level == 1 and status.state is McuState.DRIVING


def test_duplicates_are_answered_again_but_applied_once(rig):
    rig.hello()
    rig.heartbeat()
    rig.advance(0.02)
    ts = rig.host_ms - 10
    first = rig.intent(speed=Speed.FASTER, ts=ts, seq=40)
    again = rig.intent(speed=Speed.FASTER, ts=ts, seq=40)
    assert first == again == Ack(40, MsgType.INTENT)
    assert rig.sim.level == 1
    assert rig.sim.ignored["duplicate"] == 1
    assert sum(1 for _t, _s, m in rig.sim.applied if isinstance(m, Intent)) == 1


def test_stale_and_replayed_windows_are_refused(rig):
    rig.hello()
    rig.heartbeat()
    rig.advance(0.02)
    assert isinstance(rig.intent(speed=Speed.FASTER, ts=rig.host_ms - 10), Ack)
    old = rig.intent(speed=Speed.FASTER, ts=rig.host_ms - 600)  # older than intent_max_age_ms 500
    assert old == Nack(old.acked_seq, MsgType.INTENT, NackReason.STALE)
    replay = rig.intent(speed=Speed.FASTER, ts=rig.host_ms - 10)  # same window, new seq
    assert isinstance(replay, Nack) and replay.reason is NackReason.STALE
    future = rig.intent(speed=Speed.FASTER, ts=rig.host_ms + 500)
    assert isinstance(future, Nack) and future.reason is NackReason.STALE
    assert rig.sim.level == 1
    # a delayed duplicate HEARTBEAT never feeds the watchdog
    rig.heartbeat()
    before = rig.sim.last_feed
    rig.advance(0.1)
    rig.send(Heartbeat(True, 3000, rig.host_ms - 100))
    rig.sim.step()
    assert rig.sim.last_feed == before and rig.sim.ignored["stale_heartbeat"] == 1


@pytest.mark.parametrize("state", ["NO_SESSION", "IDLE", "DRIVING", "STOPPING", "WATCHDOG"])
def test_stop_is_accepted_and_stops_from_every_state(rig, state):
    if state != "NO_SESSION":
        rig.hello()
        rig.heartbeat()
    if state in ("DRIVING", "STOPPING", "WATCHDOG"):
        for _ in range(3):
            rig.advance(0.03)
            rig.heartbeat()
            assert isinstance(rig.intent(speed=Speed.FASTER), Ack)
        for _ in range(10):
            rig.advance(0.05)
            rig.heartbeat()
        assert rig.sim.state is McuState.DRIVING
    if state == "STOPPING":
        rig.send(Stop("first"))
        rig.advance(0.02)
        assert rig.sim.state is McuState.STOPPING
    if state == "WATCHDOG":
        rig.advance(0.31)
        assert rig.sim.faults & Fault.WATCHDOG
    assert rig.sim.state.name == state if state != "WATCHDOG" else True
    seq = rig.send(Stop("user"))
    acks = rig.replies(Ack)
    assert Ack(seq, MsgType.STOP) in acks
    assert rig.sim.level == 0 and rig.sim.steer_target == 0
    rig.advance(1.0)
    assert rig.sim.speed == 0
    assert rig.sim.state in (McuState.IDLE, McuState.NO_SESSION)


def test_a_new_hello_while_driving_stops_the_chair(rig):
    rig.hello()
    rig.heartbeat()
    rig.advance(0.03)
    assert isinstance(rig.intent(speed=Speed.FASTER), Ack)
    rig.drive(0.5)
    assert rig.sim.speed > 0
    rig.hello()
    assert rig.sim.level == 0 and rig.sim.stopping
    rig.drive(0.5)
    assert rig.sim.speed == 0 and rig.sim.state is McuState.IDLE


def test_watchdog_stops_within_its_deadline_and_never_resumes_alone(rig):
    rig.hello()
    rig.heartbeat()
    for _ in range(5):
        rig.advance(0.03)
        rig.heartbeat()
        assert isinstance(rig.intent(speed=Speed.FASTER), Ack)
    rig.drive(3.0)  # 400 pm/s to full speed
    assert rig.sim.speed == pytest.approx(1000)
    last = rig.clock.t
    rig.advance(1.0, step=0.001)
    [trip] = rig.sim.trips
    print(
        f"\nfake clock: watchdog tripped {trip.trip_delay * 1000:.1f} ms after the last heartbeat, "
        f"standstill after {trip.stop_delay * 1000:.1f} ms (from {trip.speed_at_trip:.0f} pm)"
    )
    assert trip.last_feed == last
    assert 0.300 <= trip.trip_delay <= 0.302
    assert trip.stop_delay <= 0.300 + 1000 / 2000 + 0.003
    assert rig.sim.faults & Fault.WATCHDOG and rig.sim.watchdog_trips == 1
    rig.heartbeat()  # heartbeats come back: fault clears, the chair stays stopped
    rig.advance(0.1)
    rig.heartbeat()
    assert not rig.sim.faults & Fault.WATCHDOG and rig.sim.level == 0 and rig.sim.speed == 0


def test_tracking_lost_or_low_frame_rate_stops_and_refuses_intents(rig):
    rig.hello()
    rig.heartbeat()
    rig.advance(0.02)
    assert isinstance(rig.intent(speed=Speed.FASTER), Ack)
    rig.advance(0.02)
    rig.heartbeat(tracking=False)
    assert rig.sim.level == 0 and rig.sim.faults & Fault.TRACKING_LOST
    rig.advance(0.02)
    nack = rig.intent(speed=Speed.FASTER)
    assert isinstance(nack, Nack) and nack.reason is NackReason.NOT_TRACKING
    rig.heartbeat(tracking=True, cfps=300)  # 3 fps < min 5 fps
    assert rig.sim.faults & Fault.LOW_FRAME_RATE and not rig.sim.faults & Fault.TRACKING_LOST
    rig.advance(0.02)
    rig.heartbeat()
    assert not rig.sim.faults & (Fault.LOW_FRAME_RATE | Fault.TRACKING_LOST)
    rig.advance(0.02)
    assert isinstance(rig.intent(speed=Speed.FASTER), Ack)


def test_config_applies_only_when_valid_and_is_acknowledged(rig):
    rig.hello()
    seq = rig.send(Config(max_level=2, watchdog_ms=100))
    assert Ack(seq, MsgType.CONFIG) in rig.replies(Ack)
    assert rig.sim.config.max_level == 2 and rig.sim.config.watchdog_ms == 100
    wire = encode_frame(Config(watchdog_ms=499), 78)
    # craft a CRC-valid CONFIG with watchdog 501 (the encoder refuses to make one)
    raw = bytearray(cobs_decode(wire[:-1]))
    raw[4 + 13] = 501 & 0xFF
    raw[4 + 14] = 501 >> 8
    raw[-2:] = crc16(bytes(raw[:-2])).to_bytes(2, "little")
    rig.host.write(cobs_encode(bytes(raw)) + b"\x00")
    assert Nack(78, MsgType.CONFIG, NackReason.BAD_VALUE) in rig.replies(Nack)
    assert rig.sim.config.watchdog_ms == 100 and rig.sim.dropped["payload"] == 1
    rig.hello()  # a new session restores the defaults
    assert rig.sim.config == Config()


def test_corrupted_frames_are_counted_by_reason_and_never_applied(rig):
    rig.hello()
    rig.heartbeat()
    rig.advance(0.02)
    wire = bytearray(
        encode_frame(Intent(Direction.LEFT, Speed.FASTER, 9000, rig.host_ms - 5, "x"), 50)
    )
    wire[7] ^= 0x10
    rig.host.write(bytes(wire))
    rig.host.write(encode_frame(Heartbeat(True, 3000, rig.host_ms), 51, version=9))
    rig.host.write(b"\x01\x02\x03\x00")
    rig.host.write(bytes([0x33] * 80) + b"\x00")
    rig.sim.step()
    assert rig.sim.dropped == {"crc": 1, "version": 1, "length": 2}
    assert rig.sim.level == 0 and not rig.replies((Ack, Nack))
    rig.advance(0.11)
    assert rig.replies(Status)[-1].rx_dropped == 4


_actions = st.one_of(
    st.tuples(st.just("advance"), st.floats(0.001, 0.4)),
    st.tuples(st.just("hb"), st.booleans(), st.sampled_from([0, 300, 3000])),
    st.tuples(
        st.just("intent"),
        st.sampled_from(Direction),
        st.sampled_from(Speed),
        st.integers(-300, 900),
    ),
    st.tuples(st.just("dup_last")),
    st.tuples(st.just("flip_last"), st.integers(0, 10_000)),
    st.tuples(st.just("stop")),
    st.tuples(st.just("config"), st.integers(1, 10), st.integers(0, 1000), st.integers(20, 500)),
    st.tuples(st.just("garbage"), st.binary(max_size=40)),
    st.tuples(st.just("hello")),
)


@settings(max_examples=60, deadline=None)
@given(st.lists(_actions, max_size=40))
def test_safety_invariants_hold_for_any_host_behaviour(actions):
    """Whatever the host (or the line) does, the chair stays within its limits, stops within the
    watchdog deadline, never applies a damaged frame and never applies an older window."""
    r = Rig()
    try:
        last_wire = b""
        last_intents: list[int] = []
        for action in actions:
            kind = action[0]
            applied_before = r.sim.applied_total
            if kind == "advance":
                r.advance(action[1])
            elif kind == "hb":
                r.heartbeat(action[1], action[2])
            elif kind == "intent":
                msg = Intent(action[1], action[2], 5000, (r.host_ms - action[3]) & 0xFFFFFFFF, "p")
                last_wire = encode_frame(msg, r.seq)
                r.seq = (r.seq + 1) & 0xFF
                r.host.write(last_wire)
            elif kind == "dup_last" and last_wire:
                r.host.write(last_wire)
            elif kind == "flip_last" and last_wire:
                bad = bytearray(last_wire)
                bit = action[1] % ((len(bad) - 1) * 8)
                bad[bit // 8] ^= 1 << (bit % 8)
                r.host.write(b"\x00" + bytes(bad) + b"\x00")
                r.sim.step()
                assert r.sim.applied_total == applied_before, "a damaged frame was applied"
            elif kind == "stop":
                r.send(Stop("p"))
            elif kind == "config":
                r.send(Config(max_level=action[1], max_speed_pm=action[2], watchdog_ms=action[3]))
            elif kind == "garbage":
                r.host.write(action[1] + b"\x00")
                r.sim.step()
            elif kind == "hello":
                r.send(Hello(1, 1, 7, r.host_ms))
                last_intents.clear()
            r.sim.step()
            sim, cfg = r.sim, r.sim.config
            assert 0 <= sim.level <= cfg.max_level
            assert 0 <= sim.speed <= 1000
            assert abs(sim.steering) <= 1000
            if sim.faults & (Fault.TRACKING_LOST | Fault.LOW_FRAME_RATE | Fault.WATCHDOG):
                assert sim.level == 0
            if sim.last_feed is not None and sim.session:
                silent = r.clock.t - sim.last_feed
                if silent > cfg.watchdog_ms / 1000 + 1000 / cfg.stop_decel_pm_s + 0.02:
                    assert sim.speed == 0, f"still moving {silent:.3f} s after the last valid frame"
            since = list(sim.applied)[
                len(sim.applied) - (sim.applied_total - applied_before) :
            ]  # bounded record
            new = [m for _t, _s, m in since if isinstance(m, Intent)]
            for m in new:
                if last_intents:
                    assert wrap_diff(m.window_timestamp_ms, last_intents[-1]) > 0, (
                        "older window applied"
                    )
                last_intents.append(m.window_timestamp_ms)
            if any(isinstance(m, Hello) for _t, _s, m in since):
                last_intents.clear()
    finally:
        r.sim.close()
        r.line.close()
