"""Windows slid over a long clip at the bundle's nominal rate, for training (not for scoring).

The learned curve classifier (training/curve_classifier.py) adds windows slid over the
training subjects' stationary clips as ``centre`` examples: 10 frames at the nominal rate
(a clip at another rate is resampled by nearest frame index), one window every ``stride``
frames. Clips are *scored* only by the runtime's own loop (training/runtime_clips.py), which
resamples features the way the chair does.
"""

from __future__ import annotations

import itertools
from collections import deque
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from wheelintent.dataset.format import WINDOW


class ClipError(ValueError):
    """A clip that cannot be read."""


def clip_rate(path: Path, dataset_rate: float | None) -> float:
    """The clip's frame rate: the video's own, else the dataset's; refuse a clip with neither."""
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            raise ClipError(f"{path}: not a video OpenCV can open")
        fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
    finally:
        cap.release()
    if fps > 0 and np.isfinite(fps):
        return fps
    if dataset_rate:
        return float(dataset_rate)
    raise ClipError(f"{path}: the video states no frame rate and dataset.json has no frame_rate")


def clip_windows(
    path: Path, rate: float, nominal_rate: float, stride: int
) -> Iterator[tuple[float, list[np.ndarray]]]:
    """Yield (start time in s, 10 frames at the nominal rate) every ``stride`` nominal frames."""
    if stride < 1:
        raise ValueError("stride must be at least 1 frame")
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise ClipError(f"{path}: not a video OpenCV can open")
    buf: deque[np.ndarray] = deque(maxlen=WINDOW)
    src = -1
    frame: np.ndarray | None = None
    k = 0  # index of the next nominal-rate frame
    try:
        while True:
            want = int(round(k * rate / nominal_rate))
            while src < want:
                ok, frame = cap.read()
                if not ok or frame is None:
                    return
                src += 1
            assert frame is not None
            buf.append(frame)
            k += 1
            if len(buf) == WINDOW and (k - WINDOW) % stride == 0:
                yield (k - WINDOW) / nominal_rate, list(buf)
    finally:
        cap.release()


def first_windows(
    path: Path, dataset_rate: float | None, nominal_rate: float, stride: int, limit: int
) -> list[list[np.ndarray]]:
    """The first ``limit`` windows of :func:`clip_windows` over one clip, read at the clip's own rate."""
    windows = clip_windows(path, clip_rate(path, dataset_rate), nominal_rate, stride)
    try:
        return [w for _, w in itertools.islice(windows, max(limit, 0))]
    finally:
        windows.close()  # the video is released now, not when the generator is collected


def count_frames(path: Path) -> int:
    """Frames in a video, by reading it (container counts are unreliable)."""
    cap = cv2.VideoCapture(str(path))
    n = 0
    try:
        while cap.grab():
            n += 1
    finally:
        cap.release()
    return n
