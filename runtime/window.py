"""The sliding window of per-frame features, at the bundle's nominal frame rate.

Every new frame gives a new window of ``size`` feature vectors ending at that frame.
When the source runs at the bundle's nominal rate (within ``rate_tolerance``) and no frame
was dropped, the window is exactly the last ``size`` frames (what training saw). Otherwise
(a 30 fps camera for a 25 fps bundle, or dropped frames) the window is resampled: feature
vectors at times t_last - j / nominal_rate, j = size-1 .. 0, linearly interpolated between
the two source frames around each time (thesis 5.4 studies what skipped frames cost).

A window is not valid, and carries the reason, if any frame it uses failed (no face,
lost tracking, unreadable frame), if it reaches back before the first frame, or if a gap
between two source frames inside it is longer than ``max_gap_s``.

Each window also carries ``drift``: how far the face box moved over the frames it uses, in face
sizes (``core.face.box_drift``); the loop does not act on a window whose head travelled across
the frame (a body leaning or leaving, not a head motion).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from wheelintent.core.face import box_drift


@dataclass(frozen=True)
class FrameFeatures:
    """One source frame's outcome: its time and index, ``features`` if ok, else the reason."""

    index: int
    t: float
    ok: bool
    reason: str
    features: np.ndarray | None
    box: tuple[int, int, int, int] | None = None


@dataclass(frozen=True)
class Window:
    """A window ending at the frame ``last``: (size, F) features if ``ok``, else ``reason``."""

    last: FrameFeatures
    ok: bool
    reason: str
    features: np.ndarray | None
    resampled: bool
    drift: float = 0.0


def resample_times(t_last: float, size: int, rate: float) -> np.ndarray:
    """The window's sample times t_last - j / rate, oldest first (10 frames at the nominal rate)."""
    return t_last - (np.arange(size - 1, -1, -1, dtype=np.float64) / rate)


class FeatureWindow:
    """A sliding window over per-frame features at ``nominal_rate``; push each frame, get its window."""

    def __init__(
        self,
        size: int,
        nominal_rate: float,
        source_rate: float | None = None,
        *,
        rate_tolerance: float = 0.05,
        max_gap_frames: float = 2.5,
    ) -> None:
        if size < 2:
            raise ValueError(f"window size {size} must be at least 2")
        if nominal_rate <= 0:
            raise ValueError(f"nominal frame rate {nominal_rate} must be positive")
        self.size = size
        self.nominal_rate = float(nominal_rate)
        self.source_rate = source_rate
        self.same_rate = (
            source_rate is not None
            and abs(source_rate - nominal_rate) <= rate_tolerance * nominal_rate
        )
        self.max_gap_s = max_gap_frames / nominal_rate
        span = (size - 1) / nominal_rate
        keep = size + 2
        if source_rate:
            keep = max(keep, int(np.ceil(span * source_rate * 1.5)) + 3)
        self._frames: deque[FrameFeatures] = deque(maxlen=keep)

    def clear(self) -> None:
        """Forget every frame (after a stall, so no window spans it)."""
        self._frames.clear()

    def push(self, frame: FrameFeatures) -> Window:
        """Add a frame and return the window that ends at it."""
        if self._frames and frame.t <= self._frames[-1].t:
            raise ValueError(
                f"frame {frame.index}: time {frame.t} is not after the previous frame's"
            )
        self._frames.append(frame)
        frames = list(self._frames)
        if self.same_rate and len(frames) >= self.size:
            last = frames[-self.size :]
            if all(b.index - a.index == 1 for a, b in zip(last, last[1:], strict=False)):
                return self._direct(frame, last)
        return self._resampled(frame, frames)

    def _direct(self, frame: FrameFeatures, used: list[FrameFeatures]) -> Window:
        bad = next((f for f in reversed(used) if not f.ok), None)
        if bad is not None:
            return Window(frame, False, bad.reason, None, False)
        return Window(frame, True, "", np.stack([_features(f) for f in used]), False, _drift(used))

    def _resampled(self, frame: FrameFeatures, frames: list[FrameFeatures]) -> Window:
        times = resample_times(frame.t, self.size, self.nominal_rate)
        ts = np.array([f.t for f in frames])
        eps = 1e-9
        if times[0] < ts[0] - eps:
            return Window(frame, False, "filling", None, True)
        first = int(np.searchsorted(ts, times[0] - eps, side="right")) - 1
        first = max(first, 0)
        used = frames[first:]
        bad = next((f for f in reversed(used) if not f.ok), None)
        if bad is not None:
            return Window(frame, False, bad.reason, None, True)
        uts = ts[first:]
        if len(uts) > 1 and float(np.max(np.diff(uts))) > self.max_gap_s:
            return Window(frame, False, "frame_gap", None, True)
        feats = np.stack([_features(f) for f in used]).astype(np.float64)
        out = np.empty((self.size, feats.shape[1]), dtype=np.float64)
        for j in range(feats.shape[1]):
            out[:, j] = np.interp(times, uts, feats[:, j])
        return Window(frame, True, "", out.astype(np.float32), True, _drift(used))


def _features(frame: FrameFeatures) -> np.ndarray:
    """The features of a frame the window already checked is ok (never None there)."""
    assert frame.features is not None, "an ok frame carries its features"
    return frame.features


def _drift(used: list[FrameFeatures]) -> float:
    """core.face.box_drift over the frames of a window that carry a box (0 when none does)."""
    return box_drift([f.box for f in used if f.box is not None])
