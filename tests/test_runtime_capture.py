"""Capture: files are read every frame once; a live grabber keeps only the newest frame and counts drops."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from wheelintent.runtime.capture import CaptureError, FrameTimeout, LatestFrameGrabber, open_source


def _frames(n: int) -> list[np.ndarray]:
    return [np.full((24, 32, 3), 10 * i, np.uint8) for i in range(n)]


def test_folder_is_read_in_natural_order_every_frame_once(tmp_path: Path) -> None:
    for i, f in enumerate(_frames(12)):
        cv2.imwrite(str(tmp_path / f"f{i}.png"), f)
    (tmp_path / "f12.png").write_bytes(b"not a png")
    src = open_source(str(tmp_path), frame_rate=30.0)
    got = []
    while (fr := src.read()) is not None:
        got.append(fr)
    assert [g.index for g in got] == list(range(13))
    assert [int(g.image[0, 0, 0]) for g in got[:12]] == [10 * i for i in range(12)]
    assert got[12].image is None and "unreadable" in got[12].reason
    assert got[3].t == pytest.approx(3 / 30.0)


def test_video_file_every_frame_once(tmp_path: Path) -> None:
    path = tmp_path / "v.avi"
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (32, 24))
    for f in _frames(15):
        vw.write(f)
    vw.release()
    src = open_source(str(path))
    assert src.frame_rate == pytest.approx(30.0)
    n = 0
    while (fr := src.read()) is not None:
        assert fr.image is not None and fr.index == n
        n += 1
    assert n == 15


def test_bad_source_is_refused(tmp_path: Path) -> None:
    with pytest.raises(CaptureError, match="not a camera index"):
        open_source(str(tmp_path / "nothing.mp4"))
    with pytest.raises(CaptureError, match="no image files"):
        open_source(str(tmp_path))


def test_grabber_keeps_the_newest_frame_and_counts_drops() -> None:
    counter = {"i": 0}

    def grab():
        time.sleep(0.002)
        counter["i"] += 1
        return True, np.full((2, 2, 3), counter["i"] % 256, np.uint8)

    g = LatestFrameGrabber(grab, name="fake")
    try:
        first = g.read(timeout=1.0)
        time.sleep(0.1)  # a slow loop: the grabber keeps grabbing
        second = g.read(timeout=1.0)
        assert second.index > first.index + 5  # it skipped to the newest frame
        assert g.dropped >= second.index - first.index - 2
    finally:
        g.close()


def test_grabber_times_out_on_a_stalled_camera() -> None:
    release = threading.Event()

    def grab():
        release.wait(5.0)  # a camera that stops delivering
        return True, np.zeros((2, 2, 3), np.uint8)

    g = LatestFrameGrabber(grab, name="stalled")
    try:
        t0 = time.monotonic()
        with pytest.raises(FrameTimeout):
            g.read(timeout=0.1)
        assert time.monotonic() - t0 < 0.5
    finally:
        release.set()
        g.close()


def test_grabber_delivers_a_failed_read_as_unreadable() -> None:
    g = LatestFrameGrabber(lambda: (False, None), name="broken")
    try:
        fr = g.read(timeout=1.0)
        assert fr.image is None and "unreadable" in fr.reason
    finally:
        g.close()
