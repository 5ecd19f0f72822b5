"""A 3-D head: a smooth signed-distance composite turned into a textured star-shaped mesh.

Head-local frame, centimetres: origin near the centre of the head at eye level, ``y`` up,
``z`` out of the face, ``x`` towards the subject's own left (the image's right when the
head faces the camera). The surface is the smooth union of ellipsoids (cranium, face,
jaw, chin, cheekbones, brow ridge, nose, lips, ears, eyeballs) with carved eye sockets;
since a head is star-shaped about its centre, it is sampled along rays from the centre
into a (theta, phi) grid mesh. Hair adds thickness over the scalp. Albedo (skin with
mottling and redness, brows, lips, eyes, hair, stubble) is baked into an equirectangular
texture; ambient occlusion comes from the distance field.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from wheelintent.synth.render import grid_normals, grid_triangles
from wheelintent.synth.subjects import Subject

GRID_STEP_DEG = 1.5
TEX_W, TEX_H = 1024, 512


def _ellipsoid(
    p: np.ndarray,
    c: tuple[float, float, float],
    r: tuple[float, float, float],
    rot: np.ndarray | None = None,
) -> np.ndarray:
    """Approximate signed distance to an ellipsoid (Quilez's bound k0(k0-1)/k1)."""
    q = p - np.asarray(c, dtype=np.float32)
    if rot is not None:
        q = q @ rot
    x, y, z = q[..., 0], q[..., 1], q[..., 2]
    rx, ry, rz = (float(v) for v in r)
    x1, y1, z1 = x / rx, y / ry, z / rz
    k0 = np.sqrt(x1 * x1 + y1 * y1 + z1 * z1)
    x1, y1, z1 = x1 / rx, y1 / ry, z1 / rz
    k1 = np.sqrt(x1 * x1 + y1 * y1 + z1 * z1)
    return k0 * (k0 - 1.0) / np.maximum(k1, 1e-6)


def _smin(a: np.ndarray, b: np.ndarray, k: float) -> np.ndarray:
    """Polynomial smooth minimum (smooth union of two distance fields)."""
    h = np.clip(0.5 + 0.5 * (b - a) / k, 0.0, 1.0)
    return b * (1 - h) + a * h - k * h * (1 - h)


def _smax(a: np.ndarray, b: np.ndarray, k: float) -> np.ndarray:
    """Polynomial smooth maximum (smooth intersection / subtraction)."""
    return -_smin(-a, -b, k)


def _rx(deg: float) -> np.ndarray:
    """Rotation matrix about x (for row vectors: q @ R rotates by -deg)."""
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=np.float32)


def _rz(deg: float) -> np.ndarray:
    """Rotation matrix about z."""
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], dtype=np.float32)


@dataclass(frozen=True)
class HeadGeometry:
    """Landmarks of a subject's head in the head-local frame (cm)."""

    eye_l: tuple[float, float, float]  # subject's left eyeball centre (x > 0)
    eye_r: tuple[float, float, float]
    eye_radius: float
    nose_tip: tuple[float, float, float]
    mouth: tuple[float, float, float]
    mouth_half_width: float
    brow_y: float
    chin_y: float


def geometry(s: Subject) -> HeadGeometry:
    """Landmark positions for a subject."""
    ex = 3.15 * s.eye_spacing * s.head_width
    return HeadGeometry(
        eye_l=(ex, 0.9, 6.55 * s.head_depth),
        eye_r=(-ex, 0.9, 6.55 * s.head_depth),
        eye_radius=1.2 * s.eye_size,
        nose_tip=(
            0.0,
            -2.55 * s.nose_length,
            (9.1 + 1.4 * (s.nose_projection - 1)) * s.head_depth + 0.9,
        ),
        mouth=(0.0, -4.95 * s.head_height, 8.2 * s.head_depth),
        mouth_half_width=2.3 * s.mouth_width,
        brow_y=2.35 * s.brow_height,
        chin_y=-9.4 * s.head_height * s.chin**0.3,
    )


def eye_aperture(
    x: np.ndarray, g: HeadGeometry, s: Subject, blink: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Upper and lower lid heights (y, cm) at mirrored x of the eye opening; blink 1 closes it."""
    ex, ey, _ = g.eye_l
    hw = 1.45 * s.eye_size
    xe = (x - ex) / hw
    bump = 1.0 - xe * xe
    yu = ey + 0.05 + 0.42 * s.eye_size * bump + 0.07 * xe
    yl = ey - 0.08 - 0.30 * s.eye_size * bump + 0.04 * xe
    if blink:
        yu = yu - blink * (yu - yl - 0.02)
    return yu, yl


def head_sdf(p: np.ndarray, s: Subject) -> np.ndarray:
    """Signed distance (cm) of points (...,3) to the subject's bare head surface (no hair)."""
    w, hh, d = s.head_width, s.head_height, s.head_depth
    g = geometry(s)
    cran = _ellipsoid(p, (0, 2.3 * hh, -0.9 * d), (7.3 * w, 8.4 * hh, 9.5 * d))
    face = _ellipsoid(p, (0, -1.4 * hh, 2.6 * d), (6.5 * w, 6.4 * hh, 6.4 * d))
    jaw = _ellipsoid(p, (0, -5.5 * hh, 2.6 * d), (5.4 * w * s.jaw_width, 3.5 * hh, 5.5 * d))
    chin = _ellipsoid(p, (0, g.chin_y + 1.6, 6.1 * d * s.chin**0.2), (2.4 * s.chin, 1.6, 2.2))
    px = np.abs(p[..., 0:1])
    pm = np.concatenate([px, p[..., 1:]], axis=-1)  # mirrored: features built on x > 0
    cheek = _ellipsoid(pm, (3.9 * w, -1.4 * hh, 5.3 * d), (2.7 * w, 2.3 * s.cheek, 2.5 * s.cheek))
    brow = _ellipsoid(pm, (2.6 * w, g.brow_y, 7.05 * d), (2.9 * w, 1.25, 1.7), _rz(-8.0))
    glab = _ellipsoid(p, (0, 1.9 * hh, 7.7 * d), (1.6, 1.8, 1.4))
    dist = _smin(cran, face, 2.4)
    dist = _smin(dist, jaw, 2.4)
    dist = _smin(dist, chin, 1.6)
    dist = _smin(dist, cheek, 1.6)
    dist = _smin(dist, brow, 1.2)
    dist = _smin(dist, glab, 1.0)
    # eye sockets carved, then eyeballs
    ex, ey, ez = g.eye_l
    sock = _ellipsoid(pm, (ex, ey + 0.15, ez + 1.2), (1.75 * s.eye_size, 1.2 * s.eye_size, 1.05))
    dist = _smax(dist, -sock, 0.55)
    rad = np.linalg.norm(pm - np.array([ex, ey, ez], np.float32), axis=-1)
    dist = _smin(dist, rad - g.eye_radius, 0.4)
    # eyelids: a low bulge over the eyeball around the opening (the opening itself is painted)
    lids = _ellipsoid(pm, (ex, ey + 0.55, ez + 0.2), (1.5 * s.eye_size, 0.7, 1.15))
    dist = _smin(dist, lids, 0.4)
    # nose: bridge, tip, wings (alae)
    nx, ny, nz = g.nose_tip
    nl = s.nose_length
    bridge = _ellipsoid(
        p, (0, 0.1 * nl, nz - 1.55), (0.72 * s.nose_width, 2.7 * nl, 0.95), _rx(-24)
    )
    tip = _ellipsoid(p, (0, ny + 0.15, nz - 0.95), (0.95 * s.nose_width, 0.9, 0.95))
    ala = _ellipsoid(
        pm, (1.05 * s.nose_width, ny - 0.05, nz - 1.75), (0.75 * s.nose_width, 0.68, 0.85)
    )
    dist = _smin(dist, bridge, 0.9)
    dist = _smin(dist, tip, 0.55)
    dist = _smin(dist, ala, 0.5)
    # lips
    mx, my, mz = g.mouth
    lf = s.lip_fullness
    upper = _ellipsoid(p, (0, my + 0.45, mz - 0.55), (g.mouth_half_width, 0.55 * lf, 0.95 * lf))
    lower = _ellipsoid(
        p, (0, my - 0.55, mz - 0.75), (g.mouth_half_width * 0.92, 0.62 * lf, 0.95 * lf)
    )
    dist = _smin(dist, upper, 0.6)
    dist = _smin(dist, lower, 0.6)
    # mouth line: a thin groove
    groove = _ellipsoid(p, (0, my, mz + 0.2), (g.mouth_half_width * 0.95, 0.09, 0.8))
    dist = _smax(dist, -groove, 0.12)
    # ears
    es = s.ear_size
    ear = _ellipsoid(pm, (7.15 * w, -0.4, -0.8 * d), (0.75, 3.0 * es, 1.85 * es), _rx(-12) @ _rz(4))
    ear_hole = _ellipsoid(pm, (7.75 * w, -0.5, -0.6 * d), (0.5, 1.8 * es, 1.05 * es))
    dist = _smin(dist, _smax(ear, -ear_hole, 0.3), 0.45)
    return dist


def _directions(rows: int, cols: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit directions on an equirectangular grid: theta (elevation) rows x phi (azimuth) cols."""
    theta = np.linspace(-np.pi / 2, np.pi / 2, rows, dtype=np.float32)
    phi = np.linspace(-np.pi, np.pi, cols, dtype=np.float32)
    th, ph = np.meshgrid(theta, phi, indexing="ij")
    # phi = 0 looks out of the face (+z), phi > 0 towards +x
    u = np.stack([np.cos(th) * np.sin(ph), np.sin(th), np.cos(th) * np.cos(ph)], axis=-1)
    return u.astype(np.float32), th, ph


def _radial_surface(u: np.ndarray, sdf, r0: float = 17.0, iters: int = 48) -> np.ndarray:
    """Distance from the origin to the outermost surface along each direction (sphere tracing inwards)."""
    r = np.full(u.shape[:-1], r0, dtype=np.float32).ravel()
    uf = u.reshape(-1, 3)
    active = np.arange(r.size)
    for _ in range(iters):
        d = sdf(uf[active] * r[active, None])
        r[active] = np.clip(r[active] - 0.9 * d, 0.5, r0)
        active = active[np.abs(d) > 1e-3]
        if active.size == 0:
            break
    return r.reshape(u.shape[:-1])


def _hair_amount(p: np.ndarray, s: Subject) -> np.ndarray:
    """Hair coverage in [0,1] at scalp points (...,3): above a hairline that falls towards the nape."""
    if s.hair_style == "bald":
        return np.zeros(p.shape[:-1], np.float32)
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    az = np.arctan2(x, z)  # 0 at the face, +-pi at the back
    a = np.abs(az) / np.pi  # 0 front .. 1 back
    front = s.hairline * s.head_height
    side = 1.2 if s.hair_style in ("medium", "long") else 2.6
    back = {"buzz": -3.5, "short": -4.5, "medium": -6.5, "long": -9.5}[s.hair_style]
    line = np.where(
        a < 0.45,
        front + (side - front) * (a / 0.45) ** 1.4,
        side + (back - side) * np.clip((a - 0.45) / 0.4, 0, 1),
    )
    # keep the ears and the area just in front of them bare for short styles
    near_ear = np.exp(-((np.abs(x) - 7.2) ** 2 / 2.0 + (y + 0.4) ** 2 / 9.0 + (z + 0.8) ** 2 / 5.0))
    # a slightly irregular hairline: small bumps along its length, a sharp-ish edge
    jag = 0.06 * np.sin(az * 23.0 + 1.3) + 0.04 * np.sin(az * 41.0 + 0.4) + 0.15 * np.sin(az * 7.0)
    cov = np.clip((y - line - jag * (a < 0.5)) / 0.45 + 0.5, 0, 1)
    if s.hair_style in ("buzz", "short"):
        cov = cov * (1 - near_ear)
    return cov.astype(np.float32)


def _hair_thickness(s: Subject) -> float:
    """Thickness (cm) of the hair shell for the subject's style."""
    return {"bald": 0.0, "buzz": 0.15, "short": 0.9, "medium": 1.5, "long": 1.7}[s.hair_style]


def _value_noise(rng: np.random.Generator, h: int, w: int, cell: int) -> np.ndarray:
    """Smooth value noise in [0,1] of size (h, w) with features about ``cell`` px."""
    g = rng.random((h // cell + 2, w // cell + 2)).astype(np.float32)
    return cv2.resize(g, (w + 2 * cell, h + 2 * cell), interpolation=cv2.INTER_CUBIC)[
        cell : cell + h, cell : cell + w
    ]


def eye_colour(ang: np.ndarray, s: Subject, fine: np.ndarray | float = 0.0) -> np.ndarray:
    """Eyeball albedo by angle (deg) from the gaze axis: pupil, iris with a dark limbus, sclera."""
    iris_r, pupil_r = 31.0, 12.0
    sclera = np.array([0.60, 0.56, 0.53], np.float32)
    iris = (
        np.array(s.iris_rgb, np.float32)
        * (0.7 + 0.6 * np.asarray(fine) + 0.35 * (ang / iris_r))[..., None]
    )
    col = np.where(
        (ang < pupil_r)[..., None],
        np.array([0.004, 0.004, 0.004], np.float32),
        np.where(
            (ang < iris_r)[..., None],
            iris,
            sclera * (1 - 0.4 * np.clip((ang - 38) / 40, 0, 1))[..., None],
        ),
    )
    limb = np.exp(-(((ang - iris_r) / 2.5) ** 2))[..., None]
    return (col * (1 - 0.55 * limb)).astype(np.float32)


@dataclass
class HeadModel:
    """A subject's head mesh, ready to pose and render."""

    subject: Subject
    geom: HeadGeometry
    verts: np.ndarray  # (N,3) local positions
    normals: np.ndarray  # (N,3)
    uv: np.ndarray  # (N,2) texture coordinates in texels
    ao: np.ndarray  # (N,)
    tris: np.ndarray  # (T,3)
    texture: np.ndarray  # (TEX_H, TEX_W, 3) linear albedo
    gloss: np.ndarray  # (TEX_H, TEX_W) specular strength
    hair: np.ndarray  # (TEX_H, TEX_W) hair coverage
    nose_tip: np.ndarray  # (3,)


def _albedo(
    p: np.ndarray,
    n: np.ndarray,
    s: Subject,
    g: HeadGeometry,
    rng: np.random.Generator,
    hair_cov: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Albedo (linear RGB) and specular strength at surface points (H,W,3) of the texture."""
    H, W = p.shape[:2]
    skin = np.array(s.skin, np.float32)
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    ax = np.abs(x)
    mott = _value_noise(rng, H, W, 24) - 0.5
    fine = _value_noise(rng, H, W, 3) - 0.5
    col = skin[None, None, :] * (1.0 + 0.10 * mott[..., None] + 0.05 * fine[..., None])
    # redness on cheeks, nose and ears; darker around the eyes
    red = np.array([1.0, 0.86, 0.86], np.float32)
    cheeks = np.exp(-((ax - 3.8) ** 2 / 3.0 + (y + 1.8) ** 2 / 2.5)) * (z > 3)
    nose = np.exp(-(x**2 / 1.2 + (y - g.nose_tip[1]) ** 2 / 2.0)) * (z > 6)
    ears = np.exp(-((ax - 7.4) ** 2 / 1.0 + (y + 0.4) ** 2 / 6.0))
    rmix = np.clip(0.45 * cheeks + 0.35 * nose + 0.35 * ears, 0, 1)[..., None]
    col = col * (1 - rmix + rmix * red)
    ex, ey, ez = g.eye_l
    orbit = np.exp(-((ax - ex) ** 2 / 2.4 + (y - ey + 0.2) ** 2 / 1.3)) * (z > 4)
    col = col * (1 - 0.08 * orbit[..., None])
    spec = np.full((H, W), 0.05, np.float32)
    spec += 0.06 * np.exp(-(x**2 / 3.0 + (y - 5.0) ** 2 / 6.0)) * (z > 4)  # forehead shine
    spec += 0.08 * nose * 1.0
    # lips: a cupid's-bow upper lip (darker, it faces down) and a fuller lower lip
    mx, my, mz = g.mouth
    xn = x / (g.mouth_half_width * 1.02)
    lf = s.lip_fullness
    top = (
        my
        + (
            0.55
            + 0.12 * np.exp(-(((np.abs(xn) - 0.22) / 0.14) ** 2))
            - 0.1 * np.exp(-((xn / 0.1) ** 2))
        )
        * lf
    )
    bot = my - 0.62 * lf
    prof = np.clip(1 - xn**2, 0, 1) ** 0.5
    lip = np.clip(
        np.minimum(
            (top * prof + my * (1 - prof) - y) / 0.12, (y - (bot * prof + my * (1 - prof))) / 0.12
        ),
        0,
        1,
    )
    lip = lip * (np.abs(xn) < 1) * (z > mz - 2.0)
    lipc = 0.55 * np.array(s.lip_rgb, np.float32) + 0.45 * skin
    lipc = np.where((y > my)[..., None], lipc * 0.85, lipc)
    col = col * (1 - lip[..., None]) + lipc * lip[..., None]
    spec += 0.08 * lip
    line = np.exp(-(((y - my) / 0.09) ** 2)) * np.clip(1 - xn**2, 0, 1) * (z > mz - 2)
    col = col * (1 - 0.7 * line[..., None])
    # stubble / beard
    if s.beard > 0:
        jaw = np.clip(((-y - 3.5) / 1.5), 0, 1) * (z > -1.5) * (1 - lip)
        jaw = np.maximum(jaw, np.exp(-(x**2 / 6.0 + (y - my - 0.95) ** 2 / 0.25)) * (z > mz - 2.5))
        dots = np.clip((_value_noise(rng, H, W, 2) - 0.35) * 2.5, 0, 1)
        bmix = (s.beard * 0.8 * jaw * (0.6 + 0.4 * dots))[..., None]
        col = col * (1 - bmix) + np.array(s.hair_rgb, np.float32) * bmix
    # brows: a tapered arch on the brow ridge, thicker at the inner end
    bx = (ax - 2.7 * s.eye_spacing * s.head_width) / 1.85
    by = y - (g.brow_y + 0.25 - 0.3 * bx**2 + 0.1 * bx)
    bw = 0.27 * s.brow_thickness * (1.15 - 0.45 * np.clip(bx, -1, 1))
    brow = (
        np.clip((1.0 - (by / bw) ** 2) * 2.5, 0, 1)
        * np.clip((1.15 - np.abs(bx)) * 4, 0, 1)
        * (z > 5)
    )
    brow = np.clip(brow * (0.85 + 0.3 * (_value_noise(rng, H, W, 4) - 0.5)), 0, 1)[..., None]
    bc = np.minimum(np.array(s.hair_rgb, np.float32), skin * 0.35)
    col = col * (1 - 0.8 * brow) + bc * 0.8 * brow
    yu, yl = eye_aperture(ax, g, s)
    for sx in (1.0, -1.0):
        c = np.array([sx * ex, ey, ez], np.float32)
        q = p - c
        dist = np.linalg.norm(q, axis=-1)
        near = (q[..., 2] > 0) & (dist < g.eye_radius + 0.5) & (sx * x > 0)
        on_ball = near & (dist < g.eye_radius + 0.07)
        cosang = q[..., 2] / np.maximum(dist, 1e-6)
        ang = np.degrees(np.arccos(np.clip(cosang, -1, 1)))
        col = np.where(on_ball[..., None], eye_colour(ang, s, fine), col)
        spec = np.where(on_ball, 0.6, spec)
        # lash line along the upper lid edge, a softer one along the lower lid
        up_edge = np.exp(-(((y - yu) / 0.09) ** 2)) * near * (~on_ball)
        lo_edge = np.exp(-(((y - yl) / 0.07) ** 2)) * near * (~on_ball)
        col = col * (1 - 0.8 * up_edge[..., None]) * (1 - 0.35 * lo_edge[..., None])
        crease = (
            np.exp(-(((y - yu - 0.45) / 0.14) ** 2))
            * np.exp(-((q[..., 0] / 1.3) ** 2))
            * (q[..., 2] > 0)
        )
        col = col * (1 - 0.2 * crease[..., None])
    # hair on top
    hcol = np.array(s.hair_rgb, np.float32)
    strands = _value_noise(rng, H, W // 8, 2)
    strands = cv2.resize(strands, (W, H), interpolation=cv2.INTER_LINEAR)
    hair_tex = hcol * (0.65 + 0.7 * strands[..., None]) * (1 + 0.2 * mott[..., None])
    hc = hair_cov[..., None]
    col = col * (1 - hc) + hair_tex * hc
    spec = spec * (1 - hair_cov) + 0.18 * hair_cov
    return np.clip(col, 0, 1).astype(np.float32), spec.astype(np.float32)


@lru_cache(maxsize=16)
def build_head(s: Subject) -> HeadModel:
    """Build (and cache) the mesh, normals, occlusion and texture of a subject's head."""
    rng = np.random.default_rng(s.texture_seed)
    g = geometry(s)
    rows = int(round(180 / GRID_STEP_DEG)) + 1
    cols = int(round(360 / GRID_STEP_DEG)) + 1
    u, th, ph = _directions(rows, cols)

    def sdf(pts):
        return head_sdf(pts, s)

    r = _radial_surface(u, sdf)
    p0 = u * r[..., None]
    # hair thickness over the scalp
    cov_v = _hair_amount(p0, s)
    thick = _hair_thickness(s)
    hairvol = np.clip(
        (cv2.GaussianBlur(cov_v, (0, 0), 2.0) - 0.45) * 2.2, 0, 1
    )  # tapers to the hairline
    r_h = r + thick * hairvol * (0.75 + 0.25 * np.clip(u[..., 1] + 0.6, 0, 1))
    p = u * r_h[..., None]
    # close the mesh at the neck: the lowest rows collapse into the neck (hidden)
    n_grid = grid_normals(p, outward_hint=u)
    # exact normals of the bare head from the distance field's gradient; the grid's on hair
    e = 0.03
    grad = np.stack(
        [
            sdf(p0 + np.array(v, np.float32) * e) - sdf(p0 - np.array(v, np.float32) * e)
            for v in ((1, 0, 0), (0, 1, 0), (0, 0, 1))
        ],
        axis=-1,
    )
    n_sdf = grad / np.maximum(np.linalg.norm(grad, axis=-1, keepdims=True), 1e-9)
    hw = np.clip(hairvol * 3, 0, 1)[..., None]
    n = n_sdf * (1 - hw) + n_grid * hw
    n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-9)
    # ambient occlusion from the distance field (bare head; hair counts as open)
    ao = np.ones(r.shape, np.float32)
    for i, dd in enumerate((0.25, 0.6, 1.3, 2.6)):
        q = p0 + n * dd
        ao -= 0.55 * np.clip(dd - sdf(q), 0, None) / dd / (2**i)
    ao = np.clip(ao, 0.15, 1.0)
    ao = np.where(cov_v > 0.5, np.maximum(ao, 0.75), ao)
    # texture: surface points at texel resolution
    ut, _, _ = _directions(TEX_H, TEX_W)
    rt = cv2.resize(r, (TEX_W, TEX_H), interpolation=cv2.INTER_LINEAR)
    pt = ut * rt[..., None]
    cov_t = _hair_amount(pt, s)
    nt = cv2.resize(n.reshape(rows, cols, 3), (TEX_W, TEX_H), interpolation=cv2.INTER_LINEAR)
    tex, gloss = _albedo(
        pt, nt, s, g, rng, np.clip(cov_t * 2.0, 0, 1)
    )  # hair colour covers the shell edge
    uv = np.stack(
        [(ph + np.pi) / (2 * np.pi) * (TEX_W - 1), (th + np.pi / 2) / np.pi * (TEX_H - 1)], axis=-1
    )
    tris = grid_triangles(rows, cols)
    # nose tip: the most forward point near the midline
    flat = p.reshape(-1, 3)
    mid = np.abs(flat[:, 0]) < 0.6
    k = np.argmax(np.where(mid & (flat[:, 1] < 0) & (flat[:, 1] > -5), flat[:, 2], -1e9))
    return HeadModel(
        subject=s,
        geom=g,
        verts=flat.astype(np.float32),
        normals=n.reshape(-1, 3).astype(np.float32),
        uv=uv.reshape(-1, 2).astype(np.float32),
        ao=ao.ravel().astype(np.float32),
        tris=tris,
        texture=tex,
        gloss=gloss,
        hair=cov_t,
        nose_tip=flat[k].astype(np.float32),
    )


NECK_RINGS, NECK_SEGS = 20, 48
PIVOT = np.array([0.0, -3.5, -1.0], np.float32)


@lru_cache(maxsize=16)
def build_neck(s: Subject) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A neck tube under the head: local vertices, outward normals, head-follow weights, triangles."""
    t = np.linspace(0.0, 1.0, NECK_RINGS, dtype=np.float32)
    a = np.linspace(-np.pi, np.pi, NECK_SEGS, dtype=np.float32)
    tt, aa = np.meshgrid(t, a, indexing="ij")
    rx = 5.5 * s.head_width * (1 + 0.35 * tt**3)
    rz = 5.3 * s.head_depth * (1 + 0.1 * tt)
    y = -4.0 - 13.8 * tt
    zc = -1.6 - 0.8 * tt
    v = np.stack([rx * np.sin(aa), y, zc + rz * np.cos(aa)], axis=-1)
    n = np.stack([np.sin(aa) / rx, np.zeros_like(aa), np.cos(aa) / rz], axis=-1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    w = 1.0 - np.clip(tt / 0.75, 0, 1) ** 2 * (3 - 2 * np.clip(tt / 0.75, 0, 1))
    tris = grid_triangles(NECK_RINGS, NECK_SEGS, flip=True)
    return (
        v.reshape(-1, 3).astype(np.float32),
        n.reshape(-1, 3).astype(np.float32),
        w.ravel().astype(np.float32),
        tris,
    )


def rotation(yaw_deg: float, pitch_deg: float, roll_deg: float = 0.0) -> np.ndarray:
    """Head rotation matrix: yaw > 0 turns to the subject's own right (nose to image left), pitch > 0 faces up."""
    a = np.radians(-yaw_deg)
    ry = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]], np.float32)
    b = np.radians(-pitch_deg)
    rx = np.array([[1, 0, 0], [0, np.cos(b), -np.sin(b)], [0, np.sin(b), np.cos(b)]], np.float32)
    c = np.radians(roll_deg)
    rz = np.array([[np.cos(c), -np.sin(c), 0], [np.sin(c), np.cos(c), 0], [0, 0, 1]], np.float32)
    return (ry @ rx @ rz).astype(np.float32)
