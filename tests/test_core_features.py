"""Symmetry curve, COG, intercept and eigenspace maths (core/features.py, core/eigenspace.py)."""

from __future__ import annotations

import numpy as np
import pytest
from test_core_face import draw_head

from wheelintent.core.eigenspace import Eigenspace, class_distance, project, reconstruction_distance
from wheelintent.core.face import HeadParams, observe_head
from wheelintent.core.features import (
    FEATURE_INDEX,
    HEAD_FEATURE_NAMES,
    HeadFeatureModel,
    curve_cog,
    curve_intercept,
    curve_line,
    curve_positions,
    head_frame_features,
    scaled_k,
    symmetry_curve,
)
from wheelintent.training.eigen_fit import face_threshold, fit_eigenspace


def test_row_constant_image_is_symmetric_about_every_column() -> None:
    img = np.tile(np.random.default_rng(0).random((40, 1)).astype(np.float32), (1, 50))
    assert np.allclose(symmetry_curve(img, 4), 0.0, atol=1e-6)


def test_mirror_symmetric_image_gives_a_mirror_symmetric_curve() -> None:
    rng = np.random.default_rng(1)
    half = rng.random((30, 16)).astype(np.float32)
    img = np.concatenate([half, half[:, ::-1]], axis=1)  # 32 wide, symmetric about 15.5
    img = np.concatenate([img, img[:, -1:]], axis=1)[:, :31]  # 31 wide, symmetric about column 15
    img[:, 16:] = img[:, :15][:, ::-1]
    k = 3
    f = symmetry_curve(img, k)
    assert f[15 - k] == pytest.approx(0.0, abs=1e-6)  # the centre column
    assert np.allclose(f, f[::-1], atol=1e-6)
    assert f.max() > 0.1
    u = curve_positions(31, k)
    assert curve_cog(f, u) == pytest.approx(0.5, abs=1e-6)
    assert curve_line(f, u)[1] == pytest.approx(0.0, abs=1e-5)


def test_symmetry_curve_matches_the_formula() -> None:
    img = np.random.default_rng(2).random((8, 20)).astype(np.float32)
    k = 3
    f = symmetry_curve(img, k)
    ref = [
        sum(abs(img[r, x - w] - img[r, x + w]) for r in range(8) for w in range(1, k + 1)) / (8 * k)
        for x in range(k, 20 - k)
    ]
    assert np.allclose(f, ref, atol=1e-5)
    with pytest.raises(ValueError):
        symmetry_curve(img, 10)


def test_line_fit_is_exact_on_a_line() -> None:
    u = curve_positions(40, 4)
    b1, b2 = curve_line(2.0 + 3.0 * u, u)
    assert (b1, b2) == (pytest.approx(2.0, abs=1e-5), pytest.approx(3.0, abs=1e-5))
    assert curve_intercept(2.0 + 3.0 * u, u) == pytest.approx(2.0, abs=1e-5)
    assert scaled_k(200) == 9 and scaled_k(64) == 3


def _feats(frame: np.ndarray, model: HeadFeatureModel) -> np.ndarray:
    obs, _ = observe_head(frame, HeadParams(crop_size=model.crop_size))
    assert obs.ok
    return head_frame_features(obs.crop, model)


def test_cog_and_intercept_move_in_opposite_directions_for_a_turn() -> None:
    model = HeadFeatureModel(64, 3)
    f = {yaw: _feats(draw_head(yaw=yaw), model) for yaw in (-20, 0, 20)}
    c, i = FEATURE_INDEX["cog"], FEATURE_INDEX["intercept"]
    d_cog = f[20][c] - f[-20][c]
    d_int = f[20][i] - f[-20][i]
    assert abs(d_cog) > 0.005 and abs(d_int) > 0.005
    assert np.sign(d_cog) == -np.sign(d_int)
    # and the centre pose lies between the two turns
    assert min(f[-20][c], f[20][c]) < f[0][c] < max(f[-20][c], f[20][c])


def test_head_frame_features_shape_and_nan_without_eigenspaces() -> None:
    model = HeadFeatureModel(64, 3)
    v = _feats(draw_head(), model)
    assert v.shape == (len(HEAD_FEATURE_NAMES),)
    assert np.isfinite(v[:3]).all() and np.isnan(v[3:]).all()
    with pytest.raises(ValueError, match="crop"):
        head_frame_features(np.zeros((10, 10), np.float32), model)


def test_eigenspace_fit_project_and_distances() -> None:
    rng = np.random.default_rng(3)
    basis_true = np.linalg.qr(rng.normal(size=(100, 4)))[0].T  # 4 directions in 100-D
    x = rng.normal(size=(30, 4)) @ basis_true + 5.0
    space = fit_eigenspace(x, n_components=15)
    assert space.n_components == 4  # rank-limited
    assert np.allclose(space.basis @ space.basis.T, np.eye(4), atol=1e-4)
    assert reconstruction_distance(x[0], space) < 1e-3  # inside the span
    off = x[0] + 3.0 * np.linalg.qr(rng.normal(size=(100, 1)))[0][:, 0] * 10
    assert reconstruction_distance(off, space) > 1.0
    assert class_distance(space.mean, space) == pytest.approx(0.0, abs=1e-6)
    assert project(x[1], space).shape == (4,)
    assert face_threshold(x, space) < 0.01
    with pytest.raises(ValueError):
        fit_eigenspace(x[:1], 3)
    with pytest.raises(ValueError):
        Eigenspace(np.zeros(5, np.float32), np.zeros((2, 4), np.float32))


def test_eigenspace_a_t_a_trick_matches_direct_pca() -> None:
    rng = np.random.default_rng(4)
    x = rng.normal(size=(12, 50))
    space = fit_eigenspace(x, 3)
    c = np.cov((x - x.mean(0)).T, bias=True)
    w, v = np.linalg.eigh(c)
    top = v[:, ::-1][:, :3].T
    assert np.allclose(np.abs(np.sum(top * space.basis, axis=1)), 1.0, atol=1e-4)
