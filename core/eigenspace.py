"""Eigenspace projection and distances (thesis 3.2.3.3 eq 3-13..3-16, 3.4 eq 3-32..3-35).

An eigenspace is a mean image Psi (flattened, D values) and M' orthonormal eigenfaces
(rows of ``basis``, shape (M', D)); it is fitted in ``training/eigen_fit.py`` with the
A^T A trick (eq 3-7..3-12). Distances are divided by sqrt(D) (a root-mean-square per
pixel) so that thresholds do not depend on the crop size.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Eigenspace:
    """Mean image ``mean`` (D,) and orthonormal eigenfaces ``basis`` (M', D), float32."""

    mean: np.ndarray
    basis: np.ndarray

    def __post_init__(self) -> None:
        if self.mean.ndim != 1 or self.basis.ndim != 2 or self.basis.shape[1] != self.mean.shape[0]:
            raise ValueError(
                f"eigenspace: mean {self.mean.shape} and basis {self.basis.shape} do not match"
            )

    @property
    def dim(self) -> int:
        return int(self.mean.shape[0])

    @property
    def n_components(self) -> int:
        return int(self.basis.shape[0])


def project(x: np.ndarray, space: Eigenspace) -> np.ndarray:
    """Eigenface weights Omega = V^T (Gamma - Psi) of a flattened image (eq 3-13..3-15)."""
    return space.basis @ (x.reshape(-1).astype(np.float32) - space.mean)


def reconstruction_distance(x: np.ndarray, space: Eigenspace) -> float:
    """RMS distance between Phi = Gamma - Psi and its projection Phi^ on the space (eq 3-16)."""
    phi = x.reshape(-1).astype(np.float32) - space.mean
    w = space.basis @ phi
    # ||phi - V w||^2 = ||phi||^2 - ||w||^2 for orthonormal rows of V
    r2 = float(phi @ phi) - float(w @ w)
    return float(np.sqrt(max(r2, 0.0) / space.dim))


def class_distance(x: np.ndarray, space: Eigenspace) -> float:
    """Eq 3-35: ||Omega^m - Omega_m||, the new face and the class mean projected on the class space.

    With Omega^m = V_m^T Gamma and Omega_m = V_m^T Psi_m (eq 3-32..3-34) this is
    ||V_m^T (Gamma - Psi_m)||, divided by sqrt(D) like every distance here.
    """
    w = project(x, space)
    return float(np.sqrt(float(w @ w) / space.dim))
