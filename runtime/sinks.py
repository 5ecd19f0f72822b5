"""Where each window's record and command go: JSON lines, and the serial link to the chair.

- :class:`JsonLinesSink` writes one JSON object per window (and one per stop event) to a
  stream or file. Output never blocks the loop: a stream with an OS file descriptor (stdout,
  a pipe, a file) is written by a writer thread from a bounded queue; when the queue is full
  (a reader that stopped reading, a slow disk) records are dropped and counted
  (``dropped``), and a ``{"event": "records_dropped", "count": N}`` line says so when output
  resumes. A write that fails (disk full) is counted (``write_errors``, ``error``), never
  raised into the loop.
- :class:`LinkSink` drives a link with the ``HostLink`` interface of
  ``wheelintent.firmware_link`` (``send_intent``, ``heartbeat``, ``stop``, ``close``; and
  ``stop_now``, ``stop_epoch`` when the link has them): a confirmed intent is sent, an unsafe
  window sends stop, anything else a heartbeat that says whether tracking is on and the
  frame rate *measured* over the last second.
- :class:`LoggingLink` is a placeholder link with that interface that only logs what it
  would send (``--port log:``), for running without hardware; any other URL opens
  ``wheelintent.firmware_link.HostLink`` (pyserial URLs: ``/dev/ttyUSB0``, ``loop://``, ...).

STOP never waits behind anything (docs/SAFETY.md, "Stop paths"): :meth:`LinkSink.stop`
writes the STOP frame straight to the port from the calling thread (the loop, the watchdog,
a signal) and leaves the wait for its ACK to the sink's sender thread; INTENTs and their ACK
retries run on that thread too, so the perception loop never waits for an ACK, and an INTENT
decided before a STOP is never written after it.
"""

from __future__ import annotations

import json
import logging
import os
import sys
import threading
import time
from collections import deque
from collections.abc import Callable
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


def _dumps(obj: dict[str, Any]) -> str:
    try:
        return json.dumps(obj, separators=(",", ":"), allow_nan=False)
    except ValueError:  # a NaN or infinity: write null rather than break the loop
        return json.dumps(_finite(obj), separators=(",", ":"), allow_nan=False)


def _fileno(stream: Any) -> int | None:
    try:
        return int(stream.fileno())
    except (AttributeError, OSError, ValueError):  # io.UnsupportedOperation is an OSError
        return None


class JsonLinesSink:
    """One JSON object per line: each window's record, and ``{"event": "stop", ...}`` on a stop.

    ``path`` opens a file (unbuffered: one write per line); ``stream`` defaults to stdout.
    A stream with a file descriptor is written by a writer thread from a queue of at most
    ``queue_size`` lines (drop-and-count when full), by raw ``os.write`` so that no Python
    buffer lock is ever held by a blocked writer; an in-memory stream (no descriptor, it
    cannot block) is written at once. ``close`` waits at most ``close_timeout`` s for the
    queue to drain and never raises (``error`` holds the first write error).
    """

    def __init__(
        self,
        stream: IO[str] | None = None,
        path: str | None = None,
        *,
        queue_size: int = 256,
        close_timeout: float = 1.0,
    ) -> None:
        self._own = path is not None
        self._file: Any = open(path, "wb", buffering=0) if path else None  # noqa: SIM115
        self._stream = None if path else (stream or sys.stdout)
        self._fd = self._file.fileno() if self._file is not None else _fileno(self._stream)
        if self._fd is not None and self._stream is not None:
            try:
                self._stream.flush()  # what the stream buffered goes out before our raw writes
            except (OSError, ValueError):
                pass
        self.queue_size = queue_size
        self.close_timeout = close_timeout
        self._cond = threading.Condition()
        self._queue: deque[str] = deque()
        self._closing = False
        self._busy = False
        self.lines = 0
        self.dropped = 0
        self._reported = 0
        self.write_errors = 0
        self.error: OSError | None = None
        self._thread: threading.Thread | None = None
        if self._fd is not None:
            self._thread = threading.Thread(
                target=self._writer, name="json-lines writer", daemon=True
            )
            self._thread.start()

    # ------------------------------------------------------------------ writing

    def _put(self, obj: dict[str, Any]) -> None:
        text = _dumps(obj) + "\n"
        if self._thread is None:  # an in-memory stream: cannot block
            with self._cond:
                self._stream.write(text)  # type: ignore[union-attr]
                self._stream.flush()  # type: ignore[union-attr]
                self.lines += 1
            return
        with self._cond:
            if self._closing or len(self._queue) >= self.queue_size:
                self.dropped += 1  # never wait: a record lost is better than a command late
                return
            self._queue.append(text)
            self._cond.notify()

    def _write_raw(self, text: str) -> None:
        data = memoryview(text.encode("utf-8"))
        while data:
            n = os.write(self._fd, data)  # type: ignore[arg-type]
            data = data[n:]

    def _writer(self) -> None:
        while True:
            with self._cond:
                while not self._queue and not self._closing:
                    self._cond.wait()
                if not self._queue:
                    return
                text = self._queue.popleft()
                self._busy = True
                gap = self.dropped - self._reported
                self._reported = self.dropped
            try:
                if gap:
                    self._write_raw(
                        _dumps({"event": "records_dropped", "count": gap, "total": self._reported})
                        + "\n"
                    )
                self._write_raw(text)
                self.lines += 1
            except OSError as exc:  # disk full, reader gone: count it, keep the loop going
                self.write_errors += 1
                if self.error is None:
                    self.error = exc
                    log.error(
                        "output: %s (records are lost; the chair's commands are not affected)", exc
                    )
            finally:
                with self._cond:
                    self._busy = False
                    self._cond.notify_all()

    # ------------------------------------------------------------------ sink API

    def window(self, record: dict[str, Any], command: Command, received: float = 0.0) -> None:
        self._put(record)

    def stop(self, reason: str) -> None:
        self._put({"event": "stop", "reason": reason, "command": {"action": "stop"}})

    def flush(self, timeout: float | None = None) -> bool:
        """Wait until the queue is written (at most ``timeout`` s); True if it was."""
        if self._thread is None:
            return True
        with self._cond:
            return self._cond.wait_for(
                lambda: not self._queue and not self._busy,
                self.close_timeout if timeout is None else timeout,
            )

    def close(self) -> None:
        """Write what is queued (at most ``close_timeout`` s), then close a file this sink opened."""
        if self._thread is not None:
            if not self.flush():
                with self._cond:
                    self.dropped += len(self._queue)
                    self._queue.clear()
                log.error(
                    "output: still blocked after %.1f s at close; %d record(s) dropped in all",
                    self.close_timeout,
                    self.dropped,
                )
            with self._cond:
                self._closing = True
                self._cond.notify_all()
            self._thread.join(timeout=0.1)
        if self._own and self._file is not None:
            try:
                self._file.close()
            except OSError as exc:
                self.write_errors += 1
                self.error = self.error or exc


class LoggingLink:
    """Placeholder link (HostLink's interface) that only logs what it would send: no hardware."""

    def __init__(self, url: str = "log:") -> None:
        self.url = url
        self.sent: list[tuple] = []
        self.is_up = True

    def send_intent(
        self,
        direction: str,
        speed: str,
        confidence: float,
        motion_class: str,
        window_timestamp: float,
    ) -> bool:
        self.sent.append(
            ("intent", direction, speed, round(confidence, 3), motion_class, window_timestamp)
        )
        log.info(
            "link %s: intent %s/%s (%s, %.2f) t=%.3f",
            self.url,
            direction,
            speed,
            motion_class,
            confidence,
            window_timestamp,
        )
        return True

    def heartbeat(self, tracking: bool, frame_rate: float) -> None:
        self.sent.append(("heartbeat", tracking, round(frame_rate, 2)))
        log.debug("link %s: heartbeat tracking=%s fps=%.1f", self.url, tracking, frame_rate)

    def stop(self, reason: str) -> None:
        self.sent.append(("stop", reason))
        log.info("link %s: STOP (%s)", self.url, reason)

    def close(self) -> None:
        self.sent.append(("close",))
        log.info("link %s: closed", self.url)


class LinkSink:
    """Sends each window's command over a link (HostLink or LoggingLink), per docs/PROTOCOL.md.

    Every frame sends a HEARTBEAT (tracking = the frame's face was found and the gate is not
    stopping; the frame rate measured over the last ``rate_window_s`` of frame arrival
    times), so a stalled loop is a silent link that the MCU's watchdog stops. "stop" sends
    STOP when it starts (and every ``stop_repeat_s`` while it lasts); "drive" hands the INTENT,
    stamped with the monotonic time its window's last frame arrived, to the sender thread.
    With the link, "hold" on lost tracking still reports tracking lost: the MCU then stops
    the chair (its rule is stricter than the bundle's hold).

    A link with ``stop_now`` (HostLink) gets the STOP frame written at once by the caller and
    its ACKed confirmation from the sender thread; a link without it gets ``stop`` from the
    caller (it must not block). ``frame_rate`` is the bundle's nominal rate, kept for
    reference only: heartbeats report the measured rate.
    """

    is_link = True

    def __init__(
        self,
        link: Any,
        frame_rate: float | None = None,
        stop_repeat_s: float = 0.5,
        *,
        rate_window_s: float = 1.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.link = link
        self.nominal_rate = frame_rate
        self.stop_repeat_s = stop_repeat_s
        self.rate_window_s = rate_window_s
        self.clock = clock
        self._cond = (
            threading.Condition()
        )  # guards the small state below; never held across link I/O
        self._last_stop: float | None = None
        self._times: deque[float] = deque()
        self._pending: tuple | None = None  # the newest intent not yet handed to the link
        self._confirm: str | None = None  # a STOP whose ACK the sender thread is to wait for
        self._running = True
        self._direct_stop = not callable(getattr(link, "stop_now", None))
        self.failures = 0
        self.cancelled = 0
        self.stops = 0
        self.frame_rate = 0.0
        self._sender = threading.Thread(target=self._send_loop, name="link sender", daemon=True)
        self._sender.start()

    # ------------------------------------------------------------------ measured rate

    def _measure(self, t: float) -> float:
        """Frames per second over the last ``rate_window_s`` of arrival times (0 with fewer than 2)."""
        times = self._times
        if times and t < times[-1]:
            times.clear()  # a clock that went back: start again
        times.append(t)
        while len(times) > 2 and t - times[0] > self.rate_window_s:
            times.popleft()
        span = times[-1] - times[0] if len(times) >= 2 else 0.0
        return (len(times) - 1) / span if span > 0 else 0.0

    # ------------------------------------------------------------------ stop path

    def _stop_now(self, reason: str) -> None:
        """STOP straight to the port from the calling thread; never raises."""
        with self._cond:
            self._pending = None  # an intent not yet sent is never sent after this stop
            self._last_stop = self.clock()
            self.stops += 1
            if not self._direct_stop:
                self._confirm = reason
                self._cond.notify_all()
        try:
            if self._direct_stop:
                self.link.stop(reason)
            else:
                self.link.stop_now(reason)
        except Exception as exc:  # noqa: BLE001 - STOP must never throw into the loop or the watchdog
            log.error("link: STOP (%s) failed: %s: %s", reason, type(exc).__name__, exc)

    def _send_loop(self) -> None:
        while True:
            with self._cond:
                while self._running and self._pending is None and self._confirm is None:
                    self._cond.wait()
                if not self._running:
                    return
                confirm, self._confirm = self._confirm, None
                job = None if confirm is not None else self._pending
                if confirm is None:
                    self._pending = None
            try:
                if confirm is not None:
                    self.link.stop(confirm)  # waits for the ACK (HostLink retries); never raises
                elif job is not None:
                    self._send_intent(job)
            except Exception as exc:  # noqa: BLE001 - the sender must outlive any link error
                self.failures += 1
                log.error("link sender: %s: %s", type(exc).__name__, exc)

    def _send_intent(self, job: tuple) -> None:
        command, received, epoch = job
        args = (
            command.direction,
            command.speed,
            float(command.confidence),
            command.motion_class,
            float(received),
        )
        if epoch is None:
            ok = self.link.send_intent(*args)
        else:
            ok = self.link.send_intent(*args, stop_epoch=epoch)
        if not ok:
            self.failures += 1
            log.warning("link: intent %s not applied", command.motion_class)

    # ------------------------------------------------------------------ sink API

    def window(self, record: dict[str, Any], command: Command, received: float = 0.0) -> None:
        now = self.clock()
        with self._cond:
            self.frame_rate = fps = self._measure(float(received or now))
        tracking = bool(record.get("observation", {}).get("ok")) and command.action != "stop"
        self.link.heartbeat(tracking, fps)  # one frame written, no ACK to wait for
        if command.action == "stop":
            with self._cond:
                due = self._last_stop is None or now - self._last_stop >= self.stop_repeat_s
            if due:
                self._stop_now(command.reason)
            return
        with self._cond:
            self._last_stop = None
            if command.action == "drive":
                epoch = getattr(self.link, "stop_epoch", None)
                self._pending = (command, received or now, epoch)
                self._cond.notify_all()

    def stop(self, reason: str) -> None:
        """Stop the chair now (any thread): the STOP frame goes out before this returns."""
        self._stop_now(reason)

    def close(self) -> None:
        """STOP first, then end the sender and close the link; never raises."""
        self._stop_now("shutdown")
        with self._cond:
            self._running = False
            self._cond.notify_all()
        self._sender.join(timeout=0.5)
        try:
            self.link.close()
        except Exception as exc:  # noqa: BLE001
            log.error("link: close failed: %s: %s", type(exc).__name__, exc)


def open_link(url: str) -> Any:
    """The link for ``--port URL``: ``log:`` gives the logging placeholder, anything else HostLink."""
    if url in ("log", "log:"):
        return LoggingLink(url)
    from wheelintent.firmware_link import HostLink

    return HostLink.open(url)
