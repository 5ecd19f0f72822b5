"""Face localisation and tracking (core/face.py, thesis 3.2.3) on frames drawn here."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from wheelintent.core.face import HeadParams, kernel_sizes, normalise_crop, observe_head

#: skin colours (BGR) from very light to very dark (Fitzpatrick I..VI-like)
SKIN_TONES = {"I": (195, 215, 243), "III": (125, 160, 210), "V": (55, 80, 125), "VI": (30, 40, 60)}


def draw_head(
    yaw: float = 0.0,
    pitch: float = 0.0,
    skin: tuple[int, int, int] = (125, 160, 210),
    shape: tuple[int, int] = (576, 768),
    centre: tuple[int, int] = (384, 270),
    size: int = 170,
    bg: tuple[int, int, int] = (120, 95, 70),
    seed: int = 0,
) -> np.ndarray:
    """A cartoon head: a skin ellipse with hair, eyes, nose and mouth shifted by yaw/pitch (degrees).

    Yaw > 0 is the subject's own right: the features move towards the image's LEFT edge.
    """
    h, w = shape
    img = np.empty((h, w, 3), np.uint8)
    img[:] = bg
    cx, cy = centre
    a, b = size // 2, int(size * 0.65)
    dx = -math.sin(math.radians(yaw)) * a * 0.7
    dy = -math.sin(math.radians(pitch)) * b * 0.6
    sk = np.array(skin, float)
    cv2.rectangle(
        img,
        (cx - a // 2, cy + b // 2),
        (cx + a // 2, cy + b + 60),
        tuple(int(v) for v in sk * 0.85),
        -1,
    )
    cv2.ellipse(img, (cx, cy), (a, b), 0, 0, 360, tuple(int(v) for v in sk), -1)
    cv2.ellipse(
        img, (cx, cy - b // 2 + int(dy * 0.3)), (a + 4, b // 2), 0, 180, 360, (25, 25, 30), -1
    )
    eye = (20, 20, 25)
    for s in (-1, 1):
        ex = int(cx + s * 0.38 * a * math.cos(math.radians(yaw)) + dx)
        cv2.ellipse(
            img,
            (ex, int(cy - 0.12 * b + dy)),
            (max(3, a // 7), max(2, a // 14)),
            0,
            0,
            360,
            eye,
            -1,
        )
    cv2.ellipse(
        img,
        (int(cx + 1.3 * dx), int(cy + 0.15 * b + dy)),
        (a // 10, b // 7),
        0,
        0,
        360,
        tuple(int(v) for v in sk * 0.7),
        -1,
    )
    cv2.ellipse(
        img, (int(cx + dx), int(cy + 0.5 * b + dy)), (a // 3, a // 12), 0, 0, 360, (60, 60, 150), -1
    )
    img = cv2.GaussianBlur(img, (5, 5), 1.2)
    return _add_noise(img, seed)


_NOISE: dict[tuple[int, ...], np.ndarray] = {}


def _add_noise(img: np.ndarray, seed: int) -> np.ndarray:
    """Add +-3 grey-level sensor noise from a cached tile, shifted by the seed (fast)."""
    tile = _NOISE.get(img.shape)
    if tile is None:
        tile = np.random.default_rng(0).integers(-3, 4, img.shape).astype(np.int16)
        _NOISE[img.shape] = tile
    shifted = np.roll(tile, (seed * 7919) % img.shape[0], axis=0)
    return np.clip(img.astype(np.int16) + shifted, 0, 255).astype(np.uint8)


def test_face_found_on_drawn_frame_and_box_covers_head() -> None:
    frame = draw_head()
    obs, state = observe_head(frame, HeadParams())
    assert obs.ok and obs.reason == "ok"
    x, y, w, h = obs.box
    assert abs((x + w / 2) - 384) < 20 and 120 < w < 220
    assert obs.crop.shape == (64, 64) and obs.crop.dtype == np.float32
    assert abs(float(obs.crop.mean())) < 1e-3 and abs(float(obs.crop.std()) - 1) < 1e-2
    assert state.box == obs.box


@pytest.mark.parametrize("tone", sorted(SKIN_TONES))
def test_face_found_for_every_skin_tone(tone: str) -> None:
    obs, _ = observe_head(draw_head(skin=SKIN_TONES[tone]), HeadParams())
    assert obs.ok, obs.reason


def test_no_skin_gives_reason() -> None:
    frame = np.full((576, 768, 3), (120, 95, 70), np.uint8)
    obs, state = observe_head(frame, HeadParams())
    assert not obs.ok and obs.reason == "no_skin" and obs.crop is None
    assert state.box is None


def test_tracking_follows_and_then_loses_the_face() -> None:
    params = HeadParams()
    obs, state = observe_head(draw_head(centre=(384, 270)), params)
    obs2, state2 = observe_head(draw_head(centre=(410, 280)), params, state)
    assert obs2.ok and obs2.box[0] > obs.box[0]
    # the head jumps far away: the tracking window no longer holds it
    obs3, state3 = observe_head(draw_head(centre=(120, 150), size=120), params, state2)
    assert not obs3.ok and obs3.reason == "lost" and state3.box is None
    obs4, _ = observe_head(draw_head(centre=(120, 150), size=120), params, state3)
    assert obs4.ok


def test_eigenface_verification_rejects() -> None:
    params = HeadParams(face_threshold=1.0)
    obs, state = observe_head(draw_head(), params, None, lambda crop: 5.0)
    assert not obs.ok and obs.reason == "not_a_face" and obs.face_distance == 5.0
    assert state.box is None
    obs, _ = observe_head(draw_head(), params, None, lambda crop: 0.5)
    assert obs.ok and obs.face_distance == 0.5


def test_sizes_scale_with_the_frame() -> None:
    small = cv2.resize(draw_head(), (384, 288), interpolation=cv2.INTER_AREA)
    obs, _ = observe_head(small, HeadParams())
    assert obs.ok
    assert abs((obs.box[0] + obs.box[2] / 2) - 192) < 12
    assert kernel_sizes(HeadParams(), 768) == (3, 10)


def test_localise_none_uses_whole_image() -> None:
    grey = (np.random.default_rng(0).random((30, 32)) * 255).astype(np.uint8)
    obs, _ = observe_head(
        cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR), HeadParams(localise="none", crop_size=32)
    )
    assert obs.ok and obs.box == (0, 0, 32, 30) and obs.crop.shape == (32, 32)


def test_bad_input() -> None:
    with pytest.raises(ValueError, match="empty"):
        observe_head(np.zeros((0, 0, 3), np.uint8), HeadParams())
    with pytest.raises(ValueError, match="uint8"):
        observe_head(np.zeros((10, 10, 3), np.float32), HeadParams())
    obs, _ = observe_head(np.zeros((40, 40), np.uint8), HeadParams())
    assert not obs.ok and obs.reason == "no_colour"
    assert normalise_crop(np.full((20, 20), 7, np.uint8), 16) is None
    with pytest.raises(ValueError, match="crop_size"):
        HeadParams(crop_size=2)


def test_face_cut_by_the_frame_edge_is_unsure() -> None:
    obs, state = observe_head(draw_head(centre=(40, 270)), HeadParams())
    assert not obs.ok and obs.reason == "at_edge" and state.box is None
    obs, _ = observe_head(draw_head(centre=(384, 270)), HeadParams(edge_margin=-1))
    assert obs.ok


def test_box_drift_is_the_centres_travel_in_face_sizes() -> None:
    from wheelintent.core.face import box_drift

    still = [(100, 50, 80, 100)] * 10
    assert box_drift(still) == 0.0 and box_drift(still[:1]) == 0.0
    # a head turning in place: the box jitters by a few pixels
    assert box_drift([(100 + (i % 3), 50, 80 + (i % 2), 100) for i in range(10)]) < 0.05
    # the body carries the head 40 px to the side (half a face width) or 30 px down (0.3 heights)
    assert box_drift([(100 + 4 * i, 50, 80, 100) for i in range(11)]) == pytest.approx(0.5)
    assert box_drift([(100, 50 + 3 * i, 80, 100) for i in range(11)]) == pytest.approx(0.3)
    with pytest.raises(ValueError, match="positive size"):
        box_drift([(0, 0, 0, 0), (1, 1, 0, 0)])


def test_head_rows_cut_the_shoulders_off_not_a_neck() -> None:
    from wheelintent.core.face import head_rows

    def rows(*widths: int) -> list[int]:  # each width for 8 rows: a 64-row head about 60 wide
        return [w for w in widths for _ in range(8)]

    head = rows(20, 40, 55, 60, 60, 58, 55, 50)  # the crown to the chin: widest 60
    neck = rows(40, 38, 38, 40)
    assert head_rows(np.array(head + neck)) == len(
        head + neck
    )  # a head over a neck keeps every row
    shoulders = [50, 58, 62, 90, 140, 180]
    assert (
        head_rows(np.array(head + neck + shoulders)) == len(head + neck) + 2
    )  # cut at the first row wider than the head
    assert head_rows(np.array(rows(10, 30, 50, 80, 120))) == 40  # never narrows: nothing to cut
    assert head_rows(np.array([])) == 0


def test_face_found_over_a_skin_coloured_shirt() -> None:
    """A red shirt (or bare shoulders) joins the skin region below the head: the face is still found, not at edge."""
    img = draw_head()
    shirt = (60, 60, 130)  # a dull red: inside the Chai & Ngan YCrCb skin range (Cr 163, Cb 116)
    cv2.rectangle(img, (0, 430), (767, 575), shirt, -1)
    cv2.rectangle(
        img, (384 - 45, 380), (384 + 45, 440), (105, 140, 190), -1
    )  # a bare neck joins head and shirt
    from wheelintent.core.skin import default_skin_model, skin_mask

    assert skin_mask(np.full((4, 4, 3), shirt, np.uint8), default_skin_model()).all()
    obs, _ = observe_head(img, HeadParams())
    assert obs.ok, obs.reason
    x, y, w, h = obs.box
    assert 384 - 130 < x < 384 - 60 and w < 200 and y + h < 500  # the head's box, not the shirt's
