"""Face localisation and tracking (thesis 3.2.3) from a skin mask, with eigenface verification.

Pipeline of :func:`observe_head` on one BGR frame:

1. segment skin at reduced resolution (the frame is area-downscaled so that its width is
   ``params.seg_width``; the thesis's 576x768 frames are segmented at 144x192),
2. erode, then dilate (3.2.3.1, 3.2.3.2; the thesis's 3x3 and 10x10 squares at 768 pixels
   wide, scaled to the segmentation width: at 192 wide no erosion (1x1, the area
   downscale already removes pixel noise) and a 3x3 dilation),
3. 8-connected components, keep the largest (eq 3-6); too small -> ``"no_skin"``,
4. the face box: the region's bounding box, its height capped at ``box_aspect`` times its
   width (cuts the neck), mapped back to full resolution,
5. the crop: grey, cut from the full-resolution frame, area-resized to
   ``crop_size x crop_size``, zero mean and unit variance (float32),
6. eigenface verification (eq 3-13..3-16): ``face_distance(crop)`` must be below
   ``params.face_threshold`` (learned from training faces); otherwise a few shifted and
   scaled boxes are tried (the thesis's scan, kept small) and the best is kept, else
   ``"not_a_face"``,
7. a face whose box or skin region touches the frame's left, right or top border (within
   ``edge_margin``) gives ``"at_edge"``: a face entering or leaving changes its crop as a
   turn would,
8. tracking: with a face in ``track_state`` the search is restricted to a window
   ``track_margin`` times the last box larger on each side; a miss there gives ``"lost"``
   and the next frame searches the whole frame again.

``params.localise == "none"`` skips 1-4 and 6-7: the whole image is the crop (for data
such as CMU Faces whose images are already the head, and grey).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import cv2
import numpy as np

from wheelintent.core.skin import SkinModel, default_skin_model, skin_mask

#: reasons an observation can fail
REASONS = ("ok", "no_skin", "not_a_face", "lost", "flat_crop", "no_colour", "at_edge")
Box = tuple[int, int, int, int]  # x, y, w, h in full-frame pixels


@dataclass(frozen=True)
class HeadParams:
    """Localisation parameters (JSON-able via ``to_dict``); sizes scale with the frame."""

    crop_size: int = 64
    seg_width: int = 192
    erode_ref: int = 3
    dilate_ref: int = 10
    ref_width: int = 768
    min_area_frac: float = 0.004
    box_aspect: float = 1.25
    face_threshold: float | None = None
    scan_shift: float = 0.12
    track_margin: float = 0.5
    localise: str = "skin"
    illumination: str = "none"
    box_smoothing: float = 0.0
    edge_margin: float = 0.005

    def __post_init__(self) -> None:
        if self.illumination not in ILLUMINATIONS:
            raise ValueError(
                f"HeadParams.illumination = {self.illumination!r}: must be one of {', '.join(ILLUMINATIONS)}"
            )
        if self.crop_size < 8:
            raise ValueError(f"HeadParams.crop_size = {self.crop_size}: must be at least 8")
        if self.seg_width < 16:
            raise ValueError(f"HeadParams.seg_width = {self.seg_width}: must be at least 16")
        if self.localise not in ("skin", "none"):
            raise ValueError(f"HeadParams.localise = {self.localise!r}: must be 'skin' or 'none'")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> HeadParams:
        known = {k: d[k] for k in cls.__dataclass_fields__ if k in d}
        return cls(**known)


@dataclass(frozen=True)
class TrackState:
    """The tracker's memory between frames: the last face box (or None) and frames since lost."""

    box: Box | None = None
    misses: int = 0


@dataclass(frozen=True)
class HeadObservation:
    """One frame's result: ``ok`` with a ``crop`` (crop_size^2 float32, zero-mean/unit-var), or a ``reason``."""

    ok: bool
    reason: str
    box: Box | None = None
    crop: np.ndarray | None = None
    face_distance: float | None = None


def kernel_sizes(params: HeadParams, seg_width: int) -> tuple[int, int]:
    """Erosion and dilation square sizes (3.2.3.1/3.2.3.2) scaled to the segmentation width."""
    f = seg_width / params.ref_width
    return max(1, int(round(params.erode_ref * f))), max(3, int(np.ceil(params.dilate_ref * f)))


ILLUMINATIONS = ("none", "log_highpass")


def normalise_crop(
    grey: np.ndarray, size: int | tuple[int, int], illumination: str = "none"
) -> np.ndarray | None:
    """Area-resize a grey patch to size x size (or (width, height)), float32, zero mean, unit variance.

    None if flat.

    ``illumination="log_highpass"`` first removes smooth shading: log(1 + I) minus its
    Gaussian blur (sigma = size / 8), a Retinex-style normalisation, so that a face lit
    from one side is not read as turned (docs/HEAD_METHODS.md).
    """
    wh = (size, size) if isinstance(size, (int, np.integer)) else (int(size[0]), int(size[1]))
    patch: np.ndarray = cv2.resize(grey, wh, interpolation=cv2.INTER_AREA).astype(np.float32)
    if illumination == "log_highpass":
        if float(patch.max() - patch.min()) < 1e-3:
            return None
        lp = np.log1p(patch)
        patch = lp - cv2.GaussianBlur(lp, (0, 0), min(wh) / 8.0)
    elif illumination != "none":
        raise ValueError(f"illumination {illumination!r} is not one of {', '.join(ILLUMINATIONS)}")
    mean, std = cv2.meanStdDev(patch)
    s = float(std[0, 0])
    if s < 1e-3:
        return None
    return (patch - np.float32(mean[0, 0])) * np.float32(1.0 / s)


def _grey(frame: np.ndarray) -> np.ndarray:
    if frame.ndim == 2:
        return frame
    return cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)


def cut_crop(
    frame_bgr: np.ndarray, box: Box, size: int, illumination: str = "none"
) -> np.ndarray | None:
    """The normalised crop of ``box`` (clipped to the frame) from a BGR or grey frame."""
    x, y, w, h = box
    H, W = frame_bgr.shape[:2]
    x0, y0 = max(0, x), max(0, y)
    x1, y1 = min(W, x + w), min(H, y + h)
    if x1 - x0 < 2 or y1 - y0 < 2:
        return None
    return normalise_crop(_grey(frame_bgr[y0:y1, x0:x1]), size, illumination)


def largest_skin_region(mask: np.ndarray, params: HeadParams) -> tuple[Box, int] | None:
    """Erode, dilate, 8-connected labelling, largest component (eq 3-4..3-6); its box and area.

    The component is cut at the shoulders (:func:`head_rows`) when skin-coloured clothes or bare
    shoulders join it below the head.
    """
    e, d = kernel_sizes(params, params.seg_width)
    m = cv2.erode(mask, np.ones((e, e), np.uint8))
    m = cv2.dilate(m, np.ones((d, d), np.uint8))
    n, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
    if n <= 1:
        return None
    areas = stats[1:, cv2.CC_STAT_AREA]
    i = int(np.argmax(areas)) + 1
    x, y, w, h, area = (int(v) for v in stats[i])
    comp = labels[y : y + h, x : x + w] == i
    keep = head_rows(comp.sum(axis=1))
    if keep < h:
        cols = np.flatnonzero(comp[:keep].any(axis=0))
        return (x + int(cols[0]), y, int(cols[-1] - cols[0] + 1), keep), int(comp[:keep].sum())
    return (x, y, w, h), area


def head_rows(widths: np.ndarray, neck: float = 0.8, min_height: float = 0.6) -> int:
    """Rows of a skin region, from its top, that belong to the head and neck (beyond the thesis).

    ``widths`` are the region's skin pixels per row, top first. The head's width is the widest
    row until the region narrows below ``neck`` x that width (the neck), at least ``min_height``
    head widths below the top; the first row after the neck wider than the head starts the
    shoulders (a skin-coloured shirt, bare shoulders) and is cut off with all below it. A
    region that never narrows, or never widens again, keeps every row.
    """
    w = np.asarray(widths, dtype=np.float64)
    if len(w) < 2:
        return len(w)
    rows = np.arange(len(w))
    above = np.concatenate(([0.0], np.maximum.accumulate(w)[:-1]))  # widest row above each row
    necks = np.flatnonzero((above > 0) & (rows >= min_height * above) & (w < neck * above))
    if not necks.size:
        return len(w)
    n = int(necks[0])
    wider = np.flatnonzero(w[n + 1 :] > above[n])
    return n + 1 + int(wider[0]) if wider.size else len(w)


def face_box_from_region(region: Box, scale: float, aspect: float) -> Box:
    """Full-resolution face box from a segmentation-scale region: height capped at aspect * width."""
    x, y, w, h = region
    h = min(h, int(np.ceil(aspect * w)))
    return (
        int(round(x * scale)),
        int(round(y * scale)),
        max(1, int(round(w * scale))),
        max(1, int(round(h * scale))),
    )


def _at_edge(
    box: Box, region: Box, scale: float, wx: int, wy: int, shape: tuple[int, ...], margin: float
) -> bool:
    """Whether the face box or its skin region's top/sides touch the frame's border (within margin)."""
    H, W = shape[:2]
    mx, my = margin * W, margin * H
    x, y, w, h = box
    rx, ry, rw, _ = region
    left = min(x, wx + rx * scale)
    right = max(x + w, wx + (rx + rw) * scale)
    top = min(y, wy + ry * scale)
    return left <= mx or right >= W - mx or top <= my


def smooth_box(last: Box, new: Box, keep: float) -> Box:
    """Tracking: blend the new box with the last one (``keep`` of the last), centre and size separately."""
    lx, ly, lw, lh = last
    nx, ny, nw, nh = new
    w = keep * lw + (1 - keep) * nw
    h = keep * lh + (1 - keep) * nh
    cx = keep * (lx + lw / 2) + (1 - keep) * (nx + nw / 2)
    cy = keep * (ly + lh / 2) + (1 - keep) * (ny + nh / 2)
    return (
        int(round(cx - w / 2)),
        int(round(cy - h / 2)),
        max(1, int(round(w))),
        max(1, int(round(h))),
    )


def box_drift(boxes: Sequence[Box]) -> float:
    """How far the face box's centre travels over a window, in face sizes (beyond the thesis).

    The larger of the centre's horizontal range over the median box width and its vertical
    range over the median box height. A seated user turns or nods the head in place (the
    measured drift of intended motions stays under 0.2); a body that leans or moves out of
    view carries the whole head across the frame, and its yaw then is no intent.
    """
    if len(boxes) < 2:
        return 0.0
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    w, h = float(np.median(b[:, 2])), float(np.median(b[:, 3]))
    if w <= 0 or h <= 0:
        raise ValueError(f"box_drift: face boxes must have a positive size, got median {w} x {h}")
    cx, cy = b[:, 0] + b[:, 2] / 2, b[:, 1] + b[:, 3] / 2
    return float(max(np.ptp(cx) / w, np.ptp(cy) / h))


def _window(box: Box, margin: float, shape: tuple[int, ...]) -> Box:
    x, y, w, h = box
    H, W = shape[:2]
    x0, y0 = max(0, int(x - margin * w)), max(0, int(y - margin * h))
    x1, y1 = min(W, int(x + w + margin * w)), min(H, int(y + h + margin * h))
    return x0, y0, x1 - x0, y1 - y0


def _candidates(box: Box, shift: float) -> list[Box]:
    x, y, w, h = box
    dx, dy = int(round(shift * w)), int(round(shift * h))
    out = [(x + sx, y + sy, w, h) for sx, sy in ((-dx, 0), (dx, 0), (0, -dy), (0, dy))]
    for f in (0.85, 1.15):
        nw, nh = int(round(w * f)), int(round(h * f))
        out.append((x + (w - nw) // 2, y + (h - nh) // 2, nw, nh))
    return out


def observe_head(
    frame_bgr: np.ndarray,
    params: HeadParams,
    track_state: TrackState | None = None,
    face_distance: Callable[[np.ndarray], float] | None = None,
    skin: SkinModel | None = None,
) -> tuple[HeadObservation, TrackState]:
    """Find (or track) the face in one frame and cut its normalised crop (thesis 3.2.3).

    ``face_distance`` maps a crop to its eigenface reconstruction distance (numpy
    reference in training, an ONNX session at run time); with None, or with
    ``params.face_threshold`` None, no verification is done. ``skin`` defaults to the
    fixed Chai & Ngan rule.
    """
    if frame_bgr is None or frame_bgr.size == 0:
        raise ValueError("observe_head: empty frame")
    if frame_bgr.dtype != np.uint8:
        raise ValueError(f"observe_head: frame must be uint8, got {frame_bgr.dtype}")
    state = track_state or TrackState()
    if params.localise == "none":
        H, W = frame_bgr.shape[:2]
        box = (0, 0, W, H)
        crop = cut_crop(frame_bgr, box, params.crop_size, params.illumination)
        if crop is None:
            return HeadObservation(False, "flat_crop", box), state
        return HeadObservation(True, "ok", box, crop), TrackState(box, 0)
    if frame_bgr.ndim != 3 or frame_bgr.shape[2] != 3:
        return HeadObservation(False, "no_colour"), state
    model = skin if skin is not None else default_skin_model()
    H, W = frame_bgr.shape[:2]
    if state.box is not None:
        wx, wy, ww, wh = _window(state.box, params.track_margin, frame_bgr.shape)
    else:
        wx, wy, ww, wh = 0, 0, W, H
    scale = W / params.seg_width  # full pixels per segmentation pixel, same for window and frame
    sw, sh = max(1, int(round(ww / scale))), max(1, int(round(wh / scale)))
    region_img = frame_bgr[wy : wy + wh, wx : wx + ww]
    small = cv2.resize(region_img, (sw, sh), interpolation=cv2.INTER_AREA)
    mask = skin_mask(small, model)
    found = largest_skin_region(mask, params)
    seg_area = (H / scale) * params.seg_width
    fail_reason = "lost" if state.box is not None else "no_skin"
    if found is None or found[1] < params.min_area_frac * seg_area:
        return HeadObservation(False, fail_reason), TrackState(None, state.misses + 1)
    fx, fy, fw, fh = face_box_from_region(found[0], scale, params.box_aspect)
    box = (fx + wx, fy + wy, fw, fh)
    if state.box is not None and params.box_smoothing > 0:
        box = smooth_box(state.box, box, params.box_smoothing)
    if params.edge_margin >= 0 and _at_edge(
        box, found[0], scale, wx, wy, frame_bgr.shape, params.edge_margin
    ):
        # a face cut by the frame's edge gives a crop that changes as it enters or leaves: unsure
        return HeadObservation(False, "at_edge", box), TrackState(None, state.misses + 1)
    crop = cut_crop(frame_bgr, box, params.crop_size, params.illumination)
    if crop is None:
        return HeadObservation(False, "flat_crop", box), TrackState(None, state.misses + 1)
    dist: float | None = None
    if face_distance is not None and params.face_threshold is not None:
        dist = float(face_distance(crop))
        if dist >= params.face_threshold:
            best = (dist, box, crop)
            for cand in _candidates(box, params.scan_shift):
                c = cut_crop(frame_bgr, cand, params.crop_size, params.illumination)
                if c is None:
                    continue
                dc = float(face_distance(c))
                if dc < best[0]:
                    best = (dc, cand, c)
            dist, box, crop = best
            if dist >= params.face_threshold:
                return HeadObservation(False, "not_a_face", box, None, dist), TrackState(
                    None, state.misses + 1
                )
    return HeadObservation(True, "ok", box, crop, dist), TrackState(box, 0)
