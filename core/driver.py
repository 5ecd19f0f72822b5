"""Cheap face tracking that keeps to one person: the driver (beyond the thesis; docs/FACE_DETECTOR.md).

:class:`DriverTracker` turns a full detector (``detect(frame) -> [Face]``, MTCNN's pyramid) and a
cheap refiner (``refine(frame, boxes) -> [Face | None]``, O-Net on the last box) into one face
per frame, the driver's, or a reason why not:

- Acquisition (the full pyramid) runs only when there is no track, on loss, and every
  ``redetect_every`` tracked frames (to re-anchor the box and to see who else is in view).
  Every other frame is a tracked frame: O-Net alone on the square around the last box.
- The driver is the face that was calibrated: the first ``calib_frames`` consecutive frames
  of one tracked face fix its reference position and size (median centre and size). Until
  then a loss starts over. At the first acquisition with several faces in view, one is taken
  only if it is clearly the largest (``dominance`` x the next); otherwise ``"several_faces"``.
- Identity is continuity: a tracked box moves on only to the O-Net box around it, and a
  jump in size or position within one frame (more than ``max_step_ratio`` /
  ``max_step_shift`` face sizes) counts as a loss, not as the same face.
- After the reference is fixed, every face reported must be consistent with it: centre
  within ``max_shift`` reference face sizes of the reference centre and size within a factor
  ``max_size_ratio``. A lost driver is re-acquired only from a face that is; when faces are in
  view but none is, the result is ``"driver_lost"``: the tracker never adopts another face
  silently, however long the driver is away. Only :meth:`forget_driver` (a recentre, which
  also re-learns the neutral pose) lets a new face become the driver.
- A face whose features (eyes, nose, mouth and a small margin, :func:`face_extent`) touch the
  frame border (``edge_margin``) is tracked but reported ``"at_edge"``: its landmarks are a guess.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass

import numpy as np

from wheelintent.core.face_detect import Face

DetectFn = Callable[[np.ndarray], "list[Face]"]
RefineFn = Callable[[np.ndarray, Sequence[Sequence[float]]], "list[Face | None]"]

#: what :meth:`DriverTracker.step` reports; only "ok" carries a usable face
STATUSES = ("ok", "no_face", "no_driver", "several_faces", "driver_lost", "at_edge")


@dataclass(frozen=True)
class DriverParams:
    """Tracking and driver-selection settings (JSON-able via ``to_dict``)."""

    redetect_every: int = 25
    calib_frames: int = 10
    max_shift: float = 1.0
    max_size_ratio: float = 1.5
    max_step_ratio: float = 1.35
    max_step_shift: float = 0.5
    dominance: float = 1.5
    edge_margin: float = 0.005
    reanchor_iou: float = 0.5
    #: a face smaller than this fraction of the frame's shorter side never becomes the driver (a person
    #: walking by behind, when the user's own face is cut by the border and not found)
    min_driver_frac: float = 0.15

    def __post_init__(self) -> None:
        if self.redetect_every < 0 or self.calib_frames < 1:
            raise ValueError("DriverParams: redetect_every must be >= 0 and calib_frames >= 1")
        for name in ("max_size_ratio", "max_step_ratio", "dominance"):
            if getattr(self, name) < 1.0:
                raise ValueError(f"DriverParams.{name} = {getattr(self, name)}: must be >= 1")
        if self.max_shift <= 0 or self.max_step_shift <= 0:
            raise ValueError("DriverParams: max_shift and max_step_shift must be positive")

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> DriverParams:
        unknown = sorted(set(d) - set(cls.__dataclass_fields__))
        if unknown:
            raise ValueError(f"DriverParams: unknown parameter(s) {', '.join(unknown)}")
        return cls(**d)


@dataclass(frozen=True)
class DriverRef:
    """The calibrated driver: centre (x, y) and face size, pixels."""

    cx: float
    cy: float
    size: float


@dataclass(frozen=True)
class TrackOutcome:
    """One frame: the driver's face if ``status == "ok"`` (else the face seen, if any, for display)."""

    status: str
    face: Face | None
    acquired: bool
    others: int = 0

    @property
    def ok(self) -> bool:
        return self.status == "ok"


def iou(a: Sequence[float], b: Sequence[float]) -> float:
    """Intersection over union of two (x1, y1, x2, y2) boxes."""
    w = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    h = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = w * h
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


def consistent(face: Face, ref: DriverRef, params: DriverParams) -> bool:
    """Whether a face sits where the calibrated driver sat: centre within max_shift sizes, size within the ratio."""
    cx, cy = face.centre
    r = face.size / ref.size
    shift = float(np.hypot(cx - ref.cx, cy - ref.cy)) / ref.size
    return shift <= params.max_shift and 1.0 / params.max_size_ratio <= r <= params.max_size_ratio


def step_plausible(last: Face, new: Face, params: DriverParams) -> bool:
    """Whether new can be the same face as last one frame later (size and centre did not jump)."""
    r = new.size / max(last.size, 1e-6)
    (lx, ly), (nx, ny) = last.centre, new.centre
    shift = float(np.hypot(nx - lx, ny - ly)) / max(last.size, 1e-6)
    return (
        1.0 / params.max_step_ratio <= r <= params.max_step_ratio and shift <= params.max_step_shift
    )


#: the part of the face the pose reads, around its landmarks: above the eyes and below the mouth in
#: eye-mouth distances, beyond the outer landmarks in eye distances (a little more than the eyes, the
#: nose and the mouth corners themselves; the face reaches about 0.6 / 0.9 / 0.55 beyond them). A face
#: is cut when this part reaches the border: a chin or a forehead cut by the border moves no landmark,
#: O-Net sees its crop padded as in training, and the pose holds. The earlier rule (the whole face
#: from its 5th-percentile extents) reported ``at_edge`` on 182 of 1035 fully-in-view frames of the
#: hard selfie scenes (docs/FACE_DETECTOR.md).
FACE_ABOVE_EYES = 0.25
FACE_BELOW_MOUTH = 0.3
FACE_BESIDE = 0.2


def face_extent(face: Face) -> tuple[float, float, float, float]:
    """(x1, y1, x2, y2) of the part of the face the pose reads, from its 5 landmarks (else the box)."""
    lm = np.asarray(face.landmarks, np.float64).reshape(5, 2)
    eyes, mouth = 0.5 * (lm[0] + lm[1]), 0.5 * (lm[3] + lm[4])
    h = float(np.hypot(*(mouth - eyes)))
    d = float(np.hypot(*(lm[1] - lm[0])))
    if not (np.all(np.isfinite(lm)) and h > 1e-6 and d > 1e-6):
        return face.box
    return (
        float(lm[:, 0].min()) - FACE_BESIDE * d,
        float(eyes[1]) - FACE_ABOVE_EYES * h,
        float(lm[:, 0].max()) + FACE_BESIDE * d,
        float(mouth[1]) + FACE_BELOW_MOUTH * h,
    )


def at_edge(face: Face, shape: tuple[int, ...], margin: float) -> bool:
    """Whether the face's features (:func:`face_extent`, not MTCNN's box) reach the frame's border."""
    H, W = shape[:2]
    x1, y1, x2, y2 = face_extent(face)
    return x1 <= margin * W or y1 <= margin * H or x2 >= W * (1 - margin) or y2 >= H * (1 - margin)


class DriverTracker:
    """Per-frame driver face from a detector and an O-Net refiner (module docstring)."""

    def __init__(
        self, detect: DetectFn, refine: RefineFn, params: DriverParams | None = None
    ) -> None:
        self.detect = detect
        self.refine = refine
        self.params = params or DriverParams()
        self.reference: DriverRef | None = None
        self._last: Face | None = None
        self._since_detect = 0
        self._calib: list[tuple[float, float, float]] = []
        self._short_side = 0.0

    def reset(self) -> None:
        """Forget the track (after a stall or an unreadable frame); the calibrated driver is kept."""
        self._last = None
        self._since_detect = 0
        if self.reference is None:
            self._calib.clear()

    def forget_driver(self) -> None:
        """Forget the driver too (a recentre): the next steady face becomes the driver."""
        self.reset()
        self.reference = None
        self._calib.clear()

    def _pick_new(self, faces: list[Face]) -> tuple[str, Face | None]:
        """A face to start tracking from an acquisition without a track."""
        if not faces:
            return "no_face", None
        if self.reference is not None:
            ok = [f for f in faces if consistent(f, self.reference, self.params)]
            if not ok:
                return "driver_lost", None
            ref = self.reference
            return "ok", min(ok, key=lambda f: np.hypot(f.centre[0] - ref.cx, f.centre[1] - ref.cy))
        by_size = sorted(faces, key=lambda f: -f.size)
        if by_size[0].size < self.params.min_driver_frac * self._short_side:
            return "no_driver", None
        if len(by_size) > 1 and by_size[0].size < self.params.dominance * by_size[1].size:
            return "several_faces", None
        return "ok", by_size[0]

    def _lose(self) -> None:
        self._last = None
        if self.reference is None:
            self._calib.clear()

    def step(self, frame: np.ndarray) -> TrackOutcome:
        """Track (or find) the driver in one frame."""
        p = self.params
        self._short_side = float(min(frame.shape[:2]))
        tracked: Face | None = None
        if self._last is not None:
            (tracked,) = self.refine(frame, [self._last.box])
            if tracked is not None and not step_plausible(self._last, tracked, p):
                tracked = None
        acquire = tracked is None or (
            p.redetect_every > 0 and self._since_detect + 1 >= p.redetect_every
        )
        others = 0
        face: Face | None
        if acquire:
            faces = self.detect(frame)
            self._since_detect = 0
            if tracked is not None:
                # periodic check: the tracked face stays the driver (its landmarks stay O-Net's on the
                # tracked box, so they do not jump); the detector counts who else is in view
                others = sum(1 for f in faces if iou(f.box, tracked.box) < p.reanchor_iou)
                face, status = tracked, "ok"
            else:
                status, face = self._pick_new(faces)
                others = len(faces) - (face is not None)
                if face is not None:
                    # one O-Net pass on the detected box: acquisition and tracked frames then measure
                    # the landmarks the same way (O-Net on the last regressed box)
                    (again,) = self.refine(frame, [face.box])
                    face = again if again is not None and step_plausible(face, again, p) else face
        else:
            self._since_detect += 1
            face, status = tracked, "ok"
        if face is None:
            self._lose()
            return TrackOutcome(status, None, acquire, others)
        if self.reference is not None and not consistent(face, self.reference, p):
            self._lose()
            return TrackOutcome("driver_lost", face, acquire, others)
        self._last = face
        if self.reference is None:
            self._calib.append((face.centre[0], face.centre[1], face.size))
            if len(self._calib) >= p.calib_frames:
                cx, cy, s = np.median(np.asarray(self._calib), axis=0)
                self.reference = DriverRef(float(cx), float(cy), float(s))
        if p.edge_margin >= 0 and at_edge(face, frame.shape, p.edge_margin):
            return TrackOutcome("at_edge", face, acquire, others)
        return TrackOutcome("ok", face, acquire, others)
