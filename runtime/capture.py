"""Frame sources: a live camera, a video file, or a folder of frames.

Files are read frame by frame, every frame once, with timestamps from the file's frame
rate. A live camera is read by a background thread that keeps only the newest frame:
a slow decision loop never makes the camera queue up stale frames (drop, don't queue),
and every frame overwritten before the loop took it is counted in ``dropped``. A frame
that cannot be decoded is delivered as a :class:`Frame` with ``image=None`` so that the
loop stops the chair instead of silently skipping it; so is a frame of a folder whose size
differs from the first frame's (the features, and so the decisions, depend on the scale: the
reason names both sizes). A video that ends before the frame count its header states (a
truncated file) sets ``end_reason``, which the loop reports with a final stop. A named pipe
(FIFO) or a stream URL (``rtsp://``, ``http://``...) is read as a live camera.
"""

from __future__ import annotations

import logging
import re
import stat
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

log = logging.getLogger("wheelintent.runtime")

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".pgm", ".ppm", ".tif", ".tiff", ".webp")


class CaptureError(RuntimeError):
    """A source that cannot be opened."""


class FrameTimeout(TimeoutError):
    """No new frame arrived within the timeout (a stalled camera)."""


@dataclass(frozen=True)
class Frame:
    """One frame: its index, its time (s, source clock), the image (None = unreadable), and
    ``received``: the ``time.monotonic()`` when it was captured or read (link time stamps)."""

    index: int
    t: float
    image: np.ndarray | None
    reason: str = ""
    received: float = 0.0


class FileSource:
    """Frames of a video file or a folder of images, every frame once, in order."""

    live = False

    def __init__(
        self,
        frames: Callable[[], tuple[bool, np.ndarray | None, str]],
        frame_rate: float,
        name: str,
        count: int | None = None,
        release: Callable[[], None] | None = None,
    ) -> None:
        self._next = frames
        self.frame_rate = float(frame_rate)
        self.name = name
        self.count = count
        self.dropped = 0
        self.end_reason = ""
        self._index = 0
        self._release = release

    def read(self, timeout: float | None = None) -> Frame | None:
        """The next frame, or None at the end of the file(s)."""
        more, image, reason = self._next()
        if not more:
            if not self.end_reason and self.count is not None and self._index < self.count:
                self.end_reason = (
                    f"{self.name}: ended after {self._index} of the {self.count} frames its "
                    "header states (truncated or corrupt file)"
                )
            return None
        frame = Frame(self._index, self._index / self.frame_rate, image, reason, time.monotonic())
        self._index += 1
        return frame

    def close(self) -> None:
        if self._release:
            self._release()


def _natural_key(path: Path) -> list:
    return [int(s) if s.isdigit() else s for s in re.split(r"(\d+)", path.name)]


def open_folder(folder: str | Path, frame_rate: float) -> FileSource:
    """A folder of image files in natural name order (frame2 before frame10)."""
    folder = Path(folder)
    files = sorted(
        (p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES), key=_natural_key
    )
    if not files:
        raise CaptureError(f"{folder}: holds no image files ({', '.join(IMAGE_SUFFIXES)})")
    it = iter(files)
    first: dict[str, tuple[int, int]] = {}

    def nxt() -> tuple[bool, np.ndarray | None, str]:
        path = next(it, None)
        if path is None:
            return False, None, ""
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is None:
            return True, None, f"unreadable: {path.name}"
        size = (int(image.shape[1]), int(image.shape[0]))
        want = first.setdefault("size", size)
        if size != want:  # a mixed folder: never decide on a frame of another scale
            if "warned" not in first:
                first["warned"] = size
                log.warning(
                    "%s: %s is %dx%d, the first frame was %dx%d: such frames are treated as "
                    "unreadable (the chair stops)",
                    folder,
                    path.name,
                    *size,
                    *want,
                )
            return (
                True,
                None,
                f"unreadable: {path.name} is {size[0]}x{size[1]}, the first frame was {want[0]}x{want[1]}",
            )
        return True, image, ""

    return FileSource(nxt, frame_rate, str(folder), len(files))


def open_video(path: str | Path, frame_rate: float | None = None) -> FileSource:
    """A video file; its own frame rate unless ``frame_rate`` overrides it."""
    path = Path(path)
    if not path.is_file():
        raise CaptureError(f"{path}: no such file")
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise CaptureError(f"{path}: OpenCV cannot open it as a video")
    rate = frame_rate or cap.get(cv2.CAP_PROP_FPS) or 0.0
    if not rate or rate != rate or rate <= 0:
        raise CaptureError(f"{path}: the file states no frame rate; pass --fps")
    count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0) or None
    state = {"i": 0, "fails": 0}

    def nxt() -> tuple[bool, np.ndarray | None, str]:
        ok, image = cap.read()
        i = state["i"]
        state["i"] += 1
        if ok and image is not None:
            state["fails"] = 0
            return True, image, ""
        # A failed read before the stated frame count is a corrupt frame, not the end.
        state["fails"] += 1
        if count is not None and i < count and state["fails"] <= 3:
            return True, None, f"unreadable: frame {i} of {path.name}"
        return False, None, ""

    return FileSource(nxt, rate, str(path), count, cap.release)


class LatestFrameGrabber:
    """Background reader that keeps only the newest frame and counts the ones it overwrote.

    ``grab`` is called in a loop on the thread and returns ``(ok, image)``; a failed grab is
    delivered as an unreadable frame. ``read(timeout)`` returns the newest frame not yet
    returned, waiting up to ``timeout`` seconds, else raises :class:`FrameTimeout`.
    """

    live = True

    def __init__(
        self,
        grab: Callable[[], tuple[bool, np.ndarray | None]],
        *,
        name: str = "camera",
        frame_rate: float | None = None,
        clock: Callable[[], float] = time.monotonic,
        release: Callable[[], None] | None = None,
    ) -> None:
        self._grab = grab
        self.name = name
        self.frame_rate = frame_rate
        self.count = None
        self._clock = clock
        self._release = release
        self._cond = threading.Condition()
        self._latest: Frame | None = None
        self._taken = True
        self._index = 0
        self._running = True
        self.dropped = 0
        self._thread = threading.Thread(target=self._run, name=f"grab-{name}", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        fails = 0
        while self._running:
            ok, image = self._grab()
            t = self._clock()
            if not ok or image is None:
                fails += 1
                image = None
                if (
                    fails > 1
                ):  # a dead camera: do not spin; the loop's frame timeout stops the chair
                    time.sleep(0.01)
                    continue
            else:
                fails = 0
            with self._cond:
                if not self._taken:
                    self.dropped += 1
                self._latest = Frame(
                    self._index,
                    t,
                    image,
                    "" if image is not None else "unreadable: camera read failed",
                    time.monotonic(),
                )
                self._index += 1
                self._taken = False
                self._cond.notify_all()

    def read(self, timeout: float | None = None) -> Frame | None:
        """The newest frame not returned before; :class:`FrameTimeout` if none within ``timeout``."""
        with self._cond:
            if not self._cond.wait_for(lambda: not self._taken or not self._running, timeout):
                raise FrameTimeout(f"{self.name}: no frame for {timeout:.3f} s")
            if self._taken:
                return None
            self._taken = True
            return self._latest

    def close(self) -> None:
        self._running = False
        with self._cond:
            self._cond.notify_all()
        self._thread.join(timeout=1.0)
        if self._release:
            self._release()


def open_camera(
    index: int, *, width: int | None = None, height: int | None = None
) -> LatestFrameGrabber:
    """A live camera by OpenCV index, read by a background thread (newest frame only)."""
    cap = cv2.VideoCapture(index)
    if not cap.isOpened():
        raise CaptureError(f"camera {index}: cannot be opened")
    if width:
        cap.set(cv2.CAP_PROP_FRAME_WIDTH, width)
    if height:
        cap.set(cv2.CAP_PROP_FRAME_HEIGHT, height)
    cap.set(cv2.CAP_PROP_BUFFERSIZE, 1)
    rate = cap.get(cv2.CAP_PROP_FPS) or None
    return LatestFrameGrabber(
        cap.read, name=f"camera {index}", frame_rate=rate, release=cap.release
    )


def open_stream(spec: str, frame_rate: float | None = None) -> LatestFrameGrabber:
    """A live stream read by OpenCV (a named pipe, e.g. YUV4MPEG2 from ffmpeg, or a stream URL)."""
    cap = cv2.VideoCapture(spec)
    if not cap.isOpened():
        raise CaptureError(f"{spec}: OpenCV cannot open it as a video stream")
    rate = frame_rate or cap.get(cv2.CAP_PROP_FPS) or None
    if rate is not None and (rate != rate or rate <= 0):
        rate = None
    return LatestFrameGrabber(cap.read, name=spec, frame_rate=rate, release=cap.release)


def open_source(
    spec: str, *, frame_rate: float | None = None, default_folder_rate: float = 25.0
) -> FileSource | LatestFrameGrabber:
    """A camera index (``"0"``), a video file, a folder of frames, or a live stream (FIFO, URL)."""
    if re.fullmatch(r"\d+", spec) and not Path(spec).exists():
        return open_camera(int(spec))
    if re.match(r"^[a-z][a-z0-9+.-]*://", spec, re.IGNORECASE):
        return open_stream(spec, frame_rate)
    path = Path(spec)
    try:
        if stat.S_ISFIFO(path.stat().st_mode):
            return open_stream(str(path), frame_rate)
    except OSError:
        pass
    if path.is_dir():
        return open_folder(path, frame_rate or default_folder_rate)
    if path.is_file():
        return open_video(path, frame_rate)
    raise CaptureError(f"{spec}: not a camera index, a video file or a folder of frames")
