"""``--annotate FILE.mp4``: the input video with the box, the intention curve and the decision drawn on it."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from wheelintent.runtime.capture import Frame
from wheelintent.runtime.recogniser import FrameResult
from wheelintent.runtime.window import Window

_ACTION_COLOURS = {
    "drive": (0, 200, 0),
    "none": (200, 200, 200),
    "hold": (0, 200, 255),
    "stop": (0, 0, 255),
}


class Annotator:
    """A loop observer that writes each frame, annotated, to an MP4 (mp4v) file."""

    def __init__(
        self,
        path: str | Path,
        frame_rate: float,
        feature_names: tuple[str, ...],
        curve_feature: str = "cog",
    ) -> None:
        self.path = Path(path)
        self.frame_rate = frame_rate
        self.curve_index = (
            feature_names.index(curve_feature) if curve_feature in feature_names else 0
        )
        self.curve_name = feature_names[self.curve_index]
        self._writer: cv2.VideoWriter | None = None
        self._size: tuple[int, int] | None = None
        self.frames = 0

    def _open(self, width: int, height: int) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        writer = cv2.VideoWriter(
            str(self.path), cv2.VideoWriter.fourcc(*"mp4v"), self.frame_rate, (width, height)
        )
        if not writer.isOpened():
            raise RuntimeError(f"{self.path}: OpenCV cannot write an MP4 video here")
        self._writer, self._size = writer, (width, height)

    def _curve(self, img: np.ndarray, win: Window) -> None:
        h, w = img.shape[:2]
        x0, y0, cw, ch = 10, h - 110, min(220, w - 20), 90
        cv2.rectangle(img, (x0, y0), (x0 + cw, y0 + ch), (40, 40, 40), -1)
        if not win.ok or win.features is None:
            cv2.putText(
                img,
                f"{self.curve_name} curve: no window",
                (x0 + 4, y0 + 14),
                cv2.FONT_HERSHEY_SIMPLEX,
                0.4,
                (220, 220, 220),
                1,
                cv2.LINE_AA,
            )
            return
        v = win.features[:, self.curve_index].astype(np.float64)
        if not np.all(np.isfinite(v)):
            return
        lo, hi = float(v.min()), float(v.max())
        cv2.putText(
            img,
            f"{self.curve_name} curve, span {hi - lo:.4f}",
            (x0 + 4, y0 + 14),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.4,
            (220, 220, 220),
            1,
            cv2.LINE_AA,
        )
        span = max(hi - lo, 1e-6)
        pts = [
            (
                x0 + 8 + int(i * (cw - 16) / max(1, len(v) - 1)),
                y0 + ch - 8 - int((val - lo) / span * (ch - 30)),
            )
            for i, val in enumerate(v)
        ]
        cv2.polylines(img, [np.array(pts, np.int32)], False, (0, 255, 255), 2, cv2.LINE_AA)

    def __call__(self, frame: Frame, result: FrameResult, win: Window, record: dict) -> None:
        img: np.ndarray
        if frame.image is None:
            if self._size is None:
                return
            img = np.zeros((self._size[1], self._size[0], 3), np.uint8)
        else:
            img = (
                frame.image.copy()
                if frame.image.ndim == 3
                else cv2.cvtColor(frame.image, cv2.COLOR_GRAY2BGR)
            )
        if self._writer is None or self._size is None:
            self._open(img.shape[1], img.shape[0])
        writer, size = self._writer, self._size
        assert writer is not None and size is not None
        if img.shape[1::-1] != size:
            img = cv2.resize(img, size)
        if result.box is not None:
            x, y, w, h = result.box
            cv2.rectangle(img, (x, y), (x + w, y + h), (0, 255, 0) if result.ok else (0, 0, 255), 2)
        self._curve(img, win)
        cmd = record["command"]
        action = cmd["action"]
        raw = record.get("raw") or {}
        text = {"none": "no new command", "hold": "HOLD", "stop": "STOP"}.get(
            action, action.upper()
        )
        if action == "drive":
            text += f" {cmd['direction']}/{cmd['speed']} ({cmd['motion_class']})"
        cv2.putText(
            img,
            text,
            (10, 30),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.9,
            _ACTION_COLOURS.get(action, (255, 255, 255)),
            2,
            cv2.LINE_AA,
        )
        sub = f"raw: {raw.get('motion_class')} {raw.get('confidence', '')}  reason: {record['reason']}"
        cv2.putText(
            img, sub, (10, 56), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA
        )
        writer.write(img)
        self.frames += 1

    def close(self) -> None:
        if self._writer is not None:
            self._writer.release()
