"""The one progress bar of every long command (synth, train, evaluate): tqdm on stderr when it is
installed (a training extra), else a one-line stand-in, so that the base install shows progress too."""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from typing import Any, Protocol, TextIO, TypeVar

T = TypeVar("T")


class Bar(Protocol):
    """What a long loop calls: ``update(n)`` after n more units are done, ``close()`` at the end."""

    def update(self, n: int = 1) -> object: ...

    def close(self) -> object: ...


class _Silent:
    def update(self, n: int = 1) -> None:
        return None

    def close(self) -> None:
        return None


class LineBar:
    """A small stand-in for tqdm: ``desc:  40% 120/300 frames, 3 s, about 5 s left``.

    On a terminal it rewrites one line at most twice a second; in a log it writes a line every 5 s.
    """

    def __init__(
        self,
        total: int,
        desc: str,
        unit: str = "frame",
        stream: TextIO | None = None,
        clock=time.monotonic,
        every_s: float | None = None,
    ) -> None:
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
            self.stream.write(
                ("\r" if self._tty else "") + self.line() + ("" if self._tty else "\n")
            )
            self.stream.flush()

    def close(self) -> None:
        if self._tty:
            self.stream.write("\n")
            self.stream.flush()


def open_bar(total: int, desc: str, enabled: bool = True, unit: str = "item") -> Bar:
    """A bar for ``total`` units on stderr (tqdm if installed, else :class:`LineBar`); silent when not ``enabled``.

    The caller closes it (or uses :func:`progress_bar`).
    """
    if not enabled:
        return _Silent()
    try:
        from tqdm import tqdm
    except ImportError:
        return LineBar(total, desc, unit)
    bar: Any = tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, leave=False)
    return bar


@contextmanager
def progress_bar(total: int, desc: str, enabled: bool = True, unit: str = "item") -> Iterator[Bar]:
    """:func:`open_bar` as a context manager: the bar is closed on the way out."""
    bar = open_bar(total, desc, enabled, unit)
    try:
        yield bar
    finally:
        bar.close()


def track(
    items: Iterable[T], total: int, desc: str, enabled: bool = True, unit: str = "item"
) -> Iterator[T]:
    """Yield ``items`` while a bar counts them."""
    with progress_bar(total, desc, enabled, unit) as bar:
        for item in items:
            yield item
            bar.update(1)
