"""The host side of the link: handshake, INTENT/CONFIG with ACK and bounded retries, heartbeats,
STOP, link-down detection and recovery (docs/PROTOCOL.md sections 4 and 5)."""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import replace
from typing import Any

from .codec import BadFrame, Frame, FrameDecoder, encode_frame
from .messages import (
    ALL_CAPABILITIES,
    CONFIG_NAMES,
    MAX_MOTION_CLASS,
    MCU_TYPES,
    PROTOCOL_VERSION,
    Ack,
    Capability,
    Caps,
    Config,
    Direction,
    Heartbeat,
    Hello,
    Intent,
    Message,
    MsgType,
    Nack,
    NackReason,
    Speed,
    Status,
    Stop,
)
from .ports import open_port

log = logging.getLogger(__name__)

DIRECTIONS = {"straight": Direction.STRAIGHT, "left": Direction.LEFT, "right": Direction.RIGHT}
SPEEDS = {"keep": Speed.KEEP, "faster": Speed.FASTER, "slower": Speed.SLOWER}
REHELLO_PERIOD = 0.2
HELLO_RESEND = 0.1
FUTURE_SLACK = 0.1


class LinkError(Exception):
    """The link to the motor microcontroller cannot be opened or used."""


class _Cancelled(Exception):
    """An INTENT (or its retry) not written because a STOP went out after it was decided."""


class _Waiter:
    __slots__ = ("msg_type", "reply")

    def __init__(self, msg_type: MsgType) -> None:
        self.msg_type = msg_type
        self.reply: Ack | Nack | None = None


def _ms(t: float) -> int:
    return int(round(t * 1000)) & 0xFFFFFFFF


class HostLink:
    """The host's end of the serial link to the wheelchair's motor microcontroller.

    Thread-safe: ``heartbeat`` (perception loop), ``send_intent`` and ``stop`` may be called
    from different threads. Time stamps are ``time.monotonic()`` seconds.
    """

    def __init__(
        self,
        port: Any,
        *,
        ack_timeout: float = 0.05,
        retries: int = 3,
        handshake_timeout: float = 1.0,
        intent_max_age: float = 0.5,
        silence_timeout: float = 1.0,
        clock: Callable[[], float] = time.monotonic,
        name: str | None = None,
    ) -> None:
        if ack_timeout <= 0 or retries < 0 or handshake_timeout <= 0:
            raise ValueError("ack_timeout and handshake_timeout must be > 0, retries >= 0")
        self.port = port
        self.name = name or str(getattr(port, "port", port))
        self.ack_timeout = ack_timeout
        self.retries = retries
        self.handshake_timeout = handshake_timeout
        self.intent_max_age = intent_max_age
        self.silence_timeout = silence_timeout
        self.clock = clock
        self.port.timeout = 0.005
        self._decoder = FrameDecoder(accept=MCU_TYPES)
        self._cond = threading.Condition()
        self._tx_lock = threading.Lock()
        self._cmd_lock = threading.Lock()
        self._seq = 0
        self._stop_epoch = (
            0  # STOP frames written so far: an INTENT decided before one is never written after it
        )
        self._waiters: dict[int, _Waiter] = {}
        self._up = False
        self._down_reason = "not connected"
        self._caps: Caps | None = None
        self._last_hello_seq: int | None = None
        self._last_hello_at = -1e9
        self._last_rx = -1e9
        self._status: Status | None = None
        self._config = Config()
        self._version = PROTOCOL_VERSION
        self.stats: Counter[str] = Counter()
        self._running = True
        self._reader = threading.Thread(
            target=self._read_loop, name=f"HostLink reader {self.name}", daemon=True
        )
        self._reader.start()

    # ------------------------------------------------------------------ opening

    @classmethod
    def open(
        cls,
        url: str,
        *,
        ack_timeout: float = 0.05,
        retries: int = 3,
        handshake_timeout: float = 1.0,
        **kwargs: Any,
    ) -> HostLink:
        """Open ``url`` with pyserial's serial_for_url and negotiate the protocol version (HELLO/CAPS)."""
        try:
            port = open_port(url)
        except OSError as exc:
            raise LinkError(str(exc)) from exc
        link = cls(
            port,
            ack_timeout=ack_timeout,
            retries=retries,
            handshake_timeout=handshake_timeout,
            name=url,
            **kwargs,
        )
        try:
            link.handshake()
        except BaseException:
            link._shutdown()
            raise
        return link

    def handshake(self) -> Caps:
        """Send HELLO until CAPS arrives (resent every 100 ms) or ``handshake_timeout``; LinkError if not."""
        deadline = self.clock() + self.handshake_timeout
        caps = None
        while caps is None:
            seq = self._send_hello()
            resend = min(deadline, self.clock() + HELLO_RESEND)
            with self._cond:
                while self.clock() < resend and not (self._caps and self._caps.hello_seq == seq):
                    self._cond.wait(max(0.0, resend - self.clock()))
                if self._caps and self._caps.hello_seq == seq:
                    caps = self._caps
            if caps is None and self.clock() >= deadline:
                raise LinkError(
                    f"no answer to HELLO on {self.name} within {self.handshake_timeout:g} s: is the "
                    "motor microcontroller connected, powered and running wheelintent firmware "
                    f"(protocol v{PROTOCOL_VERSION})? ({self._rx_summary()})"
                )
        self._accept_caps(caps)
        if not self._up:
            raise LinkError(f"{self.name}: {self._down_reason}")
        return caps

    def _rx_summary(self) -> str:
        bad = {k[4:]: v for k, v in self.stats.items() if k.startswith("bad_")}
        return f"{self.stats['rx_frames']} good frame(s) received, bad: {bad or 'none'}"

    def _accept_caps(self, caps: Caps) -> None:
        with self._cond:
            if caps.version == 0:
                self._up = False
                self._down_reason = (
                    f"no common protocol version: host speaks {PROTOCOL_VERSION}.."
                    f"{PROTOCOL_VERSION}, MCU {caps.min_version}..{caps.max_version}"
                )
                return
            self._version = caps.version
            self._config = Config()  # a new session restores the MCU's defaults
            self._last_rx = self.clock()
            self._up = True
            self._down_reason = ""
            self.stats["sessions"] += 1
            self._cond.notify_all()

    def _send_hello(self) -> int:
        self._last_hello_at = self.clock()
        seq = self._write(
            Hello(PROTOCOL_VERSION, PROTOCOL_VERSION, ALL_CAPABILITIES, _ms(self.clock())),
            version=PROTOCOL_VERSION,
        )
        self._last_hello_seq = seq
        self.stats["hello"] += 1
        return seq

    # ------------------------------------------------------------------ I/O

    def _write(
        self,
        msg: Message,
        *,
        seq: int | None = None,
        version: int | None = None,
        epoch: int | None = None,
    ) -> int:
        """Send ``msg`` (with a new seq unless given); returns the seq. OSError on a dead port.

        With ``epoch``, the frame is written only if no STOP was written since that epoch
        (checked under the write lock): else :class:`_Cancelled`. A STOP advances the epoch.
        """
        with self._tx_lock:
            if epoch is not None and epoch != self._stop_epoch:
                raise _Cancelled
            if isinstance(msg, Stop):
                self._stop_epoch += 1
            if seq is None:
                seq = self._seq
                self._seq = (self._seq + 1) & 0xFF
            frame = encode_frame(msg, seq, self._version if version is None else version)
            self.port.write(b"\x00" + frame)
            self.stats["tx_frames"] += 1
        return seq

    def _read_loop(self) -> None:
        while self._running:
            try:
                data = self.port.read(self.port.in_waiting or 1)
            except Exception as exc:  # noqa: BLE001 - port gone: report the link down, stop reading
                if self._running:
                    self._mark_down(f"serial port error: {exc}")
                return
            if data:
                for result in self._decoder.feed(data):
                    self._on_frame(result)

    def _on_frame(self, result: Frame | BadFrame) -> None:
        if isinstance(result, BadFrame):
            self.stats[f"bad_{result.reason.value}"] += 1
            return
        msg = result.msg
        with self._cond:
            self.stats["rx_frames"] += 1
            self._last_rx = self.clock()
            if isinstance(msg, Status):
                self._status = msg
            elif isinstance(msg, (Ack, Nack)):
                waiter = self._waiters.get(msg.acked_seq)
                if (
                    waiter is not None
                    and waiter.msg_type == msg.acked_type
                    and waiter.reply is None
                ):
                    waiter.reply = msg
                else:
                    self.stats["stray_replies"] += 1
            elif isinstance(msg, Caps):
                if msg.hello_seq == self._last_hello_seq:
                    self._caps = msg
                else:
                    self.stats["stray_replies"] += 1
            self._cond.notify_all()

    def _command(
        self, msg: Message, *, exclusive: bool = True, epoch: int | None = None
    ) -> Ack | Nack | None:
        """Send an ACKed message with bounded retries of the identical frame; None if never answered.

        INTENT and CONFIG are ``exclusive`` (one at a time, in order); STOP is not, so that it
        goes out at once even while another thread waits for an INTENT's ACK.
        """
        if exclusive:
            with self._cmd_lock:
                return self._send_and_wait(msg, epoch)
        return self._send_and_wait(msg, epoch)

    def _send_and_wait(self, msg: Message, epoch: int | None = None) -> Ack | Nack | None:
        """Raises :class:`_Cancelled` when ``epoch`` is given and a STOP goes out before an attempt."""
        waiter = _Waiter(msg.TYPE)
        with self._tx_lock:
            seq = self._seq
            self._seq = (self._seq + 1) & 0xFF
        with self._cond:
            self._waiters[seq] = waiter
        try:
            for attempt in range(self.retries + 1):
                try:
                    self._write(msg, seq=seq, epoch=epoch)
                except OSError as exc:
                    self._mark_down(f"serial port error: {exc}")
                    return None
                if attempt:
                    self.stats["retries"] += 1
                deadline = self.clock() + self.ack_timeout
                with self._cond:
                    while waiter.reply is None and self.clock() < deadline:
                        self._cond.wait(max(0.0, deadline - self.clock()))
                    if waiter.reply is not None:
                        return waiter.reply
            return None
        finally:
            with self._cond:
                self._waiters.pop(seq, None)

    def _mark_down(self, reason: str) -> None:
        with self._cond:
            if self._up:
                log.warning("link %s down: %s", self.name, reason)
                self.stats["link_down"] += 1
            self._up = False
            self._down_reason = reason
            self._caps = None
            self._cond.notify_all()

    def _accepted(self, reply: Ack | Nack | None, what: str) -> bool:
        """Whether a command's reply is an ACK: no reply fails the link, a NACK is counted
        (NOT_READY: the MCU lost its session, so the link goes down to reconnect)."""
        if reply is None:
            self._fail(what)
            return False
        if isinstance(reply, Nack):
            self.stats[f"nack_{reply.reason.name.lower()}"] += 1
            if reply.reason == NackReason.NOT_READY:
                self._mark_down("the MCU has no session (it reset?): reconnecting")
            return False
        return True

    def _fail(self, what: str) -> None:
        """Retries exhausted: STOP (best effort, no wait) and report the link down."""
        self._mark_down(
            f"no ACK for {what} after {self.retries + 1} attempt(s) of {self.ack_timeout * 1000:g} ms"
        )
        for _ in range(2):
            try:
                self._write(Stop("link down"))
            except OSError:
                break

    # ------------------------------------------------------------------ public API

    @property
    def is_up(self) -> bool:
        """True while a session exists and the MCU has been heard within ``silence_timeout``."""
        if self._up and self.clock() - self._last_rx > self.silence_timeout:
            self._mark_down(f"nothing received from the MCU for {self.silence_timeout:g} s")
        return self._up

    @property
    def down_reason(self) -> str:
        """Why the link is down ('' when up)."""
        return "" if self.is_up else self._down_reason

    @property
    def last_status(self) -> Status | None:
        """The latest STATUS from the MCU."""
        return self._status

    @property
    def config(self) -> Config:
        """The CONFIG the MCU has acknowledged in this session (its defaults after a handshake)."""
        return self._config

    @property
    def stop_epoch(self) -> int:
        """How many STOP frames this host has written: pass it to ``send_intent(stop_epoch=)``."""
        return self._stop_epoch

    def send_intent(
        self,
        direction: str,
        speed: str,
        confidence: float,
        motion_class: str,
        window_timestamp: float,
        *,
        stop_epoch: int | None = None,
    ) -> bool:
        """Send one INTENT; True when the MCU ACKed (applied) it, False otherwise (see PROTOCOL.md 5).

        A STOP written while the INTENT waits for its ACK cancels its remaining retries (a retry
        after a STOP would drive a chair that was told to stop). With ``stop_epoch`` (the
        :attr:`stop_epoch` read when the intent was decided), an INTENT is not written at all
        once any STOP went out after that moment.
        """
        if direction not in DIRECTIONS:
            raise ValueError(f"direction {direction!r}: must be one of {', '.join(DIRECTIONS)}")
        if speed not in SPEEDS:
            raise ValueError(f"speed {speed!r}: must be one of {', '.join(SPEEDS)}")
        if (
            not isinstance(confidence, (int, float))
            or math.isnan(confidence)
            or not 0.0 <= confidence <= 1.0
        ):
            raise ValueError(f"confidence {confidence!r}: must be a number in 0..1")
        if (
            not motion_class.isascii()
            or len(motion_class) > MAX_MOTION_CLASS
            or not all(" " <= ch <= "~" for ch in motion_class)
        ):
            raise ValueError(
                f"motion_class {motion_class!r}: must be 0..{MAX_MOTION_CLASS} printable ASCII characters"
            )
        age = self.clock() - window_timestamp
        if age < -FUTURE_SLACK:
            raise ValueError(
                f"window_timestamp {window_timestamp!r} is {-age:.3f} s in the future: "
                "time stamps must come from time.monotonic()"
            )
        if not self.is_up:
            self.stats["intent_refused_down"] += 1
            return False
        if age > self.intent_max_age:
            self.stats["intent_refused_stale"] += 1
            return False
        msg = Intent(
            DIRECTIONS[direction],
            SPEEDS[speed],
            int(round(confidence * 10000)),
            _ms(window_timestamp),
            motion_class,
        )
        try:
            reply = self._command(msg, epoch=self._stop_epoch if stop_epoch is None else stop_epoch)
        except _Cancelled:
            self.stats["intent_cancelled_by_stop"] += 1
            return False
        if not self._accepted(reply, "INTENT"):
            return False
        self.stats["intent_acked"] += 1
        return True

    def heartbeat(self, tracking: bool, frame_rate: float) -> None:
        """Send a HEARTBEAT; call it from the perception loop, once per processed frame.

        While the link is down it re-sends HELLO (at most every 200 ms) instead, and brings
        the link back up when the MCU answers.
        """
        if not math.isfinite(frame_rate) or frame_rate < 0:
            raise ValueError(f"frame_rate {frame_rate!r}: must be a finite number >= 0")
        if not self.is_up:
            self._try_reconnect()
            return
        try:
            self._write(
                Heartbeat(
                    bool(tracking), min(65535, int(round(frame_rate * 100))), _ms(self.clock())
                )
            )
            self.stats["heartbeats"] += 1
        except OSError as exc:
            self._mark_down(f"serial port error: {exc}")

    def _try_reconnect(self) -> None:
        caps = self._caps
        if caps is not None and caps.hello_seq == self._last_hello_seq:
            wanted = self._config
            self._accept_caps(caps)  # the MCU is back on its default CONFIG
            if self._up and wanted != self._config:
                # re-apply the limits this host had set (e.g. a lower top speed) before driving
                reply = self._command(wanted)
                if isinstance(reply, Ack):
                    self._config = wanted
                else:
                    self._config = wanted  # keep wanting it on the next attempt
                    self._mark_down("could not re-apply CONFIG after reconnecting")
                    self._caps = None
                    return
            if self._up:
                self.stats["reconnects"] += 1
                return
        if self.clock() - self._last_hello_at >= REHELLO_PERIOD:
            try:
                self._send_hello()
            except OSError:
                pass

    def stop_now(self, reason: str = "") -> None:
        """Write one STOP frame at once and return: no ACK wait (pair it with :meth:`stop` on
        another thread for the confirmation). Never raises."""
        try:
            self._write(Stop(reason))
            self.stats["stop_sent"] += 1
        except Exception as exc:  # noqa: BLE001 - STOP must never throw into the caller
            self._mark_down(f"STOP failed: {exc}")

    def stop(self, reason: str = "") -> None:
        """Send STOP (accepted by the MCU in every state); waits for its ACK with the usual retries.

        Never raises: a STOP that cannot be delivered marks the link down.
        """
        try:
            reply = self._command(Stop(reason), exclusive=False)
        except Exception as exc:  # noqa: BLE001 - STOP must never throw into the caller
            self._mark_down(f"STOP failed: {exc}")
            return
        self.stats["stop_acked" if reply is not None else "stop_unacked"] += 1
        if reply is None:
            self._mark_down(f"no ACK for STOP after {self.retries + 1} attempt(s)")

    def send_config(self, **limits: int) -> bool:
        """Change CONFIG fields (names of :class:`Config`); True once ACKed and applied by the MCU."""
        unknown = sorted(set(limits) - set(CONFIG_NAMES))
        if unknown:
            raise ValueError(
                f"unknown CONFIG field(s) {', '.join(unknown)}; known: {', '.join(CONFIG_NAMES)}"
            )
        cfg = replace(self._config, **limits)
        problems = cfg.problems()
        if problems:
            raise ValueError("bad CONFIG: " + "; ".join(problems))
        if not self.is_up:
            return False
        caps = self._caps
        if caps is not None and not caps.capabilities & Capability.CONFIG:
            self.stats["config_unsupported"] += 1
            return False
        reply = self._command(cfg)
        if not self._accepted(reply, "CONFIG"):
            return False
        self._config = cfg
        return True

    def wait_status(self, timeout: float = 0.5) -> Status | None:
        """Wait for the next STATUS frame (or ``timeout``) and return the latest one."""
        with self._cond:
            before = self._status
            deadline = self.clock() + timeout
            while self._status is before and self.clock() < deadline:
                self._cond.wait(max(0.0, deadline - self.clock()))
            return self._status

    def close(self) -> None:
        """Send STOP, then close the port."""
        if self._running:
            if self._up:
                self.stop("host closing")
            else:
                try:
                    self._write(Stop("host closing"))
                except Exception:  # noqa: BLE001
                    pass
        self._shutdown()

    def _shutdown(self) -> None:
        self._running = False
        self._reader.join(timeout=1.0)
        try:
            self.port.close()
        except Exception:  # noqa: BLE001
            pass

    def __enter__(self) -> HostLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
