"""Section 5.4: keep every n-th frame of a 10-frame window and refill the curve by random
interpolation.

With n = 1..5 the thesis keeps m = 10, 5, 3, 2, 2 frames: frames n, 2n, ... (1-based) of the
window, i.e. 0-based indices n-1, 2n-1, ... Between two consecutive kept points (x_a, y_a) and
(x_b, y_b) a point x_c = x_a + (x_b - x_a) * P, y_c = y_a + (y_b - y_a) * P with P uniform in
[0, 1] is inserted, pass after pass over the curve, until it holds 10 points again.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from wheelintent.core.intents import WINDOW


def kept_indices(n: int, length: int = WINDOW) -> list[int]:
    """0-based indices of the frames kept when every n-th frame is used (section 5.4)."""
    if not 1 <= n <= length // 2:
        raise ValueError(f"skip step n={n} must be in 1..{length // 2}")
    return list(range(n - 1, length, n))


def kept_count(n: int, length: int = WINDOW) -> int:
    """How many frames of the window are kept for skip step n (10, 5, 3, 2, 2 for n = 1..5)."""
    return len(kept_indices(n, length))


def refill(
    xs: Sequence[float], ys: Sequence[np.ndarray], rng: np.random.Generator, length: int = WINDOW
) -> tuple[list[float], list[np.ndarray]]:
    """Random interpolation of section 5.4 until the curve holds ``length`` points (x sorted)."""
    if len(xs) != len(ys) or not xs:
        raise ValueError("refill needs as many x as y values, at least one")
    px = [float(x) for x in xs]
    py = [np.asarray(y) for y in ys]
    if len(px) == 1:
        return [px[0]] * length, [py[0].copy() for _ in range(length)]
    while len(px) < length:
        nx, ny = [px[0]], [py[0]]
        for i in range(1, len(px)):
            if len(nx) + (len(px) - i) < length:
                p = float(rng.uniform(0.0, 1.0))
                nx.append(px[i - 1] + (px[i] - px[i - 1]) * p)
                ny.append(py[i - 1] + (py[i] - py[i - 1]) * p)
            nx.append(px[i])
            ny.append(py[i])
        px, py = nx, ny
    return px, py


def skip_curve(curve: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """Thin a (10, F) intention curve to every n-th point and refill it to 10 points."""
    curve = np.asarray(curve, dtype=float)
    if curve.ndim != 2 or curve.shape[0] != WINDOW:
        raise ValueError(f"an intention curve is ({WINDOW}, F), got {curve.shape}")
    if n == 1:
        return curve.copy()
    idx = kept_indices(n)
    _, ys = refill(idx, [curve[i] for i in idx], rng)
    return np.stack(ys)


def skip_curves(
    curves: Sequence[np.ndarray | None], n: int, seed: int = 0
) -> list[np.ndarray | None]:
    """:func:`skip_curve` over many curves with one seeded generator (None stays None)."""
    rng = np.random.default_rng(seed)
    return [None if c is None else skip_curve(c, n, rng) for c in curves]


def skip_frames(frames: Sequence[np.ndarray], n: int, rng: np.random.Generator) -> list[np.ndarray]:
    """Frame-level refill for methods without curves: refilled frames blend two kept frames."""
    if len(frames) != WINDOW:
        raise ValueError(f"a window holds {WINDOW} frames, got {len(frames)}")
    if n == 1:
        return list(frames)
    idx = kept_indices(n)
    _, ys = refill(idx, [frames[i].astype(np.float32) for i in idx], rng)
    return [np.clip(np.rint(y), 0, 255).astype(frames[0].dtype) for y in ys]
