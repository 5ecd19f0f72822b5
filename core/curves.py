"""Intention curves and their tendency (thesis 3.3.5 eq 3-25..3-27, 3.4 eq 3-36/3-37).

An intention curve is one per-frame feature over a window of N frames (N = 10 at the
bundle's nominal rate). The tendency as printed, delta = sum_{i=1}^{N-1} (V(i) - V(i+1)),
telescopes to V(1) - V(N): it rests on two frames only. The robust tendency has the same
sign convention and scale (positive = the curve falls over the window) but uses every
frame: -(N - 1) times the least-squares slope of V against the frame index.
"""

from __future__ import annotations

import numpy as np

from wheelintent.core.features import FEATURE_INDEX

TENDENCIES = ("printed", "robust")


def intention_curve(window_features: np.ndarray, feature: str) -> np.ndarray:
    """Eq 3-25/3-26/3-36: the column ``feature`` of an (N, F) window of per-frame features."""
    if feature not in FEATURE_INDEX:
        raise ValueError(
            f"intention_curve: unknown feature {feature!r} (known: {', '.join(FEATURE_INDEX)})"
        )
    w = np.asarray(window_features, dtype=np.float64)
    if w.ndim != 2 or w.shape[0] < 2:
        raise ValueError(f"intention_curve: window must be (N >= 2, F), got shape {w.shape}")
    return w[:, FEATURE_INDEX[feature]]


def tendency_printed(v: np.ndarray) -> float:
    """Eq 3-27 as printed: sum_{i=1}^{N-1} (V(i) - V(i+1)), which equals V(1) - V(N)."""
    v = np.asarray(v, dtype=np.float64)
    return float(np.sum(v[:-1] - v[1:]))


def tendency_robust(v: np.ndarray) -> float:
    """Robust tendency: -(N-1) x least-squares slope of V(i) on i (same sign and scale as eq 3-27)."""
    v = np.asarray(v, dtype=np.float64)
    n = len(v)
    i = np.arange(n, dtype=np.float64) - (n - 1) / 2.0
    slope = float((i * (v - v.mean())).sum() / (i * i).sum())
    return -slope * (n - 1)


def tendency(v: np.ndarray, kind: str) -> float:
    """The tendency of kind ``"printed"`` (eq 3-27) or ``"robust"`` of an intention curve."""
    if kind == "printed":
        return tendency_printed(v)
    if kind == "robust":
        return tendency_robust(v)
    raise ValueError(f"tendency kind {kind!r} is not one of {', '.join(TENDENCIES)}")


def end_levels(v: np.ndarray, n_end: int = 3) -> tuple[float, float]:
    """Median of the first and of the last ``n_end`` values of a curve (where the window starts and ends)."""
    v = np.asarray(v, dtype=np.float64)
    n_end = max(1, min(n_end, len(v) // 2))
    return float(np.median(v[:n_end])), float(np.median(v[-n_end:]))
