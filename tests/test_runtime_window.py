"""The sliding window: exact at the nominal rate, resampled at other rates, invalid on failures."""

from __future__ import annotations

import numpy as np
import pytest

from wheelintent.runtime.neutral import NeutralPose
from wheelintent.runtime.window import FeatureWindow, FrameFeatures


def ff(i: int, t: float, value: float | None, reason: str = "ok") -> FrameFeatures:
    if value is None:
        return FrameFeatures(i, t, False, reason, None)
    return FrameFeatures(i, t, True, "ok", np.array([value, 2 * value], np.float32))


def test_same_rate_uses_the_last_frames_exactly() -> None:
    w = FeatureWindow(10, 25.0, 25.0)
    out = None
    for i in range(12):
        out = w.push(ff(i, i / 25.0, float(i)))
    assert out.ok and not out.resampled
    np.testing.assert_array_equal(out.features[:, 0], np.arange(2, 12))


def test_first_frames_fill_the_window() -> None:
    w = FeatureWindow(10, 25.0, 25.0)
    reasons = [w.push(ff(i, i / 25.0, 1.0)).reason for i in range(10)]
    assert reasons[:9] == ["filling"] * 9 and reasons[9] == ""


def test_30fps_source_is_resampled_to_25fps() -> None:
    w = FeatureWindow(10, 25.0, 30.0)
    out = None
    for i in range(20):
        t = i / 30.0
        out = w.push(ff(i, t, 3.0 * t))  # a feature linear in time
    assert out.ok and out.resampled
    times = out.last.t - np.arange(9, -1, -1) / 25.0
    np.testing.assert_allclose(out.features[:, 0], 3.0 * times, atol=1e-5)


def test_a_failed_frame_invalidates_every_window_that_holds_it() -> None:
    w = FeatureWindow(10, 25.0, 25.0)
    res = []
    for i in range(25):
        res.append(w.push(ff(i, i / 25.0, None if i == 12 else 1.0, "lost")))
    bad = [i for i, r in enumerate(res) if not r.ok]
    assert bad == list(range(0, 9)) + list(range(12, 22))
    assert res[15].reason == "lost"


def test_dropped_frames_trigger_resampling_and_long_gaps_invalidate() -> None:
    w = FeatureWindow(10, 25.0, 25.0)
    out = [w.push(ff(i, i / 25.0, float(i))) for i in range(12)]
    nxt = w.push(ff(13, 13 / 25.0, 13.0))  # frame 12 dropped
    assert out[-1].ok and nxt.ok and nxt.resampled
    gap = w.push(ff(20, 20 / 25.0, 20.0))  # 7 frames missing: longer than max_gap
    assert not gap.ok and gap.reason == "frame_gap"


def test_time_must_increase() -> None:
    w = FeatureWindow(10, 25.0, 25.0)
    w.push(ff(0, 1.0, 1.0))
    with pytest.raises(ValueError, match="not after"):
        w.push(ff(1, 1.0, 1.0))


def test_neutral_pose_median_and_recentre() -> None:
    n = NeutralPose(0.4, 25.0)  # 0.4 s: 10 frames at 25 fps
    assert not n.ready
    for i in range(9):
        n.update(np.array([0.5 + 0.001 * i, np.nan]), i / 25.0)
    n.update(None, 9 / 25.0)  # no face: not counted
    assert not n.ready and n.progress == (pytest.approx(0.36), 0.4)
    n.update(np.array([0.9, np.nan]), 10 / 25.0)  # one outlier does not move the median much
    assert n.ready and n.value[0] == pytest.approx(0.5045, abs=1e-3) and np.isnan(n.value[1])
    n.recentre()
    assert not n.ready and n.value is None
    assert NeutralPose(0.0, 25.0).ready


def test_windows_carry_the_face_boxs_drift() -> None:
    win = FeatureWindow(10, 25.0, 25.0)
    boxes = [(100 + 4 * i, 50, 80, 100) for i in range(12)]
    for i, b in enumerate(boxes):
        w = win.push(FrameFeatures(i, i / 25.0, True, "ok", np.array([1.0, 2.0], np.float32), b))
    assert w.ok and w.drift == pytest.approx(
        36 / 80
    )  # the last 10 boxes: 9 x 4 px over an 80 px face
    still = FeatureWindow(10, 25.0, 30.0)  # resampled path
    for i in range(14):
        w = still.push(
            FrameFeatures(
                i, i / 30.0, True, "ok", np.array([1.0, 2.0], np.float32), (100, 50, 80, 100)
            )
        )
    assert w.ok and w.resampled and w.drift == 0.0
