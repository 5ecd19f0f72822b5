"""The crop O-Net sees and the tracking pass: core.face_detect's fast paths keep what O-Net measures.

``resample`` shrinks a patch larger than ``SHRINK_STEP`` x the net's size in two steps (bilinear,
then a whole-factor area average) instead of one area average over every pixel; ``refine_faces``
with one view per box skips the jitter round trip. Both must keep O-Net's landmarks: equal where
the path did not change, and within less than a one-pixel box shift where it did.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from wheelintent.core import face_detect
from wheelintent.core.face_detect import (
    SHRINK_STEP,
    DetectParams,
    crop_patches,
    jitter_boxes,
    refine_faces,
    regress,
    resample,
    square,
)


def _smooth(side: int, seed: int = 0) -> np.ndarray:
    """A colour patch of blurred noise, with detail down to about a third of a 48-pixel crop's pixel."""
    noise = np.random.default_rng(seed).integers(0, 256, (side, side, 3)).astype(np.uint8)
    return cv2.GaussianBlur(noise, (0, 0), side / 150)


@pytest.mark.parametrize("side", [10, 24, 47, 48, 60, 96, 143, 144])
def test_a_patch_up_to_the_step_is_resized_as_before(side: int) -> None:
    patch = _smooth(side)
    interp = cv2.INTER_AREA if side > 48 else cv2.INTER_LINEAR
    np.testing.assert_array_equal(
        resample(patch, 48, two_step=True), cv2.resize(patch, (48, 48), interpolation=interp)
    )


def test_a_large_patch_goes_in_two_steps(monkeypatch: pytest.MonkeyPatch) -> None:
    sizes = []
    real = cv2.resize

    def spy(img, dsize, *a, **k):
        sizes.append((img.shape[1], tuple(dsize), k.get("interpolation")))
        return real(img, dsize, *a, **k)

    monkeypatch.setattr(face_detect.cv2, "resize", spy)
    resample(_smooth(400), 48, two_step=True)
    assert len(sizes) == 2
    resample(_smooth(400), 24)  # R-Net's crops: one area average
    mid = SHRINK_STEP * 48
    assert sizes == [
        (400, (mid, mid), cv2.INTER_LINEAR),
        (mid, (48, 48), cv2.INTER_AREA),
        (400, (24, 24), cv2.INTER_AREA),
    ]


@pytest.mark.parametrize("side", [145, 250, 400, 700])
def test_two_steps_stay_close_to_the_area_average(side: int) -> None:
    patch = _smooth(side, seed=side)
    area = cv2.resize(patch, (48, 48), interpolation=cv2.INTER_AREA).astype(float)
    linear = cv2.resize(patch, (48, 48), interpolation=cv2.INTER_LINEAR).astype(float)
    got = resample(patch, 48, two_step=True).astype(float)
    err = np.abs(got - area).mean()
    assert err < 0.5  # grey levels of 255
    assert err < 0.25 * np.abs(linear - area).mean()  # the tolerance tells a plain bilinear apart


def _rendered_faces():
    """Rendered heads large in a 720x1280 frame (a selfie framing), with the shipped detector's boxes."""
    from wheelintent.runtime.face_detector import FaceDetector
    from wheelintent.synth import SceneConfig, make_subject, render_head

    det = FaceDetector.from_dir(params=DetectParams(acquire="centerface"))
    out = []
    for k, (yaw, pitch) in enumerate([(0, 0), (20, 0), (-20, 5), (0, -15), (10, 12)]):
        frame, _ = render_head(
            make_subject(k, seed=k),
            yaw,
            pitch,
            SceneConfig(size=(720, 1280)),
            np.random.default_rng(k),
        )
        faces = det.detect(frame)
        if faces:
            out.append((frame, faces[0].box))
    return det, out


def _landmarks(det, frame, box, resize) -> np.ndarray:
    """O-Net's 5 landmarks (frame pixels) on the square box, the crop resized by ``resize``."""
    (sq,) = square(np.asarray([box], np.float32))
    x1, y1, x2, y2 = (int(round(v)) for v in sq)
    patch = resize(frame[y1:y2, x1:x2])
    x = face_detect.normalise(patch)[None]
    _, lm, _ = det.nets["onet"](x)
    s = x2 - x1
    return np.stack([x1 + lm[0, :5] * s, y1 + lm[0, 5:] * s], axis=1)


def test_o_net_landmarks_move_less_than_when_the_box_moves_one_pixel() -> None:
    det, faces = _rendered_faces()
    assert len(faces) >= 4
    moved, shifted = [], []
    for frame, box in faces:
        (sq,) = square(np.asarray([box], np.float32))
        assert sq[2] - sq[0] > SHRINK_STEP * 48  # the two-step path
        area = _landmarks(det, frame, box, lambda p: cv2.resize(p, (48, 48), interpolation=3))
        moved.append(
            np.abs(_landmarks(det, frame, box, lambda p: resample(p, 48, True)) - area).mean()
        )
        one_px = (box[0] + 1, box[1], box[2] + 1, box[3])
        shifted.append(
            np.abs(
                _landmarks(det, frame, one_px, lambda p: cv2.resize(p, (48, 48), interpolation=3))
                - area
            ).mean()
        )
    assert np.mean(moved) < 0.3  # pixels, on faces of 200-400 px
    assert np.mean(moved) < np.mean(shifted)


def _content_onet(x: np.ndarray):
    """A stand-in O-Net whose outputs depend on the crop (so views that differ give different answers)."""
    m = x.reshape(len(x), 3, -1).mean(axis=2)  # (n, 3)
    reg = np.concatenate([m, m[:, :1]], axis=1) * 0.1
    lm = np.tile(np.linspace(0.2, 0.8, 10, dtype=np.float32), (len(x), 1)) + 0.05 * m[:, :1]
    prob = np.stack([0.2 - 0.1 * m[:, 0], 0.8 + 0.1 * m[:, 0]], axis=1)
    return reg.astype(np.float32), lm.astype(np.float32), prob.astype(np.float32)


def _reference(img, boxes, k, jitter):
    """refine_faces as it was written first: every box's k jitter views, averaged view by view."""
    out = []
    for b in square(np.asarray(boxes, np.float32)):
        views = jitter_boxes(b, k, jitter)
        reg, lm, prob = _content_onet(crop_patches(img, views, 48, two_step=True))
        vb = views.astype(np.float64)
        w, h = (vb[:, 2] - vb[:, 0])[:, None], (vb[:, 3] - vb[:, 1])[:, None]
        pts = np.stack([vb[:, :1] + lm[:, :5] * w, vb[:, 1:2] + lm[:, 5:] * h], axis=2)
        out.append((regress(vb, reg).mean(axis=0), float(prob[:, 1].mean()), pts.mean(axis=0)))
    return out


@pytest.mark.parametrize("k", [1, 3, 7])
def test_refine_faces_keeps_the_boxes_and_landmarks_of_its_views(k: int) -> None:
    img = _smooth(300, seed=1)
    boxes = [(40.3, 50.7, 190.2, 210.9), (120.0, 20.5, 260.4, 160.0), (-20.0, 200.0, 90.0, 320.0)]
    got = refine_faces(img, boxes, _content_onet, DetectParams(track_crops=k))
    want = _reference(img, boxes, k, DetectParams().track_jitter)
    assert len(got) == len(want)
    for g, (box, score, pts) in zip(got, want, strict=True):
        assert g is not None
        np.testing.assert_allclose(g.box, box, atol=1e-3)
        assert g.score == pytest.approx(score, abs=1e-6)
        np.testing.assert_allclose(g.landmarks, pts, atol=1e-3)
    assert not np.shares_memory(got[0].landmarks, got[1].landmarks)  # each face owns its points


def test_refine_faces_drops_each_box_whose_views_score_too_low() -> None:
    img = np.zeros((100, 100, 3), np.uint8)

    def onet(x):
        n = len(x)
        prob = np.tile([[0.6, 0.4]], (n, 1)).astype(np.float32)
        prob[: n // 2, 1] = 0.9  # the first box's views are sure, the second's are not
        return np.zeros((n, 4), np.float32), np.zeros((n, 10), np.float32), prob

    got = refine_faces(img, [(10, 10, 40, 40), (50, 50, 90, 90)], onet, DetectParams(track_crops=3))
    assert got[0] is not None and got[0].score == pytest.approx(0.9)
    assert got[1] is None


def test_normalise_gives_the_nets_input_bit_for_bit() -> None:
    patch = np.random.default_rng(2).integers(0, 256, (48, 48, 3)).astype(np.uint8)
    want = ((patch.astype(np.float32) - 127.5) / 128).transpose(2, 0, 1)[::-1]
    got = face_detect.normalise(patch)
    assert got.flags.c_contiguous and got.dtype == np.float32
    np.testing.assert_array_equal(got, want)
    into = np.full((2, 3, 48, 48), np.nan, np.float32)
    face_detect.normalise(patch, into[1])
    np.testing.assert_array_equal(into[1], want)
    assert np.isnan(into[0]).all()
    # crop_patches' channels are RGB: the blue of a BGR patch comes last
    blue = np.zeros((48, 48, 3), np.uint8)
    blue[..., 0] = 255
    (crop,) = crop_patches(blue, np.array([[0, 0, 48, 48]], np.float32), 48)
    assert crop[2].min() == pytest.approx(127.5 / 128) and crop[0].max() == pytest.approx(
        -127.5 / 128
    )
