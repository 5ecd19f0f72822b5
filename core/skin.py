"""Skin-colour classification (thesis 3.2.1, 3.2.2) applied through one colour lookup table.

Every skin model is plain JSON-able state (``SkinModel.to_dict``) plus a lookup table
built from it: ``lut[b >> s, g >> s, r >> s]`` (``s = 8 - LUT_BITS``) is 1 for skin. The
pure function :func:`skin_mask` quantises a (downscaled) BGR frame and indexes the table,
so the HSV histogram, the AdaBoost discs and the fixed rule all cost the same at run time.

Models (``SkinModel.kind``):

- ``"ycrcb_rule"``: the fixed default needing no training, Chai & Ngan (1999), "Face
  segmentation using skin-color map in videophone applications", IEEE TCSVT 9(4):
  133 <= Cr <= 173 and 77 <= Cb <= 127 (OpenCV's 8-bit YCrCb). The bounds are params.
- ``"hsv_hist"``: eq 3-1. Two 1-D histograms of H and S (100 bins each, H and S scaled to
  [0, 1]) normalised to frequencies; a pixel is skin if both its H bin and its S bin hold
  at least ``threshold`` (a fraction of the skin pixels; the thesis's lambda = 2000 of
  69,601 pixels is 0.0287).
- ``"adaboost"``: eq 3-2, 3-3 and table 3-1. Y is split into intervals; each interval has
  T discs (centre (Cr, Cb), radius r) with weights alpha; a pixel is skin if its Y falls
  in an interval and the alpha-weighted vote of the discs holding it is at least half the
  total alpha of that interval. A Y outside every interval is non-skin.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

#: bits kept per BGR channel in the lookup table (64 levels: 262,144 entries)
LUT_BITS = 6
LUT_LEVELS = 1 << LUT_BITS
SKIN_KINDS = ("ycrcb_rule", "hsv_hist", "adaboost")

#: Chai & Ngan (1999) skin chrominance box in OpenCV 8-bit YCrCb
CHAI_NGAN = {"cr_min": 133.0, "cr_max": 173.0, "cb_min": 77.0, "cb_max": 127.0}


class SkinModelError(ValueError):
    """A skin model whose state is missing a field or holds a wrong value."""


def lut_colours() -> np.ndarray:
    """The BGR colour at the centre of every lookup-table cell, shape (LEVELS**3, 3) uint8."""
    step = 256 // LUT_LEVELS
    levels = (np.arange(LUT_LEVELS) * step + step // 2).astype(np.uint8)
    b, g, r = np.meshgrid(levels, levels, levels, indexing="ij")
    return np.stack([b.ravel(), g.ravel(), r.ravel()], axis=1)


def _ycrcb(bgr: np.ndarray) -> np.ndarray:
    """OpenCV YCrCb of an (N, 3) uint8 BGR array, as float32 (N, 3) [Y, Cr, Cb]."""
    return (
        cv2.cvtColor(bgr.reshape(-1, 1, 3), cv2.COLOR_BGR2YCrCb).reshape(-1, 3).astype(np.float32)
    )


def hsv_bins(bgr: np.ndarray, bins: int = 100) -> tuple[np.ndarray, np.ndarray]:
    """H and S bin indices (eq 3-1) of an (N, 3) uint8 BGR array: H, S scaled to [0, 1)."""
    hsv = (
        cv2.cvtColor(bgr.reshape(-1, 1, 3), cv2.COLOR_BGR2HSV_FULL).reshape(-1, 3).astype(np.int32)
    )
    h_bin = np.minimum(hsv[:, 0] * bins // 256, bins - 1)
    s_bin = np.minimum(hsv[:, 1] * bins // 256, bins - 1)
    return h_bin, s_bin


def classify_pixels(bgr: np.ndarray, kind: str, params: dict[str, Any]) -> np.ndarray:
    """Exact per-pixel skin decision of a model (eq 3-1 / 3-3 / Chai-Ngan) for (N, 3) uint8 BGR."""
    bgr = np.ascontiguousarray(bgr, dtype=np.uint8).reshape(-1, 3)
    if kind == "ycrcb_rule":
        ycc = _ycrcb(bgr)
        cr, cb = ycc[:, 1], ycc[:, 2]
        return (
            (cr >= params["cr_min"])
            & (cr <= params["cr_max"])
            & (cb >= params["cb_min"])
            & (cb <= params["cb_max"])
        )
    if kind == "hsv_hist":
        bins = int(params["bins"])
        h_bin, s_bin = hsv_bins(bgr, bins)
        h_freq = np.asarray(params["h_freq"], dtype=np.float64)
        s_freq = np.asarray(params["s_freq"], dtype=np.float64)
        thr = float(params["threshold"])
        return (h_freq[h_bin] >= thr) & (s_freq[s_bin] >= thr)
    if kind == "adaboost":
        ycc = _ycrcb(bgr)
        y, cr, cb = ycc[:, 0], ycc[:, 1], ycc[:, 2]
        out = np.zeros(len(bgr), dtype=bool)
        for it in params["intervals"]:
            sel = (y >= it["y_min"]) & (y < it["y_max"])
            if not sel.any():
                continue
            discs = np.asarray(it["discs"], dtype=np.float64).reshape(-1, 3)  # cr, cb, r
            alpha = np.asarray(it["alpha"], dtype=np.float64)
            if len(discs) == 0:
                continue
            d2 = (cr[sel, None] - discs[None, :, 0]) ** 2 + (cb[sel, None] - discs[None, :, 1]) ** 2
            votes = (d2 <= discs[None, :, 2] ** 2) @ alpha
            out[sel] = votes >= 0.5 * alpha.sum()
        return out
    raise SkinModelError(f"skin model kind {kind!r} is not one of {', '.join(SKIN_KINDS)}")


def build_lut(kind: str, params: dict[str, Any]) -> np.ndarray:
    """The (LEVELS, LEVELS, LEVELS) uint8 table of a model: the decision at each cell's centre colour."""
    return (
        classify_pixels(lut_colours(), kind, params)
        .astype(np.uint8)
        .reshape(LUT_LEVELS, LUT_LEVELS, LUT_LEVELS)
    )


def _check_params(kind: str, params: dict[str, Any]) -> None:
    need = {
        "ycrcb_rule": ("cr_min", "cr_max", "cb_min", "cb_max"),
        "hsv_hist": ("bins", "h_freq", "s_freq", "threshold"),
        "adaboost": ("intervals",),
    }
    if kind not in need:
        raise SkinModelError(f"skin model kind {kind!r} is not one of {', '.join(SKIN_KINDS)}")
    missing = [k for k in need[kind] if k not in params]
    if missing:
        raise SkinModelError(f"skin model {kind!r} lacks field(s): {', '.join(missing)}")
    if kind == "hsv_hist":
        bins = int(params["bins"])
        for name in ("h_freq", "s_freq"):
            if len(params[name]) != bins:
                raise SkinModelError(
                    f"skin model 'hsv_hist': {name} has {len(params[name])} values, expected bins = {bins}"
                )
    if kind == "adaboost":
        for i, it in enumerate(params["intervals"]):
            for key in ("y_min", "y_max", "discs", "alpha"):
                if key not in it:
                    raise SkinModelError(f"skin model 'adaboost': interval {i} lacks {key!r}")
            if len(it["discs"]) != len(it["alpha"]):
                raise SkinModelError(
                    f"skin model 'adaboost': interval {i} has {len(it['discs'])} discs but {len(it['alpha'])} alphas"
                )


@dataclass(frozen=True)
class SkinModel:
    """A skin model: its kind, its JSON-able params, and the lookup table built from them."""

    kind: str
    params: dict[str, Any]
    lut: np.ndarray = field(repr=False, compare=False)

    @classmethod
    def create(cls, kind: str, params: dict[str, Any]) -> SkinModel:
        """Check the params and build the lookup table."""
        _check_params(kind, params)
        return cls(kind, params, build_lut(kind, params))

    def to_dict(self) -> dict[str, Any]:
        """JSON-able state; :meth:`from_dict` rebuilds the same model."""
        return {"kind": self.kind, "params": self.params}

    @classmethod
    def from_dict(cls, state: dict[str, Any]) -> SkinModel:
        """Rebuild a model saved by :meth:`to_dict`."""
        if not isinstance(state, dict) or "kind" not in state or "params" not in state:
            raise SkinModelError("skin model state must be an object with 'kind' and 'params'")
        return cls.create(str(state["kind"]), dict(state["params"]))


@functools.lru_cache(maxsize=1)
def default_skin_model() -> SkinModel:
    """The fixed Chai & Ngan (1999) YCrCb rule: works before any training (built once, read-only)."""
    model = SkinModel.create("ycrcb_rule", dict(CHAI_NGAN))
    model.lut.setflags(write=False)
    return model


def lut_index(frame_bgr: np.ndarray) -> np.ndarray:
    """Flat lookup-table index of every pixel of a BGR uint8 image (no per-pixel Python)."""
    shift = 8 - LUT_BITS
    q = frame_bgr >> shift
    idx = q[..., 0].astype(np.int32) << (2 * LUT_BITS)
    idx |= q[..., 1].astype(np.int32) << LUT_BITS
    idx |= q[..., 2]
    return idx


def skin_mask(frame_bgr: np.ndarray, model: SkinModel) -> np.ndarray:
    """Binary skin mask (uint8, 1 = skin) of a BGR uint8 frame through the model's table (3.2.1/3.2.2)."""
    if frame_bgr.ndim != 3 or frame_bgr.shape[2] != 3 or frame_bgr.dtype != np.uint8:
        raise ValueError(
            f"skin_mask needs an HxWx3 uint8 BGR image, got shape {frame_bgr.shape} dtype {frame_bgr.dtype}"
        )
    return model.lut.reshape(-1)[lut_index(frame_bgr)]
