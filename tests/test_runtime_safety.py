"""The safety gate and the watchdog: stop/hold, confirmation, no last guess, bounded stop on a stall."""

from __future__ import annotations

import threading
import time

import pytest

from wheelintent.core.intents import DIRECTION, SPEED
from wheelintent.runtime.safety import Policy, SafetyGate, Watchdog

COMMANDS = {
    **{c: {"direction": d, "speed": "keep"} for c, d in DIRECTION.items()},
    **{c: {"direction": "straight", "speed": s} for c, s in SPEED.items()},
}


def gate(**kw) -> SafetyGate:
    return SafetyGate(Policy(**kw), COMMANDS)


def test_intent_fires_only_after_n_consecutive_windows_and_once() -> None:
    g = gate(confirm_windows=3)
    actions = [g.step(True, "rotation", "centre_to_right", 0.9).action for _ in range(6)]
    assert actions == ["none", "none", "drive", "none", "none", "none"]
    cmd = gate(confirm_windows=1).step(True, "rotation", "centre_to_right", 0.9)
    assert (cmd.action, cmd.direction, cmd.speed) == ("drive", "right", "keep")


def test_back_motion_maps_to_the_opposite_intent() -> None:
    cmd = gate(confirm_windows=1).step(True, "rotation", "right_to_centre", 0.9)
    assert cmd.direction == "left"
    cmd = gate(confirm_windows=1).step(True, "vertical", "up_to_centre", 0.9)
    assert (cmd.direction, cmd.speed) == ("straight", "faster")


def test_a_different_class_restarts_the_count() -> None:
    g = gate(confirm_windows=2)
    seq = [
        ("centre_to_right", "none"),
        ("centre_to_left", "none"),
        ("centre_to_right", "none"),
        ("centre_to_right", "drive"),
    ]
    for cls, want in seq:
        assert g.step(True, "r", cls, 0.9).action == want


@pytest.mark.parametrize("policy", ["stop", "hold"])
def test_no_observation_gives_the_policy_never_the_last_guess(policy: str) -> None:
    g = gate(confirm_windows=2, on_no_observation=policy)
    g.step(True, "r", "centre_to_right", 0.9)
    lost = g.step(False, "lost")
    assert lost.action == policy and lost.reason == "lost" and lost.direction is None
    # the streak was broken: one more agreeing window does not fire
    assert g.step(True, "r", "centre_to_right", 0.9).action == "none"


def test_low_confidence_and_unsure() -> None:
    g = gate(confirm_windows=1, min_confidence=0.5, on_low_confidence="stop")
    assert g.step(True, "r", "centre_to_right", 0.4).action == "stop"
    assert g.step(True, "rotation_undecided", None, 0.0).action == "stop"
    assert g.step(True, "r", "centre_to_right", 0.6).action == "drive"


def test_still_head_fires_nothing() -> None:
    g = gate(confirm_windows=1)
    assert all(not g.step(True, "still", "centre", 1.0).fired for _ in range(50))


def test_unknown_class_stops() -> None:
    assert gate(confirm_windows=1).step(True, "r", "somersault", 0.9).action == "stop"


def test_policy_refuses_bad_values() -> None:
    with pytest.raises(ValueError, match="on_no_observation"):
        Policy(on_no_observation="guess")
    with pytest.raises(ValueError, match="confirm_windows"):
        Policy(confirm_windows=0)


def test_watchdog_stops_within_a_bounded_time_and_rearms() -> None:
    fired: list[float] = []
    event = threading.Event()

    def on_stall(reason: str) -> None:
        assert reason == "frame_timeout"
        fired.append(time.monotonic())
        event.set()

    dog = Watchdog(0.3, on_stall, period_s=0.01)
    try:
        for _ in range(10):  # frames every 20 ms: no stall
            dog.kick()
            time.sleep(0.02)
        assert not fired
        t_last = time.monotonic()
        assert event.wait(1.0)
        assert (
            0.3 <= fired[0] - t_last + 0.02 <= 0.3 + 0.01 + 0.5
        )  # timeout + period + scheduling slack
        time.sleep(0.4)
        assert len(fired) == 1  # once per stall
        dog.kick()
        event.clear()
        assert event.wait(1.0) and len(fired) == 2
    finally:
        dog.close()


def test_refractory_after_a_fire_then_fires_again() -> None:
    g = gate(confirm_windows=1, refractory_windows=3)
    got = [
        g.step(True, "r", cls, 0.9).action
        for cls in [
            "centre_to_right",
            "right_to_centre",
            "right_to_centre",
            "right_to_centre",
            "right_to_centre",
            "centre_to_left",
        ]
    ]
    assert got == ["drive", "none", "none", "none", "drive", "none"]
    # an unsafe window during the refractory period still stops at once
    g = gate(confirm_windows=1, refractory_windows=5)
    g.step(True, "r", "centre_to_right", 0.9)
    assert g.step(False, "lost").action == "stop"


def test_one_long_motion_is_one_command_until_the_head_rests() -> None:
    """A slow nod outlasts the refractory windows: a second 'faster' (a second speed level) waits for a still window."""
    g = gate(confirm_windows=1, refractory_windows=2)
    seq = [
        "centre_to_down",
        "centre_to_down",
        "centre_to_down",
        "centre_to_down",
        "up_to_centre",
        "centre",
        "centre_to_down",
    ]
    got = [(c.action, c.reason) for c in (g.step(True, "vertical", cls, 0.9) for cls in seq)]
    assert [a for a, _ in got] == ["drive", "none", "none", "none", "none", "none", "drive"]
    assert got[3][1] == "same_intent_until_still" and got[4][1] == "same_intent_until_still"
    # a still window re-arms it whatever its confidence; another intent is not blocked
    g = gate(confirm_windows=1, refractory_windows=0, min_confidence=0.5)
    assert g.step(True, "r", "centre_to_right", 0.9).action == "drive"
    assert g.step(True, "r", "centre_to_left", 0.9).action == "drive"
    assert g.step(True, "r", "centre_to_left", 0.9).action == "none"
    assert g.step(True, "r", "centre", 0.1).action == "hold"
    assert g.step(True, "r", "centre_to_left", 0.9).action == "drive"
