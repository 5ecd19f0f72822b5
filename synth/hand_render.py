"""Render one camera frame of a posed synthetic right hand (dorsal view) in its scene.

The camera sits beside and above the armrest and looks down at the back of the hand at
``VIEW_ELEVATION_DEG``: the forearm enters from the image's left, the fingertips point to
the image's right, the thumb is on the far (upper) side. The hand's ``yaw_deg`` is its
rotation about the forearm axis (> 0: the back of the hand turns to the subject's own
right, i.e. towards the camera, the little-finger edge going down); ``pitch_deg`` is wrist
extension (> 0: the back of the hand tilts up towards the ceiling) or flexion (< 0).
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from wheelintent.synth.hand_model import build_hand
from wheelintent.synth.head_render import Expression, Truth
from wheelintent.synth.render import (
    composite,
    pixel_box,
    rasterize,
    shade,
    srgb_encode,
    visible_fraction,
)
from wheelintent.synth.scene import SceneConfig, add_sensor_noise, background, non_skin_colour
from wheelintent.synth.subjects import Subject

VIEW_ELEVATION_DEG = 55.0


def _rot(axis: str, deg: float) -> np.ndarray:
    """Rotation matrix about a coordinate axis (right-handed, degrees)."""
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], np.float32)
    if axis == "y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], np.float32)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], np.float32)


def hand_rotations(yaw_deg: float, pitch_deg: float, dev_deg: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(roll about the forearm axis, wrist bend) in hand-local coordinates.

    Roll > 0 turns the back of the hand towards -y (the subject's right, the camera side);
    extension > 0 lifts the fingers towards +z (the back of the hand up); ``dev_deg`` is a
    small radial/ulnar deviation about z.
    """
    roll = _rot("x", yaw_deg)
    bend = _rot("y", -pitch_deg) @ _rot("z", dev_deg)
    return roll, bend


def _camera_basis() -> np.ndarray:
    """Rows: the camera's x, y (up) and z (backwards) axes in world (hand rest) coordinates."""
    e = np.radians(VIEW_ELEVATION_DEG)
    d = np.array([0.0, np.cos(e), -np.sin(e)])       # view direction: towards +y and down
    up = np.array([0.0, np.sin(e), np.cos(e)])
    return np.stack([np.array([1.0, 0.0, 0.0]), up, -d]).astype(np.float32)


@lru_cache(maxsize=8)
def _hand_base(scene: SceneConfig) -> np.ndarray:
    """The background with a dark armrest pad under the forearm (cached per scene)."""
    bg = background(scene).copy()
    rng = np.random.default_rng([scene.seed, 23])
    h, w = scene.size
    col = non_skin_colour(rng, tint=scene.tint, sat=(0.0, 0.15), val=(0.04, 0.2))
    bgr = tuple(float(c) for c in srgb_encode(col * scene.tint)[::-1])
    y = int(h * rng.uniform(0.55, 0.7))
    cv2.rectangle(bg, (-10, y), (int(w * rng.uniform(0.35, 0.55)), y + int(h * 0.35)), bgr, -1, cv2.LINE_AA)
    return cv2.GaussianBlur(bg, (0, 0), 1.5)


def render_hand(subject: Subject, yaw_deg: float, pitch_deg: float, scene: SceneConfig,
                rng: np.random.Generator, expr: Expression | None = None,
                noise: bool = True) -> tuple[np.ndarray, Truth]:
    """Render the subject's right hand at (rotation, flexion) in the scene: BGR frame and truth."""
    frame, truth, _ = render_hand_skin(subject, yaw_deg, pitch_deg, scene, rng, expr, noise)
    return frame, truth


def render_hand_skin(subject: Subject, yaw_deg: float, pitch_deg: float, scene: SceneConfig,
                     rng: np.random.Generator, expr: Expression | None = None,
                     noise: bool = True) -> tuple[np.ndarray, Truth, np.ndarray]:
    """render_hand, and the frame's skin truth: a bool mask of the pixels whose visible surface is bare skin.

    Skin is the hand (nails included, as a hand-drawn mask would have them) and the forearm;
    the sleeve and the scene are not. A pixel is in the mask when its centre is covered by
    skin (the rasteriser's test), before the optical blur that mixes the outline's pixels.
    The frame is the very frame render_hand gives with the same arguments and generator state.
    """
    expr = expr or Expression()
    m = build_hand(subject)
    h, w = scene.size
    cam = scene.camera
    roll, bend = hand_rotations(yaw_deg, pitch_deg, expr.roll_deg)
    v = m.verts
    # wrist bend for the hand (blended over the wrist), then roll (twisting along the forearm)
    bent = v @ bend.T
    v1 = bent * m.flex[:, None] + v * (1 - m.flex[:, None])
    n1 = (m.normals @ bend.T) * m.flex[:, None] + m.normals * (1 - m.flex[:, None])
    rolled = v1 @ roll.T
    v2 = rolled * m.follow[:, None] + v1 * (1 - m.follow[:, None])
    n2 = (n1 @ roll.T) * m.follow[:, None] + n1 * (1 - m.follow[:, None])
    basis = _camera_basis()
    # wrist placed on the optical axis offset to the left, at the scene's distance
    k = scene.distance_cm * 0.58
    wrist = np.array([-8.5 + scene.head_offset_cm[0] * 0.5, -1.5 + scene.head_offset_cm[1] * 0.4, -k], np.float32)
    shift = np.asarray(expr.shift_cm, np.float32)
    pc = v2 @ basis.T + wrist + shift
    nc = n2 @ basis.T
    nc /= np.maximum(np.linalg.norm(nc, axis=1, keepdims=True), 1e-6)
    xy, depth = cam.project(pc)
    tip_c = ((m.fingertip @ bend.T) @ roll.T) @ basis.T + wrist + shift
    tip_xy, _ = cam.project(tip_c[None, :])
    point: tuple[float, float] | None = (float(tip_xy[0, 0]), float(tip_xy[0, 1]))
    if not (0 <= point[0] < w and 0 <= point[1] < h):
        point = None
    base = _hand_base(scene)
    frame = base.copy()
    x0 = int(np.clip(np.floor(xy[:, 0].min()) - 2, 0, w))
    x1 = int(np.clip(np.ceil(xy[:, 0].max()) + 3, 0, w))
    y0 = int(np.clip(np.floor(xy[:, 1].min()) - 2, 0, h))
    y1 = int(np.clip(np.ceil(xy[:, 1].max()) + 3, 0, h))
    box = None
    visible = 0.0
    skin = np.zeros((h, w), bool)
    if x1 - x0 > 2 and y1 - y0 > 2:
        fr = rasterize(xy, depth, m.tris, (x0, y0, x1 - x0, y1 - y0))
        mask = fr.mask
        attr = np.concatenate([nc, m.albedo, m.gloss[:, None], m.is_hand[:, None].astype(np.float32),
                               m.ao[:, None], m.is_skin[:, None].astype(np.float32)], axis=1)
        a = fr.interpolate(m.tris, attr)
        nrm = a[:, 0:3] / np.maximum(np.linalg.norm(a[:, 0:3], axis=1, keepdims=True), 1e-6)
        alb = a[:, 3:6]
        view = -pc.mean(axis=0)
        view = view / np.linalg.norm(view)
        # soft self-shadowing: surfaces facing away from the camera and down are a little darker
        ao = np.clip((0.8 + 0.2 * nrm[:, 1] + 0.15 * nrm[:, 2]) * a[:, 8], 0.3, 1.0)
        col = shade(alb, nrm, view[None, :], scene.light_vector, scene.light_rgb, scene.ambient_rgb,
                    ao, a[:, 6], shininess=18.0)
        rgb = srgb_encode(col)
        region = frame[y0:y1, x0:x1].astype(np.float32)
        region, cov = composite(region, mask, rgb, scene.blur_sigma)
        frame[y0:y1, x0:x1] = np.clip(region + 0.5, 0, 255).astype(np.uint8)
        hand_px = np.zeros(mask.shape, bool)
        hand_px[mask] = a[:, 7] > 0.5
        box = pixel_box(hand_px, x0, y0)
        skin_px = np.zeros(mask.shape, bool)
        skin_px[mask] = a[:, 9] > 0.5
        skin[y0:y1, x0:x1] = skin_px
        visible = visible_fraction(xy[m.is_hand], w, h)
    if noise:
        frame = add_sensor_noise(frame, scene, rng)
    return frame, Truth(float(yaw_deg), float(pitch_deg), box, point, visible), skin
