"""The safety gate between a window's raw decision and the command sent to the chair.

Policy (from the bundle's ``policy``, docs/BUNDLE.md):

- a window that is not valid (no face or hand, lost tracking, an unreadable frame, a gap,
  still calibrating the neutral pose) gives ``on_no_observation`` ("stop" or "hold"),
  never the last guess;
- an undecided window (motion class None) or one below ``min_confidence`` gives
  ``on_low_confidence``;
- an intent (any motion class but "centre") becomes a command only after
  ``confirm_windows`` consecutive windows agree on it; it fires once per run of agreeing
  windows (edge-triggered), so one head turn is one command; after a command fires, the
  next ``refractory_windows`` windows (default: the window length - 1, i.e. until no window
  shares a frame with the one that fired) fire nothing, because the overlapping windows
  sliding over one motion see it as its neighbouring classes too (centre->right, then
  right->centre as the window leaves it);
- after a command fires, the same command (the same direction and speed) does not fire again
  until a window has been decided "centre" (the head came to rest): one long or slow motion
  outlasts the refractory windows, and a second "faster" would be a second speed level;
- "centre" (a still head) fires nothing;
- a window over which the face box travelled more than ``max_box_drift`` face sizes (the
  body leaning or leaving the view, not a head motion; core.face.box_drift) is undecided:
  ``on_low_confidence`` (reason ``head_translating``; ``hand_translating`` for a hand bundle,
  whose box is the hand's).

Actions: ``"drive"`` (send the confirmed intent), ``"none"`` (safe, nothing new to send),
``"hold"`` (unsure: send nothing new, report tracking lost), ``"stop"`` (stop the chair).
The :class:`Watchdog` stops the chair if the loop sees no frame for ``frame_timeout_s``.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal, get_args

from wheelintent.core.intents import WINDOW

log = logging.getLogger("wheelintent.runtime")

#: what the gate tells the chair for one window: drive (a confirmed intent), none (keep what it does),
#: hold (keep the state, do not act on this window), stop
Action = Literal["drive", "none", "hold", "stop"]
#: what the policy does when unsure
Fallback = Literal["stop", "hold"]
ACTIONS: tuple[str, ...] = get_args(Action)


@dataclass(frozen=True)
class Policy:
    """The stop/hold policy and the confirmation count (bundle.json ``policy``).

    Its defaults are the one home of the policy an exported bundle gets unless told otherwise
    (``export.bundle_writer.DEFAULT_POLICY``).
    """

    on_no_observation: Fallback = "stop"
    on_low_confidence: Fallback = "hold"
    min_confidence: float = 0.1
    confirm_windows: int = 2
    frame_timeout_s: float = 0.5
    neutral_seconds: float = 2.0
    refractory_windows: int = WINDOW - 1
    max_box_drift: float = 0.3

    def __post_init__(self) -> None:
        for name in ("on_no_observation", "on_low_confidence"):
            if getattr(self, name) not in get_args(Fallback):
                raise ValueError(
                    f"policy.{name} = {getattr(self, name)!r}: must be 'stop' or 'hold'"
                )
        if self.refractory_windows < 0:
            raise ValueError(f"policy.refractory_windows = {self.refractory_windows}: must be >= 0")
        if self.confirm_windows < 1:
            raise ValueError(f"policy.confirm_windows = {self.confirm_windows}: must be >= 1")
        if self.frame_timeout_s <= 0:
            raise ValueError(f"policy.frame_timeout_s = {self.frame_timeout_s}: must be > 0")
        if not self.max_box_drift > 0:
            raise ValueError(f"policy.max_box_drift = {self.max_box_drift}: must be > 0")
        if not 0.0 <= self.min_confidence <= 1.0:
            raise ValueError(f"policy.min_confidence = {self.min_confidence}: must be in [0, 1]")

    @classmethod
    def from_dict(cls, d: dict) -> Policy:
        return cls(**{k: d[k] for k in cls.__dataclass_fields__ if k in d})


@dataclass(frozen=True)
class Command:
    """What the gate lets through for one window."""

    action: Action
    reason: str
    motion_class: str | None = None
    direction: str | None = None
    speed: str | None = None
    confidence: float = 0.0
    streak: int = 0

    @property
    def fired(self) -> bool:
        return self.action == "drive"


class SafetyGate:
    """Turns each window's (validity, raw decision) into a :class:`Command` under a :class:`Policy`."""

    def __init__(
        self, policy: Policy, commands: dict[str, dict[str, str]], indicator: str = "head"
    ) -> None:
        self.policy = policy
        self.commands = commands
        #: the drift reason names what travelled: "head_translating" or "hand_translating"
        self.drift_reason = f"{indicator}_translating"
        self._class: str | None = None
        self._streak = 0
        self._since_fire: int | None = None
        self._last_fired: tuple[str | None, str | None] | None = None  # re-armed by a centre window

    def reset(self) -> None:
        """Forget the confirmation streak (after a stall, a recentre or an unsafe window)."""
        self._class = None
        self._streak = 0

    def step(
        self,
        valid: bool,
        reason: str,
        motion_class: str | None = None,
        confidence: float = 0.0,
        drift: float = 0.0,
    ) -> Command:
        """The command for one window: ``valid``, ``reason`` and ``drift`` from the window, the raw decision after."""
        p = self.policy
        if self._since_fire is not None:
            self._since_fire += 1
            if self._since_fire > p.refractory_windows:
                self._since_fire = None
        if not valid:
            self.reset()
            return Command(p.on_no_observation, reason or "no_observation")
        if drift > p.max_box_drift:  # the head travelled across the view: no head motion to read
            self.reset()
            return Command(p.on_low_confidence, self.drift_reason, confidence=confidence)
        if motion_class is None:
            self.reset()
            return Command(p.on_low_confidence, reason or "unsure", confidence=confidence)
        if (
            motion_class == "centre"
        ):  # the head is at rest (whatever the confidence): the same intent may fire again
            self._last_fired = None
        if confidence < p.min_confidence:
            self.reset()
            return Command(
                p.on_low_confidence, "low_confidence", motion_class, confidence=confidence
            )
        if motion_class == "centre":
            self.reset()
            return Command("none", "no_intent", "centre", confidence=confidence)
        if motion_class not in self.commands:
            self.reset()
            return Command(
                "stop",
                f"no command for motion class {motion_class!r}",
                motion_class,
                confidence=confidence,
            )
        if self._since_fire is not None:
            self.reset()
            return Command(
                "none",
                f"refractory {self._since_fire}/{p.refractory_windows}",
                motion_class,
                confidence=confidence,
            )
        self._streak = self._streak + 1 if motion_class == self._class else 1
        self._class = motion_class
        n = p.confirm_windows
        if self._streak < n:
            return Command(
                "none",
                f"confirming {self._streak}/{n}",
                motion_class,
                confidence=confidence,
                streak=self._streak,
            )
        if self._streak > n:
            return Command(
                "none", "already_fired", motion_class, confidence=confidence, streak=self._streak
            )
        cmd = self.commands[motion_class]
        key = (cmd["direction"], cmd["speed"])
        if key == self._last_fired:
            return Command(
                "none",
                "same_intent_until_still",
                motion_class,
                confidence=confidence,
                streak=self._streak,
            )
        self._last_fired = key
        self._since_fire = 0
        return Command(
            "drive",
            "confirmed",
            motion_class,
            cmd["direction"],
            cmd["speed"],
            confidence,
            self._streak,
        )


class Watchdog:
    """Calls ``on_stall(reason)`` once when ``kick`` has not been called for ``timeout_s`` seconds.

    It runs on its own thread so a stalled camera *and* a stalled loop both stop the chair
    within ``timeout_s`` + ``period_s``. After a stall it re-arms at the next ``kick``.
    """

    def __init__(
        self,
        timeout_s: float,
        on_stall: Callable[[str], None],
        *,
        period_s: float | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.timeout_s = timeout_s
        self.period_s = period_s if period_s is not None else min(0.05, timeout_s / 4)
        self._on_stall = on_stall
        self._clock = clock
        self._last = clock()
        self._stalled = False
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.stalls = 0
        self.errors = 0
        self._thread = threading.Thread(target=self._run, name="watchdog", daemon=True)
        self._thread.start()

    def kick(self) -> bool:
        """A frame arrived: the camera and the loop are alive. True if a stall fired since the last kick."""
        with self._lock:
            self._last = self._clock()
            was, self._stalled = self._stalled, False
            return was

    @property
    def stalled(self) -> bool:
        with self._lock:
            return self._stalled

    def _run(self) -> None:
        while not self._stop.wait(self.period_s):
            try:
                fire = False
                with self._lock:
                    if not self._stalled and self._clock() - self._last > self.timeout_s:
                        self._stalled = True
                        self.stalls += 1
                        fire = True
                if fire:
                    self._on_stall("frame_timeout")
            except Exception as exc:  # noqa: BLE001 - the watchdog outlives any error of its callback
                self.errors += 1
                log.error("watchdog: %s: %s", type(exc).__name__, exc)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
