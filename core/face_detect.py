"""MTCNN face detection maths (Zhang et al. 2016), numpy + OpenCV, with the three nets as callables.

Beyond the thesis (its 3.2.3 finds the face from skin colour; docs/FACE_DETECTOR.md says why a
learned detector replaces that on real footage). The nets come from ``models/face-detector``
(``runtime.face_detector`` wraps them as onnxruntime sessions); here they are any callables:

- ``pnet(x)``: x (1, 3, H, W) -> (reg (1, 4, h, w), prob (1, 2, h, w)),
- ``rnet(x)``: x (N, 3, 24, 24) -> (reg (N, 4), prob (N, 2)),
- ``onet(x)``: x (N, 3, 48, 48) -> (reg (N, 4), landmarks (N, 10), prob (N, 2)),

with x RGB, ``(pixel - 127.5) / 128``. Images come in as the runtime holds them, OpenCV BGR
(or grey); :func:`normalise` puts the channels in the nets' RGB order on each small patch, so no
whole frame is converted. Boxes are float (x1, y1, x2, y2) in image pixels.

Acquisition (:func:`detect_faces`): an image pyramid whose first scale maps ``min_face``
pixels onto P-Net's 12-pixel window, each level shrunk by ``factor``; P-Net's cells above
``thresholds[0]`` become boxes (NMS 0.5 per scale, 0.7 over all), regressed and squared;
R-Net re-scores 24x24 crops (``thresholds[1]``, NMS 0.7, regression, square); O-Net scores
48x48 crops (``thresholds[2]``) and gives the 5 landmarks, then the regressed boxes go
through an NMS by the smaller area ("Min", 0.7).

Tracking (:func:`refine_faces`): O-Net alone on the square box around the last face; its
box regression follows the head from frame to frame. Crops that reach outside the image
are padded with black, as the original implementation does.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from wheelintent.core.centerface import CenterFaceFn, candidate_squares, centerface_boxes

PNetFn = Callable[[np.ndarray], "tuple[np.ndarray, ...]"]
RNetFn = Callable[[np.ndarray], "tuple[np.ndarray, ...]"]
ONetFn = Callable[[np.ndarray], "tuple[np.ndarray, ...]"]

#: the 5 landmarks of O-Net, in order (image left first: the subject's right eye is "eye_l")
LANDMARKS: tuple[str, ...] = ("eye_l", "eye_r", "nose", "mouth_l", "mouth_r")
P_STRIDE = 2
P_CELL = 12
#: the acquisition searches (DetectParams.acquire)
ACQUIRE = ("mtcnn", "centerface")


@dataclass(frozen=True)
class DetectParams:
    """MTCNN's settings (JSON-able); the defaults are the original paper's except ``min_face``."""

    #: smallest face side searched for, as a fraction of the image's shorter side
    min_face_frac: float = 0.08
    #: ... but never below this many pixels (P-Net's window is 12)
    min_face_px: float = 12.0
    factor: float = 0.709
    thresholds: tuple[float, float, float] = (0.6, 0.7, 0.7)
    #: O-Net probability a tracked face must keep (mean over its views). Lower than acquisition's 0.7: a
    #: tracked box must also move on plausibly (core.driver.step_plausible), and a face whose O-Net score
    #: hovers about 0.7 (dark or low-contrast faces) was re-acquired every frame, each acquisition moving
    #: the box and the landmarks with it: yaw jumps of 6 degrees that fired turns on a still head
    #: (docs/FACE_DETECTOR.md)
    track_threshold: float = 0.5
    #: O-Net views per tracked face (1 = the box alone; up to 7: shifted and scaled copies, averaged)
    track_crops: int = 1
    #: shift / scale of those views, fraction of the box's side
    track_jitter: float = 0.04
    #: when the pyramid finds no face, search once more on the frame with its lightness equalised
    #: (:func:`equalise`): dark, low-contrast faces (a dark skin against a bright wall) that MTCNN misses
    #: (docs/FACE_DETECTOR.md). Only on a miss, so a frame where a face is found is searched as before.
    equalise_retry: bool = True
    #: the acquisition search: "mtcnn" (P-Net over the pyramid, then R-Net) or "centerface" (one CenterFace
    #: pass, core.centerface; O-Net then scores its boxes as it scores R-Net's). Tracking is O-Net in both.
    acquire: str = "mtcnn"
    #: CenterFace: the frame's longer side is resized to this many pixels
    acquire_side: int = 320
    #: CenterFace: a heatmap cell above this is a face centre
    acquire_threshold: float = 0.5
    #: CenterFace box -> O-Net candidate (dx, dy, k): core.centerface.candidate_squares; the median over the
    #: training sets of scripts/build_default_bundle.sh (benchmarks/bench_face_acquire.py, 280 frames)
    acquire_box: tuple[float, float, float] = (-0.023, -0.003, 1.141)
    #: O-Net probability a CenterFace candidate must reach (two nets agree, as R-Net and O-Net do in MTCNN)
    acquire_onet: float = 0.5

    def __post_init__(self) -> None:
        if not 0.0 < self.factor < 1.0:
            raise ValueError(f"DetectParams.factor = {self.factor}: must be in (0, 1)")
        if self.min_face_px < 12:
            raise ValueError(
                f"DetectParams.min_face_px = {self.min_face_px}: P-Net cannot see faces under 12 px"
            )
        if len(self.thresholds) != 3 or not all(0.0 <= t <= 1.0 for t in self.thresholds):
            raise ValueError(f"DetectParams.thresholds = {self.thresholds}: three probabilities")
        if not 0.0 <= self.track_threshold <= 1.0:
            raise ValueError(
                f"DetectParams.track_threshold = {self.track_threshold}: a probability"
            )
        if not 1 <= self.track_crops <= 7:
            raise ValueError(f"DetectParams.track_crops = {self.track_crops}: must be 1..7")
        if not isinstance(self.equalise_retry, bool):
            raise ValueError(
                f"DetectParams.equalise_retry = {self.equalise_retry!r}: must be true or false"
            )
        if self.acquire not in ACQUIRE:
            raise ValueError(
                f"DetectParams.acquire = {self.acquire!r}: one of {', '.join(ACQUIRE)}"
            )
        if not 32 <= self.acquire_side <= 4096:
            raise ValueError(
                f"DetectParams.acquire_side = {self.acquire_side}: must be 32..4096 pixels"
            )
        for name in ("acquire_threshold", "acquire_onet"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"DetectParams.{name} = {getattr(self, name)}: a probability")
        if len(self.acquire_box) != 3 or not 0.5 <= self.acquire_box[2] <= 2.0:
            raise ValueError(
                f"DetectParams.acquire_box = {self.acquire_box}: (dx, dy, k), k in 0.5..2"
            )

    def to_dict(self) -> dict:
        return {
            "min_face_frac": self.min_face_frac,
            "min_face_px": self.min_face_px,
            "factor": self.factor,
            "thresholds": list(self.thresholds),
            "track_threshold": self.track_threshold,
            "track_crops": self.track_crops,
            "track_jitter": self.track_jitter,
            "equalise_retry": self.equalise_retry,
            "acquire": self.acquire,
            "acquire_side": self.acquire_side,
            "acquire_threshold": self.acquire_threshold,
            "acquire_box": list(self.acquire_box),
            "acquire_onet": self.acquire_onet,
        }

    @classmethod
    def from_dict(cls, d: dict) -> DetectParams:
        unknown = sorted(set(d) - set(cls.__dataclass_fields__))
        if unknown:
            raise ValueError(f"DetectParams: unknown parameter(s) {', '.join(unknown)}")
        kw = dict(d)
        if "thresholds" in kw:
            kw["thresholds"] = tuple(float(t) for t in kw["thresholds"])
        if "acquire_box" in kw:
            kw["acquire_box"] = tuple(float(t) for t in kw["acquire_box"])
        return cls(**kw)


def _box4(row: np.ndarray) -> tuple[float, float, float, float]:
    """(x1, y1, x2, y2) of a box row as plain floats."""
    x1, y1, x2, y2 = (float(v) for v in row[:4])
    return x1, y1, x2, y2


@dataclass(frozen=True)
class Face:
    """One detected face: its box (x1, y1, x2, y2), O-Net probability and landmarks (5, 2) (x, y)."""

    box: tuple[float, float, float, float]
    score: float
    landmarks: np.ndarray

    @property
    def size(self) -> float:
        """The box's mean side, pixels."""
        x1, y1, x2, y2 = self.box
        return 0.5 * ((x2 - x1) + (y2 - y1))

    @property
    def centre(self) -> tuple[float, float]:
        x1, y1, x2, y2 = self.box
        return 0.5 * (x1 + x2), 0.5 * (y1 + y2)

    def xywh(self) -> tuple[int, int, int, int]:
        """The box as integer (x, y, w, h), the runtime's box convention."""
        x1, y1, x2, y2 = self.box
        return (
            int(round(x1)),
            int(round(y1)),
            max(1, int(round(x2 - x1))),
            max(1, int(round(y2 - y1))),
        )


def pyramid_scales(height: int, width: int, min_face: float, factor: float) -> list[float]:
    """Image scales of the P-Net pyramid: 12 / min_face, then x factor while the short side stays >= 12 px."""
    if min_face < P_CELL:
        raise ValueError(f"pyramid_scales: min_face {min_face} is under P-Net's {P_CELL} px window")
    m = P_CELL / float(min_face)
    side = min(height, width) * m
    scales = []
    s = m
    while side >= P_CELL:
        scales.append(s)
        s *= factor
        side *= factor
    return scales


def normalise(patch_bgr: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """(H, W, 3) uint8 BGR -> (3, H, W) float32 RGB (pixel - 127.5) / 128, MTCNN's input (into ``out`` if given)."""
    rgb = patch_bgr.transpose(2, 0, 1)[::-1]
    if out is None:
        out = np.empty(rgb.shape, np.float32)
    out[...] = rgb
    out -= np.float32(127.5)
    out *= np.float32(1.0 / 128.0)  # a power of two: the same float32 values as (x - 127.5) / 128
    return out


#: O-Net's crops (acquisition's last stage and every tracked frame) that shrink by more than this whole
#: factor are first resized bilinearly to this many times O-Net's side (:func:`resample`, ``two_step``)
SHRINK_STEP = 3


def resample(patch: np.ndarray, size: int, two_step: bool = False) -> np.ndarray:
    """A patch resized to size x size: area averaging when shrinking (facenet-pytorch's choice), else bilinear.

    With ``two_step``, a patch more than :data:`SHRINK_STEP` times larger than ``size`` goes bilinear to
    ``SHRINK_STEP * size``, then area averaging by that whole factor (OpenCV's fast path). A direct area
    average reads every pixel of the patch: 0.45 ms for a 380-pixel selfie face, 0.14 ms in two steps.
    O-Net's landmarks then move by 0.12-0.19 px on average, less than when its box moves by one pixel
    (0.31-0.34 px; docs/FACE_DETECTOR.md, "Speed of a tracked frame"). R-Net's 24-pixel crops keep the
    direct average.
    """
    big = max(patch.shape[:2])
    if two_step and big > SHRINK_STEP * size:
        mid = SHRINK_STEP * size
        patch = cv2.resize(patch, (mid, mid), interpolation=cv2.INTER_LINEAR)
        return cv2.resize(patch, (size, size), interpolation=cv2.INTER_AREA)
    interp = cv2.INTER_AREA if big > size else cv2.INTER_LINEAR
    return cv2.resize(patch, (size, size), interpolation=interp)


def pnet_boxes(reg: np.ndarray, prob: np.ndarray, scale: float, threshold: float) -> np.ndarray:
    """P-Net's cells above threshold as rows (x1, y1, x2, y2, score, dx1, dy1, dx2, dy2) in image pixels."""
    p = prob[0, 1]
    ys, xs = np.nonzero(p >= threshold)
    if ys.size == 0:
        return np.zeros((0, 9), np.float32)
    x1 = (P_STRIDE * xs) / scale
    y1 = (P_STRIDE * ys) / scale
    x2 = (P_STRIDE * xs + P_CELL) / scale
    y2 = (P_STRIDE * ys + P_CELL) / scale
    d = reg[0][:, ys, xs].T
    return np.column_stack([x1, y1, x2, y2, p[ys, xs], d]).astype(np.float32)


def nms(boxes: np.ndarray, scores: np.ndarray, threshold: float, mode: str = "union") -> np.ndarray:
    """Greedy non-maximum suppression; indices kept, best first. ``mode`` "min" divides by the smaller area."""
    if mode not in ("union", "min"):
        raise ValueError(f"nms mode {mode!r} is not 'union' or 'min'")
    if len(boxes) == 0:
        return np.zeros(0, np.int64)
    x1, y1, x2, y2 = (boxes[:, i].astype(np.float64) for i in range(4))
    area = np.maximum(x2 - x1, 0) * np.maximum(y2 - y1, 0)
    order = np.argsort(-np.asarray(scores, np.float64), kind="stable")
    keep = []
    while order.size:
        i = order[0]
        keep.append(i)
        rest = order[1:]
        w = np.maximum(0.0, np.minimum(x2[i], x2[rest]) - np.maximum(x1[i], x1[rest]))
        h = np.maximum(0.0, np.minimum(y2[i], y2[rest]) - np.maximum(y1[i], y1[rest]))
        inter = w * h
        denom = np.minimum(area[i], area[rest]) if mode == "min" else area[i] + area[rest] - inter
        o = inter / np.maximum(denom, 1e-12)
        order = rest[o <= threshold]
    return np.asarray(keep, np.int64)


def regress(boxes: np.ndarray, reg: np.ndarray) -> np.ndarray:
    """Apply box regression offsets (fractions of the box's width and height) to (x1, y1, x2, y2)."""
    b = np.asarray(boxes[:, :4], np.float64)
    w = (b[:, 2] - b[:, 0])[:, None]
    h = (b[:, 3] - b[:, 1])[:, None]
    scale = np.concatenate([w, h, w, h], axis=1)
    return (b + reg[:, :4] * scale).astype(np.float32)


def square(boxes: np.ndarray) -> np.ndarray:
    """Each box made square about its centre, side = its longer side."""
    b = np.asarray(boxes[:, :4], np.float64)
    w, h = b[:, 2] - b[:, 0], b[:, 3] - b[:, 1]
    side = np.maximum(w, h)
    cx, cy = b[:, 0] + w / 2, b[:, 1] + h / 2
    return np.column_stack([cx - side / 2, cy - side / 2, cx + side / 2, cy + side / 2]).astype(
        np.float32
    )


def crop_patches(
    image: np.ndarray, boxes: np.ndarray, size: int, two_step: bool = False
) -> np.ndarray:
    """(N, 3, size, size) normalised crops of boxes of a BGR image, black outside the image (``two_step``:
    :func:`resample`'s)."""
    H, W = image.shape[:2]
    out = np.empty((len(boxes), 3, size, size), np.float32)
    for k, (x1, y1, x2, y2) in enumerate(np.asarray(boxes[:, :4], np.float64).tolist()):
        ix1, iy1 = math.floor(x1), math.floor(y1)
        ix2, iy2 = max(ix1 + 1, math.ceil(x2)), max(iy1 + 1, math.ceil(y2))
        if ix1 >= 0 and iy1 >= 0 and ix2 <= W and iy2 <= H:
            tmp = image[iy1:iy2, ix1:ix2]
        else:
            tmp = np.zeros((iy2 - iy1, ix2 - ix1, 3), np.uint8)
            sx1, sy1, sx2, sy2 = max(0, ix1), max(0, iy1), min(W, ix2), min(H, iy2)
            if sx2 > sx1 and sy2 > sy1:
                tmp[sy1 - iy1 : sy2 - iy1, sx1 - ix1 : sx2 - ix1] = image[sy1:sy2, sx1:sx2]
        normalise(resample(tmp, size, two_step), out[k])
    return out


def as_colour(image: np.ndarray) -> np.ndarray:
    """A uint8 3-channel (BGR) image from a BGR or a grey one (grey copied to the three channels)."""
    img = np.asarray(image)
    if img.dtype != np.uint8:
        raise ValueError(f"face detection needs a uint8 image, got {img.dtype}")
    if img.ndim == 2:
        return np.repeat(img[:, :, None], 3, axis=2)
    if img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(
            f"face detection needs an (H, W) or (H, W, 3) image, got shape {img.shape}"
        )
    return img


def propose(
    image: np.ndarray, pnet: PNetFn, params: DetectParams, scales: Sequence[float] | None = None
) -> np.ndarray:
    """Stage 1: P-Net over the pyramid -> squared candidate boxes (n, 5: x1, y1, x2, y2, score)."""
    H, W = image.shape[:2]
    if scales is None:
        min_face = max(params.min_face_px, params.min_face_frac * min(H, W))
        scales = pyramid_scales(H, W, min_face, params.factor)
    found = []
    for s in scales:
        hs, ws = int(np.ceil(H * s)), int(np.ceil(W * s))
        if min(hs, ws) < P_CELL:
            continue
        level = cv2.resize(image, (ws, hs), interpolation=cv2.INTER_AREA)
        reg, prob = pnet(normalise(level)[None])
        b = pnet_boxes(np.asarray(reg), np.asarray(prob), s, params.thresholds[0])
        if len(b):
            found.append(b[nms(b[:, :4], b[:, 4], 0.5)])
    if not found:
        return np.zeros((0, 5), np.float32)
    b = np.concatenate(found)
    b = b[nms(b[:, :4], b[:, 4], 0.7)]
    boxes = square(regress(b[:, :4], b[:, 5:9]))
    return np.column_stack([boxes, b[:, 4]]).astype(np.float32)


def refine(image: np.ndarray, cands: np.ndarray, rnet: RNetFn, threshold: float) -> np.ndarray:
    """Stage 2: R-Net on 24x24 crops -> kept, regressed, squared boxes (n, 5)."""
    if len(cands) == 0:
        return np.zeros((0, 5), np.float32)
    reg, prob = rnet(crop_patches(image, cands, 24))
    score = np.asarray(prob)[:, 1]
    ok = score > threshold
    if not ok.any():
        return np.zeros((0, 5), np.float32)
    b, s, r = cands[ok, :4], score[ok], np.asarray(reg)[ok]
    keep = nms(b, s, 0.7)
    boxes = square(regress(b[keep], r[keep]))
    return np.column_stack([boxes, s[keep]]).astype(np.float32)


def output_stage(
    image: np.ndarray, cands: np.ndarray, onet: ONetFn, threshold: float, final_nms: bool = True
) -> list[Face]:
    """Stage 3: O-Net on 48x48 crops -> faces with landmarks (landmarks are fractions of the input box)."""
    if len(cands) == 0:
        return []
    reg, lm, prob = onet(crop_patches(image, cands, 48, two_step=True))
    reg, lm, score = np.asarray(reg), np.asarray(lm), np.asarray(prob)[:, 1]
    ok = np.flatnonzero(score > threshold)
    if ok.size == 0:
        return []
    b = np.asarray(cands[ok, :4], np.float64)
    w, h = (b[:, 2] - b[:, 0])[:, None], (b[:, 3] - b[:, 1])[:, None]
    pts = np.stack([b[:, :1] + lm[ok, :5] * w, b[:, 1:2] + lm[ok, 5:] * h], axis=2)  # (n, 5, 2)
    boxes = regress(b, reg[ok])
    keep = nms(boxes, score[ok], 0.7, "min") if final_nms else np.argsort(-score[ok], kind="stable")
    return [Face(_box4(boxes[i]), float(score[ok][i]), pts[i].astype(np.float32)) for i in keep]


def equalise(image_bgr: np.ndarray) -> np.ndarray:
    """The BGR image with its lightness (CIELAB L) locally equalised: OpenCV's CLAHE, clip 2, 8 x 8 tiles."""
    lab = cv2.cvtColor(image_bgr, cv2.COLOR_BGR2LAB)
    lab[:, :, 0] = cv2.createCLAHE(clipLimit=2.0, tileGridSize=(8, 8)).apply(
        np.ascontiguousarray(lab[:, :, 0])
    )
    return cv2.cvtColor(lab, cv2.COLOR_LAB2BGR)


def _mtcnn(
    img: np.ndarray, pnet: PNetFn, rnet: RNetFn, onet: ONetFn, p: DetectParams
) -> list[Face]:
    cands = propose(img, pnet, p)
    cands = refine(img, cands, rnet, p.thresholds[1])
    return output_stage(img, cands, onet, p.thresholds[2])


def _centerface(img: np.ndarray, net: CenterFaceFn, onet: ONetFn, p: DetectParams) -> list[Face]:
    boxes, _ = centerface_boxes(img, net, p.acquire_side, p.acquire_threshold)
    return output_stage(img, candidate_squares(boxes, p.acquire_box), onet, p.acquire_onet)


def detect_faces(
    image: np.ndarray,
    pnet: PNetFn | None,
    rnet: RNetFn | None,
    onet: ONetFn,
    params: DetectParams | None = None,
    centerface: CenterFaceFn | None = None,
) -> list[Face]:
    """Acquisition on one BGR (or grey) uint8 image: every face found, most probable first (on a miss, once
    more on the equalised image if ``params.equalise_retry``).

    ``params.acquire`` "mtcnn": the full cascade (``pnet``, ``rnet``, ``onet``); "centerface": the
    ``centerface`` net's boxes scored by ``onet``.
    """
    p = params or DetectParams()
    img = as_colour(image)
    if p.acquire == "centerface":
        if centerface is None:
            raise ValueError("detect_faces: acquire 'centerface' needs the centerface net")
        net = centerface

        def search(x: np.ndarray) -> list[Face]:
            return _centerface(x, net, onet, p)
    else:
        if pnet is None or rnet is None:
            raise ValueError("detect_faces: acquire 'mtcnn' needs P-Net and R-Net")
        pn, rn = pnet, rnet

        def search(x: np.ndarray) -> list[Face]:
            return _mtcnn(x, pn, rn, onet, p)

    faces = search(img)
    if not faces and p.equalise_retry:
        faces = search(equalise(img))
    return faces


def jitter_boxes(box: np.ndarray, n: int, shift: float) -> np.ndarray:
    """The square box and n - 1 copies shifted by +-shift x its side (x, then y), then scaled by 1 +- shift."""
    x1, y1, x2, y2 = (float(v) for v in box)
    side = x2 - x1
    d = shift * side
    moves = [
        (0.0, 0.0, 1.0),
        (-d, 0.0, 1.0),
        (d, 0.0, 1.0),
        (0.0, -d, 1.0),
        (0.0, d, 1.0),
        (0.0, 0.0, 1.0 - shift),
        (0.0, 0.0, 1.0 + shift),
    ]
    if not 1 <= n <= len(moves):
        raise ValueError(f"jitter_boxes: n = {n} must be 1..{len(moves)}")
    cx, cy = x1 + side / 2, y1 + side / 2
    out = []
    for dx, dy, f in moves[:n]:
        h = side * f / 2
        out.append((cx + dx - h, cy + dy - h, cx + dx + h, cy + dy + h))
    return np.asarray(out, np.float32)


def refine_faces(
    image: np.ndarray,
    boxes: Sequence[Sequence[float]],
    onet: ONetFn,
    params: DetectParams | None = None,
) -> list[Face | None]:
    """Tracking: O-Net alone on the square box around each last box; None where the face is lost.

    With ``params.track_crops`` k > 1, O-Net also sees k - 1 slightly shifted and scaled copies
    of each box (one batch) and the landmarks and boxes are averaged: O-Net's landmarks on a
    48-pixel crop jitter by about a pixel, and the average of k views jitters less.
    """
    p = params or DetectParams()
    img = as_colour(image)
    if len(boxes) == 0:
        return []
    sq = square(np.asarray(boxes, np.float32).reshape(-1, 4))
    n, k = len(sq), p.track_crops
    views = np.concatenate([jitter_boxes(b, k, p.track_jitter) for b in sq])
    reg, lm, prob = onet(crop_patches(img, views, 48, two_step=True))
    reg, lm, score = np.asarray(reg), np.asarray(lm), np.asarray(prob)[:, 1]
    vb = views.astype(np.float64)
    w, h = vb[:, 2:3] - vb[:, :1], vb[:, 3:4] - vb[:, 1:2]
    pts = np.stack([vb[:, :1] + lm[:, :5] * w, vb[:, 1:2] + lm[:, 5:] * h], axis=2)  # (n*k, 5, 2)
    nb = regress(vb, reg).astype(np.float64)
    if k > 1:  # the mean of each box's k views
        score = score.reshape(n, k).mean(axis=1)
        nb = nb.reshape(n, k, 4).mean(axis=1)
        pts = pts.reshape(n, k, 5, 2).mean(axis=1)
    pts = pts.astype(np.float32)
    scores = [float(v) for v in score]
    return [
        Face(_box4(nb[i]), scores[i], pts[i].copy()) if scores[i] > p.track_threshold else None
        for i in range(n)
    ]
