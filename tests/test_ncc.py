"""core.ncc: OpenCV's TM_CCOEFF_NORMED equals the thesis's normalised cross-correlation (eq 3-45)."""

from __future__ import annotations

import numpy as np
import pytest

from wheelintent.core.ncc import best_match, classify_by_templates, ncc_map, ncc_map_reference


def _formula_at(image: np.ndarray, template: np.ndarray, x: int, y: int) -> float:
    """Eq 3-45 written out term by term for one placement (no vectorisation at all)."""
    h, w = template.shape
    region = image[y : y + h, x : x + w].astype(np.float64)
    g = template.astype(np.float64)
    gm, rm = g.mean(), region.mean()
    num = sum((g[k, j] - gm) * (region[k, j] - rm) for k in range(h) for j in range(w))
    den = np.sqrt(
        sum((g[k, j] - gm) ** 2 for k in range(h) for j in range(w))
        * sum((region[k, j] - rm) ** 2 for k in range(h) for j in range(w))
    )
    return float(num / den)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_opencv_equals_formula(seed: int) -> None:
    rng = np.random.default_rng(seed)
    image = rng.integers(0, 256, size=(13, 17)).astype(np.uint8)
    template = rng.integers(0, 256, size=(4, 6)).astype(np.uint8)
    fast = ncc_map(image, template)
    ref = ncc_map_reference(image, template)
    assert fast.shape == ref.shape == (10, 12)
    np.testing.assert_allclose(fast, ref, atol=2e-5)
    for x, y in [(0, 0), (11, 9), (5, 3)]:
        assert ref[y, x] == pytest.approx(_formula_at(image, template, x, y), abs=1e-9)


def test_invariant_to_gain_and_offset_and_finds_the_patch() -> None:
    rng = np.random.default_rng(5)
    image = rng.normal(100, 30, size=(40, 50)).astype(np.float32)
    template = image[12:22, 30:38].copy()
    score, (x, y) = best_match(image, template)
    assert (x, y) == (30, 12)
    assert score == pytest.approx(1.0, abs=1e-4)
    # the same patch brighter and with more contrast still matches perfectly
    score2, loc2 = best_match(image, 2.0 * template + 50.0)
    assert loc2 == (30, 12) and score2 == pytest.approx(1.0, abs=1e-4)
    # an inverted patch anti-correlates
    assert ncc_map(image, -template)[12, 30] == pytest.approx(-1.0, abs=1e-4)
    assert (
        ncc_map(image, template).max() <= 1.0 + 1e-5
        and ncc_map(image, template).min() >= -1.0 - 1e-5
    )


def test_classify_by_templates_threshold() -> None:
    rng = np.random.default_rng(9)
    image = rng.normal(0, 1, size=(30, 30)).astype(np.float32)
    templates = [rng.normal(0, 1, size=(6, 6)).astype(np.float32), image[3:9, 10:16].copy()]
    label, scores = classify_by_templates(image, templates, threshold=0.9)
    assert label == 1 and scores[1] == pytest.approx(1.0, abs=1e-4) and scores[0] < 0.9
    label, _ = classify_by_templates(image, templates[:1], threshold=0.9)
    assert label is None


def test_bad_input() -> None:
    with pytest.raises(ValueError, match="flat"):
        ncc_map(np.zeros((10, 10)), np.ones((3, 3)))
    with pytest.raises(ValueError, match="larger"):
        ncc_map(np.zeros((3, 3)), np.eye(4))
    with pytest.raises(ValueError, match="2-D"):
        ncc_map(np.zeros((5, 5, 3)), np.eye(2))
    with pytest.raises(ValueError, match="empty"):
        ncc_map(np.zeros((0, 5)), np.eye(2))
