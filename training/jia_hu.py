"""The comparison method of Jia and Hu (thesis 3.5): Haar cascades, CamShift, nose templates.

Per frame: Viola-Jones detection with OpenCV's pretrained frontal and profile cascades
(3.5.1), CamShift tracking of the face's hue (3.5.2, table 3-5), a second layer of the
cascades inside the search window (table 3-6) and nose templates of ONE training subject
matched by normalised cross-correlation (3.5.3, eq 3-44..3-47). Per 10-frame window: the
**original** intent (the last frame's pose only, so every back motion reads as ``centre``:
the point of the comparison) and the thesis's **modified** version (score curves per window
and rule 3-38 / the rebuilt rule 3-50, :func:`score_curve_rule`). A window or frame the
method cannot decide is None, which the evaluator counts as wrong.

docs/JIA_HU.md writes out every choice (cascade files, sizes, the learned nose threshold,
the margin of a cascade, rule 3-50 as rebuilt, the ``_margin`` and ``_learned`` variants).

Held-out evaluation of every variant on the same tracking pass:
``python -m wheelintent.training.jia_hu --train TRAIN_DIR --test TEST_DIR``.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from wheelintent.core.ncc import best_match
from wheelintent.dataset import load_dataset, read_image, read_window
from wheelintent.dataset.format import LABELS
from wheelintent.training.methods import TASK_POSES, PoseSample, WindowSample
from wheelintent.training.scoring import require_held_out, score

Box = tuple[int, int, int, int]
FRONTAL_CASCADE = "haarcascade_frontalface_alt2.xml"
PROFILE_CASCADE = "haarcascade_profileface.xml"
#: the order of the rotation score curves (centre, side A, side B) and the vertical ones
ROTATION_CURVES = ("centre", "right", "left")
VERTICAL_CURVES = ("centre", "up", "down")
#: thesis's printed lambdas: 0.8 for rule 3-38, 0.35 for rule 3-50
LAMBDA_ROTATION = 0.8
LAMBDA_VERTICAL = 0.35
STATE_FORMAT = "wheelintent.jia_hu/1"

_CASCADES: dict[str, cv2.CascadeClassifier] = {}


def load_cascade(name: str) -> cv2.CascadeClassifier:
    """One of OpenCV's shipped Haar cascades by file name (cached per process)."""
    if name not in _CASCADES:
        path = cv2.data.haarcascades + name
        c = cv2.CascadeClassifier(path)
        if c.empty():
            raise FileNotFoundError(f"OpenCV Haar cascade {path!r} could not be loaded")
        _CASCADES[name] = c
    return _CASCADES[name]


@dataclass(frozen=True)
class JiaHuParams:
    """Detection and tracking parameters; sizes are fractions of the frame height."""

    work_height: int = 288
    scale_factor: float = 1.1
    min_neighbors: int = 3
    min_face_frac: float = 0.12
    max_face_frac: float = 0.9
    search_margin: float = 0.35
    track_scale: tuple[float, float] = (0.7, 1.5)  # second layer: face sizes around the tracked one
    face_size: int = 64
    nose_box: tuple[float, float, float, float] = (0.28, 0.36, 0.44, 0.42)  # x, y, w, h of face
    hue_bins: int = 32
    min_saturation: int = 40
    min_value: int = 40
    nose_quantile: float = 0.05
    second_layer: str = "table_3_6"  # or "largest_margin" (a variant, not the thesis's)
    min_face_frames: int = 8  # modified version: a window needs a face in this many frames

    def __post_init__(self) -> None:
        if self.work_height < 48:
            raise ValueError(f"JiaHuParams.work_height = {self.work_height}: must be at least 48")
        if not 1.0 < self.scale_factor < 2.0:
            raise ValueError(f"JiaHuParams.scale_factor = {self.scale_factor}: must be in (1, 2)")
        if self.second_layer not in ("table_3_6", "largest_margin"):
            raise ValueError(
                f"JiaHuParams.second_layer = {self.second_layer!r}: 'table_3_6' or 'largest_margin'"
            )
        if not 0.0 < self.min_face_frac < self.max_face_frac <= 1.0:
            raise ValueError("JiaHuParams: need 0 < min_face_frac < max_face_frac <= 1")


@dataclass(frozen=True)
class CascadeAnswer:
    """One cascade in one region: best detection (frame pixels) or None, and its margin."""

    box: Box | None
    margin: float  # neighbours of the best cluster (raw full-cascade windows); 0 if none

    @property
    def area(self) -> int:
        return 0 if self.box is None else self.box[2] * self.box[3]


@dataclass(frozen=True)
class JiaHuObservation:
    """One frame through the method: detections, table 3-6 pose, margins and nose scores."""

    ok: bool
    reason: str  # "ok", "no_face", "lost", "no_detection"
    box: Box | None = None
    frontal: CascadeAnswer | None = None
    right: CascadeAnswer | None = None  # the subject's own right (nose to the image's left)
    left: CascadeAnswer | None = None  # the subject's own left (found on the flipped image)
    rotation_pose: str | None = None
    nose_scores: np.ndarray | None = None  # (3,) centre, up, down, or None without templates
    patch: np.ndarray | None = (
        None  # the face patch (face_size^2 float32 grey) the scores come from
    )

    def margins(self) -> np.ndarray:
        """(3,) classifier margins in ROTATION_CURVES order (centre, right, left)."""
        return np.array(
            [a.margin if a is not None else 0.0 for a in (self.frontal, self.right, self.left)]
        )


def _group(rects: np.ndarray, min_neighbors: int) -> tuple[Box | None, int]:
    """Cluster raw detections as detectMultiScale does (eps 0.2); best cluster and its size."""
    if rects is None or len(rects) == 0:
        return None, 0
    raw = [tuple(int(v) for v in r) for r in rects]
    grouped, weights = cv2.groupRectangles(raw + raw, 1, 0.2)  # doubled: keeps singletons
    if len(grouped) == 0:
        return None, 0
    counts = np.asarray(weights).reshape(-1) // 2
    i = int(np.argmax(counts))
    n = int(counts[i])
    box = tuple(int(v) for v in grouped[i])
    return (box if n >= min_neighbors else None), n


def run_cascade(
    cascade: cv2.CascadeClassifier,
    grey: np.ndarray,
    params: JiaHuParams,
    min_size: int,
    max_size: int,
    flip: bool = False,
) -> CascadeAnswer:
    """Viola-Jones detection in a grey region (3.5.1); ``flip`` mirrors it first and maps boxes
    back."""
    img = cv2.flip(grey, 1) if flip else grey
    side = min(img.shape[:2])
    if side < min_size:
        return CascadeAnswer(None, 0.0)
    rects, _levels, _weights = cascade.detectMultiScale3(
        img,
        scaleFactor=params.scale_factor,
        minNeighbors=0,
        minSize=(min_size, min_size),
        maxSize=(max_size, max_size),
        outputRejectLevels=True,
    )
    box, n = _group(np.asarray(rects), params.min_neighbors)
    if box is not None and flip:
        x, y, w, h = box
        box = (img.shape[1] - x - w, y, w, h)
    return CascadeAnswer(box, float(n))


def largest_margin(frontal: CascadeAnswer, right: CascadeAnswer, left: CascadeAnswer) -> str | None:
    """Variant of table 3-6 (not the thesis's): of the cascades that fired, the largest margin
    wins."""
    fired = [
        (a.margin, k)
        for k, a in (("centre", frontal), ("right", right), ("left", left))
        if a.box is not None
    ]
    if not fired:
        return None
    fired.sort(key=lambda t: -t[0])
    if len(fired) > 1 and fired[0][0] == fired[1][0]:
        return "centre"
    return fired[0][1]


def table_3_6(frontal: CascadeAnswer, right: CascadeAnswer, left: CascadeAnswer) -> str | None:
    """Table 3-6: frontal -> centre; one profile -> that side; both -> the larger; none -> None."""
    if frontal.box is not None:
        return "centre"
    if right.box is not None and left.box is None:
        return "right"
    if left.box is not None and right.box is None:
        return "left"
    if left.box is not None and right.box is not None:
        if left.area > right.area:
            return "left"
        if left.area < right.area:
            return "right"
        return "centre"
    return None


def score_curve_rule(curves: np.ndarray, lam: float, sides: tuple[str, str]) -> tuple[str, float]:
    """Rebuilt rule 3-50 (and 3-38 on scores): the five classes from three score curves (module
    doc).

    ``curves`` is (3, N): centre, side A, side B, higher = closer to that pose. Returns the
    motion class and the evidence |e_s*|.
    """
    c = np.asarray(curves, dtype=np.float64)
    if c.ndim != 2 or c.shape[0] != 3 or c.shape[1] < 2:
        raise ValueError(f"score_curve_rule needs a (3, N>=2) array, got {c.shape}")
    if not np.all(np.isfinite(c)):
        raise ValueError("score_curve_rule: curves hold NaN or inf")
    delta = c[:, 0] - c[:, -1]  # eq 3-37 telescoped
    e = delta[0] - delta[1:]  # rise of each side's score relative to the centre's
    s = int(np.argmax(np.abs(e)))
    strength = float(abs(e[s]))
    if strength < lam:
        return "centre", strength
    side = sides[s]
    return (f"centre_to_{side}" if e[s] > 0 else f"{side}_to_centre"), strength


def _grow(box: Box, margin: float, shape: tuple[int, ...]) -> Box:
    x, y, w, h = box
    H, W = shape[:2]
    x0, y0 = max(0, int(x - margin * w)), max(0, int(y - margin * h))
    x1, y1 = min(W, int(np.ceil(x + w + margin * w))), min(H, int(np.ceil(y + h + margin * h)))
    return x0, y0, x1 - x0, y1 - y0


def face_patch(grey: np.ndarray, box: Box, size: int) -> np.ndarray | None:
    """The face box cut from a grey image, clipped, area-resized to size x size float32."""
    x, y, w, h = box
    H, W = grey.shape[:2]
    x0, y0, x1, y1 = max(0, x), max(0, y), min(W, x + w), min(H, y + h)
    if x1 - x0 < 4 or y1 - y0 < 4:
        return None
    return cv2.resize(grey[y0:y1, x0:x1], (size, size), interpolation=cv2.INTER_AREA).astype(
        np.float32
    )


def nose_region(face: np.ndarray, nose_box: tuple[float, float, float, float]) -> np.ndarray:
    """The nose template's region of a face patch (fractions x, y, w, h of the patch)."""
    s = face.shape[0]
    x, y, w, h = (int(round(v * s)) for v in nose_box)
    return face[y : y + h, x : x + w]


def nose_scores(face: np.ndarray, templates: Sequence[np.ndarray]) -> np.ndarray | None:
    """Eq 3-46: the best NCC of each nose template over the face patch (None on a flat patch)."""
    if float(face.std()) < 1e-3:
        return None
    return np.array([best_match(face, t)[0] for t in templates], dtype=np.float64)


class JiaHuTracker:
    """Frame-by-frame state of the method: the CamShift window and the face's hue histogram."""

    def __init__(
        self,
        params: JiaHuParams,
        templates: Sequence[np.ndarray] | None = None,
        cascades: tuple[object, object] | None = None,
    ) -> None:
        self.params = params
        self.templates = list(templates) if templates is not None else None
        front, prof = (
            cascades
            if cascades is not None
            else (load_cascade(FRONTAL_CASCADE), load_cascade(PROFILE_CASCADE))
        )
        self._frontal = front
        self._profile = prof
        self.reset()

    def reset(self) -> None:
        """Forget the track (the next frame is searched whole)."""
        self._hist: np.ndarray | None = None
        self._window: Box | None = None  # CamShift window, work pixels
        self._face_wh: tuple[int, int] | None = None  # last detected face size, work pixels

    def _detect(
        self, grey: np.ndarray, region: Box, face_side: int | None = None
    ) -> tuple[CascadeAnswer, CascadeAnswer, CascadeAnswer]:
        """The three cascades in a region; ``face_side`` (tracking) limits the sizes around it."""
        p = self.params
        x, y, w, h = region
        sub = grey[y : y + h, x : x + w]
        lo = max(20, int(round(p.min_face_frac * grey.shape[0])))
        hi = max(lo + 1, int(round(p.max_face_frac * grey.shape[0])))
        if face_side is not None:
            lo = max(lo, int(round(p.track_scale[0] * face_side)))
            hi = max(lo + 1, min(hi, int(round(p.track_scale[1] * face_side))))
        out = []
        for casc, flip in ((self._frontal, False), (self._profile, False), (self._profile, True)):
            a = run_cascade(casc, sub, p, lo, hi, flip=flip)
            if a.box is not None:
                a = CascadeAnswer((a.box[0] + x, a.box[1] + y, a.box[2], a.box[3]), a.margin)
            out.append(a)
        return out[0], out[1], out[2]

    def _start_track(self, hsv: np.ndarray, box: Box) -> None:
        p = self.params
        x, y, w, h = box
        roi = hsv[y : y + h, x : x + w]
        mask = cv2.inRange(roi, (0, p.min_saturation, p.min_value), (180, 255, 255))
        hist = cv2.calcHist([roi], [0], mask, [p.hue_bins], [0, 180])
        cv2.normalize(hist, hist, 0, 255, cv2.NORM_MINMAX)
        self._hist = hist
        self._window = box
        self._face_wh = (w, h)

    def step(self, frame_bgr: np.ndarray) -> JiaHuObservation:
        """Process the next frame of a sequence (thesis tables 3-5 and 3-6)."""
        if frame_bgr is None or frame_bgr.size == 0:
            raise ValueError("JiaHuTracker.step: empty frame")
        if frame_bgr.dtype != np.uint8:
            raise ValueError(f"JiaHuTracker.step: frame must be uint8, got {frame_bgr.dtype}")
        p = self.params
        H, W = frame_bgr.shape[:2]
        f = p.work_height / H
        small = cv2.resize(
            frame_bgr, (max(1, int(round(W * f))), p.work_height), interpolation=cv2.INTER_AREA
        )
        colour = small.ndim == 3 and small.shape[2] == 3
        grey = cv2.cvtColor(small, cv2.COLOR_BGR2GRAY) if colour else small.reshape(small.shape[:2])
        hsv = cv2.cvtColor(small, cv2.COLOR_BGR2HSV) if colour else None
        reason = "ok"
        if self._window is not None and hsv is not None and self._hist is not None:
            back = cv2.calcBackProject([hsv], [0], self._hist, [0, 180], 1)
            crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 10, 1)
            _rot, win = cv2.CamShift(back, self._window, crit)
            win = tuple(int(v) for v in win)
            if win[2] < 4 or win[3] < 4:
                self.reset()
                reason = "lost"
            else:
                self._window = win
        elif self._window is not None and hsv is None:
            pass  # grey frames: no hue to track, the last box is the search window
        if self._window is None:
            fr, ri, le = self._detect(grey, (0, 0, grey.shape[1], grey.shape[0]))
        else:
            side = max(self._face_wh) if self._face_wh is not None else None
            fr, ri, le = self._detect(grey, _grow(self._window, p.search_margin, grey.shape), side)
        pose = (table_3_6 if p.second_layer == "table_3_6" else largest_margin)(fr, ri, le)
        face: Box | None = None
        for a in (fr, ri, le):
            if a.box is not None and (face is None or (a is fr)):
                face = a.box
                if a is fr:
                    break
        if face is not None:
            if self._window is None and hsv is not None:
                self._start_track(hsv, face)
            elif self._window is None:
                self._window, self._face_wh = face, (face[2], face[3])
            else:
                self._face_wh = (face[2], face[3])
        elif self._window is not None and self._face_wh is not None:
            cx = self._window[0] + self._window[2] / 2.0
            cy = self._window[1] + self._window[3] / 2.0
            w, h = self._face_wh
            face = (int(round(cx - w / 2)), int(round(cy - h / 2)), w, h)
        if face is None:
            return JiaHuObservation(
                False, "lost" if reason == "lost" else "no_face", None, fr, ri, le
            )
        patch = face_patch(grey, face, p.face_size)
        scores = None
        if self.templates is not None and patch is not None:
            scores = nose_scores(patch, self.templates)
        s = 1.0 / f
        full_box = (
            int(round(face[0] * s)),
            int(round(face[1] * s)),
            int(round(face[2] * s)),
            int(round(face[3] * s)),
        )
        return JiaHuObservation(
            True,
            "ok" if pose is not None else "no_detection",
            full_box,
            fr,
            ri,
            le,
            pose,
            scores,
            patch,
        )


def observe_window(frames: Sequence[np.ndarray], tracker: JiaHuTracker) -> list[JiaHuObservation]:
    """Run a fresh track through a window: detection on frame 1, CamShift + second layer after."""
    tracker.reset()
    return [tracker.step(fr) for fr in frames]


def original_intent(
    obs: Sequence[JiaHuObservation],
    task: str,
    threshold: float | None = None,
    second_layer: str = "table_3_6",
) -> str | None:
    """Jia and Hu's decision from the LAST frame only: pose p -> centre_to_p, centre -> centre."""
    if not obs:
        raise ValueError("original_intent: empty window")
    last = obs[-1]
    pose = frame_pose(last, second_layer)
    if pose is None:
        return None
    if task == "head_vertical":
        if pose != "centre":
            return None  # table 3-6: nose templates only on a frontal face
        pose = vertical_pose(last.nose_scores, threshold)
        if pose is None:
            return None
    return "centre" if pose == "centre" else f"centre_to_{pose}"


def vertical_pose(scores: np.ndarray | None, threshold: float | None) -> str | None:
    """Eq 3-47: the template of the highest NCC, if it reaches the threshold."""
    if scores is None:
        return None
    i = int(np.argmax(scores))
    if threshold is not None and scores[i] < threshold:
        return None
    return VERTICAL_CURVES[i]


def _enough_faces(obs: Sequence[JiaHuObservation], min_face_frames: int) -> bool:
    return bool(obs) and sum(o.ok for o in obs) >= min(min_face_frames, len(obs))


def rotation_curves(obs: Sequence[JiaHuObservation], min_face_frames: int = 8) -> np.ndarray | None:
    """Eq 3-48/3-49: (3, N) margins (centre, right, left) divided by their joint maximum, or None.

    Every observed frame has margins (0 where a cascade found nothing); the window needs a
    face in at least ``min_face_frames`` frames and some margin above 0.
    """
    if not _enough_faces(obs, min_face_frames) or not all(o.frontal is not None for o in obs):
        return None
    m = np.stack([o.margins() for o in obs], axis=1)
    top = float(m.max())
    if top <= 0.0:
        return None
    return m / top


def vertical_curves(obs: Sequence[JiaHuObservation], min_face_frames: int = 8) -> np.ndarray | None:
    """The nose-match curves M_m(i) (3, N) (centre, up, down), or None.

    Needs nose scores in at least ``min_face_frames`` frames; a frame without them takes the
    scores linearly interpolated from its neighbours (the nearest one at the ends).
    """
    have = [i for i, o in enumerate(obs) if o.nose_scores is not None]
    if not obs or len(have) < min(min_face_frames, len(obs)):
        return None
    known = np.stack([obs[i].nose_scores for i in have], axis=1)
    idx = np.arange(len(obs))
    return np.stack([np.interp(idx, have, known[m]) for m in range(known.shape[0])])


def learn_lambda(
    curves: Sequence[np.ndarray], labels: Sequence[str], sides: tuple[str, str]
) -> float:
    """The lambda of score_curve_rule that classifies the training windows best (ties: the
    larger)."""
    if not curves:
        raise ValueError("learn_lambda: no training windows with curves")
    strengths = []
    for c in curves:
        d = c[:, 0] - c[:, -1]
        strengths.append(float(np.max(np.abs(d[0] - d[1:]))))
    grid = np.unique(np.concatenate([[0.0], np.asarray(strengths) + 1e-9]))
    best, best_acc = 0.0, -1.0
    for lam in grid:
        acc = np.mean(
            [
                score_curve_rule(c, float(lam), sides)[0] == y
                for c, y in zip(curves, labels, strict=True)
            ]
        )
        if acc >= best_acc:
            best, best_acc = float(lam), float(acc)
    return best


def frame_pose(o: JiaHuObservation, second_layer: str = "table_3_6") -> str | None:
    """The rotation pose of an observed frame by the given second-layer decision."""
    if not o.ok or o.frontal is None or o.right is None or o.left is None:
        return None
    return (table_3_6 if second_layer == "table_3_6" else largest_margin)(
        o.frontal, o.right, o.left
    )


@dataclass
class _Base:
    modified: bool = False
    params: JiaHuParams = field(default_factory=JiaHuParams)
    lam: float | None = None  # None: the printed value; see learn
    learn: bool = False  # learn lambda (modified) from the training windows instead

    @property
    def name(self) -> str:
        return (
            ("jia_hu_modified" if self.modified else "jia_hu")
            + ("_learned" if self.learn else "")
            + ("_margin" if self.params.second_layer == "largest_margin" else "")
        )

    @property
    def family(self) -> str:
        return "rotation" if self.task == "head_rotation" else "vertical"

    @property
    def sides(self) -> tuple[str, str]:
        return ("right", "left") if self.task == "head_rotation" else ("up", "down")

    def _tracker(self) -> JiaHuTracker:
        return JiaHuTracker(self.params, getattr(self, "templates_", None))

    def curves(self, obs: Sequence[JiaHuObservation]) -> np.ndarray | None:
        """The modified version's three score curves of an observed window (None if unavailable)."""
        k = self.params.min_face_frames
        return rotation_curves(obs, k) if self.task == "head_rotation" else vertical_curves(obs, k)

    def fit_lambda(
        self, observed: Sequence[Sequence[JiaHuObservation]], labels: Sequence[str]
    ) -> None:
        """Set lambda_: the printed value, or (learn and modified) the best on observed training
        windows."""
        printed = LAMBDA_ROTATION if self.task == "head_rotation" else LAMBDA_VERTICAL
        self.lambda_ = self.lam if self.lam is not None else printed
        if self.modified and self.learn:
            cs, ys = [], []
            for obs, y in zip(observed, labels, strict=True):
                c = self.curves(obs)
                if c is not None:
                    cs.append(c)
                    ys.append(y)
            self.lambda_ = learn_lambda(cs, ys, self.sides)

    def _observe_training_windows(self, windows: Sequence[WindowSample]) -> tuple[list, list[str]]:
        tr = self._tracker()
        ws = [w for w in windows if w.family == self.family]
        if not (self.modified and self.learn):
            return [], []
        return [observe_window(w.frames, tr) for w in ws], [w.label for w in ws]

    def decide_intent(self, obs: Sequence[JiaHuObservation]) -> str | None:
        """Motion class of an observed window: original (last frame) or modified (rule on
        curves)."""
        if not obs:
            raise ValueError(f"{self.name}: empty window")
        if not self.modified:
            return original_intent(
                obs, self.task, getattr(self, "threshold_", None), self.params.second_layer
            )
        c = self.curves(obs)
        return None if c is None else score_curve_rule(c, self.lambda_, self.sides)[0]

    def decide_pose(self, o: JiaHuObservation) -> str | None:
        """Single-frame pose of an observed frame (rotation: table 3-6; vertical: nose on a frontal
        face)."""
        pose = frame_pose(o, self.params.second_layer)
        if self.task == "head_rotation" or pose is None:
            return pose
        return vertical_pose(o.nose_scores, self.threshold_) if pose == "centre" else None

    def predict_pose(self, images: Sequence[np.ndarray]) -> list[str | None]:
        """Each image on its own: full-frame detection, then decide_pose; None without a face."""
        _check_images(images, f"{self.name}.predict_pose")
        tr = self._tracker()
        out = []
        for im in images:
            tr.reset()
            out.append(self.decide_pose(tr.step(im)))
        return out

    def predict_intent(self, windows: Sequence[Sequence[np.ndarray]]) -> list[str | None]:
        """Each window tracked from its first frame, then decide_intent; None when undecidable."""
        tr = self._tracker()
        out: list[str | None] = []
        for w in windows:
            _check_images(w, f"{self.name}.predict_intent")
            out.append(self.decide_intent(observe_window(w, tr)))
        return out

    @property
    def state_stem(self) -> str:
        """File stem of the saved state: ``<name>__<task>``."""
        return f"{self.name}__{self.task}"

    def save(self, directory: str | Path) -> Path:
        """Write the learned state as ``<stem>.json`` (+ ``<stem>.templates.npy``); no pickles."""
        if not hasattr(self, "lambda_"):
            raise ValueError(f"{self.name}: fit before save")
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        state: dict[str, Any] = {
            "format": STATE_FORMAT,
            "class": type(self).__name__,
            "modified": self.modified,
            "learn": self.learn,
            "lam": self.lam,
            "params": asdict(self.params),
            "lambda": self.lambda_,
        }
        if isinstance(self, JiaHuVertical):
            state.update(
                threshold=self.threshold_,
                template_subject=self.template_subject_,
                templates=f"{self.state_stem}.templates.npy",
            )
            np.save(
                d / state["templates"],
                np.stack(self.templates_).astype(np.float32),
                allow_pickle=False,
            )
        path = d / f"{self.state_stem}.json"
        path.write_text(json.dumps(state, indent=2), encoding="utf-8")
        return path


def _check_images(images: Sequence[np.ndarray], what: str) -> None:
    for i, im in enumerate(images):
        if im is None or not isinstance(im, np.ndarray) or im.size == 0:
            raise ValueError(f"{what}: image {i} is empty or not an array")


@dataclass
class JiaHuRotation(_Base):
    """Jia and Hu's head rotation (direction) recogniser, original or modified (3.5)."""

    task: str = "head_rotation"

    def fit(self, poses: Sequence[PoseSample], windows: Sequence[WindowSample]) -> JiaHuRotation:
        """Pretrained cascades: only lambda (modified, learn=True) is learned from training
        windows."""
        self.fit_lambda(*self._observe_training_windows(windows))
        return self


@dataclass
class JiaHuVertical(_Base):
    """Jia and Hu's head vertical (speed) recogniser with nose templates, original or modified
    (3.5.3)."""

    task: str = "head_vertical"
    template_subject: str | None = None  # None: chosen on the training subjects (see fit)

    def fit_templates(self, poses: Sequence[PoseSample]) -> JiaHuVertical:
        """Nose templates from one training subject and the learned NCC threshold (3.5.3)."""
        vp = [p for p in poses if p.pose in VERTICAL_CURVES]
        if not vp:
            raise ValueError("JiaHuVertical.fit: no training frames with pose centre/up/down")
        tr = JiaHuTracker(self.params, None)
        patches = []
        for p in vp:
            tr.reset()
            o = tr.step(p.image)
            patches.append(o.patch if frame_pose(o, "table_3_6") == "centre" else None)
        by_subject: dict[str, dict[str, list[np.ndarray]]] = {}
        for p, f in zip(vp, patches, strict=True):
            if f is not None:
                by_subject.setdefault(p.subject, {}).setdefault(p.pose, []).append(f)
        candidates = [
            s for s, d in by_subject.items() if all(len(d.get(k, [])) > 0 for k in VERTICAL_CURVES)
        ]
        if self.template_subject is not None:
            if self.template_subject not in candidates:
                raise ValueError(
                    f"JiaHuVertical.fit: template subject {self.template_subject!r} has no "
                    "detected frontal face in every pose (centre, up, down)"
                )
            candidates = [self.template_subject]
        if not candidates:
            raise ValueError(
                "JiaHuVertical.fit: no training subject has a detected frontal face in all of "
                "centre, up and down: cannot cut nose templates"
            )
        best = None
        for s in sorted(candidates):
            tpl = [
                np.mean([nose_region(f, self.params.nose_box) for f in by_subject[s][k]], axis=0)
                for k in VERTICAL_CURVES
            ]
            others = [
                (p.pose, f)
                for p, f in zip(vp, patches, strict=True)
                if f is not None and (p.subject != s or len(candidates) == 1)
            ]
            sc = [(y, nose_scores(f, tpl)) for y, f in others]
            sc = [(y, v) for y, v in sc if v is not None]
            acc = (
                float(np.mean([VERTICAL_CURVES[int(np.argmax(v))] == y for y, v in sc]))
                if sc
                else 0.0
            )
            if best is None or acc > best[0]:
                best = (acc, s, tpl, sc)
        _, self.template_subject_, self.templates_, sc = best
        tops = np.array([float(v.max()) for _, v in sc])
        self.threshold_ = float(np.quantile(tops, self.params.nose_quantile)) if len(tops) else -1.0
        return self

    def fit(self, poses: Sequence[PoseSample], windows: Sequence[WindowSample]) -> JiaHuVertical:
        """Nose templates from one training subject, the NCC threshold, and lambda (if learn)."""
        self.fit_templates(poses)
        self.fit_lambda(*self._observe_training_windows(windows))
        return self


def jia_hu_methods(params: JiaHuParams | None = None, learn: bool = False) -> list[_Base]:
    """The four Jia and Hu methods: rotation and vertical, original and modified."""
    p = params or JiaHuParams()
    return [
        JiaHuRotation(modified=False, params=p),
        JiaHuRotation(modified=True, params=p, learn=learn),
        JiaHuVertical(modified=False, params=p),
        JiaHuVertical(modified=True, params=p, learn=learn),
    ]


def load_method(path: str | Path) -> _Base:
    """Rebuild a fitted method from the ``<stem>.json`` that :meth:`save` wrote."""
    path = Path(path)
    try:
        st = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: cannot read Jia and Hu state: {exc}") from exc
    if not isinstance(st, dict) or st.get("format") != STATE_FORMAT:
        raise ValueError(
            f"{path}: not a {STATE_FORMAT} state (format "
            f"{st.get('format') if isinstance(st, dict) else None!r})"
        )
    try:
        raw = dict(st["params"])
        raw = {k: tuple(v) if isinstance(v, list) else v for k, v in raw.items()}
        params = JiaHuParams(**raw)
        cls = {"JiaHuRotation": JiaHuRotation, "JiaHuVertical": JiaHuVertical}[st["class"]]
        m = cls(
            modified=bool(st["modified"]), params=params, lam=st["lam"], learn=bool(st["learn"])
        )
        m.lambda_ = float(st["lambda"])
        if isinstance(m, JiaHuVertical):
            m.threshold_ = float(st["threshold"])
            m.template_subject_ = st["template_subject"]
            tpl = np.load(path.parent / st["templates"], allow_pickle=False)
            if tpl.ndim != 3 or tpl.shape[0] != len(VERTICAL_CURVES):
                raise ValueError(f"templates array has shape {tpl.shape}, expected (3, h, w)")
            m.templates_ = [t for t in tpl]
    except (KeyError, TypeError, OSError) as exc:
        raise ValueError(f"{path}: bad Jia and Hu state: {exc!r}") from exc
    return m


def load_methods(directory: str | Path) -> list[_Base]:
    """Every Jia and Hu method saved in a directory (files ``jia_hu*__*.json``)."""
    return [load_method(p) for p in sorted(Path(directory).glob("jia_hu*__*.json"))]


def _records(data_dirs: Sequence[str | Path], limit: int | None = None) -> tuple[list, list]:
    """The head frames.csv and sequences.csv rows of datasets (at most ``limit`` of each per
    dataset)."""
    frames, seqs = [], []
    for d in data_dirs:
        ds = load_dataset(d)
        frames += [f for f in ds.frames if f.indicator == "head"][:limit]
        seqs += [s for s in ds.sequences if s.indicator == "head"][:limit]
    return frames, seqs


def detection_rates(
    observed: Sequence[JiaHuObservation], labels: Sequence[str]
) -> dict[str, dict[str, int]]:
    """Per true pose: how many frames, and on how many each cascade (and any) fired (full frame)."""
    out: dict[str, dict[str, int]] = {}
    for o, y in zip(observed, labels, strict=True):
        r = out.setdefault(y, {"n": 0, "any": 0, "frontal": 0, "right": 0, "left": 0})
        r["n"] += 1
        r["any"] += int(frame_pose(o) is not None)
        for k, a in (("frontal", o.frontal), ("right", o.right), ("left", o.left)):
            r[k] += int(a is not None and a.box is not None)
    return out


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        description="Fit Jia and Hu's method (thesis 3.5) on training subjects and "
        "score it on held-out subjects (pose and intent level)."
    )
    ap.add_argument("--train", nargs="+", required=True, help="training dataset directories")
    ap.add_argument(
        "--test", nargs="+", required=True, help="evaluation dataset directories (other subjects)"
    )
    ap.add_argument(
        "--limit", type=int, default=None, help="at most this many frames and windows per dataset"
    )
    ap.add_argument("--save", default=None, help="directory to save the fitted states in")
    ap.add_argument("--json", default=None, help="write the results to this JSON file")
    return ap


def _all_variants() -> list[_Base]:
    """Every variant: both second layers, original and modified, printed and learned lambda."""
    methods: list[_Base] = []
    for sl in ("table_3_6", "largest_margin"):
        p = JiaHuParams(second_layer=sl)
        methods += jia_hu_methods(p) + [
            JiaHuRotation(modified=True, params=p, learn=True),
            JiaHuVertical(modified=True, params=p, learn=True),
        ]
    return methods


def _share_templates(
    methods: Sequence[_Base], frames: Sequence[Any], params: JiaHuParams
) -> JiaHuVertical:
    """Fit the nose templates once on the training frames and give them to every vertical
    variant."""
    vert = [
        PoseSample(read_image(r.path), r.subject, r.pose)
        for r in frames
        if r.pose in VERTICAL_CURVES
    ]
    ref = JiaHuVertical(params=params).fit_templates(vert)
    for m in methods:
        if isinstance(m, JiaHuVertical):
            m.templates_, m.threshold_, m.template_subject_ = (
                ref.templates_,
                ref.threshold_,
                ref.template_subject_,
            )
    return ref


def _observe_windows(seqs: Sequence[Any], tracker: JiaHuTracker) -> list[list[JiaHuObservation]]:
    return [observe_window(read_window(r.frames), tracker) for r in seqs]


def _observe_frames(frames: Sequence[Any], tracker: JiaHuTracker) -> list[JiaHuObservation]:
    """Each frame alone (the tracker reset before it)."""
    out = []
    for r in frames:
        tracker.reset()
        out.append(tracker.step(read_image(r.path)))
    return out


def _score_variants(
    methods: Sequence[_Base],
    frames: Sequence[Any],
    frame_obs: Sequence[JiaHuObservation],
    seqs: Sequence[Any],
    window_obs: Sequence[list[JiaHuObservation]],
) -> list[dict[str, Any]]:
    """Pose and intent scores of every variant on the same held-out observations (printed as they
    come)."""
    results: list[dict[str, Any]] = []
    for m in methods:
        extra = f" lambda={m.lambda_:.3f}"
        fi = [i for i, r in enumerate(frames) if r.pose in TASK_POSES[m.task]]
        if {frames[i].pose for i in fi} - {"centre"}:
            r = score(
                m.name,
                m.task,
                "pose",
                [frames[i].pose for i in fi],
                [m.decide_pose(frame_obs[i]) for i in fi],
                TASK_POSES[m.task],
            )
            results.append(r)
            print(
                f"{m.name:30s} {m.task:14s} pose   n={r['n']:4d} "
                f"acc={r['accuracy']:.3f} undecided={r['undecided']}"
            )
        si = [i for i, r in enumerate(seqs) if r.family == m.family]
        if si:
            r = score(
                m.name,
                m.task,
                "intent",
                [seqs[i].label for i in si],
                [m.decide_intent(window_obs[i]) for i in si],
                LABELS[m.family],
            )
            results.append(r)
            print(
                f"{m.name:30s} {m.task:14s} intent n={r['n']:4d} acc={r['accuracy']:.3f} "
                f"intent3={r['intent_accuracy']:.3f} undecided={r['undecided']}{extra}"
            )
            print(
                "    "
                + json.dumps({k: f"{v['correct']}/{v['n']}" for k, v in r["per_class"].items()})
            )
    return results


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m wheelintent.training.jia_hu --train DIR --test DIR``: fit, score held-out
    subjects.

    Every variant is scored on the same observations (each frame and window is tracked once).
    """
    args = _parser().parse_args(argv)
    tr_frames, tr_seqs = _records(args.train, args.limit)
    te_frames, te_seqs = _records(args.test, args.limit)
    require_held_out(
        {r.subject for r in tr_frames + tr_seqs}, {r.subject for r in te_frames + te_seqs}
    )
    params = JiaHuParams()
    methods = _all_variants()
    t0 = time.perf_counter()
    ref = _share_templates(methods, tr_frames, params)
    tracker = JiaHuTracker(params, ref.templates_)
    print(
        f"templates from {ref.template_subject_}, NCC threshold {ref.threshold_:.3f} "
        f"({time.perf_counter() - t0:.0f} s)",
        flush=True,
    )
    tr_obs = _observe_windows(tr_seqs, tracker)
    for m in methods:
        sel = [i for i, r in enumerate(tr_seqs) if r.family == m.family]
        m.fit_lambda([tr_obs[i] for i in sel], [tr_seqs[i].label for i in sel])
        if args.save:
            m.save(args.save)
    te_fobs = _observe_frames(te_frames, tracker)
    te_obs = _observe_windows(te_seqs, tracker)
    print(
        f"observed {len(tr_seqs)} training windows, "
        f"{len(te_frames)} test frames and {len(te_seqs)} test "
        f"windows ({time.perf_counter() - t0:.0f} s)",
        flush=True,
    )
    rates = detection_rates(te_fobs, [r.pose for r in te_frames])
    print("detection on held-out frames (full frame): " + json.dumps(rates))
    results = _score_variants(methods, te_frames, te_fobs, te_seqs, te_obs)
    if args.json:
        Path(args.json).write_text(
            json.dumps(
                {
                    "detection": rates,
                    "template_subject": ref.template_subject_,
                    "ncc_threshold": ref.threshold_,
                    "results": results,
                },
                indent=2,
            ),
            encoding="utf-8",
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
