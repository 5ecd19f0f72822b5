"""Where each window's record and command go: JSON lines, and the serial link to the chair.

- :class:`JsonLinesSink` writes one JSON object per window (and one per stop event) to a
  stream or file.
- :class:`LinkSink` drives a link with the ``HostLink`` interface of
  ``wheelintent.firmware_link`` (``send_intent``, ``heartbeat``, ``stop``, ``close``):
  a confirmed intent is sent, an unsafe window sends stop (every window, idempotent, so a
  lost message is repeated), anything else a heartbeat that says whether tracking is on.
- :class:`LoggingLink` is a placeholder link with that interface that only logs what it
  would send (``--port log:``), for running without hardware; any other URL opens
  ``wheelintent.firmware_link.HostLink`` (pyserial URLs: ``/dev/ttyUSB0``, ``loop://``, ...).

Every method may be called from the watchdog thread as well as the loop: they lock.
"""

from __future__ import annotations

import json
import logging
import sys
import threading
import time
from typing import IO, Any, Protocol

from wheelintent.runtime.safety import Command

log = logging.getLogger("wheelintent.runtime")


class Sink(Protocol):
    def window(self, record: dict[str, Any], command: Command, received: float) -> None: ...
    def stop(self, reason: str) -> None: ...
    def close(self) -> None: ...


def _finite(obj: Any) -> Any:
    """``obj`` with every NaN or infinite float replaced by None (JSON has no NaN)."""
    if isinstance(obj, float):
        return obj if obj == obj and obj not in (float("inf"), float("-inf")) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


class JsonLinesSink:
    """One JSON object per line: each window's record, and ``{"event": "stop", ...}`` on a stall."""

    def __init__(self, stream: IO[str] | None = None, path: str | None = None) -> None:
        self._own = path is not None
        self._stream = open(path, "w", encoding="utf-8") if path else (stream or sys.stdout)  # noqa: SIM115
        self._lock = threading.Lock()
        self.lines = 0

    def _write(self, obj: dict[str, Any]) -> None:
        try:
            text = json.dumps(obj, separators=(",", ":"), allow_nan=False)
        except ValueError:  # a NaN or infinity: write null rather than break the loop
            text = json.dumps(_finite(obj), separators=(",", ":"), allow_nan=False)
        with self._lock:
            self._stream.write(text + "\n")
            self._stream.flush()
            self.lines += 1

    def window(self, record: dict[str, Any], command: Command, received: float = 0.0) -> None:
        self._write(record)

    def stop(self, reason: str) -> None:
        self._write({"event": "stop", "reason": reason, "command": {"action": "stop"}})

    def close(self) -> None:
        if self._own:
            self._stream.close()


class LoggingLink:
    """Placeholder link (HostLink's interface) that only logs what it would send: no hardware."""

    def __init__(self, url: str = "log:") -> None:
        self.url = url
        self.sent: list[tuple] = []
        self.is_up = True

    def send_intent(self, direction: str, speed: str, confidence: float, motion_class: str,
                    window_timestamp: float) -> bool:
        self.sent.append(("intent", direction, speed, round(confidence, 3), motion_class, window_timestamp))
        log.info("link %s: intent %s/%s (%s, %.2f) t=%.3f", self.url, direction, speed, motion_class,
                 confidence, window_timestamp)
        return True

    def heartbeat(self, tracking: bool, frame_rate: float) -> None:
        self.sent.append(("heartbeat", tracking, round(frame_rate, 2)))
        log.debug("link %s: heartbeat tracking=%s fps=%.1f", self.url, tracking, frame_rate)

    def stop(self, reason: str) -> None:
        self.sent.append(("stop", reason))
        log.info("link %s: STOP (%s)", self.url, reason)

    def close(self) -> None:
        log.info("link %s: closed", self.url)


class LinkSink:
    """Sends each window's command over a link (HostLink or LoggingLink), per docs/PROTOCOL.md.

    Every frame sends a HEARTBEAT (tracking = the frame's face was found and the gate is not
    stopping), so a stalled loop is a silent link that the MCU's watchdog stops. "stop" sends
    STOP when it starts (and every ``stop_repeat_s`` while it lasts); "drive" sends the INTENT
    after the heartbeat, stamped with the monotonic time its window's last frame arrived.
    With the link, "hold" on lost tracking still reports tracking lost: the MCU then stops
    the chair (its rule is stricter than the bundle's hold).
    """

    def __init__(self, link: Any, frame_rate: float, stop_repeat_s: float = 0.5) -> None:
        self.link = link
        self.frame_rate = frame_rate
        self.stop_repeat_s = stop_repeat_s
        self._lock = threading.Lock()
        self._last_stop: float | None = None
        self.failures = 0

    def _stop(self, reason: str, now: float) -> None:
        if self._last_stop is None or now - self._last_stop >= self.stop_repeat_s:
            self.link.stop(reason)
            self._last_stop = now

    def window(self, record: dict[str, Any], command: Command, received: float = 0.0) -> None:
        now = time.monotonic()
        with self._lock:
            tracking = bool(record.get("observation", {}).get("ok")) and command.action != "stop"
            self.link.heartbeat(tracking, self.frame_rate)
            if command.action == "stop":
                self._stop(command.reason, now)
                return
            self._last_stop = None
            if command.action == "drive":
                ok = self.link.send_intent(command.direction, command.speed, float(command.confidence),
                                           command.motion_class, float(received or now))
                if not ok:
                    self.failures += 1
                    log.warning("link: intent %s not applied", command.motion_class)

    def stop(self, reason: str) -> None:
        with self._lock:
            self.link.stop(reason)
            self._last_stop = time.monotonic()

    def close(self) -> None:
        with self._lock:
            try:
                self.link.stop("shutdown")
            finally:
                self.link.close()


def open_link(url: str) -> Any:
    """The link for ``--port URL``: ``log:`` gives the logging placeholder, anything else HostLink."""
    if url in ("log", "log:"):
        return LoggingLink(url)
    from wheelintent.firmware_link import HostLink

    return HostLink.open(url)
