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
from wheelintent.export.selftest import selftest_block


def _space(rng: np.random.Generator, dim: int, n: int, mean: np.ndarray) -> Eigenspace:
    q, _ = np.linalg.qr(rng.normal(size=(dim, n)))
    return Eigenspace(mean.astype(np.float32), q.T.astype(np.float32))


def handmade_head_state(
    crop_size: int = 32,
    seed: int = 0,
    *,
    face_threshold: float | None = 10.0,
    vertical: bool = True,
    n_face: int = 8,
    n_vertical: int = 6,
) -> HeadState:
    """A complete, deterministic HeadState with random eigenspaces (see module docstring)."""
    rng = np.random.default_rng(seed)
    s = crop_size
    d = s * s
    yy, xx = np.mgrid[0:s, 0:s] / (s - 1)
    base = np.exp(-((xx - 0.5) ** 2 + (yy - 0.5) ** 2) / 0.08).reshape(-1)
    base = (base - base.mean()) / base.std()
    k = scaled_k(s)
    face = _space(rng, d, n_face, base)
    spaces = (
        tuple(_space(rng, d, n_vertical, base + 0.1 * rng.normal(size=d)) for _ in range(3))
        if vertical
        else ()
    )
    u = curve_positions(s, k)
    rules = {
        "rotation": {
            "feature": "cog",
            "kind": "deadband",
            "tendency": "robust",
            "deadband": 0.02,
            "right_sign": 1.0,
            "centre_level": float(u.mean()),
            "n_end": 3,
        },
    }
    if vertical:
        rules["vertical"] = {"kind": "towards", "tendency": "robust", "lambda": 0.05}
    params = HeadParams(crop_size=s, face_threshold=face_threshold)
    features = HeadFeatureModel(s, k, face, spaces)
    return HeadState(
        params=params,
        skin=None,
        features=features,
        rules=rules,
        frame_size=(
            (96, 128),
            (1152, 1536),
        ),  # tests draw small frames; the benchmark renders 576x768
        selftest=handmade_selftest(features, base.reshape(s, s), rng),
    )


def _norm(x: np.ndarray) -> np.ndarray:
    return ((x - x.mean()) / x.std()).astype(np.float32)


def handmade_selftest(
    features: HeadFeatureModel, base: np.ndarray, rng: np.random.Generator
) -> dict:
    """Self-test crops that this state's rules read as still, a turn each way and (with vertical spaces) a nod each way.

    Still: the mean face with a little noise. A turn: the mean face shifted 2 px (to the image's
    left is the subject's right: the COG falls). A nod towards pose m: from the centre space's
    mean pushed along pose m's first axis to pose m's mean pushed along the centre space's
    first axis (d_m falls while d_centre rises).
    """
    s = features.crop_size
    crops = [_norm(base + 0.01 * rng.normal(size=base.shape)) for _ in range(4)]
    crops += [_norm(np.roll(base, -2, axis=1)), _norm(np.roll(base, 2, axis=1))]
    windows = {
        "still": ([0, 1, 2, 3, 0, 1, 2, 3, 0, 1], {"direction": "straight", "speed": "keep"}),
        "turn_right": ([0, 1, 2, 3, 0, 4, 4, 4, 4, 4], {"direction": "right", "speed": "keep"}),
        "turn_left": ([0, 1, 2, 3, 0, 5, 5, 5, 5, 5], {"direction": "left", "speed": "keep"}),
    }
    if features.vertical:
        centre, up, down = features.vertical
        push = 8.0
        for name, space, speed in (("nod_down", down, "faster"), ("nod_up", up, "slower")):
            i = len(crops)
            crops += [
                _norm((centre.mean + push * space.basis[0]).reshape(s, s)),
                _norm((space.mean + push * centre.basis[0]).reshape(s, s)),
            ]
            windows[name] = ([i] * 5 + [i + 1] * 5, {"direction": "straight", "speed": speed})
    return selftest_block(
        np.stack(crops),
        windows,
        "export/handmade.py: drawn crops (no real face)",
        vertical=bool(features.vertical),
    )
