"""Render one camera frame of a posed synthetic head in its scene, with its ground truth."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from wheelintent.synth.hand_touch import draw_hand_on_face
from wheelintent.synth.head_model import (
    GRID_STEP_DEG,
    PIVOT,
    build_head,
    build_neck,
    eye_aperture,
    rotation,
)
from wheelintent.synth.render import (
    coverage_layer,
    grid_triangles,
    pixel_box,
    rasterize,
    shade,
    shadow_factor,
    srgb_encode,
    visible_fraction,
)
from wheelintent.synth.scene import SceneConfig, add_sensor_noise, background, clothing
from wheelintent.synth.subjects import Subject

#: Most pixels of the head's render box drawn at full resolution; a bigger head (near camera,
#: selfie framing, large frames) is shaded at a lower scale and resized up (it costs per pixel).
MAX_RENDER_PIXELS = 24_000
#: A head whose capped scale would be this or more is drawn at full resolution.
FULL_SCALE_FROM = 0.75
#: Below this spacing (px) of the head's 1.5-degree grid on screen, every other row and column is drawn.
COARSE_BELOW_PX = 1.2


@dataclass(frozen=True)
class Truth:
    """Ground truth of one frame: pose, the head/hand box and the nose tip/fingertip in pixels."""

    yaw_deg: float
    pitch_deg: float
    box: (
        tuple[int, int, int, int] | None
    )  # x, y, w, h of the visible head (or hand); None if out of view
    point: tuple[float, float] | None  # nose tip (or middle fingertip) image position
    visible: float  # fraction of the object inside the frame
    face_box: tuple[float, float, float, float] | None = (
        None  # whole face (brows-chin, cheeks), may leave the frame
    )
    in_view: float = 1.0  # fraction of the face box inside the frame
    hand_cover: float = 0.0  # fraction of the face box covered by a hand


@dataclass(frozen=True)
class Expression:
    """Small involuntary/face motions of a frame, and what the camera does to it."""

    blink: float = 0.0  # 0 open .. 1 closed
    mouth: float = 0.0  # 0 closed .. 1 open (talking)
    roll_deg: float = 0.0
    shift_cm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    jaw: float = 0.0  # the jaw drops with the mouth (0 still .. 1 about 9 degrees)
    hand: float = 0.0  # a hand raised to the face: 0 out of view .. 1 touching
    hand_spot: int = 0  # where it touches: 0 chin, 1 own right cheek, 2 own left cheek, 3 mouth
    streak_px: tuple[float, float] = (
        0.0,
        0.0,
    )  # motion blur: image motion of the face during the exposure
    gain: float = 1.0  # auto-exposure gain on the whole frame (linear light)


@lru_cache(maxsize=8)
def _base(
    scene: SceneConfig, clothes_rgb: tuple[float, float, float]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(background with clothing, bare background, clothing, clothing alpha), cached per scene."""
    bg = background(scene)
    cloth, alpha = clothing(scene, clothes_rgb)
    return _dress(bg, cloth, alpha), bg, cloth, alpha


def _dress(bg: np.ndarray, cloth: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """The clothing laid over a background (uint8), only over the rows the clothing covers."""
    out = bg.copy()
    rows = np.flatnonzero(alpha.max(axis=1) > 0)
    if rows.size:
        r0, r1 = int(rows[0]), int(rows[-1]) + 1
        a = np.ascontiguousarray(alpha[r0:r1])
        out[r0:r1] = cv2.blendLinear(bg[r0:r1], cloth[r0:r1], 1.0 - a, a)
    return out


@lru_cache(maxsize=16)
def _face_vertices(s: Subject) -> np.ndarray:
    """Indices of the head vertices of the face (brows to chin, cheek to cheek, the front)."""
    m = build_head(s)
    g = m.geom
    v = m.verts
    sel = (
        (np.abs(v[:, 0]) < 6.2 * s.head_width)
        & (v[:, 1] > g.chin_y - 0.6)
        & (v[:, 1] < g.brow_y + 1.6)
        & (v[:, 2] > 2.0)
    )
    return np.flatnonzero(sel)


@lru_cache(maxsize=16)
def _jaw_weights(s: Subject) -> np.ndarray:
    """Per head vertex, how much it follows the jaw (1 on the chin and lower lip, 0 above the mouth)."""
    m = build_head(s)
    g = m.geom
    v = m.verts
    my = g.mouth[1]
    wy = np.clip((my + 0.15 - v[:, 1]) / 0.9, 0, 1)
    wz = np.clip((v[:, 2] + 1.0) / 3.0, 0, 1)
    wx = np.clip((6.8 * s.head_width - np.abs(v[:, 0])) / 2.0, 0, 1)
    w = wy * wz * wx
    return (w * w * (3 - 2 * w)).astype(np.float32)


def _jaw(verts: np.ndarray, s: Subject, amount: float) -> np.ndarray:
    """Head-local vertices with the jaw opened by ``amount`` (0..1: up to 9 degrees about the jaw joints)."""
    w = _jaw_weights(s)
    a = np.radians(9.0 * amount) * w
    c, sn = np.cos(a), np.sin(a)
    q = verts - np.array([0.0, -1.8, -1.2], np.float32)
    out = verts.copy()
    out[:, 1] = -1.8 + q[:, 1] * c - q[:, 2] * sn
    out[:, 2] = -1.2 + q[:, 1] * sn + q[:, 2] * c
    return out


def render_scale(scene: SceneConfig) -> float:
    """The scale (<= 1) the head is shaded at in a scene: fixed per scene, so a recording never flickers.

    From the nominal size of a head and neck (17.5 x 30.5 cm) at the scene's distance, not
    from each frame's box, so that every frame of a recording is drawn alike. A head that
    would be shaded at ``FULL_SCALE_FROM`` or more is shaded at full resolution (small frames
    are drawn exactly as before).
    """
    k = scene.px_per_cm()
    scale = float(np.sqrt(MAX_RENDER_PIXELS / ((17.5 * k) * (30.5 * k))))
    return scale if scale < FULL_SCALE_FROM else 1.0


def _texture_lookup(m, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Albedo (K,3) and gloss (K,) of the head texture at texel coordinates (u, v), bilinear."""
    n = u.size
    cols = 1024
    rows = max(1, -(-n // cols))
    mx = np.zeros(rows * cols, np.float32)
    my = np.zeros(rows * cols, np.float32)
    mx[:n] = u
    my[:n] = v
    mx, my = mx.reshape(rows, cols), my.reshape(rows, cols)
    alb = cv2.remap(m.texture, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).reshape(
        -1, 3
    )[:n]
    gloss = cv2.remap(m.gloss, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).reshape(
        -1
    )[:n]
    return alb, gloss


def exposure_lut(gain: float) -> np.ndarray:
    """The 8-bit table of an exposure ``gain`` applied in linear light (gamma 2.2)."""
    v = np.arange(256, dtype=np.float64) / 255.0
    return np.clip((v**2.2 * gain) ** (1 / 2.2) * 255.0 + 0.5, 0, 255).astype(np.uint8)


def render_head(
    subject: Subject,
    yaw_deg: float,
    pitch_deg: float,
    scene: SceneConfig,
    rng: np.random.Generator,
    expr: Expression | None = None,
    noise: bool = True,
    behind: np.ndarray | None = None,
) -> tuple[np.ndarray, Truth]:
    """Render the subject's head at (yaw, pitch) in the scene: a BGR uint8 frame and its truth.

    ``behind`` replaces the scene's room behind the subject (a frame that already holds a
    person further back, say); the subject's shoulders and shirt are laid over it.
    """
    expr = expr or Expression()
    m = build_head(subject)
    nv, nn, nw, ntris = build_neck(subject)
    h, w = scene.size
    cam = scene.camera
    R = rotation(yaw_deg, pitch_deg, expr.roll_deg)
    pos = scene.head_position() + np.asarray(expr.shift_cm, np.float32)
    local = m.verts if expr.jaw <= 0.01 else _jaw(m.verts, subject, expr.jaw)
    head_w = (local - PIVOT) @ R.T + (PIVOT + pos)
    # the neck bends: its top follows the head, its base stays on the shoulders
    neck_rot = (nv - PIVOT) @ R.T + PIVOT + pos
    neck_still = nv + pos
    neck_w = neck_rot * nw[:, None] + neck_still * (1 - nw[:, None])
    verts = np.concatenate([head_w, neck_w])
    nh = len(m.verts)
    # per-vertex attributes, fixed per subject: local normal(3), uv(2), ao(1), how much it turns with the head(1)
    tris, attr, local_all = _assembly(subject)
    n_head_tris = len(m.tris)
    xy, depth = cam.project(verts)
    clothes = scene.clothes_rgb or subject.clothes_rgb
    if behind is None:
        dressed, bg, cloth, calpha = _base(scene, clothes)
    else:
        cloth, calpha = clothing(scene, clothes)
        bg = dressed = behind
    sx, sy = expr.shift_cm[0], expr.shift_cm[1]
    moved = abs(sx) > 1.0 or abs(sy) > 1.0
    if moved:  # the body moves too (leaning out of view, walking by): move the clothes
        k = scene.px_per_cm()
        mat = np.float32([[1, 0, sx * k], [0, 1, -sy * k]])
        cloth = cv2.warpAffine(cloth, mat, (w, h), flags=cv2.INTER_LINEAR)
        calpha = cv2.warpAffine(calpha, mat, (w, h), flags=cv2.INTER_LINEAR)
    if moved or behind is not None:
        dressed = _dress(bg, cloth, calpha)
    frame = dressed.copy()
    nose_w = (m.nose_tip - PIVOT) @ R.T + PIVOT + pos
    nose_xy, _ = cam.project(nose_w[None, :])
    point: tuple[float, float] | None = (float(nose_xy[0, 0]), float(nose_xy[0, 1]))
    if not (0 <= point[0] < w and 0 <= point[1] < h):
        point = None
    fxy = xy[_face_vertices(subject)]
    fx0, fy0 = float(fxy[:, 0].min()), float(fxy[:, 1].min())
    face_box = (fx0, fy0, float(fxy[:, 0].max()) - fx0, float(fxy[:, 1].max()) - fy0)
    in_view = visible_fraction(fxy, w, h)
    # render box: the projected head and neck, clipped to the frame, with room for the blur
    pad = 3 + int(np.ceil(2.5 * scene.blur_sigma + 0.5 * float(np.hypot(*expr.streak_px))))
    x0 = int(np.clip(np.floor(xy[:, 0].min()) - pad, 0, w))
    x1 = int(np.clip(np.ceil(xy[:, 0].max()) + pad + 1, 0, w))
    y0 = int(np.clip(np.floor(xy[:, 1].min()) - pad, 0, h))
    y1 = int(np.clip(np.ceil(xy[:, 1].max()) + pad + 1, 0, h))
    box = None
    visible = 0.0
    hand_cover = 0.0
    if x1 - x0 > 2 and y1 - y0 > 2:
        bw, bh = x1 - x0, y1 - y0
        scale = render_scale(scene)
        rw, rh = max(2, int(np.ceil(bw * scale))), max(2, int(np.ceil(bh * scale)))
        sxy = np.array([rw / bw, rh / bh], np.float32)
        rxy = (
            (xy - np.array([x0, y0], np.float32) + 0.5) * sxy - 0.5
            if scale < 1
            else xy - np.array([x0, y0], np.float32)
        )
        step_px = (
            scene.px_per_cm() * np.radians(GRID_STEP_DEG) * 9.0 * scale
        )  # the grid's spacing on screen
        if step_px < COARSE_BELOW_PX:
            tris, n_head_tris = _coarse_triangles(subject)
        fr = rasterize(rxy, depth, tris, (0, 0, rw, rh))
        mask = fr.mask
        a = fr.interpolate(tris, attr)
        turn = a[:, 6:7]
        nrm = (a[:, 0:3] @ R.T) * turn + a[:, 0:3] * (1 - turn)  # the neck's normals bend with it
        nrm /= np.maximum(np.sqrt(np.einsum("ij,ij->i", nrm, nrm)), 1e-6)[:, None]
        tri_ids = fr.tri[mask]
        is_neck = tri_ids >= n_head_tris
        alb, gloss = _texture_lookup(m, a[:, 3], a[:, 4])
        skin = np.asarray(subject.skin, np.float32)
        alb[is_neck] = skin * 0.96
        gloss[is_neck] = 0.04
        if expr.blink > 0.02 or expr.mouth > 0.02:
            loc = fr.interpolate(tris, local_all)
            _face_motion(alb, loc, ~is_neck, subject, m, expr)
        view = -verts_mean_dir(head_w[::16])
        # cast shadows (nose on the cheek, brows over the eyes, the jaw on the neck)
        lit = None
        if scene.cast_shadows:
            world_px = fr.interpolate(tris, verts)
            lit_img = np.ones(mask.shape, np.float32)
            lit_img[mask] = shadow_factor(verts, tris, world_px, scene.light_vector, nrm)
            lit = (
                0.45 + 0.55 * cv2.GaussianBlur(lit_img, (0, 0), 1.6 * scale)[mask]
            )  # soft penumbra
        col = shade(
            alb,
            nrm,
            view[None, :],
            scene.light_vector,
            scene.light_rgb,
            scene.ambient_rgb,
            a[:, 5],
            gloss,
            shininess=22.0,
            lit=lit,
        )
        rgb = srgb_encode(col)
        streak = (expr.streak_px[0] * scale, expr.streak_px[1] * scale)
        sigma = (
            scene.blur_sigma * scale if scale >= 1 else max(scene.blur_sigma * scale, 0.6)
        )  # + antialiasing
        layer, cov = coverage_layer(mask, rgb, sigma, streak)
        head_px = np.zeros(mask.shape, np.float32)
        head_px[mask] = ~is_neck
        if scale < 1:
            layer = cv2.resize(layer, (bw, bh), interpolation=cv2.INTER_LINEAR)
            cov = cv2.resize(cov, (bw, bh), interpolation=cv2.INTER_LINEAR)
            head_px = cv2.resize(head_px, (bw, bh), interpolation=cv2.INTER_LINEAR)
        region = bg[y0:y1, x0:x1].astype(np.float32) * (1 - cov[..., None]) + layer
        if subject.glasses:
            region = _draw_glasses(region, subject, m, R, pos, cam, (x0, y0), scene, yaw_deg)
        ca = calpha[y0:y1, x0:x1]
        rows = np.flatnonzero(ca.max(axis=1) > 0)  # the shirt covers only the lower rows
        if rows.size:
            r0, r1 = int(rows[0]), int(rows[-1]) + 1
            a_ = ca[r0:r1, :, None]
            region[r0:r1] = (
                region[r0:r1] * (1 - a_) + cloth[y0 + r0 : y0 + r1, x0:x1].astype(np.float32) * a_
            )
        frame[y0:y1, x0:x1] = np.clip(region + 0.5, 0, 255).astype(np.uint8)
        head = (head_px > 0.5) & (calpha[y0:y1, x0:x1] < 0.5)
        box = pixel_box(head, x0, y0)
        visible = visible_fraction(
            xy[:nh], w, h
        )  # head pixels in the frame vs the projected head's extent
    if expr.hand > 0.01:
        hand_cover = draw_hand_on_face(frame, subject, scene, face_box, expr.hand, expr.hand_spot)
    if expr.gain != 1.0:
        frame = cv2.LUT(frame, exposure_lut(expr.gain))
    if noise:
        frame = add_sensor_noise(frame, scene, rng)
    return frame, Truth(
        float(yaw_deg), float(pitch_deg), box, point, visible, face_box, in_view, hand_cover
    )


def _glasses_lines(s: Subject, m) -> list[tuple[np.ndarray, int]]:
    """Polylines (head-local cm) of a pair of glasses: two rims, the bridge and the two temple arms.

    Each comes with the side it belongs to (+1 the subject's left, -1 right, 0 middle).
    """
    g = m.geom
    ex, ey, ez = g.eye_l
    zf = ez + g.eye_radius + 1.0
    rw, rh = 1.75 * s.eye_size, 1.25 + 0.25 * s.glasses_round
    a = np.linspace(0, 2 * np.pi, 40)
    p = 2.0 + 6.0 * (1 - s.glasses_round)  # superellipse exponent: round .. rectangular
    cx = np.sign(np.cos(a)) * np.abs(np.cos(a)) ** (2 / p)
    cy = np.sign(np.sin(a)) * np.abs(np.sin(a)) ** (2 / p)
    lines = []
    for side in (1, -1):
        rim = np.stack(
            [side * ex + rw * cx, ey - 0.15 + rh * cy, zf - 0.35 * (cx * side) ** 2], axis=1
        )
        lines.append((rim, side))
        hinge = np.array([side * (ex + rw), ey + 0.4, zf - 0.4])
        ear = np.array([side * 7.3 * s.head_width, ey + 0.2, -0.5])
        arm = np.stack([hinge + (ear - hinge) * t for t in np.linspace(0, 1, 12)])
        lines.append((arm, side))
    bridge = np.stack(
        [
            np.array(
                [
                    ex - rw * 0.95 - t * 2 * (ex - rw * 0.95),
                    ey + 0.35 + 0.25 * np.sin(np.pi * t),
                    zf - 0.1,
                ]
            )
            for t in np.linspace(0, 1, 8)
        ]
    )
    lines.append((bridge, 0))
    return lines


def _draw_glasses(
    region: np.ndarray,
    s: Subject,
    m,
    R: np.ndarray,
    pos: np.ndarray,
    cam,
    origin: tuple[int, int],
    scene: SceneConfig,
    yaw_deg: float,
) -> np.ndarray:
    """Draw the glasses' frame over the rendered head region; the arm behind the head is hidden."""
    x0, y0 = origin
    k = scene.px_per_cm()
    thick = max(1, int(round(0.22 * k)))
    col = srgb_encode(np.asarray(s.glasses_rgb, np.float32) * scene.light_rgb * 0.8 + 0.02)[::-1]
    colour = tuple(int(c) for c in col)
    for pts, side in _glasses_lines(s, m):
        w = (pts.astype(np.float32) - PIVOT) @ R.T + PIVOT + pos
        xy, _ = cam.project(w)
        xy = xy - np.array([x0, y0], np.float32)
        if pts.shape[0] == 12:  # a temple arm: hidden by the head on the side turned away
            visible = (
                side * yaw_deg > -8 if side else True
            )  # yaw > 0 shows the subject's left (x > 0)
            if not visible:
                xy = xy[:3]
        poly = np.round(xy * 8).astype(np.int32).reshape(-1, 1, 2)
        closed = pts.shape[0] == 40
        cv2.polylines(region, [poly], closed, colour, thick, cv2.LINE_AA, shift=3)
        if closed:  # a faint reflection on the lens
            lens = np.zeros(region.shape[:2], np.uint8)
            cv2.fillPoly(lens, [poly], 1, cv2.LINE_AA, shift=3)
            sel = lens > 0
            region[sel] = region[sel] * 0.93 + 255 * 0.07
    return region


@lru_cache(maxsize=16)
def _assembly(s: Subject) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Head + neck triangles, their attributes (local normal, uv, ao, head-follow weight), local positions."""
    m = build_head(s)
    nv, nn, nw, ntris = build_neck(s)
    nh = len(m.verts)
    tris = np.concatenate([m.tris, ntris + nh])
    neck_ao = np.clip(0.4 + (1 - nw) * 0.9, 0.4, 1.0)
    static = np.concatenate(
        [
            np.concatenate([m.normals, nn]),
            np.concatenate([m.uv, np.zeros((len(nv), 2), np.float32)]),
            np.concatenate([m.ao, neck_ao.astype(np.float32)])[:, None],
            np.concatenate([np.ones(nh, np.float32), nw])[:, None],
        ],
        axis=1,
    ).astype(np.float32)
    local = np.concatenate([m.verts, nv]).astype(np.float32)
    return tris, static, local


@lru_cache(maxsize=16)
def _coarse_triangles(s: Subject) -> tuple[np.ndarray, int]:
    """Head + neck triangles over every other row and column of the head's grid (same vertices), head count.

    For heads drawn small, where the full grid's triangles would be under two pixels.
    """
    m = build_head(s)
    _, _, _, ntris = build_neck(s)
    rows = int(round(180 / GRID_STEP_DEG)) + 1
    cols = int(round(360 / GRID_STEP_DEG)) + 1
    r2, c2 = (rows + 1) // 2, (cols + 1) // 2
    t2 = grid_triangles(r2, c2)
    rr, cc = np.divmod(t2, c2)
    head = (2 * rr) * cols + 2 * cc
    return np.concatenate([head, ntris + len(m.verts)]), len(head)


def verts_mean_dir(v: np.ndarray) -> np.ndarray:
    """Unit direction from the camera (origin) to the mean of some world points."""
    c = v.mean(axis=0)
    return (c / np.linalg.norm(c)).astype(np.float32)


def _face_motion(
    alb: np.ndarray, local: np.ndarray, head: np.ndarray, s: Subject, m, expr: Expression
) -> None:
    """Blinks (lids over the eyeballs) and talking (a dark mouth opening), painted per pixel in place."""
    g = m.geom
    skin = np.asarray(s.skin, np.float32)
    if expr.blink > 0.02:
        ex, ey, ez = g.eye_l
        ax = np.abs(local[:, 0])
        q = local - np.array([ex, ey, ez], np.float32) * np.array([1, 1, 1], np.float32)
        q[:, 0] = ax - ex
        d = np.linalg.norm(q, axis=1)
        eye = head & (d < g.eye_radius + 0.1) & (q[:, 2] > 0)
        if eye.any():
            yu, yl = eye_aperture(ax[eye], g, s)
            lid = yu - expr.blink * (yu - yl)
            y = local[eye, 1]
            covered = y > lid
            sub = alb[eye]
            sub[covered] = skin * 0.88
            edge = np.abs(y - lid) < 0.08
            sub[edge] *= 0.25
            alb[eye] = sub
    if expr.mouth > 0.02:
        mx, my, mz = g.mouth
        x = local[:, 0] / g.mouth_half_width
        open_h = 0.45 * expr.mouth * np.clip(1 - x * x, 0, 1) * s.lip_fullness
        inside = head & (np.abs(local[:, 1] - my) < open_h) & (local[:, 2] > mz - 2.0)
        alb[inside] = np.array([0.03, 0.008, 0.008], np.float32)
