"""A small hand-made head state (no training needed) for tests, benchmarks and examples.

The eigenspaces are random orthonormal bases around smooth mean images, the rules are
plain dead-band / "towards" rules with thresholds a still head stays inside. It exercises
every graph and every code path of a bundle; it is not a useful recogniser.
"""

from __future__ import annotations

import numpy as np

from wheelintent.core.eigenspace import Eigenspace
from wheelintent.core.face import HeadParams
from wheelintent.core.features import HeadFeatureModel, curve_positions, scaled_k
from wheelintent.export.bundle_writer import HeadState


def _space(rng: np.random.Generator, dim: int, n: int, mean: np.ndarray) -> Eigenspace:
    q, _ = np.linalg.qr(rng.normal(size=(dim, n)))
    return Eigenspace(mean.astype(np.float32), q.T.astype(np.float32))


def handmade_head_state(crop_size: int = 32, seed: int = 0, *, face_threshold: float | None = 10.0,
                        vertical: bool = True, n_face: int = 8, n_vertical: int = 6) -> HeadState:
    """A complete, deterministic HeadState with random eigenspaces (see module docstring)."""
    rng = np.random.default_rng(seed)
    s = crop_size
    d = s * s
    yy, xx = np.mgrid[0:s, 0:s] / (s - 1)
    base = np.exp(-((xx - 0.5) ** 2 + (yy - 0.5) ** 2) / 0.08).reshape(-1)
    base = (base - base.mean()) / base.std()
    k = scaled_k(s)
    face = _space(rng, d, n_face, base)
    spaces = tuple(_space(rng, d, n_vertical, base + 0.1 * rng.normal(size=d)) for _ in range(3)) if vertical else ()
    u = curve_positions(s, k)
    rules = {
        "rotation": {"feature": "cog", "kind": "deadband", "tendency": "robust", "deadband": 0.02,
                     "right_sign": 1.0, "centre_level": float(u.mean()), "n_end": 3},
    }
    if vertical:
        rules["vertical"] = {"kind": "towards", "tendency": "robust", "lambda": 0.05}
    params = HeadParams(crop_size=s, face_threshold=face_threshold)
    return HeadState(params=params, skin=None, features=HeadFeatureModel(s, k, face, spaces), rules=rules)
