"""core.driver.DriverTracker with a scripted scene: tracking cost, the driver kept, never a silent switch."""

from __future__ import annotations

import numpy as np
import pytest

from wheelintent.core.driver import DriverParams, DriverTracker
from wheelintent.core.face_detect import Face

FRAME = np.zeros((480, 640, 3), np.uint8)


def _face(cx: float, cy: float, size: float, score: float = 0.99) -> Face:
    h = size / 2
    return Face((cx - h, cy - h, cx + h, cy + h), score, np.zeros((5, 2), np.float32))


class Scene:
    """Faces in view per frame; detect sees them all, refine finds the one a box overlaps most."""

    def __init__(self) -> None:
        self.faces: list[Face] = []
        self.detects = 0
        self.refines = 0

    def detect(self, frame):
        self.detects += 1
        return list(self.faces)

    def refine(self, frame, boxes):
        self.refines += 1
        out = []
        for b in boxes:
            best = None
            for f in self.faces:
                w = max(0.0, min(b[2], f.box[2]) - max(b[0], f.box[0]))
                h = max(0.0, min(b[3], f.box[3]) - max(b[1], f.box[1]))
                if w * h > 0.3 * (b[2] - b[0]) * (b[3] - b[1]) and (
                    best is None or w * h > best[0]
                ):
                    best = (w * h, f)
            out.append(best[1] if best else None)
        return out


def _tracker(scene: Scene, **kw) -> DriverTracker:
    return DriverTracker(scene.detect, scene.refine, DriverParams(**kw))


def test_still_driver_is_tracked_by_o_net_and_redetected_every_n_frames() -> None:
    s = Scene()
    s.faces = [_face(320, 200, 150)]
    t = _tracker(s, redetect_every=10)
    outs = [t.step(FRAME) for _ in range(40)]
    assert all(o.ok for o in outs)
    assert [i for i, o in enumerate(outs) if o.acquired] == [0, 10, 20, 30]
    assert s.detects == 4 and s.refines == 40  # 39 tracked frames + one pass on the first detection
    assert t.reference is not None and t.reference.size == pytest.approx(150)


def test_a_face_walking_by_behind_never_becomes_the_driver() -> None:
    s = Scene()
    driver = _face(320, 220, 160)
    t = _tracker(s, redetect_every=5)
    s.faces = [driver]
    for _ in range(15):
        assert t.step(FRAME).ok
    for x in range(0, 640, 20):  # a smaller face crosses the frame, right through the driver's box
        s.faces = [driver, _face(x, 200, 90)]
        o = t.step(FRAME)
        assert o.ok and o.face is driver


def test_driver_lost_with_another_face_present_is_reported_and_never_adopted() -> None:
    s = Scene()
    driver = _face(320, 220, 160)
    other = _face(150, 180, 140)  # about the driver's size, elsewhere
    s.faces = [driver]
    t = _tracker(s)
    for _ in range(12):
        t.step(FRAME)
    s.faces = [other]  # the driver leaves, someone else is in view
    outs = [t.step(FRAME) for _ in range(60)]
    assert all(o.status == "driver_lost" and not o.ok for o in outs)
    s.faces = []
    assert t.step(FRAME).status == "no_face"
    s.faces = [other, _face(330, 215, 150)]  # the driver comes back where they sat
    o = t.step(FRAME)
    assert o.ok and o.face.centre == (330, 215)


def test_a_lost_driver_is_reacquired_only_at_the_calibrated_size() -> None:
    s = Scene()
    s.faces = [_face(320, 220, 160)]
    t = _tracker(s)
    for _ in range(12):
        t.step(FRAME)
    s.faces = []
    t.step(FRAME)
    s.faces = [
        _face(320, 220, 80)
    ]  # someone behind, in line with the driver (over min_driver_frac)
    assert t.step(FRAME).status == "driver_lost"
    t.forget_driver()  # a recentre: now a new face may become the driver
    assert t.step(FRAME).ok


def test_two_similar_faces_at_the_start_are_not_guessed_between() -> None:
    s = Scene()
    s.faces = [_face(200, 200, 150), _face(450, 200, 140)]
    t = _tracker(s)
    assert t.step(FRAME).status == "several_faces"
    s.faces = [_face(200, 200, 150), _face(450, 200, 70)]  # clearly one driver in front
    o = t.step(FRAME)
    assert o.ok and o.face.size == 150 and o.others == 1


def test_a_jump_in_one_frame_is_a_loss_not_the_same_face() -> None:
    s = Scene()
    s.faces = [_face(320, 220, 160)]
    t = _tracker(s, redetect_every=0)
    for _ in range(12):
        t.step(FRAME)
    n = s.detects
    s.faces = [_face(320, 220, 250)]  # the box grew 1.56x in one frame: not tracked on
    o = t.step(FRAME)
    assert s.detects == n + 1 and o.status == "driver_lost"


def test_reset_keeps_the_driver_and_a_face_at_the_border_is_not_ok() -> None:
    s = Scene()
    s.faces = [_face(320, 220, 160)]
    t = _tracker(s)
    for _ in range(12):
        t.step(FRAME)
    ref = t.reference
    t.reset()
    assert t.reference == ref
    s.faces = [_face(320, 79, 160)]  # top edge at y = -1
    o = t.step(FRAME)
    assert o.status == "at_edge" and not o.ok


def test_params_are_checked() -> None:
    with pytest.raises(ValueError):
        DriverParams(max_size_ratio=0.5)
    with pytest.raises(ValueError, match="unknown"):
        DriverParams.from_dict({"every": 3})
    assert DriverParams.from_dict(DriverParams().to_dict()) == DriverParams()
