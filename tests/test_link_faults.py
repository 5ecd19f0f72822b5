"""Fault injection between host and microcontroller: dropped, corrupted, delayed, duplicated,
truncated and reordered bytes and line noise. The chair never applies a corrupted or stale
command, and the link recovers when the line does."""

from __future__ import annotations

import time

import pytest

from wheelintent.firmware_link import HostLink, McuSim, new_line
from wheelintent.firmware_link.faults import FaultModel
from wheelintent.firmware_link.messages import Heartbeat, Intent

SCENARIOS = {
    "drop": {"drop": 0.02},
    "corrupt": {"corrupt": 0.02},
    "noise": {"noise": 0.02},
    "duplicate": {"duplicate": 0.3},
    "truncate": {"truncate": 0.1},
    "reorder_delay": {"reorder": 0.2, "delay": 0.003, "jitter": 0.01, "reorder_delay": 0.03},
    "everything": {
        "drop": 0.01,
        "corrupt": 0.01,
        "noise": 0.01,
        "duplicate": 0.1,
        "truncate": 0.05,
        "reorder": 0.1,
        "jitter": 0.005,
    },
}
DIRECTIONS = ["straight", "left", "right"]
SPEEDS = ["keep", "faster", "slower"]


def _perception_loop(
    link: HostLink, seconds: float, sent: dict[int, tuple], acked: set[int]
) -> int:
    """50 Hz heartbeats, an INTENT every 5th frame; returns how many INTENTs were ACKed."""
    end = time.monotonic() + seconds
    i = 0
    while time.monotonic() < end:
        link.heartbeat(True, 50.0)
        if i % 5 == 0:
            ts = time.monotonic() - 0.01
            d, s = DIRECTIONS[i // 5 % 3], SPEEDS[i // 15 % 3]
            conf = round(0.5 + (i % 50) / 100, 4)
            ms = int(round(ts * 1000)) & 0xFFFFFFFF
            sent[ms] = (d.upper(), s.upper(), int(round(conf * 10000)), f"c{i % 97}")
            if link.send_intent(d, s, conf, f"c{i % 97}", ts):
                acked.add(ms)
        i += 1
        time.sleep(0.02)
    return len(acked)


@pytest.mark.parametrize("scenario", list(SCENARIOS))
def test_faulty_line_never_applies_corrupt_or_stale_commands_and_recovers(scenario):
    line = new_line()
    h2m = FaultModel(seed=11, **SCENARIOS[scenario])
    m2h = FaultModel(seed=12, **SCENARIOS[scenario])
    line.set_faults("a", h2m)
    line.set_faults("b", m2h)
    sim = McuSim(line.port("b"))
    applied_at: list[tuple[float, Intent]] = []
    sim.start()
    try:
        link = None
        deadline = time.monotonic() + 5
        while link is None:  # the handshake itself may need a few tries on a bad line
            try:
                link = HostLink.open(f"vline://{line.name}?end=a", handshake_timeout=1.0)
            except Exception:
                if time.monotonic() > deadline:
                    raise
        sent: dict[int, tuple] = {}
        acked: set[int] = set()
        _perception_loop(link, 1.5, sent, acked)
        with sim._lock:
            applied = list(sim.applied)
            dropped = dict(sim.dropped)
        intents = [(t, m) for t, _s, m in applied if isinstance(m, Intent)]
        applied_at.extend(intents)
        # 1. nothing applied that the host did not send, field for field
        for _t, m in intents:
            want = sent.get(m.window_timestamp_ms)
            assert want is not None, f"applied an INTENT the host never sent: {m}"
            assert (m.direction.name, m.speed.name, m.confidence_e4, m.motion_class) == want, m
        # 2. each window applied at most once, in strictly increasing order (never stale or replayed)
        stamps = [m.window_timestamp_ms for _t, m in intents]
        assert stamps == sorted(set(stamps)), "an INTENT was applied twice or out of order"
        # 3. never older than intent_max_age_ms (500) when applied (same monotonic clock here)
        worst = max(((t - m.window_timestamp_ms / 1000) for t, m in intents), default=0.0)
        assert worst <= 0.5 + 0.05, worst
        # 4. an ACK is never forged: every INTENT the host saw ACKed was really applied
        assert acked <= set(stamps)
        beats = [m.host_time_ms for _t, _s, m in applied if isinstance(m, Heartbeat)]
        assert beats == sorted(set(beats)), "a HEARTBEAT was applied twice or out of order"
        injected = dict(h2m.injected + m2h.injected)
        print(
            f"\n{scenario}: injected {injected}; MCU dropped {dropped}, applied {len(intents)}/{len(sent)} "
            f"intents ({len(acked)} ACKed), host {dict(link.stats)}; worst age at apply {worst * 1000:.0f} ms"
        )
        assert sum(injected.values()) > 0
        if scenario in ("corrupt", "noise", "truncate"):
            assert sum(dropped.values()) > 0
        # 5. the line heals: the link is up again and every INTENT gets through
        h2m.active = m2h.active = False
        t0 = time.monotonic()
        while not link.is_up and time.monotonic() - t0 < 3.0:
            link.heartbeat(True, 50.0)
            time.sleep(0.02)
        assert link.is_up, link.down_reason
        ok = 0
        for _ in range(5):
            link.heartbeat(True, 50.0)
            time.sleep(0.02)
            ok += link.send_intent("straight", "keep", 0.9, "healed", time.monotonic())
        print(
            f"{scenario}: recovered {time.monotonic() - t0:.2f} s after the line healed, {ok}/5 ACKed"
        )
        assert ok == 5
        link.close()
    finally:
        sim.close()
        line.close()


def test_fault_model_is_seeded_and_rates_are_checked():
    a = FaultModel(drop=0.1, corrupt=0.1, noise=0.1, duplicate=0.5, truncate=0.5, seed=3)
    b = FaultModel(drop=0.1, corrupt=0.1, noise=0.1, duplicate=0.5, truncate=0.5, seed=3)
    data = bytes(range(1, 200))
    assert [a.apply(data, 0.0) for _ in range(20)] == [b.apply(data, 0.0) for _ in range(20)]
    assert set(a.injected) == {"drop", "corrupt", "noise", "duplicate", "truncate"}
    with pytest.raises(ValueError, match="drop=1.5"):
        FaultModel(drop=1.5)
    with pytest.raises(ValueError, match="unknown fault option 'lose'"):
        FaultModel.from_options({"lose": "0.1"})
    off = FaultModel(drop=1.0, active=False)
    assert off.apply(b"abc", 1.0) == [(1.0, b"abc")]


def test_reorder_lets_later_writes_overtake():
    line = new_line()
    line.set_faults("a", FaultModel(reorder=1.0, reorder_delay=0.05, seed=1))
    a, b = line.port("a"), line.port("b", timeout=0.2)
    a.write(b"first")
    line.set_faults("a", None)
    a.write(b"second")
    got = b.read(100)
    time.sleep(0.06)
    got += b.read(100)
    assert got == b"secondfirst"
    line.close()
