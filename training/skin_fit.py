"""Fitting the skin models (thesis 3.2.1 eq 3-1, 3.2.2 eq 3-2/3-3, table 3-1) from labelled pixels.

Pixels come from frames.csv rows with a ``mask`` (non-zero = skin); background pixels are
used as negatives, which the thesis did not have: they pick the HSV threshold and make
the AdaBoost discs a two-class boosting problem.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from wheelintent.core.skin import SkinModel, classify_pixels, hsv_bins

#: the thesis's lambda = 2000 of 69,601 skin pixels, as a fraction
THESIS_HSV_THRESHOLD = 2000.0 / 69601.0


def sample_pixels(
    images: Sequence[np.ndarray], masks: Sequence[np.ndarray], per_image: int = 400, seed: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """Up to ``per_image`` skin and as many background BGR pixels from each (image, mask) pair."""
    rng = np.random.default_rng(seed)
    skin, bg = [], []
    for img, mask in zip(images, masks, strict=True):
        if img.shape[:2] != mask.shape[:2]:
            raise ValueError(
                f"sample_pixels: mask {mask.shape[:2]} and image {img.shape[:2]} differ in size"
            )
        flat = img.reshape(-1, 3)
        m = (mask.reshape(-1) if mask.ndim == 2 else mask[..., 0].reshape(-1)) > 0
        for sel, out in ((np.flatnonzero(m), skin), (np.flatnonzero(~m), bg)):
            if len(sel):
                out.append(flat[rng.choice(sel, size=min(per_image, len(sel)), replace=False)])
    if not skin:
        raise ValueError("sample_pixels: the masks hold no skin pixels")
    return np.concatenate(skin), (np.concatenate(bg) if bg else np.zeros((0, 3), np.uint8))


def balanced_accuracy(pred: np.ndarray, skin_n: int) -> float:
    """Mean of the skin and background recall, the first skin_n predictions being skin."""
    tpr = float(pred[:skin_n].mean()) if skin_n else 0.0
    tnr = float((~pred[skin_n:]).mean()) if len(pred) > skin_n else 0.0
    return 0.5 * (tpr + tnr)


def fit_hsv_hist(
    skin: np.ndarray, background: np.ndarray | None = None, bins: int = 100
) -> SkinModel:
    """Eq 3-1: H and S histograms of the skin pixels as frequencies; the threshold from the
    negatives.

    With background pixels the normalised threshold maximises balanced accuracy on the
    training pixels; without, it is the thesis's 2000 / 69,601.
    """
    h_bin, s_bin = hsv_bins(skin, bins)
    h_freq = np.bincount(h_bin, minlength=bins) / len(skin)
    s_freq = np.bincount(s_bin, minlength=bins) / len(skin)
    threshold = THESIS_HSV_THRESHOLD
    if background is not None and len(background):
        hb, sb = hsv_bins(background, bins)
        hs, ss = h_freq[h_bin], s_freq[s_bin]
        hbg, sbg = h_freq[hb], s_freq[sb]
        best = -1.0
        for t in np.unique(
            np.concatenate(
                [np.quantile(np.minimum(hs, ss), np.linspace(0, 0.2, 41)), [THESIS_HSV_THRESHOLD]]
            )
        ):
            acc = 0.5 * (np.mean((hs >= t) & (ss >= t)) + np.mean(~((hbg >= t) & (sbg >= t))))
            if acc > best:
                best, threshold = acc, float(t)
    params = {
        "bins": bins,
        "h_freq": [float(v) for v in h_freq],
        "s_freq": [float(v) for v in s_freq],
        "threshold": threshold,
    }
    return SkinModel.create("hsv_hist", params)


def _best_disc(
    crcb: np.ndarray, y: np.ndarray, w: np.ndarray, centres: np.ndarray
) -> tuple[float, float, float, float]:
    """The disc (cr, cb, r) with the lowest weighted error (eq 3-2: inside = skin) among candidate
    centres."""
    best = (np.inf, 0.0, 0.0, 0.0)
    signed = np.where(y, -w, w)  # entering the disc: skin lowers the error, background raises it
    base = float(w[y].sum())  # error with an empty disc: every skin pixel missed
    for c in centres:
        d = np.hypot(crcb[:, 0] - c[0], crcb[:, 1] - c[1])
        order = np.argsort(d, kind="stable")
        err = base + np.cumsum(signed[order])
        j = int(np.argmin(err))
        if err[j] < best[0]:
            r = float(d[order[j]]) + 1e-3
            best = (float(err[j]), float(c[0]), float(c[1]), r)
    return best


def fit_adaboost(
    skin: np.ndarray,
    background: np.ndarray | None = None,
    intervals: int = 4,
    rounds: int = 8,
    n_centres: int = 48,
    seed: int = 0,
) -> SkinModel:
    """Table 3-1: per Y interval, T rounds of discrete AdaBoost over discs in (Cr, Cb) (eq 3-2,
    3-3).

    Intervals are Y quantiles of the skin pixels (so a Y outside the skin's range is
    non-skin). Each round the disc with the least weighted error is chosen among
    candidate centres drawn from the weighted skin pixels; alpha_t = 1/2 log((1-e)/e).
    """
    rng = np.random.default_rng(seed)
    ycc_s = (
        cv2.cvtColor(skin.reshape(-1, 1, 3), cv2.COLOR_BGR2YCrCb).reshape(-1, 3).astype(np.float64)
    )
    bg = background if background is not None else np.zeros((0, 3), np.uint8)
    ycc_b = (
        cv2.cvtColor(bg.reshape(-1, 1, 3), cv2.COLOR_BGR2YCrCb).reshape(-1, 3).astype(np.float64)
        if len(bg)
        else np.zeros((0, 3))
    )
    edges = np.quantile(ycc_s[:, 0], np.linspace(0.0, 1.0, intervals + 1))
    edges[0] -= 1e-6
    edges[-1] += 1e-6
    out = []
    for k in range(intervals):
        lo, hi = float(edges[k]), float(edges[k + 1])
        s_sel = ycc_s[(ycc_s[:, 0] >= lo) & (ycc_s[:, 0] < hi)]
        b_sel = ycc_b[(ycc_b[:, 0] >= lo) & (ycc_b[:, 0] < hi)] if len(ycc_b) else ycc_b
        if len(s_sel) == 0:
            continue
        crcb = np.concatenate([s_sel[:, 1:], b_sel[:, 1:]]) if len(b_sel) else s_sel[:, 1:]
        y = np.concatenate([np.ones(len(s_sel), bool), np.zeros(len(b_sel), bool)])
        # table 3-1: weights 1/n, balanced between the two classes when negatives exist
        w = (
            np.where(y, 0.5 / len(s_sel), 0.5 / max(len(b_sel), 1))
            if len(b_sel)
            else np.full(len(y), 1.0 / len(y))
        )
        discs, alphas = [], []
        for _ in range(rounds):
            w = w / w.sum()
            ps = w[y] / w[y].sum()
            cand = s_sel[rng.choice(len(s_sel), size=min(n_centres, len(s_sel)), p=ps), 1:]
            cand = np.vstack([cand, (ps[:, None] * s_sel[:, 1:]).sum(axis=0)])
            err, cr, cb, r = _best_disc(crcb, y, w, cand)
            err = float(np.clip(err, 1e-6, 1 - 1e-6))
            if err >= 0.5:
                break
            alpha = 0.5 * np.log((1 - err) / err)
            inside = np.hypot(crcb[:, 0] - cr, crcb[:, 1] - cb) <= r
            w = w * np.exp(np.where(inside == y, -alpha, alpha))
            discs.append([cr, cb, r])
            alphas.append(float(alpha))
        if discs:
            out.append({"y_min": lo, "y_max": hi, "discs": discs, "alpha": alphas})
    if not out:
        raise ValueError("fit_adaboost: no interval could be trained")
    return SkinModel.create("adaboost", {"intervals": out})


def evaluate_skin(model: SkinModel, skin: np.ndarray, background: np.ndarray) -> dict[str, float]:
    """True-positive rate, true-negative rate and balanced accuracy of a model on labelled
    pixels."""
    pred = classify_pixels(np.concatenate([skin, background]), model.kind, model.params)
    return {
        "tpr": float(pred[: len(skin)].mean()),
        "tnr": float((~pred[len(skin) :]).mean()) if len(background) else float("nan"),
        "balanced_accuracy": balanced_accuracy(pred, len(skin)),
    }


def box_pixels(
    image: np.ndarray, box: tuple[int, int, int, int], per_image: int = 400, seed: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """Weak pixel labels from a head box when no mask exists: cheeks/nose as skin, far background as
    not.

    Skin: the box's central 40% of width and rows 40-75% of its height (cheeks, nose;
    eyes and mouth are the few wrong labels). Background: pixels outside the box grown
    by 25%, except the band below it (the neck). Documented in docs/HEAD_METHODS.md.
    """
    h_img, w_img = image.shape[:2]
    x, y, w, h = box
    mask = np.full((h_img, w_img), 128, np.uint8)  # 128 = unlabelled
    gx, gy = int(0.25 * w), int(0.25 * h)
    bg = np.ones((h_img, w_img), bool)
    bg[max(0, y - gy) : y + h + gy, max(0, x - gx) : x + w + gx] = False
    bg[y:, max(0, x - gx) : x + w + gx] = False  # neck and shoulders below the head
    mask[bg] = 0
    mask[y + int(0.40 * h) : y + int(0.75 * h), x + int(0.30 * w) : x + int(0.70 * w)] = 255
    rng = np.random.default_rng(seed)
    flat = image.reshape(-1, 3)
    m = mask.reshape(-1)
    out = []
    for value in (255, 0):
        sel = np.flatnonzero(m == value)
        out.append(
            flat[rng.choice(sel, size=min(per_image, len(sel)), replace=False)]
            if len(sel)
            else np.zeros((0, 3), np.uint8)
        )
    return out[0], out[1]
