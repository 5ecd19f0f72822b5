"""Per-frame head features on a normalised face crop (thesis 3.3.1-3.3.3 and 3.4).

Everything here is simple tensor maths (slices, abs, sums, matmuls) so that export/ can
rebuild it 1:1 as an ONNX graph. The crop is the float32 square image that
``core.face.observe_head`` cuts (zero mean, unit variance).

Conventions (documented in docs/HEAD_METHODS.md):

- Symmetry curve (eq 3-17), 0-based columns x = k .. X-k-1:
  f(x) = mean over rows r and w = 1..k of |I[r, x-w] - I[r, x+w]|
  (the thesis's sum divided by rows * k, so the scale does not depend on the crop size).
- Curve positions are normalised, u = x / (X - 1) in [0, 1], so COG (eq 3-18) and the
  intercept (eq 3-19/3-20, the least-squares line's value at u = 0, the crop's left edge)
  do not depend on the crop size.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wheelintent.core.eigenspace import Eigenspace, class_distance, reconstruction_distance
from wheelintent.core.pose import POSE_OUTPUTS, PoseNetWeights, pose_forward

#: the thesis's per-frame features (the ``frame_features`` graph of a bundle), in this order
THESIS_FEATURE_NAMES: tuple[str, ...] = (
    "cog",
    "intercept",
    "slope",
    "d_centre",
    "d_up",
    "d_down",
    "face_dist",
)
#: the learned pose estimator's per-frame angles in degrees (the ``pose_net`` graph; NaN without one)
POSE_FEATURE_NAMES: tuple[str, ...] = POSE_OUTPUTS
#: the per-frame feature vector, in this order
HEAD_FEATURE_NAMES: tuple[str, ...] = THESIS_FEATURE_NAMES + POSE_FEATURE_NAMES
FEATURE_INDEX = {n: i for i, n in enumerate(HEAD_FEATURE_NAMES)}
#: the vertical poses of the three per-pose eigenspaces (3.4), in the order of d_centre, d_up, d_down
VERTICAL_POSES: tuple[str, ...] = ("centre", "up", "down")
#: what d_centre, d_up, d_down measure (HeadFeatureModel.vertical_distance)
VERTICAL_DISTANCES = ("in_space", "residual")


def scaled_k(crop_width: int, k_ref: int = 9, ref_width: int = 200) -> int:
    """The symmetry half-width k scaled from the thesis's k = 9 on 200-pixel faces (3.3.1)."""
    return max(1, int(round(k_ref * crop_width / ref_width)))


def symmetry_curve(crop: np.ndarray, k: int) -> np.ndarray:
    """Eq 3-17: the mean absolute difference of the pixels w = 1..k either side of each column."""
    img = np.asarray(crop, dtype=np.float32)
    if img.ndim != 2:
        raise ValueError(f"symmetry_curve needs a 2-D grey crop, got shape {img.shape}")
    width = img.shape[1]
    if k < 1 or width < 2 * k + 1:
        raise ValueError(
            f"symmetry_curve: k = {k} needs a crop at least {2 * k + 1} wide, got {width}"
        )
    n = width - 2 * k
    acc = np.zeros(n, dtype=np.float32)
    for w in range(1, k + 1):
        acc += np.abs(img[:, k - w : k - w + n] - img[:, k + w : k + w + n]).sum(axis=0)
    return acc / np.float32(img.shape[0] * k)


def curve_positions(width: int, k: int) -> np.ndarray:
    """Normalised positions u = x / (X - 1) of the curve's columns x = k .. X-k-1."""
    return (np.arange(k, width - k, dtype=np.float32) / np.float32(width - 1)).astype(np.float32)


def curve_cog(curve: np.ndarray, u: np.ndarray) -> float:
    """Eq 3-18: centre of gravity sum(u f(u)) / sum(f(u)) of the symmetry curve."""
    total = float(curve.sum())
    if total <= 0.0:
        return float(u.mean())
    return float((u * curve).sum() / total)


def curve_line(curve: np.ndarray, u: np.ndarray) -> tuple[float, float]:
    """Eq 3-19/3-20: least-squares line f = b1 + b2 u of the curve; returns (intercept b1, slope b2)."""
    um = float(u.mean())
    fm = float(curve.mean())
    du = u - um
    slope = float((du * (curve - fm)).sum() / (du * du).sum())
    return fm - slope * um, slope


def curve_intercept(curve: np.ndarray, u: np.ndarray) -> float:
    """Eq 3-20: the y-intercept beta(1) of the curve's least-squares line."""
    return curve_line(curve, u)[0]


@dataclass(frozen=True)
class HeadFeatureModel:
    """What the per-frame features need: k, the face eigenspace and the three pose eigenspaces.

    ``face`` is None when no eigenface model was trained (face_dist is then NaN);
    ``vertical`` holds the eigenspaces of VERTICAL_POSES in order, or is empty (d_* are NaN).
    ``vertical_distance`` says what d_m is: ``"in_space"`` = eq 3-35 as printed,
    ||V_m^T (Gamma - Psi_m)|| (core.eigenspace.class_distance); ``"residual"`` = the
    distance from pose m's eigenspace, eq 3-16 in that space (Turk & Pentland's
    per-class distance; core.eigenspace.reconstruction_distance). The in-space distance
    measures a face's spread along the directions its own class varies most, so on
    held-out subjects it ranks the poses wrongly; the trained default is "residual"
    (docs/HEAD_METHODS.md).
    """

    crop_size: int
    k: int
    face: Eigenspace | None = None
    vertical: tuple[Eigenspace, ...] = ()
    vertical_distance: str = "in_space"
    #: the learned pose CNN (core.pose); None = yaw and pitch are NaN
    pose: PoseNetWeights | None = None

    def __post_init__(self) -> None:
        if self.vertical_distance not in VERTICAL_DISTANCES:
            raise ValueError(
                f"HeadFeatureModel.vertical_distance = {self.vertical_distance!r}: "
                f"must be one of {', '.join(VERTICAL_DISTANCES)}"
            )
        if self.pose is not None and self.pose.crop_size != self.crop_size:
            raise ValueError(
                f"HeadFeatureModel: the pose net takes {self.pose.crop_size}px crops, the model cuts {self.crop_size}px"
            )


def head_frame_features(crop: np.ndarray, model: HeadFeatureModel) -> np.ndarray:
    """The per-frame HEAD_FEATURE_NAMES of one normalised crop (eq 3-17..3-20, 3-16, 3-35; yaw/pitch: core.pose)."""
    img = np.asarray(crop, dtype=np.float32)
    if img.shape != (model.crop_size, model.crop_size):
        raise ValueError(
            f"head_frame_features: crop is {img.shape}, the model expects {model.crop_size}x{model.crop_size}"
        )
    curve = symmetry_curve(img, model.k)
    u = curve_positions(img.shape[1], model.k)
    intercept, slope = curve_line(curve, u)
    out = np.full(len(HEAD_FEATURE_NAMES), np.nan, dtype=np.float32)
    out[0] = curve_cog(curve, u)
    out[1] = intercept
    out[2] = slope
    if len(model.vertical) == len(VERTICAL_POSES):
        dist = class_distance if model.vertical_distance == "in_space" else reconstruction_distance
        for i, space in enumerate(model.vertical):
            out[3 + i] = dist(img, space)
    if model.face is not None:
        out[6] = reconstruction_distance(img, model.face)
    if model.pose is not None:
        out[len(THESIS_FEATURE_NAMES) :] = pose_forward(img, model.pose)
    return out
