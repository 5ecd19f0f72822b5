"""Per-frame hand features (thesis 4.3, 4.4, 4.5) on the crop and points of core.hand.

- Vertical symmetry curve (eq 4-7): for each row y in [k, Y-k-1] (0-based), the mean over
  columns and w = 1..k of |I[y-w, x] - I[y+w, x]|: the head's eq 3-17 (core.features.
  symmetry_curve) on the transposed crop. I is the detected hand's binary region over the crop
  (``symmetry_image="mask"``, the default: the "detected hand" of 4.2, figures 4-1/4-2 d) or
  the grey crop (``"grey"``); on held-out synthetic subjects the mask's (mean, std) separate
  the rotation poses far better (docs/HAND_METHODS.md). k = 35 at the thesis's scale, taken as a hand
  region 200 rows high (a hand's height in a 576x768 frame of our scenes), scaled to the crop.
  Its mean and standard deviation (eq 4-8, 4-9) are the 2-D feature of the classifiers.
- Finger region (4.3.6): the fingertip side of the crop (columns from ``FINGER_FROM`` of its
  width to its right edge); templates are matched by NCC (core.ncc).
- Ellipse mask (eq 4-32, 4-33): an ellipse centred on the hand region's centroid, major axis
  the typical hand length Hp, minor axis ``minor_ratio`` Hp, turned through theta in
  [-pi/6, pi/6]; phi = the angle whose ellipse holds the most skin pixels. Angles here are
  positive when the fingertips rise in the image (y up), so phi > 0 is "up".
- HOG (4.5, eq 4-36/4-37): Canny edges of the crop convolved with a Gaussian, then 4x4-pixel
  cells; in each cell the gradient orientations of the smoothed edge image are counted,
  weighted by magnitude, into four edge-orientation bins (horizontal, vertical, diagonal 1
  rising to the right "/", diagonal 2 falling "\\") and a non-directional bin (pixels whose
  magnitude is below ``HOG_FLAT`` of the image's largest); each cell's five counts are
  normalised to sum 1 and the descriptor is their mean over cells, in percent. Neither
  OpenCV's HOGDescriptor nor scikit-image's ``hog`` computes this: both bin gradients of the
  grey image itself into 9+ orientation bins with block normalisation and have no
  non-directional component, so this is a short numpy implementation.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Collection
from dataclasses import dataclass

import cv2
import numpy as np

from wheelintent.core.features import symmetry_curve
from wheelintent.core.ncc import best_match

#: thesis k for the vertical symmetry curve and the hand height it applies to (module docstring)
K_REF = 35
K_REF_HEIGHT = 200
#: the finger region: this fraction of the crop's width from its left edge to its right edge
FINGER_FROM = 0.55
#: the ellipse search: -pi/6..pi/6 in this many steps (0.5 degree)
ELLIPSE_STEPS = 121
#: an optional coarse pass of the search (ellipse_angle's ``coarse``): every 10th grid angle (5 degrees)
ELLIPSE_COARSE = 10
HOG_CELL = 4
HOG_COMPONENTS = ("horizontal", "vertical", "diagonal1", "diagonal2", "none")
HOG_FLAT = 0.1


def scaled_hand_k(crop_height: int, k_ref: int = K_REF, ref_height: int = K_REF_HEIGHT) -> int:
    """The vertical symmetry half-width k (4.3.1, k = 35) scaled to the crop's height."""
    return max(1, int(round(k_ref * crop_height / ref_height)))


def vertical_symmetry_curve(crop: np.ndarray, k: int) -> np.ndarray:
    """Eq 4-7: mean |I(y-w, x) - I(y+w, x)| over columns x and w = 1..k, for each row y."""
    img = np.asarray(crop, dtype=np.float32)
    if img.ndim != 2:
        raise ValueError(f"vertical_symmetry_curve needs a 2-D grey crop, got shape {img.shape}")
    return symmetry_curve(np.ascontiguousarray(img.T), k)


def curve_stats(curve: np.ndarray) -> tuple[float, float]:
    """Eq 4-8, 4-9: the mean and the standard deviation of a symmetry curve."""
    c = np.asarray(curve, dtype=np.float64)
    if c.size == 0:
        raise ValueError("curve_stats: empty curve")
    return float(c.mean()), float(c.std())


def finger_region(crop: np.ndarray, start: float = FINGER_FROM) -> np.ndarray:
    """4.3.6: the fingertip side of a hand crop (the image's right), columns start*width .. width."""
    img = np.asarray(crop)
    if img.ndim != 2:
        raise ValueError(f"finger_region needs a 2-D crop, got shape {img.shape}")
    if not 0.0 <= start < 1.0:
        raise ValueError(f"finger_region: start {start} must be in [0, 1)")
    return img[:, int(round(start * img.shape[1])) :]


def ellipse_counts(
    points: np.ndarray, angles: np.ndarray, major: float = 1.0, minor: float = 0.45
) -> np.ndarray:
    """Phi(theta) of eq 4-32: skin points inside the ellipse (axes major, minor) turned by each angle.

    ``points`` (N, 2) are (x right, y down) relative to the ellipse's centre; an angle > 0
    turns the major axis so that its right end rises in the image.

    A point (x, y) is inside when (u / a)^2 + (v / b)^2 <= 1 with (u, v) the point in the turned
    ellipse's axes; for one row y that is an interval of x (a quadratic in x), so the points are
    grouped by row (the hand's pixels share few rows) and each (row, angle) count is two binary
    searches in the row's sorted x: O(rows x angles x log N) instead of O(N x angles).
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    a = np.asarray(angles, dtype=np.float64).reshape(-1)
    if major <= 0 or minor <= 0:
        raise ValueError(f"ellipse_counts: axes must be positive, got {major}, {minor}")
    if len(p) == 0:
        return np.zeros(len(a), dtype=np.int64)
    xs, ys = p[:, 0], p[:, 1]
    dy = np.diff(ys)
    if not np.all(
        (dy > 0) | ((dy == 0) & (np.diff(xs) >= 0))
    ):  # observe_hand's points come sorted by row, then x
        order = np.lexsort((xs, ys))
        xs, ys = xs[order], ys[order]
        dy = np.diff(ys)
    starts = np.concatenate(([0], np.flatnonzero(dy) + 1))
    rows, per_row = ys[starts], np.diff(np.append(starts, len(ys)))
    ia, ib = 1.0 / (major / 2) ** 2, 1.0 / (minor / 2) ** 2
    c, s = np.cos(a)[None, :], np.sin(a)[None, :]
    y_up = -rows[:, None]
    # ia u^2 + ib v^2 with u = x c + y s, v = -x s + y c:  qa x^2 + qb x + qc <= 0
    qa = ia * c * c + ib * s * s
    qb = 2.0 * c * s * (ia - ib) * y_up
    qc = (ia * s * s + ib * c * c) * y_up * y_up - 1.0
    disc = qb * qb - 4.0 * qa * qc
    root = np.sqrt(np.maximum(disc, 0.0))
    lo, hi = (-qb - root) / (2.0 * qa), (-qb + root) / (2.0 * qa)
    # one sorted key over all rows: row r's x shifted by r * span, so a search never leaves its row
    span = float(xs.max() - xs.min()) + float(np.abs(hi).max() + np.abs(lo).max()) + 1.0
    shift = np.arange(len(rows), dtype=np.float64) * span
    key = xs + np.repeat(shift, per_row)
    n = np.searchsorted(key, (hi + shift[:, None]).ravel(), "right") - np.searchsorted(
        key, (lo + shift[:, None]).ravel(), "left"
    )
    n = np.where(disc.ravel() >= 0.0, n, 0).reshape(len(rows), len(a))
    return n.sum(axis=0)


def ellipse_angle(
    points: np.ndarray,
    minor: float = 0.45,
    steps: int = ELLIPSE_STEPS,
    limit: float = math.pi / 6,
    coarse: int | None = None,
) -> float:
    """Eq 4-32: phi = argmax over theta in [-limit, limit] of Phi(theta) (ties: the mean of the best angles).

    The angles are the ``steps`` of a regular grid; the default searches all of them (eq 4-32
    exactly). With ``coarse`` (e.g. ELLIPSE_COARSE), every ``coarse``-th grid angle is tried
    first and then every grid angle within one coarse step of the best: the same answer when Phi
    has one peak, at about a third of the cost (on 150 held-out synthetic frames 149 agreed and
    one differed by 3 degrees: a second peak), for the runtime's speed budget to weigh.
    """
    angles = np.linspace(-limit, limit, steps)
    if coarse is None or coarse <= 1 or coarse >= steps:
        counts = ellipse_counts(points, angles, 1.0, minor)
        return float(angles[counts == counts.max()].mean())
    idx = np.arange(0, steps, coarse)
    c0 = ellipse_counts(points, angles[idx], 1.0, minor)
    top = idx[c0 == c0.max()]
    lo, hi = max(0, int(top.min()) - coarse), min(steps - 1, int(top.max()) + coarse)
    fine = angles[lo : hi + 1]
    counts = ellipse_counts(points, fine, 1.0, minor)
    return float(fine[counts == counts.max()].mean())


_TAN_22_5 = np.float32(math.tan(math.radians(22.5)))


@functools.lru_cache(maxsize=8)
def _hog_cell_index(ny: int, nx: int, cell: int) -> np.ndarray:
    """5 x (the index of the cell holding each pixel) over the cells' rows and columns (read-only)."""
    r = np.arange(ny * cell)[:, None] // cell
    c = np.arange(nx * cell)[None, :] // cell
    out = (5 * (r * nx + c)).astype(np.intp)
    out.setflags(write=False)
    return out


def hog_components(
    crop: np.ndarray, sigma: float = 1.0, cell: int = HOG_CELL, canny: tuple[int, int] = (50, 150)
) -> np.ndarray:
    """Eq 4-36/4-37 and 4.5: the five HOG components (percent) of a grey crop (module docstring)."""
    img = np.asarray(crop)
    if img.ndim != 2:
        raise ValueError(f"hog_components needs a 2-D grey image, got shape {img.shape}")
    if img.dtype != np.uint8:
        f = img.astype(np.float32)
        lo, hi = float(f.min()), float(f.max())
        img = (
            np.zeros(f.shape, np.uint8)
            if hi - lo < 1e-6
            else ((f - lo) * (255.0 / (hi - lo))).astype(np.uint8)
        )
    edges = cv2.Canny(img, canny[0], canny[1]).astype(np.float32) / 255.0
    smooth = cv2.GaussianBlur(edges, (0, 0), sigma)  # R = G_rect (x) I_E (eq 4-37)
    gx = cv2.Sobel(smooth, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(smooth, cv2.CV_32F, 0, 1, ksize=3)
    mag = cv2.magnitude(gx, gy)
    h, w = img.shape
    ny, nx = h // cell, w // cell
    if ny == 0 or nx == 0:
        raise ValueError(
            f"hog_components: image {img.shape} is smaller than one {cell}x{cell} cell"
        )
    peak = float(mag.max())
    # the edge orientation (perpendicular to the gradient, y up, mod 180) binned to the nearest of
    # 0 / 45 / 90 / 135 degrees is the gradient's, 90 degrees on: a gradient within 22.5 degrees of
    # the horizontal is a vertical edge, within 22.5 of the vertical a horizontal edge, otherwise
    # "/" (diagonal1) when gx and the upward gradient -gy differ in sign and "\\" when they agree
    ax, ay = np.abs(gx), np.abs(gy)
    bins = np.where(
        ay * _TAN_22_5 > ax, 0, np.where(ax * _TAN_22_5 > ay, 1, np.where((gx * gy) > 0, 2, 3))
    )
    weight = mag
    if peak > 0:
        flat = mag <= HOG_FLAT * peak
        weight = np.where(
            flat, np.float32(peak), mag
        )  # a flat pixel counts as one full-weight vote
    else:
        flat = np.ones(mag.shape, bool)
        weight = np.ones(mag.shape, np.float32)
    bins = np.where(flat, 4, bins)
    sl = (slice(0, ny * cell), slice(0, nx * cell))
    idx = _hog_cell_index(ny, nx, cell) + bins[sl]
    cells = np.bincount(idx.ravel(), weights=weight[sl].ravel(), minlength=ny * nx * 5).reshape(
        ny * nx, 5
    )
    tot = cells.sum(axis=1, keepdims=True)
    cells = cells / np.maximum(tot, 1e-12)
    return 100.0 * cells.mean(axis=0)


#: the per-frame hand feature vector, in this order (NaN where a part of the model is missing)
HAND_FEATURE_NAMES: tuple[str, ...] = (
    "sym_mean",
    "sym_std",  # 4.3.1, eq 4-8/4-9
    "phi",  # 4.4.2, eq 4-32 (radians, > 0 = fingertips up)
    "hog_h",
    "hog_v",
    "hog_d1",
    "hog_d2",
    "hog_none",  # 4.5, percent
    "mr_centre",
    "mr_right",
    "mr_left",  # 4.3.6: NCC with the rotation finger templates
    "mv_centre",
    "mv_up",
    "mv_down",  # 4.4.1: NCC with the vertical finger templates
    "arm_theta",  # eq 4-4: the skin region's inclination (radians, image y down)
    "hand_height",  # beyond the thesis: the hand's extent across its axis / Hp
)
HAND_FEATURE_INDEX = {n: i for i, n in enumerate(HAND_FEATURE_NAMES)}


@dataclass(frozen=True)
class HandFeatureModel:
    """What the per-frame hand features need: k, the ellipse's minor axis and the finger templates."""

    k: int
    minor_ratio: float = 0.45
    #: the image of the vertical symmetry curve: "mask" = the detected hand's binary region (4.2),
    #: "grey" = the grey crop
    symmetry_image: str = "mask"
    finger_from: float = FINGER_FROM
    #: the finger templates of the poses centre, right, left (4.3.6) and centre, up, down (4.4.1); () = none
    rotation_templates: tuple[np.ndarray, ...] = ()
    vertical_templates: tuple[np.ndarray, ...] = ()


def hand_height(points: np.ndarray, lo: float = 2.0, hi: float = 98.0) -> float:
    """The hand region's vertical extent in units of Hp (the 2nd to 98th percentile of its rows; beyond the thesis).

    Turning the hand about the forearm axis changes how wide its back looks from the camera.
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(p) < 2:
        return float("nan")
    a, b = np.percentile(p[:, 1], [lo, hi])
    return float(b - a)


def template_scores(finger: np.ndarray, templates: tuple[np.ndarray, ...]) -> np.ndarray:
    """Eq 3-45/3-46: the best NCC match of each template in the finger region."""
    return np.array([best_match(finger, t)[0] for t in templates], dtype=np.float64)


def hand_frame_features(
    crop: np.ndarray,
    points: np.ndarray,
    theta: float,
    model: HandFeatureModel,
    mask: np.ndarray | None = None,
    names: Collection[str] | None = None,
) -> np.ndarray:
    """The vector HAND_FEATURE_NAMES of one observed hand (crop, points, theta and mask of core.hand.observe_hand).

    ``names`` (default: all) computes only the parts of the model those features need (e.g. a
    bundle whose methods read phi and hand_height alone); the other entries stay NaN.
    """
    want = _feature_groups(names)
    out = np.full(len(HAND_FEATURE_NAMES), np.nan, dtype=np.float64)
    img = np.asarray(crop, dtype=np.float32)
    if "sym" in want:
        if model.symmetry_image == "mask":
            if mask is None:
                raise ValueError(
                    "hand_frame_features: the model's symmetry curve is on the hand mask, but no mask was given"
                )
            out[0:2] = curve_stats(vertical_symmetry_curve(np.asarray(mask, np.float32), model.k))
        elif model.symmetry_image == "grey":
            out[0:2] = curve_stats(vertical_symmetry_curve(img, model.k))
        else:
            raise ValueError(
                f"HandFeatureModel.symmetry_image = {model.symmetry_image!r}: must be 'mask' or 'grey'"
            )
    if "phi" in want:
        out[2] = ellipse_angle(points, model.minor_ratio)
    if "hog" in want:
        out[3:8] = hog_components(img)
    if "mr" in want or "mv" in want:
        finger = finger_region(img, model.finger_from)
        if "mr" in want and len(model.rotation_templates) == 3:
            out[8:11] = template_scores(finger, model.rotation_templates)
        if "mv" in want and len(model.vertical_templates) == 3:
            out[11:14] = template_scores(finger, model.vertical_templates)
    out[14] = float(theta)
    if "height" in want:
        out[15] = hand_height(points)
    return out


#: the part of the per-frame work each feature needs (hand_frame_features' ``names``)
_FEATURE_GROUP = {
    "sym_mean": "sym",
    "sym_std": "sym",
    "phi": "phi",
    "hog_h": "hog",
    "hog_v": "hog",
    "hog_d1": "hog",
    "hog_d2": "hog",
    "hog_none": "hog",
    "mr_centre": "mr",
    "mr_right": "mr",
    "mr_left": "mr",
    "mv_centre": "mv",
    "mv_up": "mv",
    "mv_down": "mv",
    "arm_theta": "theta",
    "hand_height": "height",
}


def _feature_groups(names: Collection[str] | None) -> frozenset[str]:
    if names is None:
        return frozenset(_FEATURE_GROUP.values())
    if isinstance(names, str):
        raise ValueError(
            f"hand_frame_features: names must be a collection of feature names, not the string {names!r}"
        )
    unknown = sorted(set(names) - set(_FEATURE_GROUP))
    if unknown:
        raise ValueError(
            f"hand_frame_features: unknown feature name(s) {', '.join(map(repr, unknown))}; "
            f"known: {', '.join(HAND_FEATURE_NAMES)}"
        )
    return frozenset(_FEATURE_GROUP[n] for n in names)
