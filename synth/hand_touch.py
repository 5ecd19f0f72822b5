"""A hand raised to the face: a shaded 2-D hand and forearm drawn over the frame in front of the face.

The hand is built in hand-local centimetres (origin at the wrist, ``y`` towards the
fingertips, ``x`` towards the thumb): an elliptic palm, four fanned fingers and a thumb as
round-capped strokes, a forearm running down out of the frame. It is scaled by the face's
size, placed on the chin, a cheek or over the mouth, lit like the head (a rounded bulge
from the distance to its outline, the light's side brighter) and coloured with the
subject's skin, so that it is as skin-like as the face it touches.
"""

from __future__ import annotations

import cv2
import numpy as np

from wheelintent.synth.render import srgb_encode
from wheelintent.synth.scene import SceneConfig
from wheelintent.synth.subjects import Subject

#: Finger base x (cm, little .. index), length and fan angle (deg); the thumb leaves the radial side.
_FINGERS = ((-2.9, 6.0, -9.0), (-1.0, 7.6, -3.0), (0.95, 8.2, 2.0), (2.85, 7.4, 7.0))
_FINGER_W = 1.75
_PALM = ((0.0, 4.8), (4.2, 5.0))
_THUMB = ((3.3, 3.2), 5.6, 48.0, 2.0)
_FOREARM_W = 6.2
#: Most pixels the hand is drawn at; a bigger one (near the camera) is drawn smaller and resized up.
MAX_HAND_PIXELS = 30_000
#: Where the hand goes, per spot: palm centre (fraction of the face box) and finger direction (deg from up).
_SPOTS = {
    0: ((0.62, 1.02), -28.0, False),
    1: ((0.10, 0.80), 16.0, False),
    2: ((0.90, 0.80), -16.0, True),
    3: ((0.45, 0.80), 72.0, False),
}


def _strokes(k: float, centre: tuple[float, float], theta_deg: float, mirror: bool):
    """The hand's strokes in image coordinates: (kind, points, thickness px) with a cm -> px map."""
    t = np.radians(theta_deg)
    d = np.array([np.sin(t), -np.cos(t)])  # towards the fingertips
    e = np.array([np.cos(t), np.sin(t)])  # towards the thumb
    sgn = -1.0 if mirror else 1.0
    c = np.asarray(centre, np.float64)

    def img(px: float, py: float) -> np.ndarray:
        return c + k * ((sgn * px) * e + (py - _PALM[0][1]) * d)

    out = [("line", (img(0, 1.0), img(0, -45.0)), _FOREARM_W * k)]
    (tx, ty), tl, ta, tw = _THUMB
    a = np.radians(ta)
    out.append(("line", (img(tx, ty), img(tx + tl * np.sin(a), ty + tl * np.cos(a))), tw * k))
    for fx, fl, fa in _FINGERS:
        a = np.radians(fa)
        out.append(
            ("line", (img(fx, 8.6), img(fx + fl * np.sin(a), 8.6 + fl * np.cos(a))), _FINGER_W * k)
        )
    return out, img


def draw_hand_on_face(
    frame: np.ndarray,
    s: Subject,
    scene: SceneConfig,
    face_box: tuple[float, float, float, float],
    amount: float,
    spot: int,
) -> float:
    """Draw the subject's hand at ``spot`` of the face (in place); returns the fraction of the face box it covers.

    ``amount`` 1 touches the face; below 1 the hand is lower, on its way up from below the frame.
    """
    h, w = frame.shape[:2]
    fx, fy, fw, fh = face_box
    k = fw / 15.0  # px per cm at the face (the box spans about 15 cm)
    (u, v), theta, mirror = _SPOTS[int(spot) % len(_SPOTS)]
    drop = (1.0 - float(np.clip(amount, 0, 1))) * (h - fy + 6 * fh)
    centre = (fx + u * fw, fy + v * fh + drop)
    strokes, img = _strokes(k, centre, theta, mirror)
    pts = np.concatenate([np.stack(p) for _, p, _ in strokes])
    r = max(t for _, _, t in strokes) / 2 + 6 * k
    x0 = int(np.clip(np.floor(pts[:, 0].min() - r), 0, w))
    x1 = int(np.clip(np.ceil(pts[:, 0].max() + r), 0, w))
    y0 = int(np.clip(np.floor(pts[:, 1].min() - r), 0, h))
    y1 = int(np.clip(np.ceil(pts[:, 1].max() + r), 0, h))
    if x1 - x0 < 2 or y1 - y0 < 2:
        return 0.0
    off = np.array([x0, y0], np.float64)
    # drawn at a scale f <= 1 that keeps it under MAX_HAND_PIXELS, then resized to the frame
    rw, rh = x1 - x0, y1 - y0
    f = min(1.0, float(np.sqrt(MAX_HAND_PIXELS / (rw * rh))))
    sw, sh = max(2, int(round(rw * f))), max(2, int(round(rh * f)))
    mask = np.zeros((sh, sw), np.uint8)

    def q(p: np.ndarray) -> tuple[int, int]:
        return int(round((p[0] - off[0]) * f * 8)), int(round((p[1] - off[1]) * f * 8))

    for _, (p0, p1), thick in strokes:
        cv2.line(mask, q(p0), q(p1), 255, max(1, int(round(thick * f))), cv2.LINE_8, shift=3)
    pc = img(*_PALM[0])
    cv2.ellipse(
        mask,
        q(pc),
        (int(_PALM[1][0] * k * f * 8), int(_PALM[1][1] * k * f * 8)),
        float(theta),
        0,
        360,
        255,
        -1,
        cv2.LINE_8,
        shift=3,
    )
    k = k * f  # px per cm in the drawing
    # the rounded bulge of the fingers and palm, brighter on the light's side; creases between fingers
    dist = cv2.distanceTransform((mask > 0).astype(np.uint8), cv2.DIST_L2, 3)
    bulge = np.sqrt(np.clip(dist / max(1.1 * k, 1.0), 0, 1))
    xx = np.arange(sw, dtype=np.float32)[None, :]
    side = 1.0 + 0.25 * float(scene.light_vector[0]) * np.clip(
        (xx - (pc[0] - x0) * f) / (6 * k), -1, 1
    )
    shade = (0.45 + 0.55 * bulge) * side
    crease = np.ones_like(shade)
    for (fa_x, _, fa), (fb_x, fl_b, fb) in zip(_FINGERS[:-1], _FINGERS[1:], strict=True):
        mid = (fa_x + fb_x) / 2
        a = np.radians((fa + fb) / 2)
        p0, p1 = img(mid, 8.9), img(mid + 0.7 * fl_b * np.sin(a), 8.9 + 0.7 * fl_b * np.cos(a))
        cv2.line(crease, q(p0), q(p1), 0.55, max(1, int(round(0.18 * k))), cv2.LINE_AA, shift=3)
    skin = np.asarray(s.skin, np.float32)
    lin = skin[None, None, :] * (
        (shade * crease)[..., None] * scene.light_rgb * 0.9 + scene.ambient_rgb * 0.7
    )
    for fx_, fl, fa in _FINGERS:  # nails near the fingertips
        a = np.radians(fa)
        tip = img(fx_ + (fl - 0.9) * np.sin(a), 8.6 + (fl - 0.9) * np.cos(a))
        cv2.circle(
            lin,
            q(tip),
            max(1, int(round(0.55 * k * 8))),
            tuple(float(c) for c in np.clip(skin * 1.35 + 0.04, 0, 1) * scene.light_rgb * 0.8),
            -1,
            cv2.LINE_AA,
            shift=3,
        )
    bgr = np.ascontiguousarray(srgb_encode(lin)[..., ::-1])
    alpha = cv2.GaussianBlur(
        mask.astype(np.float32) / 255.0, (0, 0), max(0.5, scene.blur_sigma * f)
    )
    if f < 1:
        bgr = cv2.resize(bgr, (rw, rh), interpolation=cv2.INTER_LINEAR)
        alpha = cv2.resize(alpha, (rw, rh), interpolation=cv2.INTER_LINEAR)
        mask = cv2.resize(mask, (rw, rh), interpolation=cv2.INTER_LINEAR)
    frame[y0:y1, x0:x1] = cv2.blendLinear(frame[y0:y1, x0:x1], bgr, 1.0 - alpha, alpha)
    # how much of the face box the hand covers
    bx0, by0 = max(int(fx), x0), max(int(fy), y0)
    bx1, by1 = min(int(fx + fw), x1), min(int(fy + fh), y1)
    if bx1 <= bx0 or by1 <= by0:
        return 0.0
    covered = float((mask[by0 - y0 : by1 - y0, bx0 - x0 : bx1 - x0] > 127).sum())
    return float(np.clip(covered / max(fw * fh, 1.0), 0, 1))
