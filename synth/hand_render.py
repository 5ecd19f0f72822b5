"""Render one camera frame of a posed synthetic right hand (dorsal view) in its scene.

The camera sits beside and above the armrest and looks down at the back of the hand at
``VIEW_ELEVATION_DEG``: the forearm enters from the image's left, the fingertips point to
the image's right, the thumb is on the far (upper) side. The hand's ``yaw_deg`` is its
rotation about the forearm axis (> 0: the back of the hand turns to the subject's own
right, i.e. towards the camera, the little-finger edge going down); ``pitch_deg`` is wrist
extension (> 0: the back of the hand tilts up towards the ceiling) or flexion (< 0).
"""

from __future__ import annotations

from dataclasses import replace
from functools import lru_cache

import cv2
import numpy as np

from wheelintent.synth.hand_hard import HandHard
from wheelintent.synth.hand_model import HandModel, build_hand
from wheelintent.synth.head_render import Expression, Truth
from wheelintent.synth.render import (
    composite,
    pixel_box,
    rasterize,
    shade,
    srgb_encode,
    visible_fraction,
)
from wheelintent.synth.scene import (
    SceneConfig,
    add_sensor_noise,
    background,
    non_skin_colour,
    recorded_linear,
)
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


def hand_rotations(
    yaw_deg: float, pitch_deg: float, dev_deg: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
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
    d = np.array([0.0, np.cos(e), -np.sin(e)])  # view direction: towards +y and down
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
    cv2.rectangle(
        bg, (-10, y), (int(w * rng.uniform(0.35, 0.55)), y + int(h * 0.35)), bgr, -1, cv2.LINE_AA
    )
    return cv2.GaussianBlur(bg, (0, 0), 1.5)


def render_hand(
    subject: Subject,
    yaw_deg: float,
    pitch_deg: float,
    scene: SceneConfig,
    rng: np.random.Generator,
    expr: Expression | None = None,
    noise: bool = True,
    hard: HandHard | None = None,
) -> tuple[np.ndarray, Truth]:
    """Render the subject's right hand at (rotation, flexion) in the scene: BGR frame and truth.

    ``hard`` (synth.hand_hard) gives the recording's hard-scene style; None is the plain scene.
    """
    frame, truth, _ = render_hand_skin(subject, yaw_deg, pitch_deg, scene, rng, expr, noise, hard)
    return frame, truth


def render_hand_skin(
    subject: Subject,
    yaw_deg: float,
    pitch_deg: float,
    scene: SceneConfig,
    rng: np.random.Generator,
    expr: Expression | None = None,
    noise: bool = True,
    hard: HandHard | None = None,
) -> tuple[np.ndarray, Truth, np.ndarray]:
    """render_hand, and the frame's skin truth: a bool mask of the pixels whose visible surface is bare skin.

    Skin is the hand (nails included, as a hand-drawn mask would have them) and the forearm,
    and in hard scenes the other hand; the sleeve and the scene are not. A pixel is in the mask
    when its centre is covered by skin (the rasteriser's test), before the optical blur that
    mixes the outline's pixels. The frame is the very frame render_hand gives with the same
    arguments and generator state.
    """
    expr = expr or Expression()
    h, w = scene.size
    if hard is not None and hard.sleeve_srgb is not None:
        level = 0.9 * scene.light_level + 0.6 * scene.ambient_level
        subject = replace(
            subject,
            sleeve=True,
            clothes_rgb=tuple(float(c) for c in recorded_linear(hard.sleeve_srgb, scene, level)),
        )
    m = (
        build_hand(subject)
        if hard is None or hard.sleeve_srgb is None
        else build_hand(subject, hard.sleeve_from_cm)
    )
    roll, bend = hand_rotations(yaw_deg, pitch_deg, expr.roll_deg)
    # wrist placed on the optical axis offset to the left, at the scene's distance
    k = scene.distance_cm * 0.58
    wrist = np.array(
        [-8.5 + scene.head_offset_cm[0] * 0.5, -1.5 + scene.head_offset_cm[1] * 0.4, -k], np.float32
    )
    shift = np.asarray(expr.shift_cm, np.float32)
    basis = _camera_basis()
    tip_c = ((m.fingertip @ bend.T) @ roll.T) @ basis.T + wrist + shift
    tip_xy, _ = scene.camera.project(tip_c[None, :])
    point: tuple[float, float] | None = (float(tip_xy[0, 0]), float(tip_xy[0, 1]))
    if not (0 <= point[0] < w and 0 <= point[1] < h):
        point = None
    skin = np.zeros((h, w), bool)
    if hard is None:
        frame = _hand_base(scene).copy()
    else:
        frame = _hard_base(scene, hard).copy()
        if hard.other_hand > 0:
            # the left hand: the subject's hand mirrored, entering from the right edge, a little further back
            o_roll, o_bend = hand_rotations(-5.0, 0.0, 0.0)
            o_wrist = np.array(
                [8.5 + 14.0 * (1.0 - hard.other_hand) + 7.0, wrist[1] - 2.5, wrist[2] - 6.0],
                np.float32,
            )
            _draw_hand(frame, skin, m, o_roll, o_bend, o_wrist, scene, mirror=True)
    box, visible = _draw_hand(frame, skin, m, roll, bend, wrist, scene, shift=shift)
    if hard is not None and hard.window > 0:
        frame = _window_light(frame, hard, scene)
    if noise:
        frame = add_sensor_noise(frame, scene, rng)
    return frame, Truth(float(yaw_deg), float(pitch_deg), box, point, visible), skin


def _draw_hand(
    frame: np.ndarray,
    skin: np.ndarray,
    m: HandModel,
    roll: np.ndarray,
    bend: np.ndarray,
    wrist: np.ndarray,
    scene: SceneConfig,
    mirror: bool = False,
    shift: np.ndarray | None = None,
) -> tuple[tuple[int, int, int, int] | None, float]:
    """Pose, shade and lay a hand over ``frame`` (in place), marking its skin in ``skin``; (hand box, visible)."""
    h, w = scene.size
    v, nrm0, tris = m.verts, m.normals, m.tris
    if mirror:  # a left hand: x flipped (fingertips to the image's left); the winding flips with it
        flip = np.array([-1.0, 1.0, 1.0], np.float32)
        v, nrm0, tris = v * flip, nrm0 * flip, tris[:, ::-1]
    # wrist bend for the hand (blended over the wrist), then roll (twisting along the forearm)
    bent = v @ bend.T
    v1 = bent * m.flex[:, None] + v * (1 - m.flex[:, None])
    n1 = (nrm0 @ bend.T) * m.flex[:, None] + nrm0 * (1 - m.flex[:, None])
    rolled = v1 @ roll.T
    v2 = rolled * m.follow[:, None] + v1 * (1 - m.follow[:, None])
    n2 = (n1 @ roll.T) * m.follow[:, None] + n1 * (1 - m.follow[:, None])
    basis = _camera_basis()
    pc = v2 @ basis.T + wrist
    if shift is not None:
        pc = pc + shift
    nc = n2 @ basis.T
    nc /= np.maximum(np.linalg.norm(nc, axis=1, keepdims=True), 1e-6)
    xy, depth = scene.camera.project(pc)
    x0 = int(np.clip(np.floor(xy[:, 0].min()) - 2, 0, w))
    x1 = int(np.clip(np.ceil(xy[:, 0].max()) + 3, 0, w))
    y0 = int(np.clip(np.floor(xy[:, 1].min()) - 2, 0, h))
    y1 = int(np.clip(np.ceil(xy[:, 1].max()) + 3, 0, h))
    if not (x1 - x0 > 2 and y1 - y0 > 2):
        return None, 0.0
    fr = rasterize(xy, depth, tris, (x0, y0, x1 - x0, y1 - y0))
    mask = fr.mask
    attr = np.concatenate(
        [
            nc,
            m.albedo,
            m.gloss[:, None],
            m.is_hand[:, None].astype(np.float32),
            m.ao[:, None],
            m.is_skin[:, None].astype(np.float32),
        ],
        axis=1,
    )
    a = fr.interpolate(tris, attr)
    nrm = a[:, 0:3] / np.maximum(np.linalg.norm(a[:, 0:3], axis=1, keepdims=True), 1e-6)
    alb = a[:, 3:6]
    view = -pc.mean(axis=0)
    view = view / np.linalg.norm(view)
    # soft self-shadowing: surfaces facing away from the camera and down are a little darker
    ao = np.clip((0.8 + 0.2 * nrm[:, 1] + 0.15 * nrm[:, 2]) * a[:, 8], 0.3, 1.0)
    col = shade(
        alb,
        nrm,
        view[None, :],
        scene.light_vector,
        scene.light_rgb,
        scene.ambient_rgb,
        ao,
        a[:, 6],
        shininess=18.0,
    )
    rgb = srgb_encode(col)
    region = frame[y0:y1, x0:x1].astype(np.float32)
    region, _cov = composite(region, mask, rgb, scene.blur_sigma)
    frame[y0:y1, x0:x1] = np.clip(region + 0.5, 0, 255).astype(np.uint8)
    hand_px = np.zeros(mask.shape, bool)
    hand_px[mask] = a[:, 7] > 0.5
    skin_px = np.zeros(mask.shape, bool)
    skin_px[mask] = a[:, 9] > 0.5
    sub = skin[y0:y1, x0:x1]
    sub[mask] = skin_px[mask]  # nearer surfaces drawn later replace what was behind
    return pixel_box(hand_px, x0, y0), visible_fraction(xy[m.is_hand], w, h)


def _recorded_bgr(srgb: tuple[int, int, int], scene: SceneConfig) -> np.ndarray:
    """The BGR the camera records for a surface of display colour ``srgb`` in the scene's light."""
    level = 0.9 * scene.light_level + 0.6 * scene.ambient_level
    lin = recorded_linear(srgb, scene, level) * scene.tint * level
    return srgb_encode(np.clip(lin, 0, 1)).astype(np.float32)[::-1]


@lru_cache(maxsize=8)
def _hard_base(scene: SceneConfig, hard: HandHard) -> np.ndarray:
    """The hard scene behind the hand: the room, a lap or the floor, and the armrest pad in its colour."""
    h, w = scene.size
    rng = np.random.default_rng([hard.seed, 29])
    bg = background(scene).astype(np.float32)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    if hard.behind != "room":
        col = _recorded_bgr(hard.behind_srgb, scene)
        tex = cv2.resize(
            rng.random((h // 16 + 2, w // 16 + 2)).astype(np.float32),
            (w, h),
            interpolation=cv2.INTER_CUBIC,
        )
        if hard.behind == "lap":  # cloth: the lower ~60% of the view, soft folds
            top = h * rng.uniform(0.3, 0.5) + 0.08 * h * np.sin(
                xx[0] / w * rng.uniform(2, 5) + rng.uniform(0, 6)
            )
            cover = (yy >= top[None, :]).astype(np.float32)
            shade_ = 0.85 + 0.3 * tex
        else:  # floor: boards or tiles, the whole view below the armrest line
            top = np.full(w, h * rng.uniform(0.1, 0.3), np.float32)
            cover = (yy >= top[None, :]).astype(np.float32)
            pitch = rng.uniform(0.06, 0.14) * w
            lines = (np.abs(((xx + 0.3 * yy) % pitch) - pitch / 2) > 1.5).astype(np.float32)
            shade_ = (0.8 + 0.25 * tex) * (0.75 + 0.25 * lines)
        cover = cv2.GaussianBlur(cover, (0, 0), 2.0)[..., None]
        bg = bg * (1 - cover) + (col[None, None, :] * shade_[..., None]) * cover
    if hard.armrest_srgb is not None:
        col = _recorded_bgr(hard.armrest_srgb, scene)
        y = int(h * rng.uniform(0.55, 0.7))
        pad = np.zeros((h, w), np.float32)
        cv2.rectangle(
            pad,
            (-10, y),
            (int(w * rng.uniform(0.35, 0.6)), y + int(h * 0.35)),
            1.0,
            -1,
            cv2.LINE_AA,
        )
        grain = 0.9 + 0.2 * cv2.resize(rng.random((4, w // 6 + 2)).astype(np.float32), (w, h))
        bg = bg * (1 - pad[..., None]) + (col[None, None, :] * grain[..., None]) * pad[..., None]
    out = np.clip(bg + 0.5, 0, 255).astype(np.uint8)
    return cv2.GaussianBlur(out, (0, 0), 1.5)


def _window_light(frame: np.ndarray, hard: HandHard, scene: SceneConfig) -> np.ndarray:
    """Daylight from a window at one side: brighter and bluer towards it, with a soft-edged patch of sun."""
    h, w = scene.size
    rng = np.random.default_rng([hard.seed, 31])
    xx = np.arange(w, dtype=np.float32) / w
    ramp = xx if hard.window_side > 0 else 1.0 - xx
    gain = 1.0 + hard.window * (0.9 * ramp**2)[None, :] * np.ones((h, 1), np.float32)
    cx, cy = (
        (0.75 if hard.window_side > 0 else 0.25) * w + rng.uniform(-0.1, 0.1) * w,
        rng.uniform(0.2, 0.8) * h,
    )
    patch = np.zeros((h, w), np.float32)
    cv2.ellipse(
        patch,
        (int(cx), int(cy)),
        (int(w * rng.uniform(0.1, 0.2)), int(h * rng.uniform(0.15, 0.3))),
        float(rng.uniform(0, 180)),
        0,
        360,
        1.0,
        -1,
    )
    gain = gain + hard.window * 1.2 * cv2.GaussianBlur(patch, (0, 0), 6.0)
    daylight = np.array([1.08, 1.0, 0.93], np.float32)  # BGR: bluer than indoor light
    lit = frame.astype(np.float32) * gain[..., None] * (1 + (daylight - 1) * hard.window)
    return np.clip(lit + 0.5, 0, 255).astype(np.uint8)
