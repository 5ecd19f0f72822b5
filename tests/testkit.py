"""Helpers several test modules share: a drawn head frame, every frame of a video, a sink that always fails."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np


def head_frame(dx: int = 0, turn: int = 0) -> np.ndarray:
    """A skin-coloured ellipse with eyes; ``turn`` moves the eyes and nose off the axis (a turned head)."""
    img = np.full((240, 320, 3), (70, 80, 60), np.uint8)
    cv2.ellipse(img, (160 + dx, 110), (40, 55), 0, 0, 360, (110, 140, 195), -1)
    cv2.circle(img, (145 + dx + turn, 95), 5, (40, 40, 40), -1)
    cv2.circle(img, (175 + dx + turn, 95), 5, (40, 40, 40), -1)
    cv2.line(img, (160 + dx + turn, 100), (160 + dx + turn, 125), (60, 80, 130), 3)
    return img


def video_frames(path: str | Path) -> list[np.ndarray]:
    """Every frame of a video file, in order (BGR, as OpenCV decodes it)."""
    cap = cv2.VideoCapture(str(path))
    frames = []
    try:
        while True:
            ok, frame = cap.read()
            if not ok:
                break
            frames.append(frame)
    finally:
        cap.release()
    return frames


class BrokenSink:
    """A sink whose every call fails (a disk that filled up)."""

    def window(self, *a: object) -> None:
        raise OSError("disk full")

    def stop(self, reason: object) -> None:
        raise OSError("disk full")

    def close(self) -> None:
        raise OSError("disk full")
