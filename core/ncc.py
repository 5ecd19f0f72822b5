"""Normalised cross-correlation template matching (thesis 3.5.3, eq 3-44..3-47).

The thesis's match measure (eq 3-44) is the raw cross-correlation
``Ma(x, y) = sum_k sum_l g(k, l) Psi(x + k, y + l)``; it then normalises it (eq 3-45, lost in
the text extraction) because the raw sum grows with the brightness of the image region.
Its reference [191] normalises the classic way, by the correlation coefficient:

    Ma(x, y) = sum_{k,l} (g(k,l) - g_bar) (Psi(x+k, y+l) - Psi_bar(x,y))
               / sqrt( sum_{k,l} (g(k,l) - g_bar)^2 * sum_{k,l} (Psi(x+k, y+l) - Psi_bar(x,y))^2 )

where ``g_bar`` is the template's mean and ``Psi_bar(x, y)`` the mean of the image region under
the template. This is exactly OpenCV's ``cv2.matchTemplate(..., cv2.TM_CCOEFF_NORMED)``
(see its documentation: R(x,y) = sum T'(x',y') I'(x+x',y+y') / sqrt(sum T'^2 sum I'^2) with
T' and I' the mean-removed template and region), which is what :func:`ncc_map` calls;
:func:`ncc_map_reference` is a direct numpy transcription of the formula above, used by the
tests to check the equality. The measure lies in [-1, 1] (1 = identical up to gain and offset),
so the thesis's printed threshold of 2.5 cannot apply to it: callers learn their threshold from
training data (see ``training/jia_hu.py``).

Regions of zero variance (a flat patch) have no defined coefficient; the reference gives 0 there,
and OpenCV gives a value in [-1, 1] that callers must not rely on. A flat *template* is refused.
"""

from __future__ import annotations

import cv2
import numpy as np


def _check(image: np.ndarray, template: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    image = np.asarray(image)
    template = np.asarray(template)
    if image.ndim != 2 or template.ndim != 2:
        raise ValueError(
            f"NCC needs 2-D grey arrays, got image {image.shape} and template {template.shape}"
        )
    if image.size == 0 or template.size == 0:
        raise ValueError(f"NCC got an empty array: image {image.shape}, template {template.shape}")
    if template.shape[0] > image.shape[0] or template.shape[1] > image.shape[1]:
        raise ValueError(f"template {template.shape} is larger than the image {image.shape}")
    template = template.astype(np.float32)
    if float(template.std()) < 1e-6:
        raise ValueError(
            "template is flat (zero variance): its correlation coefficient is undefined"
        )
    return image.astype(np.float32), template


def ncc_map(image: np.ndarray, template: np.ndarray) -> np.ndarray:
    """Match measure Ma(x, y) of eq 3-45 (correlation coefficient) at every placement; shape (H-h+1, W-w+1)."""
    image, template = _check(image, template)
    return cv2.matchTemplate(image, template, cv2.TM_CCOEFF_NORMED)


def ncc_map_reference(image: np.ndarray, template: np.ndarray) -> np.ndarray:
    """Direct numpy evaluation of eq 3-45 (slow; the definition ncc_map is tested against)."""
    image, template = _check(image, template)
    image = image.astype(np.float64)
    t = template.astype(np.float64) - template.mean(dtype=np.float64)
    h, w = t.shape
    windows = np.lib.stride_tricks.sliding_window_view(image, (h, w))  # (H-h+1, W-w+1, h, w)
    centred = windows - windows.mean(axis=(2, 3), keepdims=True)
    num = np.einsum("ijkl,kl->ij", centred, t)
    den = np.sqrt(np.einsum("ijkl,ijkl->ij", centred, centred) * float((t * t).sum()))
    out = np.zeros_like(num)
    ok = den > 1e-12
    out[ok] = num[ok] / den[ok]
    return out


def best_match(image: np.ndarray, template: np.ndarray) -> tuple[float, tuple[int, int]]:
    """Highest match M = max_(x,y) Ma(x, y) of eq 3-46 and its top-left placement (x, y)."""
    scores = ncc_map(image, template)
    _, max_val, _, max_loc = cv2.minMaxLoc(scores)
    return float(max_val), (int(max_loc[0]), int(max_loc[1]))


def classify_by_templates(
    image: np.ndarray, templates: list[np.ndarray], threshold: float
) -> tuple[int | None, np.ndarray]:
    """Eq 3-46/3-47: best match M_i per template, class argmax_i M_i if max M_i >= threshold, else None."""
    if not templates:
        raise ValueError("classify_by_templates needs at least one template")
    scores = np.array([best_match(image, t)[0] for t in templates], dtype=np.float64)
    best = int(np.argmax(scores))
    return (best if scores[best] >= threshold else None), scores
