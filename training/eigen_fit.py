"""Fitting eigenspaces with the A^T A trick (thesis 3.2.3.3 eq 3-7..3-12, 3.4 eq 3-32)."""

from __future__ import annotations

import numpy as np

from wheelintent.core.eigenspace import Eigenspace, reconstruction_distance


def fit_eigenspace(images: np.ndarray, n_components: int, max_images: int = 600, seed: int = 0) -> Eigenspace:
    """Eq 3-7..3-12: mean face Psi and the M' leading eigenfaces v_k = A u_k of C = A A^T.

    ``images`` is (M, D) (flattened crops) or (M, h, w). With M <= D the eigenvectors u_k
    of the small M x M matrix A^T A give the eigenfaces (the thesis's trick); more than
    ``max_images`` images are subsampled (seeded) to keep that matrix small.
    """
    x = np.asarray(images, dtype=np.float64).reshape(len(images), -1)
    m, d = x.shape
    if m < 2:
        raise ValueError(f"fit_eigenspace: needs at least 2 images, got {m}")
    if n_components < 1:
        raise ValueError(f"fit_eigenspace: n_components = {n_components} must be >= 1")
    if m > max_images or m > d:
        keep = np.random.default_rng(seed).choice(m, size=min(max_images, d), replace=False)
        x = x[np.sort(keep)]
        m = len(x)
    psi = x.mean(axis=0)  # eq 3-7
    a = (x - psi).T  # eq 3-8, A = [Phi_1 ... Phi_M], D x M
    lam, u = np.linalg.eigh(a.T @ a)  # eq 3-11: A^T A u = lambda u
    order = np.argsort(lam)[::-1]
    lam, u = lam[order], u[:, order]
    keep_n = int(min(n_components, np.sum(lam > 1e-9 * max(lam[0], 1e-30))))
    if keep_n < 1:
        raise ValueError("fit_eigenspace: the images are all identical (no variation to model)")
    v = a @ u[:, :keep_n]  # eq 3-12: v_k = A u_k
    v /= np.linalg.norm(v, axis=0, keepdims=True)
    return Eigenspace(psi.astype(np.float32), np.ascontiguousarray(v.T, dtype=np.float32))


def face_threshold(crops: np.ndarray, space: Eigenspace, quantile: float = 0.995, margin: float = 1.15) -> float:
    """The eigenface acceptance threshold lambda_d (3.2.3.3) learned from training faces.

    A high quantile of the training faces' reconstruction distances (eq 3-16) times a
    margin, instead of the thesis's fixed 1.85 (whose scale depended on its images).
    """
    d = np.array([reconstruction_distance(c, space) for c in crops])
    if len(d) == 0:
        raise ValueError("face_threshold: no training faces")
    return float(np.quantile(d, quantile) * margin)
