"""Fitting eigenspaces with the A^T A trick (thesis 3.2.3.3 eq 3-7..3-12, 3.4 eq 3-32)."""

from __future__ import annotations

import numpy as np

from wheelintent.core.eigenspace import Eigenspace, reconstruction_distance


def fit_eigenspace(
    images: np.ndarray, n_components: int, max_images: int = 600, seed: int = 0
) -> Eigenspace:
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


def face_threshold(
    crops: np.ndarray,
    space: Eigenspace | None = None,
    quantile: float = 0.995,
    margin: float = 1.0,
    distances: np.ndarray | None = None,
) -> float:
    """The eigenface acceptance threshold lambda_d (3.2.3.3) learned from training faces.

    A high quantile of the faces' reconstruction distances (eq 3-16; pass the
    leave-subject-out ``distances`` of :func:`held_out_distances`, or a space to measure
    the crops in) times a margin, instead of the thesis's fixed 1.85.
    """
    if distances is None:
        if space is None:
            raise ValueError("face_threshold: give the eigenspace or the distances")
        distances = np.array([reconstruction_distance(c, space) for c in crops])
    d = np.asarray(distances, dtype=np.float64)
    if len(d) == 0:
        raise ValueError("face_threshold: no training faces")
    return float(np.quantile(d, quantile) * margin)


def held_out_distances(
    crops: np.ndarray,
    subjects: list[str],
    n_components: int,
    max_images: int = 600,
    seed: int = 0,
    max_folds: int = 8,
) -> np.ndarray:
    """Reconstruction distances (eq 3-16) of each subject's faces in an eigenspace fitted without
    them.

    In-sample distances are biased low (the eigenfaces fit the training faces); the
    threshold for new users is learned from these leave-subject-out distances. With one
    subject, the in-sample distances are returned.
    """
    x = np.asarray(crops, dtype=np.float32).reshape(len(crops), -1)
    subs = np.asarray(subjects)
    uniq = sorted(set(subjects))
    if len(uniq) < 2:
        space = fit_eigenspace(x, n_components, max_images, seed)
        return np.array([reconstruction_distance(c, space) for c in x])
    folds = [uniq[i::max_folds] for i in range(min(max_folds, len(uniq)))]
    out = []
    for held in folds:
        test = np.isin(subs, held)
        space = fit_eigenspace(x[~test], n_components, max_images, seed)
        out.extend(reconstruction_distance(c, space) for c in x[test])
    return np.array(out)
