"""Skin models (core/skin.py, training/skin_fit.py; thesis 3.2.1, 3.2.2)."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from wheelintent.core.skin import (
    SkinModel,
    SkinModelError,
    classify_pixels,
    default_skin_model,
    skin_mask,
)
from wheelintent.training.skin_fit import (
    THESIS_HSV_THRESHOLD,
    evaluate_skin,
    fit_adaboost,
    fit_hsv_hist,
    sample_pixels,
)

# sRGB skin tones from Fitzpatrick I (very light) to VI (very dark), as BGR
TONES_BGR = np.array(
    [
        (195, 215, 243),
        (160, 190, 234),
        (125, 160, 210),
        (85, 120, 175),
        (55, 80, 125),
        (38, 50, 75),
    ],
    np.uint8,
)


def _pixels(seed: int, n: int = 3000) -> tuple[np.ndarray, np.ndarray]:
    """Skin pixels: the tones under brightness 0.6..1.15 and noise; background: greys, blues, greens, clutter."""
    rng = np.random.default_rng(seed)
    tone = TONES_BGR[rng.integers(0, len(TONES_BGR), n)].astype(float)
    skin = tone * rng.uniform(0.6, 1.15, (n, 1)) + rng.normal(0, 4, (n, 3))
    kinds = rng.integers(0, 3, n)
    grey = rng.uniform(20, 235, (n, 1)) * np.ones((1, 3))
    blue = np.stack([rng.uniform(80, 230, n), rng.uniform(40, 160, n), rng.uniform(10, 90, n)], 1)
    green = np.stack([rng.uniform(20, 120, n), rng.uniform(80, 220, n), rng.uniform(20, 120, n)], 1)
    bg = np.where(
        kinds[:, None] == 0, grey, np.where(kinds[:, None] == 1, blue, green)
    ) + rng.normal(0, 4, (n, 3))
    return np.clip(skin, 0, 255).astype(np.uint8), np.clip(bg, 0, 255).astype(np.uint8)


def test_default_rule_accepts_every_tone_and_rejects_greys() -> None:
    m = default_skin_model()
    assert classify_pixels(TONES_BGR, m.kind, m.params).all()
    greys = np.repeat(np.arange(0, 256, 15, dtype=np.uint8)[:, None], 3, axis=1)
    assert not classify_pixels(greys, m.kind, m.params).any()


def test_default_rule_on_held_out_pixels() -> None:
    skin, bg = _pixels(1)
    r = evaluate_skin(default_skin_model(), skin, bg)
    assert r["tpr"] > 0.9 and r["tnr"] > 0.9


@pytest.mark.parametrize("fit", [fit_hsv_hist, fit_adaboost])
def test_trained_models_classify_held_out_pixels(fit) -> None:
    skin, bg = _pixels(2)
    model = fit(skin, bg)
    test_skin, test_bg = _pixels(3)
    r = evaluate_skin(model, test_skin, test_bg)
    assert r["tpr"] > 0.85 and r["tnr"] > 0.85, r
    # JSON round trip gives the same table
    again = SkinModel.from_dict(json.loads(json.dumps(model.to_dict())))
    assert np.array_equal(again.lut, model.lut)


def test_hsv_threshold_without_negatives_is_the_thesis_fraction() -> None:
    skin, _ = _pixels(4)
    assert fit_hsv_hist(skin).params["threshold"] == pytest.approx(THESIS_HSV_THRESHOLD)


def test_adaboost_y_outside_every_interval_is_not_skin() -> None:
    skin, bg = _pixels(5)
    m = fit_adaboost(skin, bg)
    lo = min(it["y_min"] for it in m.params["intervals"])
    assert lo > 5
    assert not classify_pixels(np.array([[0, 0, 2]], np.uint8), m.kind, m.params).any()


def test_mask_is_the_lut_of_the_exact_rule() -> None:
    rng = np.random.default_rng(6)
    img = rng.integers(0, 256, (50, 60, 3), dtype=np.uint8)
    m = default_skin_model()
    mask = skin_mask(img, m)
    exact = classify_pixels(img.reshape(-1, 3), m.kind, m.params).reshape(50, 60)
    assert mask.shape == (50, 60) and mask.dtype == np.uint8
    assert np.mean(mask.astype(bool) == exact) > 0.97  # only the table's quantisation differs


def test_sample_pixels_and_errors() -> None:
    img = np.zeros((10, 10, 3), np.uint8)
    img[:5] = (125, 160, 210)
    mask = np.zeros((10, 10), np.uint8)
    mask[:5] = 255
    s, b = sample_pixels([img], [mask], per_image=20)
    assert len(s) == 20 and len(b) == 20 and (s == (125, 160, 210)).all()
    with pytest.raises(ValueError, match="no skin"):
        sample_pixels([img], [np.zeros((10, 10), np.uint8)])
    with pytest.raises(ValueError, match="size"):
        sample_pixels([img], [np.zeros((5, 5), np.uint8)])
    with pytest.raises(SkinModelError, match="kind"):
        SkinModel.create("magic", {})
    with pytest.raises(SkinModelError, match="lacks"):
        SkinModel.create("hsv_hist", {"bins": 100})
    with pytest.raises(ValueError, match="uint8"):
        skin_mask(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY), default_skin_model())


def test_default_skin_model_is_built_once_and_read_only():
    """core/face.py asks for the default model per frame: it must not rebuild the 262k-entry table."""
    a, b = default_skin_model(), default_skin_model()
    assert a is b
    with pytest.raises(ValueError):
        a.lut[0, 0, 0] = 1
