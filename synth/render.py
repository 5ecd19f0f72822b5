"""A small vectorised z-buffer triangle rasteriser and shading helpers (numpy only).

Meshes are projected with a pinhole camera; each triangle is rasterised at pixel centres
over its bounding box, the nearest fragment per pixel wins, and per-pixel attributes
(normals, texture coordinates, local positions) come from barycentric interpolation.
This is the renderer behind the synthetic heads and hands; it is not from the thesis.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np


@dataclass(frozen=True)
class Camera:
    """A pinhole camera at the origin looking down -z (world y up, x right)."""

    focal: float
    cx: float
    cy: float

    def project(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project world points (N,3) to pixel coordinates (N,2) and depths (N,) (pinhole model)."""
        depth = -pts[:, 2]
        depth = np.maximum(depth, 1e-3)
        x = self.cx + self.focal * pts[:, 0] / depth
        y = self.cy - self.focal * pts[:, 1] / depth
        return np.stack([x, y], axis=1), depth


@dataclass
class Fragments:
    """The winning fragment per pixel of a region: triangle index (-1 = none) and barycentrics."""

    x0: int
    y0: int
    tri: np.ndarray  # (h, w) int32, -1 where empty
    bary: np.ndarray  # (h, w, 3) float32

    @property
    def mask(self) -> np.ndarray:
        return self.tri >= 0

    def interpolate(self, tris: np.ndarray, attr: np.ndarray) -> np.ndarray:
        """Interpolate per-vertex attributes (N,C) at the covered pixels; returns (K,C) in mask order."""
        idx = np.flatnonzero(self.tri.ravel() >= 0)
        t = np.take(tris, self.tri.ravel()[idx], axis=0)
        b = self.bary.reshape(-1, 3)[idx]
        attr = np.asarray(attr, np.float32)
        out = np.take(attr, t[:, 0], axis=0) * b[:, 0:1]
        out += np.take(attr, t[:, 1], axis=0) * b[:, 1:2]
        out += np.take(attr, t[:, 2], axis=0) * b[:, 2:3]
        return out


_EXACT = 4  # boxes up to this many pixels a side are evaluated at their exact size
_KEY_MAX = np.iinfo(np.int64).max


@lru_cache(maxsize=256)
def _offsets(sx: int, sy: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Pixel offsets (ox, oy as int64, then as float32 rows) of an sx x sy box, row by row."""
    oy, ox = np.divmod(np.arange(sx * sy, dtype=np.int64), sx)
    return ox, oy, ox.astype(np.float32)[None, :], oy.astype(np.float32)[None, :]


def rasterize(
    xy: np.ndarray,
    depth: np.ndarray,
    tris: np.ndarray,
    box: tuple[int, int, int, int],
    cull_back: bool = True,
) -> Fragments:
    """Rasterise triangles into the pixel box (x0, y0, w, h) with a z-buffer (nearest wins).

    Front-facing triangles have a positive signed area in image coordinates (y down).
    Triangles are grouped by the size of their pixel box and tested at every pixel centre
    of it; the z-buffer keeps, per pixel, the smallest (quantised depth, triangle) key.
    """
    x0, y0, bw, bh = box
    X = np.ascontiguousarray(xy[:, 0], dtype=np.float32)
    Y = np.ascontiguousarray(xy[:, 1], dtype=np.float32)
    i0, i1, i2 = tris[:, 0], tris[:, 1], tris[:, 2]
    ax, ay, bx, by, cx, cy = X[i0], Y[i0], X[i1], Y[i1], X[i2], Y[i2]
    area = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
    keep = (
        area > 1e-6 if cull_back else np.abs(area) > 1e-6
    )  # (px^2; float32: no smaller area holds a pixel)
    # only triangles that face the camera and touch the box go on
    keep &= (np.maximum(np.maximum(ax, bx), cx) >= x0) & (
        np.minimum(np.minimum(ax, bx), cx) <= x0 + bw - 1
    )
    keep &= (np.maximum(np.maximum(ay, by), cy) >= y0) & (
        np.minimum(np.minimum(ay, by), cy) <= y0 + bh - 1
    )
    idx = np.flatnonzero(keep)
    ax, ay, bx, by, cx, cy = ax[idx], ay[idx], bx[idx], by[idx], cx[idx], cy[idx]
    xmin = np.maximum(np.ceil(np.minimum(np.minimum(ax, bx), cx)), x0)
    xmax = np.minimum(np.floor(np.maximum(np.maximum(ax, bx), cx)), x0 + bw - 1)
    ymin = np.maximum(np.ceil(np.minimum(np.minimum(ay, by), cy)), y0)
    ymax = np.minimum(np.floor(np.maximum(np.maximum(ay, by), cy)), y0 + bh - 1)
    ok_t = (xmax >= xmin) & (ymax >= ymin)  # the box holds a pixel centre
    empty = Fragments(x0, y0, np.full((bh, bw), -1, np.int32), np.zeros((bh, bw, 3), np.float32))
    if not ok_t.any():
        return empty
    if not ok_t.all():
        sel = np.flatnonzero(ok_t)
        idx, ax, ay, bx, by, cx, cy = idx[sel], ax[sel], ay[sel], bx[sel], by[sel], cx[sel], cy[sel]
        xmin, xmax, ymin, ymax = xmin[sel], xmax[sel], ymin[sel], ymax[sel]
    xmin, xmax = xmin.astype(np.int64), xmax.astype(np.int64)
    ymin, ymax = ymin.astype(np.int64), ymax.astype(np.int64)
    den = (by - cy) * (ax - cx) + (cx - bx) * (ay - cy)
    a0 = (by - cy) / den
    b0 = (cx - bx) / den
    a1 = (cy - ay) / den
    b1 = (ax - cx) / den
    fx = xmin - cx
    fy = ymin - cy
    c0 = a0 * fx + b0 * fy
    c1 = a1 * fx + b1 * fy
    z0, z1, z2 = depth[tris[idx, 0]], depth[tris[idx, 1]], depth[tris[idx, 2]]
    # per triangle, rows (l0, l1, z) = coefficients . (ox, oy, 1) at pixel offset (ox, oy) from its box corner
    coef = (
        np.stack(
            [
                a0,
                b0,
                c0,
                a1,
                b1,
                c1,
                a0 * (z0 - z2) + a1 * (z1 - z2),
                b0 * (z0 - z2) + b1 * (z1 - z2),
                c0 * (z0 - z2) + c1 * (z1 - z2) + z2,
            ],
            axis=1,
        )
        .astype(np.float32)
        .reshape(-1, 3, 3)
    )
    wx = xmax - xmin + 1
    wy = ymax - ymin + 1
    # group triangles by the size of their pixel box: exact up to _EXACT px, powers of two beyond
    gx = np.where(wx <= _EXACT, wx, _EXACT + np.ceil(np.log2(np.maximum(wx, 1))).astype(np.int64))
    gy = np.where(wy <= _EXACT, wy, _EXACT + np.ceil(np.log2(np.maximum(wy, 1))).astype(np.int64))
    key = (gx * 256 + gy).astype(np.int16)  # small keys: numpy's stable sort is a radix sort
    order_t = np.argsort(key, kind="stable")
    ks = key[order_t]
    starts = np.flatnonzero(np.r_[True, ks[1:] != ks[:-1]])
    ends = np.r_[starts[1:], ks.size]
    eps = np.float32(-1e-5)
    one = np.float32(1.0) - eps
    pix_all, tri_all, z_all = [], [], []
    for st, en in zip(starts, ends, strict=True):
        loc = order_t[st:en]
        kx, ky = divmod(int(ks[st]), 256)
        sx = kx if kx <= _EXACT else 1 << (kx - _EXACT)
        sy = ky if ky <= _EXACT else 1 << (ky - _EXACT)
        ox, oy, oxf, oyf = _offsets(sx, sy)
        k = coef[loc]
        l0 = k[:, 0, 0:1] * oxf + k[:, 0, 1:2] * oyf + k[:, 0, 2:3]
        l1 = k[:, 1, 0:1] * oxf + k[:, 1, 1:2] * oyf + k[:, 1, 2:3]
        ok = (l0 >= eps) & (l1 >= eps) & (l0 + l1 <= one)
        if kx > _EXACT or ky > _EXACT:
            ok &= (ox[None, :] < wx[loc, None]) & (oy[None, :] < wy[loc, None])
        r, c = np.nonzero(ok)
        if r.size == 0:
            continue
        lr = loc[r]
        kz = k[r, 2]
        z_all.append(kz[:, 0] * oxf[0, c] + kz[:, 1] * oyf[0, c] + kz[:, 2])
        pix_all.append((ymin[lr] + oy[c] - y0) * bw + (xmin[lr] + ox[c] - x0))
        tri_all.append(lr)
    if not pix_all:
        return empty
    pix = np.concatenate(pix_all)
    z = np.concatenate(z_all)
    t = np.concatenate(tri_all)
    zq = ((z - z.min()) / max(float(z.max() - z.min()), 1e-9) * (2**24 - 1)).astype(np.int64)
    # z-buffer: per pixel, the smallest (depth, triangle) key wins
    buf = np.full(bh * bw, _KEY_MAX, np.int64)
    np.minimum.at(buf, pix, (zq << 32) | t)
    hit = np.flatnonzero(buf != _KEY_MAX)
    win = (buf[hit] & 0xFFFFFFFF).astype(np.int64)
    tri_buf = np.full(bh * bw, -1, np.int32)
    tri_buf[hit] = idx[win].astype(np.int32)
    # barycentrics of the winner, evaluated at the pixel
    py, px = np.divmod(hit, bw)
    ox = (px + x0 - xmin[win]).astype(np.float32)
    oy = (py + y0 - ymin[win]).astype(np.float32)
    k = coef[win]
    bary = np.zeros((bh * bw, 3), np.float32)
    l0 = k[:, 0, 0] * ox + k[:, 0, 1] * oy + k[:, 0, 2]
    l1 = k[:, 1, 0] * ox + k[:, 1, 1] * oy + k[:, 1, 2]
    bary[hit, 0] = l0
    bary[hit, 1] = l1
    bary[hit, 2] = 1.0 - l0 - l1
    return Fragments(x0, y0, tri_buf.reshape(bh, bw), bary.reshape(bh, bw, 3))


def grid_triangles(rows: int, cols: int, flip: bool = False) -> np.ndarray:
    """Triangles (2(rows-1)(cols-1), 3) of a rows x cols vertex grid, vertex id = r*cols + c."""
    r, c = np.meshgrid(np.arange(rows - 1), np.arange(cols - 1), indexing="ij")
    v00 = (r * cols + c).ravel()
    v01 = v00 + 1
    v10 = v00 + cols
    v11 = v10 + 1
    t = np.concatenate([np.stack([v00, v10, v01], 1), np.stack([v01, v10, v11], 1)])
    if flip:
        t = t[:, ::-1]
    return np.ascontiguousarray(t, dtype=np.int64)


def grid_normals(p: np.ndarray, outward_hint: np.ndarray | None = None) -> np.ndarray:
    """Unit normals of a parametric surface sampled on a grid (R,C,3) from its two tangents."""
    du = np.gradient(p, axis=1)
    dv = np.gradient(p, axis=0)
    n = np.cross(du, dv)
    ln = np.linalg.norm(n, axis=-1, keepdims=True)
    n = n / np.maximum(ln, 1e-9)
    if outward_hint is not None:
        s = np.sign(np.sum(n * outward_hint, axis=-1, keepdims=True))
        s[s == 0] = 1
        n = n * s
    return n


_SRGB_LUT_SIZE = 1 << 16


def _srgb_table() -> np.ndarray:
    """8-bit encoding of 65,536 evenly spaced linear values (gamma 1/2.2), the table behind srgb_encode."""
    lin = np.arange(_SRGB_LUT_SIZE, dtype=np.float64) / (_SRGB_LUT_SIZE - 1)
    return np.clip(np.power(lin, 1 / 2.2) * 255.0 + 0.5, 0, 255).astype(np.uint8)


_SRGB = _srgb_table()


def srgb_encode(lin: np.ndarray) -> np.ndarray:
    """Linear light in [0,1] to 8-bit sRGB-like values (gamma 1/2.2), through a 16-bit lookup table."""
    idx = np.clip(
        np.asarray(lin, np.float32) * np.float32(_SRGB_LUT_SIZE - 1) + np.float32(0.5),
        0,
        _SRGB_LUT_SIZE - 1,
    )
    return _SRGB[idx.astype(np.uint16)]


def srgb_decode(v: np.ndarray) -> np.ndarray:
    """8-bit sRGB-like values to linear light in [0,1] (gamma 2.2)."""
    return np.power(np.asarray(v, dtype=np.float32) / 255.0, 2.2)


def shade(
    albedo: np.ndarray,
    normal: np.ndarray,
    view: np.ndarray,
    light_dir: np.ndarray,
    light_rgb: np.ndarray,
    ambient_rgb: np.ndarray,
    ao: np.ndarray,
    spec: np.ndarray,
    shininess: float | np.ndarray = 24.0,
    wrap: float = 0.35,
    lit: np.ndarray | None = None,
) -> np.ndarray:
    """Wrapped-Lambert diffuse + Blinn-Phong specular + ambient with occlusion, linear RGB (K,3).

    ``lit`` (K,) in [0,1] scales the direct light: 0 where a pixel is in a cast shadow.
    """
    light_dir = np.asarray(light_dir, np.float32)
    ndl = normal @ light_dir
    diff = np.clip((ndl + wrap) / (1.0 + wrap), 0.0, 1.0)
    h = light_dir[None, :] + view
    hn = np.sqrt(np.einsum("ij,ij->i", h, h))
    ndh = np.clip(np.einsum("ij,ij->i", normal, h) / np.maximum(hn, 1e-6), 0.0, 1.0)
    sp = np.power(ndh, shininess) * spec * (ndl > 0)
    if lit is not None:
        diff = diff * lit
        sp = sp * lit
    a = ao[:, None]
    direct = diff[:, None] * (0.55 + 0.45 * a)
    return (
        albedo * (ambient_rgb[None, :] * a + light_rgb[None, :] * direct)
        + sp[:, None] * light_rgb[None, :]
    )


def light_frame(light_dir: np.ndarray) -> np.ndarray:
    """Rows x, y, z of a right-handed frame whose z points at the light (a camera looking along -z from it)."""
    z = np.asarray(light_dir, np.float64)
    z = z / np.linalg.norm(z)
    up = np.array([0.0, 1.0, 0.0]) if abs(z[1]) < 0.95 else np.array([1.0, 0.0, 0.0])
    x = np.cross(up, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.stack([x, y, z]).astype(np.float32)


def shadow_factor(
    verts: np.ndarray,
    tris: np.ndarray,
    points: np.ndarray,
    light_dir: np.ndarray,
    normals: np.ndarray | None = None,
    texel_cm: float = 0.18,
    bias_cm: float = 0.25,
) -> np.ndarray:
    """Fraction of direct light reaching each point (K,) from a directional light: a shadow map.

    The mesh is rasterised orthographically from the light into a depth map; a point
    farther from the light than the map's nearest surface (plus ``bias_cm``) is in shadow.
    Four taps a texel apart soften the edge (percentage-closer filtering). Points are
    pushed out along their ``normals`` and the bias grows at grazing light, against acne.
    """
    fr_ = light_frame(light_dir)
    lv = verts @ fr_.T
    bias = np.full(len(points), bias_cm, np.float32)
    if normals is not None:
        ndl = np.clip(normals @ np.asarray(light_dir, np.float32), 0.05, 1.0)
        points = points + normals * 0.35
        bias = bias + 0.25 * np.sqrt(1 - ndl * ndl) / ndl
    lp = points @ fr_.T
    lo = lv[:, :2].min(axis=0) - 2 * texel_cm
    hi = lv[:, :2].max(axis=0) + 2 * texel_cm
    w = int(np.ceil((hi[0] - lo[0]) / texel_cm)) + 1
    h = int(np.ceil((hi[1] - lo[1]) / texel_cm)) + 1
    if w * h > 4_000_000 or w < 2 or h < 2:
        return np.ones(len(points), np.float32)

    def tex(q: np.ndarray) -> np.ndarray:
        return np.stack(
            [(q[:, 0] - lo[0]) / texel_cm, (hi[1] - q[:, 1]) / texel_cm], axis=1
        ).astype(np.float32)

    dist = -lv[:, 2]  # distance along the light's rays (smaller = nearer the light)
    frag = rasterize(tex(lv), dist.astype(np.float32), tris, (0, 0, w, h))
    depth = np.full((h, w), np.inf, np.float32)
    depth[frag.mask] = frag.interpolate(tris, dist[:, None])[:, 0]
    tp = tex(lp)
    pd = -lp[:, 2]
    lit = np.zeros(len(points), np.float32)
    for dx, dy in ((-0.5, -0.5), (0.5, -0.5), (-0.5, 0.5), (0.5, 0.5)):
        xi = np.clip(np.round(tp[:, 0] + dx).astype(np.int64), 0, w - 1)
        yi = np.clip(np.round(tp[:, 1] + dy).astype(np.int64), 0, h - 1)
        lit += (pd <= depth[yi, xi] + bias).astype(np.float32)
    return lit / 4.0


def motion_kernel(streak: tuple[float, float]) -> np.ndarray | None:
    """A normalised line kernel for a linear motion-blur streak (dx, dy) in px; None when under half a pixel."""
    dx, dy = (float(v) for v in streak)
    n = float(np.hypot(dx, dy))
    if n < 0.5:
        return None
    r = int(np.ceil(n / 2)) + 1
    k = np.zeros((2 * r + 1, 2 * r + 1), np.float32)
    p0 = (int(round((r - dx / 2) * 8)), int(round((r - dy / 2) * 8)))
    p1 = (int(round((r + dx / 2) * 8)), int(round((r + dy / 2) * 8)))
    cv2.line(k, p0, p1, 1.0, 1, cv2.LINE_AA, shift=3)
    return k / max(float(k.sum()), 1e-6)


def coverage_layer(
    mask: np.ndarray, rgb: np.ndarray, blur_sigma: float, streak: tuple[float, float] = (0.0, 0.0)
) -> tuple[np.ndarray, np.ndarray]:
    """Premultiplied BGR layer and coverage (float32) of shaded pixels (``rgb`` at the True cells of ``mask``).

    The layer and its coverage are blurred together (lens blur ``blur_sigma``, then the
    motion ``streak`` of the exposure), so edges blend into whatever lies behind.
    """
    layer = np.zeros((*mask.shape, 3), np.float32)
    layer[mask] = rgb[:, ::-1]
    cov = mask.astype(np.float32)
    if blur_sigma > 0:
        layer = cv2.GaussianBlur(layer, (0, 0), blur_sigma)
        cov = cv2.GaussianBlur(cov, (0, 0), blur_sigma)
    k = motion_kernel(streak)
    if k is not None:
        layer = cv2.filter2D(layer, -1, k, borderType=cv2.BORDER_CONSTANT)
        cov = cv2.filter2D(cov, -1, k, borderType=cv2.BORDER_CONSTANT)
    return layer, np.clip(cov, 0, 1)


def composite(
    region: np.ndarray, mask: np.ndarray, rgb: np.ndarray, blur_sigma: float
) -> tuple[np.ndarray, np.ndarray]:
    """Lay shaded pixels (``rgb`` for the True cells of ``mask``, RGB order) over a float BGR region.

    With ``blur_sigma`` > 0 the layer and its coverage are blurred together (optics), so the
    edge blends into the background. Returns the new region and the coverage in [0, 1].
    """
    layer, cov = coverage_layer(mask, rgb, blur_sigma)
    return region * (1 - cov[..., None]) + layer, cov


def pixel_box(px: np.ndarray, x0: int, y0: int) -> tuple[int, int, int, int] | None:
    """Frame box (x, y, w, h) of the True pixels of a region mask whose corner is (x0, y0); None if none."""
    ys = np.flatnonzero(px.any(axis=1))
    if not ys.size:
        return None
    xs = np.flatnonzero(px.any(axis=0))
    return int(xs[0] + x0), int(ys[0] + y0), int(xs[-1] - xs[0] + 1), int(ys[-1] - ys[0] + 1)


def visible_fraction(xy: np.ndarray, w: int, h: int) -> float:
    """Fraction of the projected points' bounding box (n, 2) that lies inside a w x h frame."""
    full = (xy[:, 0].max() - xy[:, 0].min()) * (xy[:, 1].max() - xy[:, 1].min())
    inside = (np.clip(xy[:, 0].max(), 0, w) - np.clip(xy[:, 0].min(), 0, w)) * (
        np.clip(xy[:, 1].max(), 0, h) - np.clip(xy[:, 1].min(), 0, h)
    )
    return float(np.clip(inside / max(full, 1e-6), 0, 1))
