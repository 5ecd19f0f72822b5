"""Fault injection between host and microcontroller: a seeded fault model and an in-process line.

A :class:`Line` has two ends, ``a`` and ``b``; each direction carries its own
:class:`FaultModel`, which drops, corrupts (one bit flip), duplicates, truncates,
delays and reorders bytes and injects noise, at seeded random rates. Open an end with
``serial_for_url("vline://NAME?end=a")`` (protocol_vline.py) or use :meth:`Line.port`.
"""

from __future__ import annotations

import heapq
import itertools
import random
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

_RATE_FIELDS = ("drop", "corrupt", "noise", "duplicate", "truncate", "reorder")


@dataclass
class FaultModel:
    """Seeded fault rates. drop/corrupt/noise: per byte; duplicate/truncate/reorder: per write.

    ``delay`` (s) is added to every write, plus a uniform ``jitter`` (s); a reordered write is
    held back a further ``reorder_delay`` (s) so that later writes overtake it. ``active``
    switches the faults off (the line "recovers") without touching the random stream.
    """

    drop: float = 0.0
    corrupt: float = 0.0
    noise: float = 0.0
    duplicate: float = 0.0
    truncate: float = 0.0
    reorder: float = 0.0
    delay: float = 0.0
    jitter: float = 0.0
    reorder_delay: float = 0.02
    seed: int = 0
    active: bool = True
    injected: Counter = field(default_factory=Counter)

    def __post_init__(self) -> None:
        for name in _RATE_FIELDS:
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"fault rate {name}={value}: must be 0..1")
        for name in ("delay", "jitter", "reorder_delay"):
            if getattr(self, name) < 0:
                raise ValueError(f"fault {name}={getattr(self, name)}: must be >= 0 seconds")
        self._rng = random.Random(self.seed)

    @classmethod
    def from_options(cls, options: dict[str, str]) -> FaultModel:
        """Build from URL query options (``drop=0.01&seed=3``); ValueError names an unknown key."""
        kwargs: dict[str, Any] = {}
        known = {*_RATE_FIELDS, "delay", "jitter", "reorder_delay", "seed"}
        for key, value in options.items():
            if key not in known:
                raise ValueError(
                    f"unknown fault option {key!r} (known: {', '.join(sorted(known))})"
                )
            kwargs[key] = int(value) if key == "seed" else float(value)
        return cls(**kwargs)

    def apply(self, data: bytes, now: float) -> list[tuple[float, bytes]]:
        """What the line delivers for one write of ``data``: (release time, bytes) chunks."""
        if not self.active:
            return [(now + self.delay, data)]
        rng = self._rng
        out = bytearray()
        for byte in data:
            if self.noise and rng.random() < self.noise:
                out.append(rng.randrange(256))
                self.injected["noise"] += 1
            if self.drop and rng.random() < self.drop:
                self.injected["drop"] += 1
                continue
            if self.corrupt and rng.random() < self.corrupt:
                byte ^= 1 << rng.randrange(8)
                self.injected["corrupt"] += 1
            out.append(byte)
        if self.truncate and len(out) > 1 and rng.random() < self.truncate:
            out = out[: rng.randrange(1, len(out))]
            self.injected["truncate"] += 1
        chunk = bytes(out)
        copies = [chunk]
        if self.duplicate and rng.random() < self.duplicate:
            copies.append(chunk)
            self.injected["duplicate"] += 1
        result = []
        for c in copies:
            release = now + self.delay + (rng.uniform(0.0, self.jitter) if self.jitter else 0.0)
            if self.reorder and rng.random() < self.reorder:
                release += self.reorder_delay
                self.injected["reorder"] += 1
            result.append((release, c))
        return result


class _Direction:
    def __init__(self) -> None:
        self.heap: list[tuple[float, int, bytes]] = []
        self.ready = bytearray()
        self.model: FaultModel | None = None
        self.delivered = 0


class Line:
    """An in-process serial line: what end ``a`` writes, end ``b`` reads, and the other way."""

    def __init__(self, name: str = "") -> None:
        self.name = name
        self._cond = threading.Condition()
        self._dirs = {"a": _Direction(), "b": _Direction()}  # keyed by the *sending* end
        self._counter = itertools.count()
        self.closed = False

    def set_faults(self, sender: str, model: FaultModel | None) -> None:
        """Faults on what ``sender`` ("a" or "b") writes; None for a clean direction."""
        with self._cond:
            self._dirs[sender].model = model

    def faults(self, sender: str) -> FaultModel | None:
        """The fault model on what ``sender`` writes."""
        return self._dirs[sender].model

    def write(self, sender: str, data: bytes) -> None:
        """Put ``data`` on the line from ``sender``."""
        now = time.monotonic()
        with self._cond:
            d = self._dirs[sender]
            chunks = d.model.apply(data, now) if d.model is not None else [(now, data)]
            for release, chunk in chunks:
                if chunk:
                    heapq.heappush(d.heap, (release, next(self._counter), chunk))
            self._cond.notify_all()

    def _collect(self, d: _Direction, now: float) -> float | None:
        while d.heap and d.heap[0][0] <= now:
            d.ready += heapq.heappop(d.heap)[2]
        return d.heap[0][0] if d.heap else None

    @staticmethod
    def _other(reader: str) -> str:
        return "b" if reader == "a" else "a"

    def available(self, reader: str) -> int:
        """Bytes ``reader`` can read now."""
        with self._cond:
            d = self._dirs[self._other(reader)]
            self._collect(d, time.monotonic())
            return len(d.ready)

    def read(self, reader: str, size: int, timeout: float | None) -> bytes:
        """Up to ``size`` bytes for ``reader``, waiting up to ``timeout`` s (None: forever) for one."""
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._cond:
            d = self._dirs[self._other(reader)]
            while True:
                now = time.monotonic()
                next_release = self._collect(d, now)
                if d.ready:
                    out = bytes(d.ready[:size])
                    del d.ready[:size]
                    d.delivered += len(out)
                    return out
                if self.closed or (deadline is not None and now >= deadline):
                    return b""
                waits = [t - now for t in (deadline, next_release) if t is not None]
                self._cond.wait(max(0.0, min(waits)) if waits else None)

    def clear(self, reader: str) -> None:
        """Discard everything on its way to ``reader``."""
        with self._cond:
            d = self._dirs[self._other(reader)]
            d.heap.clear()
            d.ready.clear()

    def port(self, end: str, timeout: float | None = 0.01) -> Any:
        """A pyserial port on end ``end`` of this line (registered under its name)."""
        from .ports import open_port

        _LINES.setdefault(self.name, self)
        return open_port(f"vline://{self.name}?end={end}", timeout=timeout)

    def close(self) -> None:
        """Wake every reader; the line delivers nothing more."""
        with self._cond:
            self.closed = True
            self._cond.notify_all()
        _LINES.pop(self.name, None)


_LINES: dict[str, Line] = {}
_LINES_LOCK = threading.Lock()


def get_line(name: str) -> Line:
    """The line called ``name``, created on first use."""
    with _LINES_LOCK:
        line = _LINES.get(name)
        if line is None or line.closed:
            line = _LINES[name] = Line(name)
        return line


def new_line(name: str | None = None) -> Line:
    """A fresh, registered line (a unique name when none is given)."""
    name = name or f"line{next(_NAMES)}"
    with _LINES_LOCK:
        line = _LINES[name] = Line(name)
    return line


_NAMES = itertools.count(1)


class FaultyPort:
    """A pyserial-compatible wrapper that applies a :class:`FaultModel` to what is written.

    For ports you cannot replace by a :class:`Line` (a pty, a real UART). Drops, corruption,
    noise, duplicates and truncation apply at once; delay, jitter and reorder need the
    :class:`Line` (the wrapper has no clock of its own) and are ignored here.
    """

    def __init__(self, inner: Any, model: FaultModel) -> None:
        self.inner = inner
        self.model = model

    def write(self, data: bytes) -> int:
        """Write ``data`` as the fault model lets it through; reports the full length written."""
        for _release, chunk in self.model.apply(bytes(data), 0.0):
            if chunk:
                self.inner.write(chunk)
        return len(data)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)

    def __setattr__(self, name: str, value: Any) -> None:
        if name in ("inner", "model"):
            object.__setattr__(self, name, value)
        else:
            setattr(self.inner, name, value)
