"""The decision loop: capture -> stage -> ONNX features -> window -> decision -> safety gate -> sinks.

One record per source frame (each new frame ends a new window); the record is what the
JSON-lines sink prints:

``{"frame", "t", "window": {"valid", "reason", "resampled", "drift"}, "raw": {motion_class, family,
confidence, direction, speed, reason} | null, "command": {action, motion_class, direction,
speed}, "reason", "fired", "neutral", "dropped", "timing": {...} (milliseconds)}``

``timing.decide_ms`` is the latency from the window's last frame's features to the
command (window assembly, the decision rules, the gate); ``timing.frame_ms`` adds that
frame's localisation and features (frame in hand -> command). A live source that delivers
no frame for ``policy.frame_timeout_s`` stops the chair (``{"event": "stop"}``), and so does
the :class:`~wheelintent.runtime.safety.Watchdog` if the loop itself stalls; after either, the
window, the tracking and the confirmation count start again, so no intent is built from frames
from before the stall. Every stop goes to every sink, each guarded, links first
(:meth:`Runtime.stop_all`); a source that ends early (a truncated video) ends with a stop event
that says why.
"""

from __future__ import annotations

import logging
import signal
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

from wheelintent.core.decision import Decision
from wheelintent.runtime.capture import Frame, FrameTimeout
from wheelintent.runtime.neutral import NeutralPose
from wheelintent.runtime.recogniser import FrameResult, OnnxRecogniser
from wheelintent.runtime.safety import Command, Policy, SafetyGate, Watchdog
from wheelintent.runtime.sinks import Sink
from wheelintent.runtime.window import FeatureWindow, FrameFeatures, Window

log = logging.getLogger("wheelintent.runtime")


def _ms(seconds: float) -> float:
    return round(seconds * 1000.0, 3)


@dataclass
class RunSummary:
    """Counts of one run."""

    frames: int = 0
    windows: int = 0
    fired: int = 0
    stops: int = 0
    timeouts: int = 0
    dropped: int = 0
    sink_errors: int = 0
    loop_stalls: int = 0
    end_reason: str = ""
    actions: dict[str, int] = field(default_factory=dict)
    fired_classes: dict[str, int] = field(default_factory=dict)
    wall_s: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


class Runtime:
    """Per-frame processing with the bundle's policy; thread-safe ``recentre()``."""

    def __init__(
        self,
        recogniser: OnnxRecogniser,
        sinks: Iterable[Sink],
        *,
        policy: Policy | None = None,
        source_rate: float | None = None,
        observers: Iterable[Callable[[Frame, FrameResult, Window, dict], None]] = (),
    ) -> None:
        bundle = recogniser.bundle
        self.recogniser = recogniser
        self.policy = policy or Policy.from_dict(bundle.policy)
        self.sinks = list(sinks)
        self.observers = list(observers)
        self.window = FeatureWindow(bundle.window, bundle.frame_rate, source_rate)
        self.neutral = NeutralPose(self.policy.neutral_seconds, source_rate or bundle.frame_rate)
        self.gate = SafetyGate(
            self.policy, recogniser.commands, getattr(bundle, "indicator", "head")
        )
        self.summary = RunSummary()
        self._recentre = threading.Event()
        self.quit = threading.Event()
        self._last_t: float | None = None

    def recentre(self) -> None:
        """Ask for the neutral pose to be learned again from the next frames (any thread)."""
        self._recentre.set()

    def request_quit(self) -> None:
        """Ask :func:`run` to end after the current frame (any thread; the source is not touched)."""
        self.quit.set()

    def _apply_recentre(self) -> None:
        if self._recentre.is_set():
            self._recentre.clear()
            self.neutral.recentre()
            self.recogniser.recentre()  # a stage that keeps the calibrated driver face forgets it
            self.gate.reset()

    def process(self, frame: Frame, dropped: int = 0) -> dict[str, Any]:
        """Run one frame through the loop; send and return its window's record."""
        t_in = time.perf_counter()
        self._apply_recentre()
        if self._last_t is not None and frame.t <= self._last_t:
            frame = Frame(
                frame.index, self._last_t + 1e-6, frame.image, frame.reason, frame.received
            )
        self._last_t = frame.t
        try:
            result = self.recogniser.frame(frame.image, frame.reason)
        except Exception as exc:  # noqa: BLE001 - a frame that breaks the pipeline stops the chair
            log.warning("frame %d: %s: %s", frame.index, type(exc).__name__, exc)
            self.recogniser.reset()
            result = FrameResult(False, f"error: {type(exc).__name__}", None, None, 0.0, 0.0)
        t_feat = time.perf_counter()
        calibrating = not self.neutral.ready
        if calibrating:
            self.neutral.update(result.features if result.ok else None, frame.t)
        win = self.window.push(
            FrameFeatures(
                frame.index, frame.t, result.ok, result.reason, result.features, result.box
            )
        )
        raw = None
        if calibrating:  # always stop while learning the neutral pose, whatever the hold policy
            self.gate.reset()
            command = Command("stop", "calibrating")
        elif not win.ok or win.features is None:
            command = self.gate.step(False, win.reason)
        else:
            try:
                decision = self.recogniser.decide(win.features, self.neutral.value)
            except Exception as exc:  # noqa: BLE001 - a rule that fails is "cannot decide": stop
                log.warning(
                    "frame %d: decision failed: %s: %s", frame.index, type(exc).__name__, exc
                )
                decision = Decision(None, None, 0.0, None, None, f"error: {type(exc).__name__}")
            raw = {
                "motion_class": decision.motion_class,
                "family": decision.family,
                "confidence": round(float(decision.confidence), 4),
                "direction": decision.direction,
                "speed": decision.speed,
                "reason": decision.reason,
            }
            command = self.gate.step(
                True, decision.reason, decision.motion_class, float(decision.confidence), win.drift
            )
        t_dec = time.perf_counter()
        record = self._record(
            frame,
            result,
            win,
            raw,
            command,
            dropped,
            {
                "observe_ms": _ms(result.observe_s),
                "features_ms": _ms(result.features_s),
                "decide_ms": _ms(t_dec - t_feat),
                "frame_ms": _ms(t_dec - t_in),
            },
        )
        for sink in self.sinks:  # one failing sink must not keep the command from the others
            try:
                sink.window(record, command, frame.received)
            except Exception as exc:  # noqa: BLE001
                self._sink_error(sink, exc)
        for obs in self.observers:
            try:
                obs(frame, result, win, record)
            except Exception as exc:  # noqa: BLE001
                self._sink_error(obs, exc)
        self._count(command, dropped)
        return record

    def _sink_error(self, sink: Any, exc: Exception) -> None:
        self.summary.sink_errors += 1
        if self.summary.sink_errors <= 3:
            log.error("%s failed: %s: %s", type(sink).__name__, type(exc).__name__, exc)

    def _record(
        self,
        frame: Frame,
        result: FrameResult,
        win: Window,
        raw: dict | None,
        command: Command,
        dropped: int,
        timing: dict[str, float],
    ) -> dict[str, Any]:
        done, need = self.neutral.progress
        return {
            "frame": frame.index,
            "t": round(float(frame.t), 4),
            "observation": {
                "ok": result.ok,
                "reason": result.reason,
                "box": list(result.box) if result.box else None,
            },
            "window": {
                "valid": win.ok,
                "reason": win.reason,
                "resampled": win.resampled,
                "drift": round(win.drift, 3),
            },
            "raw": raw,
            "command": {
                "action": command.action,
                "motion_class": command.motion_class if command.fired else None,
                "direction": command.direction,
                "speed": command.speed,
            },
            "reason": command.reason,
            "fired": command.fired,
            "neutral": "ready" if self.neutral.ready else f"calibrating {done:.2f}/{need:.2f} s",
            "dropped": dropped,
            "timing": timing,
        }

    def _count(self, command: Command, dropped: int) -> None:
        s = self.summary
        s.frames += 1
        s.windows += 1
        s.dropped = dropped
        s.actions[command.action] = s.actions.get(command.action, 0) + 1
        if command.fired and command.motion_class is not None:
            s.fired += 1
            s.fired_classes[command.motion_class] = s.fired_classes.get(command.motion_class, 0) + 1
        if command.action == "stop":
            s.stops += 1

    def stop_all(self, reason: str) -> None:
        """Stop on every sink, links first, each guarded: one failing sink never keeps STOP from another."""
        for sink in sorted(self.sinks, key=lambda s: not getattr(s, "is_link", False)):
            try:
                sink.stop(reason)
            except Exception as exc:  # noqa: BLE001
                self._sink_error(sink, exc)

    def forget(self) -> None:
        """Forget the window, the tracking and the confirmation count (after a stall of any kind)."""
        self.window.clear()
        self.gate.reset()
        try:
            self.recogniser.reset()
        except Exception as exc:  # noqa: BLE001
            log.warning("recogniser reset failed: %s: %s", type(exc).__name__, exc)

    def stall(self, reason: str) -> None:
        """The source stopped delivering frames: stop the chair and forget the window and tracking."""
        self.stop_all(reason)
        self.forget()
        self.summary.timeouts += 1


def run(
    runtime: Runtime,
    source: Any,
    *,
    max_frames: int | None = None,
    watchdog: bool = True,
    handle_signals: bool = False,
    watchdog_clock: Callable[[], float] = time.monotonic,
) -> RunSummary:
    """Read ``source`` to its end (or ``max_frames``, or :meth:`Runtime.request_quit`), one record
    per frame; return the counts.

    A live source's ``read(timeout)`` raising :class:`FrameTimeout` stops the chair and the
    loop keeps waiting for the camera; the watchdog stops it when the loop itself stalls, and
    the first frame after a stall of either kind starts a new window. A source whose
    ``end_reason`` is set when it ends (a truncated video) sends a stop with that reason.
    With ``handle_signals``, SIGUSR1 asks for a recentre (``wheelintent run`` installs its
    own handlers, before anything slow).
    """
    timeout = runtime.policy.frame_timeout_s
    dog = Watchdog(timeout, runtime.stop_all, clock=watchdog_clock) if watchdog else None
    old = None
    if (
        handle_signals
        and hasattr(signal, "SIGUSR1")
        and threading.current_thread() is threading.main_thread()
    ):
        old = signal.signal(signal.SIGUSR1, lambda *_: runtime.recentre())
    t0 = time.perf_counter()
    try:
        while (
            max_frames is None or runtime.summary.frames < max_frames
        ) and not runtime.quit.is_set():
            try:
                frame = source.read(timeout=timeout)
            except FrameTimeout:
                runtime.stall("frame_timeout")
                continue
            if frame is None:
                end = str(getattr(source, "end_reason", "") or "")
                if end:
                    log.warning("%s", end)
                    runtime.summary.end_reason = end
                    runtime.stop_all(end)
                break
            if runtime.quit.is_set():
                break
            if dog and dog.kick():  # the watchdog stopped the chair since the last frame
                runtime.summary.loop_stalls += 1
                runtime.forget()
            runtime.process(frame, getattr(source, "dropped", 0))
    finally:
        if dog:
            dog.close()
            runtime.summary.timeouts += dog.stalls
        if old is not None:
            signal.signal(signal.SIGUSR1, old)
        runtime.summary.wall_s = round(time.perf_counter() - t0, 3)
    return runtime.summary
