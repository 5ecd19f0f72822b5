"""Reading the images and video frames a dataset names, with errors that name the file."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from wheelintent.dataset.format import FrameRef


class ImageReadError(OSError):
    """An image or video frame that cannot be read (missing, empty, corrupt, out of range)."""


def read_image(path: str | Path, grey: bool = False) -> np.ndarray:
    """Read one image as BGR uint8 (or grey); raise :class:`ImageReadError` naming the file."""
    path = Path(path)
    if not path.is_file():
        raise ImageReadError(f"{path}: no such image file")
    if path.stat().st_size == 0:
        raise ImageReadError(f"{path}: empty file")
    data = np.fromfile(str(path), dtype=np.uint8)
    img = cv2.imdecode(data, cv2.IMREAD_GRAYSCALE if grey else cv2.IMREAD_COLOR)
    if img is None or img.size == 0:
        raise ImageReadError(f"{path}: not an image OpenCV can decode (corrupt or unknown format)")
    return img


def read_video_frames(
    path: str | Path, indices: Sequence[int], grey: bool = False
) -> list[np.ndarray]:
    """Read the given 0-based frame indices of a video, in order of the indices."""
    path = Path(path)
    if not path.is_file():
        raise ImageReadError(f"{path}: no such video file")
    wanted = sorted(set(indices))
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise ImageReadError(f"{path}: not a video OpenCV can open")
    got: dict[int, np.ndarray] = {}
    try:
        if wanted and wanted[0] > 0:
            cap.set(cv2.CAP_PROP_POS_FRAMES, wanted[0])
            pos = int(cap.get(cv2.CAP_PROP_POS_FRAMES))
            if pos != wanted[0]:  # seeking unsupported: read from the start
                cap.release()
                cap = cv2.VideoCapture(str(path))
                pos = 0
        else:
            pos = 0
        last = wanted[-1] if wanted else -1
        while pos <= last:
            ok, frame = cap.read()
            if not ok or frame is None:
                raise ImageReadError(
                    f"{path}: frame {pos} cannot be read (the video has fewer frames or is corrupt)"
                )
            if pos in wanted:
                got[pos] = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY) if grey else frame
            pos += 1
    finally:
        cap.release()
    return [got[i] for i in indices]


def read_window(frames: Sequence[FrameRef], grey: bool = False) -> list[np.ndarray]:
    """Read the frames of a window (image files or frames of one video)."""
    if frames and all(f.index is not None for f in frames) and len({f.path for f in frames}) == 1:
        return read_video_frames(frames[0].path, [int(f.index) for f in frames], grey=grey)  # type: ignore[arg-type]
    out = []
    for f in frames:
        if f.index is None:
            out.append(read_image(f.path, grey=grey))
        else:
            out.extend(read_video_frames(f.path, [f.index], grey=grey))
    return out
