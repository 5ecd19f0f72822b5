"""A simulated motor microcontroller: the firmware side of docs/PROTOCOL.md sections 4 and 5.

It speaks the protocol over any pyserial port or URL and models what the firmware must do:
speed levels, steering, ramps and limits, the watchdog, faults, duplicate suppression and
the counters of dropped frames by reason. Drive it with :meth:`McuSim.step` (one pass: read,
apply, move, report), :meth:`McuSim.run_for`, or a background thread (:meth:`McuSim.start`).

As on a real MCU, the firmware loop (receive, watchdog, ramps) never waits for the line: with
:meth:`McuSim.start`, frames to the host go through a bounded transmit queue drained by a
thread of their own, and a frame that does not fit (a host that stopped reading) is dropped
and counted (``tx_dropped``), so the watchdog keeps its deadline whatever the I/O does. The
record of applied messages (``applied``) and of watchdog trips (``trips``) keeps the newest
``APPLIED_KEPT`` / ``TRIPS_KEPT`` (``applied_total`` counts them all): memory stays flat.
"""

from __future__ import annotations

import threading
import time
from collections import Counter, OrderedDict, deque
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

from .codec import BadFrame, DropReason, Frame, FrameDecoder, encode_frame
from .messages import (
    ALL_CAPABILITIES,
    HOST_TYPES,
    PROTOCOL_VERSION,
    Ack,
    Caps,
    Config,
    Direction,
    Fault,
    Heartbeat,
    Hello,
    Intent,
    McuState,
    Message,
    MsgType,
    Nack,
    NackReason,
    Speed,
    Status,
    Stop,
)
from .ports import open_port

HISTORY = 16
APPLIED_KEPT = 4096
TRIPS_KEPT = 256
TX_QUEUE = 64
FUTURE_SLACK_MS = 100
_ANSWERED = (MsgType.INTENT, MsgType.CONFIG, MsgType.STOP)


def wrap_diff(a: int, b: int) -> int:
    """Signed difference a - b of two u32 millisecond stamps (PROTOCOL.md section 3, wrap-around)."""
    d = (a - b) & 0xFFFFFFFF
    return d - 0x100000000 if d >= 0x80000000 else d


def ramp(value: float, target: float, up_rate: float, down_rate: float, dt: float) -> float:
    """Move ``value`` towards ``target`` at most ``rate * dt`` (per-mille ramps, PROTOCOL.md section 3)."""
    if value < target:
        return min(target, value + up_rate * dt)
    if value > target:
        return max(target, value - down_rate * dt)
    return value


@dataclass
class WatchdogTrip:
    """One watchdog trip: when the last valid frame came, when the trip fired, when the chair stood."""

    last_feed: float
    tripped: float
    standstill: float | None = None
    speed_at_trip: float = 0.0

    @property
    def trip_delay(self) -> float:
        """Seconds from the last valid HEARTBEAT/INTENT to the trip."""
        return self.tripped - self.last_feed

    @property
    def stop_delay(self) -> float | None:
        """Seconds from the last valid HEARTBEAT/INTENT to standstill."""
        return None if self.standstill is None else self.standstill - self.last_feed


class McuSim:
    """The simulated microcontroller on ``port_or_url``."""

    def __init__(
        self,
        port_or_url: Any,
        *,
        min_version: int = PROTOCOL_VERSION,
        max_version: int = PROTOCOL_VERSION,
        capabilities: int = ALL_CAPABILITIES,
        status_period: float = 0.1,
        firmware: int = 1,
        tick: float = 0.002,
        clock: Callable[[], float] = time.monotonic,
        defaults: Config | None = None,
    ) -> None:
        self.port = (
            open_port(port_or_url, timeout=tick) if isinstance(port_or_url, str) else port_or_url
        )
        if not isinstance(port_or_url, str):
            self.port.timeout = tick
        self.min_version, self.max_version = min_version, max_version
        self.capabilities = capabilities
        self.status_period = status_period
        self.firmware = firmware
        self.clock = clock
        self.defaults = defaults or Config()
        # HELLO and STOP always travel in version 1 (frozen layouts); the rest in the negotiated one.
        versions = frozenset(range(min_version, max_version + 1)) | {PROTOCOL_VERSION}
        self._decoder = FrameDecoder(versions=versions, accept=HOST_TYPES)
        self._lock = threading.RLock()
        self._thread: threading.Thread | None = None
        self._running = False
        self._boot = clock()
        self.dropped: Counter[str] = (
            Counter()
        )  # frames failing a receiver check, by DropReason value
        self.ignored: Counter[str] = (
            Counter()
        )  # valid frames not applied: stale/no_session/duplicate
        self.nacks: Counter[str] = Counter()
        self.rx_ok = 0
        self.watchdog_trips = 0
        self.trips: deque[WatchdogTrip] = deque(maxlen=TRIPS_KEPT)
        #: (time, seq, message) applied once each: the newest APPLIED_KEPT; applied_total counts all
        self.applied: deque[tuple[float, int, Message]] = deque(maxlen=APPLIED_KEPT)
        self.applied_total = 0
        self.tx_seq = 0
        self.tx_errors = 0
        self.tx_dropped = 0
        self._tx: deque[bytes] = deque()
        self._tx_cond = threading.Condition()
        self._tx_thread: threading.Thread | None = None
        self.on_frame: Callable[[float, Frame | BadFrame], None] | None = None
        self.speed = 0.0  # actual speed, per-mille of full speed
        self.steering = 0.0  # actual steering, -1000 (full left) .. +1000 (full right)
        self._reset_session(session=False)
        self._last_step: float | None = None
        self._last_status = -1e9

    # ------------------------------------------------------------------ state

    def _reset_session(self, *, session: bool, version: int = PROTOCOL_VERSION) -> None:
        now = self.clock()
        self.session = session
        self.version = version
        self.config = self.defaults
        self.level = 0
        self.steer_target = 0.0
        self.steer_until = 0.0
        self.stopping = self.speed > 0
        self.faults = Fault.NONE if session else Fault.NO_SESSION
        self.last_feed: float | None = now if session else None
        self.host_ref: tuple[int, float] | None = None
        self.last_hb_ms: int | None = None
        self.last_intent_ms: int | None = None
        self.last_seq = 0
        self.history: OrderedDict[tuple[int, int, int], bytes] = OrderedDict()

    @property
    def state(self) -> McuState:
        """NO_SESSION, IDLE, DRIVING or STOPPING (PROTOCOL.md section 3, STATUS)."""
        if not self.session:
            return McuState.NO_SESSION if self.speed <= 0 else McuState.STOPPING
        if self.stopping and self.speed > 0:
            return McuState.STOPPING
        if self.speed > 0 or self.level > 0:
            return McuState.DRIVING
        return McuState.IDLE

    def status(self) -> Status:
        """The STATUS message describing the current state."""
        return Status(
            self.state,
            self.level,
            self.config.max_level,
            round(self.speed),
            round(self.steering),
            int(self.faults),
            self.watchdog_trips & 0xFFFF,
            self.rx_ok & 0xFFFF,
            sum(self.dropped.values()) & 0xFFFF,
            self.last_seq,
            int((self.clock() - self._boot) * 1000) & 0xFFFFFFFF,
        )

    def snapshot(self) -> dict[str, Any]:
        """Everything a test or the CLI wants to see, as plain values."""
        with self._lock:
            return {
                "state": self.state.name,
                "session": self.session,
                "level": self.level,
                "speed_pm": round(self.speed, 1),
                "steering_pm": round(self.steering, 1),
                "faults": [f.name for f in Fault if f and f in self.faults],
                "watchdog_trips": self.watchdog_trips,
                "rx_ok": self.rx_ok,
                "dropped": dict(self.dropped),
                "ignored": dict(self.ignored),
                "nacks": dict(self.nacks),
                "applied": self.applied_total,
                "tx_dropped": self.tx_dropped,
            }

    # ------------------------------------------------------------------ I/O

    def _send(self, msg: Message, version: int | None = None) -> bytes:
        frame = encode_frame(msg, self.tx_seq, self.version if version is None else version)
        self.tx_seq = (self.tx_seq + 1) & 0xFF
        self._write(frame)
        return frame

    def _write(self, frame: bytes) -> None:
        data = b"\x00" + frame
        if self._tx_thread is None:  # stepped by the caller: write at once
            self._write_port(data)
            return
        with self._tx_cond:  # the firmware loop never waits for the line: queue, or drop when full
            if len(self._tx) >= TX_QUEUE:
                self.tx_dropped += 1
                return
            self._tx.append(data)
            self._tx_cond.notify()

    def _write_port(self, data: bytes) -> None:
        try:
            self.port.write(data)
        except Exception:  # noqa: BLE001 - a broken line must not kill the firmware loop
            self.tx_errors += 1  # the host's retries and this side's watchdog handle the rest

    def _tx_loop(self) -> None:
        while True:
            with self._tx_cond:
                while self._running and not self._tx:
                    self._tx_cond.wait(0.1)
                if not self._running:
                    return
                data = self._tx.popleft()
            self._write_port(data)

    def step(self, now: float | None = None) -> None:
        """One firmware loop: read what arrived (waiting up to the port timeout), apply, move, report."""
        try:
            data = self.port.read(self.port.in_waiting or 1)
        except Exception:  # noqa: BLE001 - port closed under us: keep the physics running
            data = b""
        with self._lock:
            if data:
                for result in self._decoder.feed(data):
                    self._handle(result)
            self._update(self.clock() if now is None else now)

    def run_for(self, seconds: float) -> None:
        """Run the loop for ``seconds`` of the clock."""
        end = self.clock() + seconds
        while self.clock() < end:
            self.step()

    def start(self) -> McuSim:
        """Run the loop in a background thread until :meth:`close`."""
        if self._thread is None:
            self._running = True
            self._tx_thread = threading.Thread(target=self._tx_loop, name="McuSim tx", daemon=True)
            self._tx_thread.start()
            self._thread = threading.Thread(target=self._loop, name="McuSim", daemon=True)
            self._thread.start()
        return self

    def _loop(self) -> None:
        while self._running:
            self.step()

    def close(self) -> None:
        """Stop the thread and close the port."""
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout=2)
            self._thread = None
        if self._tx_thread is not None:
            with self._tx_cond:
                self._tx_cond.notify_all()
            self._tx_thread.join(
                timeout=0.5
            )  # a write blocked on a dead line is left behind (daemon)
            self._tx_thread = None
        try:
            self.port.close()
        except Exception:  # noqa: BLE001
            pass

    def __enter__(self) -> McuSim:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ protocol

    def _handle(self, result: Frame | BadFrame) -> None:
        now = self.clock()
        if self.on_frame is not None:
            self.on_frame(now, result)
        if isinstance(result, BadFrame):
            self.dropped[result.reason.value] += 1
            if (
                result.reason is DropReason.PAYLOAD
                and result.type in _ANSWERED
                and result.seq is not None
            ):
                self.nacks["BAD_VALUE"] += 1
                self._send(Nack(result.seq, result.type, NackReason.BAD_VALUE))
            return
        msg, seq = result.msg, result.seq
        if result.version != self.version and not isinstance(msg, (Hello, Stop)):
            self.dropped[DropReason.VERSION.value] += 1
            return
        self.rx_ok += 1
        key = (seq, int(msg.TYPE), result.crc)
        if msg.TYPE in _ANSWERED and key in self.history:
            self.ignored["duplicate"] += 1
            self._write(self.history[key])  # answer again, apply nothing
            return
        if isinstance(msg, Hello):
            self._hello(seq, msg, now)
            return
        if isinstance(msg, Heartbeat):
            self._heartbeat(seq, msg, now)
            return
        if isinstance(msg, Stop):
            self._stop_motion(Fault.STOPPED)
            self._applied(now, seq, msg)
            reply = self._send(Ack(seq, MsgType.STOP))
        elif isinstance(msg, Intent):
            reply = self._intent(seq, msg, now)
        elif isinstance(msg, Config):
            reply = self._config(seq, msg, now)
        else:  # pragma: no cover - the decoder only accepts host types
            return
        self.history[key] = reply
        while len(self.history) > HISTORY:
            self.history.popitem(last=False)

    def _applied(self, now: float, seq: int, msg: Message) -> None:
        self.applied.append((now, seq, msg))
        self.applied_total += 1
        self.last_seq = seq

    def _nack(self, seq: int, msg_type: MsgType, reason: NackReason) -> bytes:
        self.nacks[reason.name] += 1
        return self._send(Nack(seq, msg_type, reason))

    def _hello(self, seq: int, msg: Hello, now: float) -> None:
        common = min(msg.max_version, self.max_version)
        ok = common >= max(msg.min_version, self.min_version)
        self._reset_session(session=ok, version=common if ok else PROTOCOL_VERSION)
        if ok:
            self.host_ref = (msg.host_time_ms, now)
            self._applied(now, seq, msg)
        self._send(
            Caps(
                seq,
                common if ok else 0,
                self.min_version,
                self.max_version,
                self.capabilities,
                self.config.max_level,
                self.config.watchdog_ms,
                self.firmware,
            ),
            version=PROTOCOL_VERSION,
        )

    def _heartbeat(self, seq: int, msg: Heartbeat, now: float) -> None:
        if not self.session:
            self.ignored["no_session"] += 1
            return
        if self.last_hb_ms is not None and wrap_diff(msg.host_time_ms, self.last_hb_ms) <= 0:
            self.ignored["stale_heartbeat"] += 1
            return
        self.last_hb_ms = msg.host_time_ms
        self.host_ref = (msg.host_time_ms, now)
        self._feed(now)
        self._applied(now, seq, msg)
        lost = Fault.NONE
        if not msg.tracking:
            lost |= Fault.TRACKING_LOST
        if msg.frame_rate_cfps < self.config.min_frame_rate_cfps:
            lost |= Fault.LOW_FRAME_RATE
        if lost:
            if not (self.faults & (Fault.TRACKING_LOST | Fault.LOW_FRAME_RATE)):
                self._stop_motion(Fault.NONE)
            self.faults = (self.faults & ~(Fault.TRACKING_LOST | Fault.LOW_FRAME_RATE)) | lost
        else:
            self.faults &= ~(Fault.TRACKING_LOST | Fault.LOW_FRAME_RATE)

    def _feed(self, now: float) -> None:
        self.last_feed = now
        self.faults &= ~Fault.WATCHDOG

    def _host_now_ms(self, now: float) -> int | None:
        if self.host_ref is None:
            return None
        host_ms, at = self.host_ref
        return (host_ms + int((now - at) * 1000)) & 0xFFFFFFFF

    def _intent(self, seq: int, msg: Intent, now: float) -> bytes:
        if not self.session:
            return self._nack(seq, MsgType.INTENT, NackReason.NOT_READY)
        if self.faults & (Fault.TRACKING_LOST | Fault.LOW_FRAME_RATE):
            return self._nack(seq, MsgType.INTENT, NackReason.NOT_TRACKING)
        host_now = self._host_now_ms(now)
        if host_now is not None:
            age = wrap_diff(host_now, msg.window_timestamp_ms)
            if age > self.config.intent_max_age_ms or age < -FUTURE_SLACK_MS:
                return self._nack(seq, MsgType.INTENT, NackReason.STALE)
        if (
            self.last_intent_ms is not None
            and wrap_diff(msg.window_timestamp_ms, self.last_intent_ms) <= 0
        ):
            return self._nack(seq, MsgType.INTENT, NackReason.STALE)
        cfg = self.config
        self.last_intent_ms = msg.window_timestamp_ms
        if msg.speed == Speed.FASTER:
            self.level = min(cfg.max_level, self.level + 1)
        elif msg.speed == Speed.SLOWER:
            self.level = max(0, self.level - 1)
        if msg.direction == Direction.STRAIGHT:
            self.steer_target = 0.0
        else:
            self.steer_target = float(
                cfg.max_steer_pm if msg.direction == Direction.RIGHT else -cfg.max_steer_pm
            )
            self.steer_until = now + cfg.steer_hold_ms / 1000
        self.stopping = self.stopping and self.level == 0
        self.faults &= ~Fault.STOPPED
        self._feed(now)
        self._applied(now, seq, msg)
        return self._send(Ack(seq, MsgType.INTENT))

    def _config(self, seq: int, msg: Config, now: float) -> bytes:
        if not self.session:
            return self._nack(seq, MsgType.CONFIG, NackReason.NOT_READY)
        if not self.capabilities & 1:
            return self._nack(seq, MsgType.CONFIG, NackReason.UNSUPPORTED)
        if msg.problems():  # the decoder already refuses these; kept for direct callers
            return self._nack(seq, MsgType.CONFIG, NackReason.BAD_VALUE)
        self.config = replace(msg)
        self.level = min(self.level, msg.max_level)
        self._applied(now, seq, msg)
        return self._send(Ack(seq, MsgType.CONFIG))

    def _stop_motion(self, flag: Fault) -> None:
        self.level = 0
        self.steer_target = 0.0
        self.stopping = True
        self.faults |= flag

    # ------------------------------------------------------------------ physics

    def _update(self, now: float) -> None:
        dt = 0.0 if self._last_step is None else max(0.0, now - self._last_step)
        self._last_step = now
        cfg = self.config
        if self.session and self.last_feed is not None and not self.faults & Fault.WATCHDOG:
            if now - self.last_feed > cfg.watchdog_ms / 1000:
                self._stop_motion(Fault.WATCHDOG)
                self.watchdog_trips += 1
                self.trips.append(
                    WatchdogTrip(self.last_feed, now, None if self.speed > 0 else now, self.speed)
                )
        if self.steer_target and now >= self.steer_until:
            self.steer_target = 0.0
        target = (
            0.0
            if (self.stopping or self.level == 0 or not self.session)
            else (self.level / cfg.max_level * cfg.max_speed_pm)
        )
        down = cfg.stop_decel_pm_s if (self.stopping or not self.session) else cfg.decel_pm_s
        self.speed = ramp(self.speed, target, cfg.accel_pm_s, down, dt)
        self.steering = ramp(
            self.steering, self.steer_target, cfg.steer_rate_pm_s, cfg.steer_rate_pm_s, dt
        )
        if self.speed <= 0:
            self.stopping = False
            for trip in reversed(self.trips):
                if trip.standstill is not None:
                    break
                trip.standstill = now
        period = self.status_period if self.session else 5 * self.status_period
        if now - self._last_status >= period:
            self._last_status = now
            self._send(self.status())
