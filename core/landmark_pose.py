"""Head yaw, pitch and roll in degrees from MTCNN's 5 landmarks (beyond the thesis; docs/FACE_DETECTOR.md).

Landmarks are (5, 2) image points in ``core.face_detect.LANDMARKS`` order: the eye on the
image's left, the eye on its right, the nose tip, the mouth corners left and right. Angles
follow the dataset convention (docs/DATASET.md): yaw > 0 = turned to the subject's own
right (the nose moves to the image's left), pitch > 0 = facing up; roll > 0 = the eye line
turns clockwise in the image.

Two estimators; both are judged relative to the user's neutral pose (the runtime subtracts
the neutral vector), so a person's own proportions cancel to first order:

- ``"ratio"`` (the default): a geometric model. The points are de-rolled about the eyes'
  midpoint E; with d the inter-ocular distance and h the eye-line-to-mouth-line distance,
  the nose's sideways offset from the eye-mouth midline is u = dx / d and its height
  along the face is v = dy / h. A generic head whose nose tip stands ``nose_depth`` x d in
  front of the eye-mouth plane gives u = nose_depth tan(yaw) (the eyes foreshorten by
  cos(yaw) as the nose moves by sin(yaw)), so yaw = -atan(u / nose_depth); likewise
  v = v0 - (nose_height) tan(pitch), pitch = atan((v0 - v) / nose_height). The two
  constants were fitted on rendered heads of subjects and seeds used for nothing else
  (docs/FACE_DETECTOR.md); v0 is the generic frontal value (the neutral removes the
  person's own).
- ``"eyes"``: yaw as ``"ratio"``; pitch from the nose's height below the eye line over the
  eye distance (corrected for the eyes' cos(yaw) foreshortening), so the mouth corners, which
  move when the user talks, do not move the pitch (training/landmark_recogniser.py chooses
  between the two on the training subjects' still and nod windows).
- ``"pnp"``: ``cv2.solvePnP`` (EPnP, then Levenberg-Marquardt) of the 5 points against a
  generic 3-D 5-point face, focal length = the image's longer side, principal point at the
  centre; the head's forward axis gives yaw and pitch.

Nods pivot about the neck, behind and below the eyes, so the eye line rises as the face tips up
and sinks as it tips down, by about half an eye distance for 20 degrees; the 5 landmarks on
O-Net's 48-pixel crop measure the pitch itself coarsely (about half the true change for the eyes
model). :func:`lifted_pitch` adds that rise to a window's pitch curve, with a gain the trainer
learns (``training/landmark_recogniser.py``, docs/FACE_DETECTOR.md). A turn pivots about the
neck too, so the eyes travel sideways with it; :func:`turn_travels` refuses a yaw change whose
eyes did not travel (a hand over the face moves the nose and mouth landmarks, not the eyes).

Every function is pure; a degenerate set of points (coincident eyes, mouth above the eyes,
non-finite values) gives NaN angles, which the window marks undecidable (hold).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from wheelintent.core.decision import angle_change

METHODS = ("ratio", "eyes", "pnp")
#: ratio model: nose-tip depth in front of the eye-mouth plane / inter-ocular distance
NOSE_DEPTH = 0.55
#: ratio model: d(v) / d(tan pitch), the nose's height change per unit tan(pitch), in eye-mouth distances
NOSE_HEIGHT = 0.31
#: ratio model: the nose tip's generic height between the eye line (0) and the mouth line (1)
V0 = 0.54
#: eyes model: d(nose height below the eye line / eye distance) / d(tan pitch)
EYES_NOSE_HEIGHT = 0.55
#: eyes model: the nose tip's generic height below the eye line, in eye distances
EYES_W0 = 0.62
#: generic 3-D face for "pnp" (mm; x to the image's right, y up, z towards the camera)
FACE_3D = np.array(
    [
        [-32.0, 35.0, -30.0],
        [32.0, 35.0, -30.0],
        [0.0, 0.0, 0.0],
        [-25.0, -30.0, -28.0],
        [25.0, -30.0, -28.0],
    ]
)
_NAN3 = (math.nan, math.nan, math.nan)


def face_frame(landmarks: np.ndarray) -> tuple[float, float, float, float, float] | None:
    """De-rolled landmark geometry: (u, v, roll_deg, eye distance d, eye-mouth distance h), None if degenerate.

    u is the nose's sideways offset from the eye-mouth midline over d (> 0 = to the image's
    right); v is the nose's height below the eye line over h (0 = eye line, 1 = mouth line).
    """
    p = np.asarray(landmarks, np.float64).reshape(5, 2)
    if not np.all(np.isfinite(p)):
        return None
    el, er = p[0], p[1]
    e = 0.5 * (el + er)
    v = er - el
    d = float(np.hypot(v[0], v[1]))
    if d < 1e-6:
        return None
    roll = math.atan2(v[1], v[0])
    c, s = math.cos(-roll), math.sin(-roll)
    q = (p - e) @ np.array([[c, s], [-s, c]])  # rotate by -roll: the eye line becomes horizontal
    mouth = 0.5 * (q[3] + q[4])
    h = float(mouth[1])
    if h <= 1e-6:  # the mouth must lie below the eyes
        return None
    nose = q[2]
    t = nose[1] / h
    mid_x = t * mouth[0]  # the eye-mouth midline at the nose's height
    return float((nose[0] - mid_x) / d), float(t), math.degrees(roll), d, h


def ratio_pose(
    landmarks: np.ndarray,
    nose_depth: float = NOSE_DEPTH,
    nose_height: float = NOSE_HEIGHT,
    v0: float = V0,
) -> tuple[float, float, float]:
    """(yaw, pitch, roll) degrees of the geometric ratio model (module docstring); NaN if degenerate."""
    g = face_frame(landmarks)
    if g is None:
        return _NAN3
    u, v, roll, _, _ = g
    yaw = -math.degrees(math.atan(u / nose_depth))
    pitch = math.degrees(math.atan((v0 - v) / nose_height))
    return yaw, pitch, roll


def eyes_pose(
    landmarks: np.ndarray,
    nose_depth: float = NOSE_DEPTH,
    nose_height: float = EYES_NOSE_HEIGHT,
    w0: float = EYES_W0,
) -> tuple[float, float, float]:
    """(yaw, pitch, roll) degrees, pitch from the nose vs the eyes only (the mouth, which moves when talking, unused).

    Yaw as in :func:`ratio_pose`. Pitch: w = the nose's height below the eye line over the eye
    distance, the eye distance first undone for its cos(yaw) foreshortening; w = w0 - nose_height
    tan(pitch) for a generic head, so pitch = atan((w0 - w) / nose_height). NaN if degenerate.
    """
    g = face_frame(landmarks)
    if g is None:
        return _NAN3
    u, v, roll, d, h = g
    yaw = -math.degrees(math.atan(u / nose_depth))
    w = v * h * math.cos(math.radians(yaw)) / d
    pitch = math.degrees(math.atan((w0 - w) / nose_height))
    return yaw, pitch, roll


def pnp_pose(landmarks: np.ndarray, image_shape: tuple[int, ...]) -> tuple[float, float, float]:
    """(yaw, pitch, roll) degrees from solvePnP against FACE_3D; NaN if the solver fails."""
    p = np.asarray(landmarks, np.float64).reshape(5, 1, 2)
    if not np.all(np.isfinite(p)) or face_frame(landmarks) is None:
        return _NAN3
    H, W = image_shape[:2]
    f = float(max(H, W))
    K = np.array([[f, 0.0, W / 2.0], [0.0, f, H / 2.0], [0.0, 0.0, 1.0]])
    obj = (FACE_3D * np.array([1.0, -1.0, -1.0])).reshape(
        5, 1, 3
    )  # camera axes: x right, y down, z away
    ok, rv, tv = cv2.solvePnP(obj, p, K, None, flags=cv2.SOLVEPNP_EPNP)
    if not ok:
        return _NAN3
    ok, rv, tv = cv2.solvePnP(
        obj, p, K, None, rv, tv, useExtrinsicGuess=True, flags=cv2.SOLVEPNP_ITERATIVE
    )
    if not ok or float(tv[2, 0]) <= 0:
        return _NAN3
    R, _ = cv2.Rodrigues(rv)
    fwd = R @ np.array([0.0, 0.0, -1.0])  # the face's outward normal in camera axes
    right = R @ np.array([1.0, 0.0, 0.0])
    yaw = -math.degrees(math.atan2(fwd[0], -fwd[2]))
    pitch = math.degrees(math.atan2(-fwd[1], -fwd[2]))
    roll = math.degrees(math.atan2(right[1], right[0]))
    return yaw, pitch, roll


def eye_line(landmarks: np.ndarray) -> tuple[float, float, float]:
    """(x, y of the eyes' midpoint, inter-ocular distance) of 5 landmarks, pixels (NaN if not finite)."""
    p = np.asarray(landmarks, np.float64).reshape(5, 2)
    if not np.all(np.isfinite(p[:2])):
        return math.nan, math.nan, math.nan
    m = 0.5 * (p[0] + p[1])
    return float(m[0]), float(m[1]), float(np.hypot(*(p[1] - p[0])))


def eye_travel(eye_pos: np.ndarray, eye_d: np.ndarray) -> np.ndarray:
    """How far the eye line moved from its window mean towards smaller image coordinates (up, or to the image's
    left), in eye distances read as radians, as degrees (module docstring); NaN if it cannot be measured."""
    q, d = np.asarray(eye_pos, np.float64), np.asarray(eye_d, np.float64)
    if q.shape != d.shape:
        raise ValueError(
            f"eye_travel: eye positions {q.shape} and eye distances {d.shape} must match"
        )
    if (
        not (np.all(np.isfinite(q)) and np.all(np.isfinite(d)))
        or q.size == 0
        or float(np.median(d)) <= 0
    ):
        return np.full(q.shape, math.nan)
    return np.degrees(-(q - q.mean()) / float(np.median(d)))


def travel_ratio(angle: np.ndarray, eye_pos: np.ndarray, eye_d: np.ndarray) -> float:
    """How far the eyes travelled with a window's angle change, per degree of it, signed (> 0: with the motion, as
    a head pivoting about the neck carries them); NaN when the angle did not change or cannot be measured."""
    da = angle_change(np.asarray(angle, np.float64))
    ds = angle_change(eye_travel(eye_pos, eye_d))
    if not (math.isfinite(da) and math.isfinite(ds)) or abs(da) < 1e-6:
        return math.nan
    return ds * math.copysign(1.0, da) / abs(da)


def turn_travels(yaw: np.ndarray, eye_x: np.ndarray, eye_d: np.ndarray, ratio: float) -> bool:
    """Whether a window's yaw change is a head turn, not landmarks moved by something over the face: a turn
    pivots about the neck, so the eyes travel sideways with it, by at least ``ratio`` x the yaw change."""
    dy = angle_change(np.asarray(yaw, np.float64))
    ds = angle_change(eye_travel(eye_x, eye_d))
    if not (math.isfinite(dy) and math.isfinite(ds)):
        return False
    return ds * math.copysign(1.0, dy) >= ratio * abs(dy)


def nod_travels(pitch: np.ndarray, eye_y: np.ndarray, eye_d: np.ndarray, ratio: float) -> bool:
    """Whether a window's pitch change is a nod, not landmarks moved by something over the face: a nod pivots
    about the neck, so the eye line rises (sinks) with it, by at least ``ratio`` x the change of ``pitch``, the
    curve the rule decides on (:func:`lifted_pitch`: the pose's own pitch may barely move in a nod the eyes
    carry, and a pose-only ratio would then be undefined)."""
    dp = angle_change(np.asarray(pitch, np.float64))
    ds = angle_change(eye_travel(eye_y, eye_d))
    if not (math.isfinite(dp) and math.isfinite(ds)):
        return False
    return ds * math.copysign(1.0, dp) >= ratio * abs(dp)


def lifted_pitch(
    pitch: np.ndarray, eye_y: np.ndarray, eye_d: np.ndarray, gain: float
) -> np.ndarray:
    """A window's pitch curve plus ``gain`` x the eye line's rise from its window mean, in eye distances read as
    radians (module docstring); eye_y (image y, down) and eye_d in one unit. NaN where an input is."""
    p = np.asarray(pitch, np.float64)
    if gain == 0:
        return p
    y, d = np.asarray(eye_y, np.float64), np.asarray(eye_d, np.float64)
    if not y.shape == d.shape == p.shape:
        raise ValueError(
            f"lifted_pitch: pitch {p.shape}, eye_y {y.shape} and eye_d {d.shape} must match"
        )
    return p + gain * eye_travel(y, d)


def bearing_deg(landmarks: np.ndarray, image_shape: tuple[int, ...], focal_frac: float) -> float:
    """The face's horizontal bearing from the optical axis, degrees (> 0: right of the image centre), for a pinhole
    camera of focal length ``focal_frac`` x the image's longer side."""
    H, W = image_shape[:2]
    cx = float(np.mean(np.asarray(landmarks, np.float64).reshape(5, 2)[:, 0]))
    return math.degrees(math.atan((cx - W / 2) / (focal_frac * max(H, W))))


def landmark_pose(
    landmarks: np.ndarray,
    image_shape: tuple[int, ...],
    method: str = "ratio",
    focal_frac: float = 0.0,
) -> tuple[float, float, float]:
    """(yaw, pitch, roll) degrees of a face's 5 landmarks by ``method`` ("ratio", "eyes" or "pnp").

    ``focal_frac`` > 0 (the "ratio" and "eyes" models): the yaw is turned from the camera's ray to the face
    into the camera's axis by adding the face's bearing (:func:`bearing_deg`). The landmarks show the head
    relative to the ray, so a head that slides sideways without turning (leaning, leaving the view) would
    otherwise read as a turn of the bearing's change: 12 degrees for a selfie face sliding a fifth of a
    640-pixel frame. "pnp" has the camera's geometry in it already.
    """
    if method == "ratio":
        yaw, pitch, roll = ratio_pose(landmarks)
    elif method == "eyes":
        yaw, pitch, roll = eyes_pose(landmarks)
    elif method == "pnp":
        return pnp_pose(landmarks, image_shape)
    else:
        raise ValueError(f"landmark pose method {method!r} is not one of {', '.join(METHODS)}")
    if focal_frac > 0 and math.isfinite(yaw):
        yaw += bearing_deg(landmarks, image_shape, focal_frac)
    return yaw, pitch, roll
