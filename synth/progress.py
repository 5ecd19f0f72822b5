"""A progress bar on stderr: tqdm when it is installed (a training extra), else a one-line stand-in."""

from __future__ import annotations

import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Protocol, TextIO


class Bar(Protocol):
    """What the generators call: ``update(n)`` after n more units are done."""

    def update(self, n: int = 1) -> object: ...


class _Silent:
    def update(self, n: int = 1) -> None:
        return None


class LineBar:
    """A small stand-in for tqdm: ``desc:  40% 120/300 frames, 3 s, about 5 s left``.

    On a terminal it rewrites one line at most twice a second; in a log it writes a line every 5 s.
    """

    def __init__(self, total: int, desc: str, unit: str = "frame", stream: TextIO | None = None,
                 clock=time.monotonic, every_s: float | None = None) -> None:
        self.total, self.desc, self.unit = max(int(total), 0), desc, unit
        self.stream = stream if stream is not None else sys.stderr
        self.clock = clock
        self.n = 0
        self.t0 = clock()
        self._last = -1e9
        self._tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.every_s = every_s if every_s is not None else (0.5 if self._tty else 5.0)

    def line(self) -> str:
        """The current progress line."""
        el = self.clock() - self.t0
        pct = 100.0 * self.n / self.total if self.total else 100.0
        left = ""
        if 0 < self.n < self.total:
            left = f", about {el / self.n * (self.total - self.n):.0f} s left"
        return f"{self.desc}: {pct:3.0f}% {self.n}/{self.total} {self.unit}s, {el:.0f} s{left}"

    def update(self, n: int = 1) -> None:
        self.n += int(n)
        now = self.clock()
        if now - self._last >= self.every_s or self.n >= self.total:
            self._last = now
            self.stream.write(("\r" if self._tty else "") + self.line() + ("" if self._tty else "\n"))
            self.stream.flush()

    def close(self) -> None:
        if self._tty:
            self.stream.write("\n")
            self.stream.flush()


@contextmanager
def progress_bar(total: int, desc: str, enabled: bool = True, unit: str = "frame") -> Iterator[Bar]:
    """A progress bar for ``total`` units on stderr (tqdm if available); a silent one when not ``enabled``."""
    if not enabled:
        yield _Silent()
        return
    try:
        from tqdm import tqdm
    except ImportError:
        bar = LineBar(total, desc, unit)
        try:
            yield bar
        finally:
            bar.close()
        return
    with tqdm(total=total, desc=desc, unit=unit, file=sys.stderr) as tbar:
        yield tbar
