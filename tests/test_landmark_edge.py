"""A face at the border: judged by the face its landmarks place (brows to chin), not by MTCNN's box, which
reaches far above the brows (selfie framing: the box leaves the frame while the face is fully in view)."""

from __future__ import annotations

import numpy as np

from wheelintent.core.driver import at_edge
from wheelintent.core.face_detect import Face

SHAPE = (576, 768, 3)


def _face(eye_y: float, box_top: float) -> Face:
    lm = np.array(
        [[330, eye_y], [430, eye_y], [380, eye_y + 60], [345, eye_y + 110], [415, eye_y + 110]],
        np.float32,
    )
    return Face((230.0, box_top, 530.0, box_top + 420.0), 0.99, lm)


def test_box_over_the_top_edge_but_face_in_view_is_not_at_edge() -> None:
    """Before (box rule): the box's top at y = -20 made every selfie frame at_edge, the face never observed."""
    assert not at_edge(_face(eye_y=140.0, box_top=-20.0), SHAPE, 0.005)


def test_face_cut_by_the_top_or_bottom_is_at_edge() -> None:
    assert at_edge(_face(eye_y=20.0, box_top=-100.0), SHAPE, 0.005)  # the eyes 20 px below the top
    assert at_edge(
        _face(eye_y=440.0, box_top=300.0), SHAPE, 0.005
    )  # the mouth at 550, 26 px above the bottom
    assert at_edge(
        _face(eye_y=140.0, box_top=-20.0), (576, 440, 3), 0.005
    )  # the right mouth corner at 415


def test_a_cut_forehead_or_chin_is_not_at_edge() -> None:
    """Before: the whole-face rule (0.5 h above the eyes, 0.65 h below the mouth) reported at_edge on 18% of
    the fully-in-view frames of the hard selfie scenes, where the chin nears the bottom edge."""
    assert not at_edge(
        _face(eye_y=40.0, box_top=-100.0), SHAPE, 0.005
    )  # brows at the top edge, eyes in view
    assert not at_edge(
        _face(eye_y=400.0, box_top=260.0), SHAPE, 0.005
    )  # chin at 576: mouth 66 px above


def test_a_small_face_alone_never_becomes_the_driver() -> None:
    """Before: with the user's face cut by the border (not found), a person behind (43x52 px in a 720x1280
    frame) became the driver and its head motions fired intents on a stationary clip."""
    from wheelintent.core.driver import DriverTracker

    frame = np.zeros((1280, 720, 3), np.uint8)
    small = Face((560.0, 600.0, 603.0, 652.0), 0.99, np.zeros((5, 2), np.float32))
    t = DriverTracker(lambda img: [small], lambda img, boxes: [small for _ in boxes])
    outs = [t.step(frame) for _ in range(15)]
    assert all(not o.ok and o.status == "no_driver" for o in outs) and t.reference is None
