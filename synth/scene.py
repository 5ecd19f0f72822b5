"""The scene around the head or hand: camera, lighting, background, clothing, sensor finish.

A scene is what stays fixed during one recording: the camera on the chair, the room
behind the subject (a wall with non-skin-coloured clutter, out of focus), the light
(direction, level, colour temperature with a partial auto white balance) and the
sensor (noise level, lens blur). Backgrounds are rendered once per scene and cached.
In the plain room no background colour is skin-like: every clutter colour is tested
against a skin box in YCrCb and in hue/saturation and redrawn if it falls inside. A
skin-coloured room (``backdrop``, the hard scenes) is the opposite on purpose.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache

import cv2
import numpy as np

from wheelintent.synth.render import Camera, srgb_encode

#: Black-body colours (sRGB 0..255) at a few colour temperatures, for the light's tint.
_KELVIN = (
    (2700, (255, 169, 87)),
    (3000, (255, 180, 107)),
    (3500, (255, 196, 137)),
    (4000, (255, 209, 163)),
    (4500, (255, 219, 186)),
    (5000, (255, 228, 206)),
    (5500, (255, 236, 224)),
    (6000, (255, 243, 239)),
    (6500, (255, 249, 253)),
    (7000, (245, 243, 255)),
)


#: Skin-coloured walls and furniture of real rooms (sRGB 0..255): each falls inside the
#: Chai-Ngan YCrCb skin box (core/skin.py) as the camera records it.
SKIN_BACKDROPS: dict[str, tuple[int, int, int]] = {
    "beige": (222, 200, 168),
    "peach": (236, 188, 156),
    "cream": (236, 214, 178),
    "wood": (150, 100, 62),
    "red": (160, 80, 68),
    "orange": (205, 135, 90),
}
#: A sand-coloured shirt (sRGB), as skin-like as the backdrops.
SAND_SHIRT = (194, 170, 130)


def kelvin_rgb(k: float) -> np.ndarray:
    """Linear RGB of a black-body light at ``k`` kelvin, green normalised to 1 (table interpolation)."""
    ks = np.array([t for t, _ in _KELVIN], np.float32)
    cs = np.array([c for _, c in _KELVIN], np.float32) / 255.0
    c = np.array([np.interp(k, ks, cs[:, i]) for i in range(3)], np.float32) ** 2.2
    return c / c[1]


def is_skin_like(rgb_linear: np.ndarray) -> np.ndarray:
    """True where a linear RGB colour (...,3) falls in a broad skin box (YCrCb or hue/saturation)."""
    s = np.clip(np.asarray(rgb_linear, np.float32), 0, 1) ** (1 / 2.2)
    r, g, b = s[..., 0] * 255, s[..., 1] * 255, s[..., 2] * 255
    y = 0.299 * r + 0.587 * g + 0.114 * b
    cr = (r - y) * 0.713 + 128
    cb = (b - y) * 0.564 + 128
    box = (cr > 133) & (cr < 180) & (cb > 72) & (cb < 135) & (y > 25)
    mx = np.maximum(np.maximum(r, g), b)
    mn = np.minimum(np.minimum(r, g), b)
    sat = (mx - mn) / np.maximum(mx, 1e-6)
    hue_ok = (r >= g) & (g >= b) & (sat > 0.12) & (sat < 0.8) & (mx > 40)
    return box | hue_ok


def non_skin_colour(
    rng: np.random.Generator,
    sat: tuple[float, float] = (0.0, 0.5),
    val: tuple[float, float] = (0.1, 0.8),
    tint: np.ndarray | None = None,
) -> np.ndarray:
    """A random linear RGB colour that :func:`is_skin_like` rejects, also under the light's ``tint``."""
    for _ in range(200):
        h = rng.uniform(0, 360)
        s = rng.uniform(*sat)
        v = rng.uniform(*val)
        hsv = np.array([[[h / 2, s * 255, v * 255]]], np.uint8)
        rgb = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)[0, 0].astype(np.float32) / 255.0
        lin = rgb**2.2
        seen = lin if tint is None else lin * tint
        looks = [np.clip(seen * k, 0, 1) for k in (0.3, 0.5, 0.7, 0.9, 1.1, 1.4)]
        if not bool(is_skin_like(lin)) and not any(bool(is_skin_like(c)) for c in looks):
            return lin.astype(np.float32)
    return np.array([0.05, 0.06, 0.08], np.float32)


@dataclass(frozen=True)
class SceneConfig:
    """Everything fixed during one recording; frozen so that backgrounds can be cached."""

    size: tuple[int, int] = (576, 768)  # (height, width)
    seed: int = 0  # background layout and textures
    focal_px: float = 900.0
    distance_cm: float = 62.0  # camera to head centre
    head_offset_cm: tuple[float, float] = (
        0.0,
        1.5,
    )  # head centre off the optical axis (x right, y up)
    light_dir: tuple[float, float, float] = (
        0.45,
        0.45,
        0.77,
    )  # towards the key light, camera frame
    light_level: float = 1.1
    ambient_level: float = 0.3
    colour_temp_k: float = 4500.0
    awb: float = 0.7  # 1 = the camera removes the light's tint entirely
    noise_sigma: float = 2.5  # sensor noise, 8-bit levels
    blur_sigma: float = 0.6  # lens blur on the subject, px
    jpeg_quality: int = 90
    indicator: str = "head"  # what the camera looks at: a head (a headrest behind) or a hand
    cast_shadows: bool = False  # shadow-mapped cast shadows on the head (off: see docs/SYNTH.md)
    clothes_rgb: tuple[float, float, float] | None = (
        None  # the shirt's linear colour (None: the subject's own)
    )
    backdrop: str = "room"  # "room" (nothing skin-coloured) or one of SKIN_BACKDROPS

    @property
    def camera(self) -> Camera:
        h, w = self.size
        return Camera(self.focal_px * h / 576.0, w / 2.0, h / 2.0)

    @property
    def tint(self) -> np.ndarray:
        """The light's colour as the camera records it after its partial white balance."""
        c = kelvin_rgb(self.colour_temp_k)
        t = c ** (1.0 - self.awb)
        return (t / t[1]).astype(np.float32)

    @property
    def light_rgb(self) -> np.ndarray:
        return self.light_level * self.tint

    @property
    def ambient_rgb(self) -> np.ndarray:
        return self.ambient_level * self.tint * np.array([0.95, 1.0, 1.08], np.float32)

    @property
    def light_vector(self) -> np.ndarray:
        v = np.asarray(self.light_dir, np.float32)
        return v / np.linalg.norm(v)

    def head_position(self) -> np.ndarray:
        """World position (cm) of the head centre; the camera looks down -z."""
        return np.array(
            [self.head_offset_cm[0], self.head_offset_cm[1], -self.distance_cm], np.float32
        )

    def px_per_cm(self) -> float:
        return self.camera.focal / self.distance_cm

    @classmethod
    def random(
        cls, rng: np.random.Generator, size: tuple[int, int] = (576, 768), indicator: str = "head"
    ) -> SceneConfig:
        """A random scene: light from any upper/side direction, 2700-6500 K, dim to bright."""
        az = np.radians(rng.uniform(-65, 65))
        el = np.radians(rng.uniform(5, 55))
        d = (float(np.sin(az) * np.cos(el)), float(np.sin(el)), float(np.cos(az) * np.cos(el)))
        return cls(
            size=size,
            seed=int(rng.integers(2**31)),
            focal_px=float(rng.uniform(780, 920)),
            distance_cm=float(rng.uniform(58, 70)),
            head_offset_cm=(float(rng.uniform(-3.5, 3.5)), float(rng.uniform(1.5, 5.0))),
            light_dir=d,
            light_level=float(rng.uniform(0.75, 1.35)),
            ambient_level=float(rng.uniform(0.2, 0.4)),
            colour_temp_k=float(rng.uniform(2700, 6500)),
            awb=float(rng.uniform(0.45, 0.9)),
            noise_sigma=float(rng.uniform(1.0, 4.5)),
            blur_sigma=float(rng.uniform(0.35, 0.9)),
            jpeg_quality=int(rng.integers(82, 95)),
            indicator=indicator,
        )

    def with_(self, **kw: object) -> SceneConfig:
        """A copy with some fields changed."""
        return replace(self, **kw)  # type: ignore[arg-type]


def _value_noise(rng: np.random.Generator, h: int, w: int, cell: int) -> np.ndarray:
    """Smooth value noise in [0,1], features about ``cell`` px."""
    g = rng.random((h // cell + 3, w // cell + 3)).astype(np.float32)
    big = cv2.resize(
        g, ((w // cell + 3) * cell, (h // cell + 3) * cell), interpolation=cv2.INTER_CUBIC
    )
    return big[cell : cell + h, cell : cell + w]


def recorded_linear(
    srgb: tuple[int, int, int], scene: SceneConfig, level: float = 1.0
) -> np.ndarray:
    """The linear albedo that the camera records as ``srgb`` under the scene's tinted light (x ``level``)."""
    lin = (np.asarray(srgb, np.float32) / 255.0) ** 2.2
    return (lin / (scene.tint * max(level, 1e-3))).astype(np.float32)


def _skin_room(img: np.ndarray, scene: SceneConfig, level: float, grad: np.ndarray) -> None:
    """Paint a skin-coloured room in place: the wall (wallpaper or wooden boards) and furniture."""
    rng = np.random.default_rng([scene.seed, 12])
    h, w = img.shape[:2]
    base = np.asarray(SKIN_BACKDROPS[scene.backdrop], np.float32) * rng.uniform(
        0.96, 1.03, 3
    ).astype(np.float32)
    base *= min(
        1.0, 240.0 / (1.2 * float(base.max()))
    )  # room for the light's gradient without clipping to white
    wall = recorded_linear(tuple(np.clip(base, 0, 255)), scene, level)  # type: ignore[arg-type]
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    if scene.backdrop == "wood":  # vertical boards with grain
        board = max(8, int(w * rng.uniform(0.06, 0.14)))
        grain = _value_noise(rng, h // 8 + 1, w, 6)
        grain = cv2.resize(grain, (w, h), interpolation=cv2.INTER_LINEAR)
        tone = 1 + 0.10 * (grain - 0.5) + 0.06 * np.sin(xx * rng.uniform(0.3, 0.8))
        tone *= 1 + 0.08 * ((xx // board) % 3 - 1)
        tone[(xx % board) < 2] *= 0.7
    else:  # wallpaper: faint stripes or a soft pattern
        period = rng.uniform(10, 40)
        tone = (
            1
            + 0.04 * np.sin(2 * np.pi * xx / period) * (rng.random() < 0.6)
            + 0.05 * (_value_noise(rng, h, w, 24) - 0.5)
        )
    img[:] = wall * (tone * grad)[..., None]
    # furniture: a sofa or chair back low in the frame, a wooden shelf or door at the side
    for _ in range(int(rng.integers(1, 4))):
        kind = str(rng.choice(["sofa", "shelf", "door"]))
        name = str(rng.choice(list(SKIN_BACKDROPS)))
        col = recorded_linear(SKIN_BACKDROPS[name], scene, level) * float(rng.uniform(0.8, 1.05))
        if kind == "sofa":
            y0 = int(h * rng.uniform(0.55, 0.8))
            cv2.rectangle(
                img,
                (int(w * rng.uniform(-0.1, 0.3)), y0),
                (int(w * rng.uniform(0.7, 1.1)), h),
                tuple(float(c) for c in col),
                -1,
            )
            cv2.rectangle(
                img, (0, y0), (w, y0 + max(2, h // 60)), tuple(float(c) * 0.8 for c in col), -1
            )
        else:
            cw = int(w * rng.uniform(0.12, 0.3))
            x0 = int(
                w * (rng.uniform(-0.05, 0.2) if rng.random() < 0.5 else rng.uniform(0.7, 0.95))
            )
            y0 = int(h * (rng.uniform(0.0, 0.3) if kind == "door" else rng.uniform(0.1, 0.5)))
            img[y0:h, max(x0, 0) : max(0, min(x0 + cw, w))] = col
            if kind == "shelf":
                for y in range(y0, h, max(6, int(h * 0.12))):
                    img[y : y + max(2, h // 80), max(x0, 0) : max(0, min(x0 + cw, w))] = col * 0.6


@lru_cache(maxsize=8)
def background(scene: SceneConfig, headrest: bool = True) -> np.ndarray:
    """The static room behind the subject, BGR uint8 of ``scene.size`` (cached per scene).

    ``headrest=False`` leaves out the wheelchair's headrest (someone further back is drawn
    first, then :func:`headrest_layer` over them).
    """
    return _room(scene)[0 if headrest else 1]


def headrest_layer(scene: SceneConfig) -> tuple[np.ndarray, np.ndarray]:
    """(the room with the headrest, the headrest's coverage in [0, 1]) of a scene."""
    rooms = _room(scene)
    return rooms[0], rooms[2]


@lru_cache(maxsize=8)
def _room(scene: SceneConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The room with and without the headrest (BGR uint8) and the headrest's blurred coverage."""
    rng = np.random.default_rng([scene.seed, 11])
    h, w = scene.size
    wall = non_skin_colour(rng, tint=scene.tint, sat=(0.0, 0.25), val=(0.35, 0.85))
    img = np.ones((h, w, 3), np.float32) * wall
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    lv = scene.light_vector
    grad = (
        1.0
        + 0.35 * (xx / w - 0.5) * np.sign(lv[0]) * min(1.0, abs(float(lv[0])) * 2)
        - 0.2 * (yy / h - 0.5)
    )
    img *= grad[..., None]
    img *= (1 + 0.06 * (_value_noise(rng, h, w, 40) - 0.5))[..., None]
    # clutter: door, shelves, posters, a window, boxes; none skin-coloured
    n = int(rng.integers(3, 9))
    for _ in range(n):
        kind = rng.choice(["door", "poster", "shelf", "window", "box", "stripe"])
        cw = int(rng.uniform(0.08, 0.35) * w)
        ch = int(rng.uniform(0.1, 0.6) * h)
        x0 = int(rng.uniform(-0.1, 1.0) * w)
        y0 = int(rng.uniform(-0.1, 0.9) * h)
        if kind == "window":
            col = non_skin_colour(rng, tint=scene.tint, sat=(0.0, 0.15), val=(0.8, 1.0))
        elif kind == "door":
            ch = int(h * rng.uniform(0.6, 1.0))
            y0 = h - ch
            col = non_skin_colour(rng, tint=scene.tint, sat=(0.0, 0.4), val=(0.2, 0.7))
        elif kind == "stripe":
            ch = int(rng.uniform(0.02, 0.06) * h)
            x0, cw = 0, w
            col = non_skin_colour(rng, tint=scene.tint, sat=(0.0, 0.5), val=(0.1, 0.6))
        else:
            col = non_skin_colour(rng, tint=scene.tint, sat=(0.0, 0.7), val=(0.05, 0.85))
        x1, y1 = max(x0, 0), max(y0, 0)
        x2, y2 = min(x0 + cw, w), min(y0 + ch, h)
        if x2 <= x1 or y2 <= y1:
            continue
        img[y1:y2, x1:x2] = col * grad[y1:y2, x1:x2, None]
        if kind in ("poster", "box") and rng.random() < 0.7:
            # an inner pattern: a second non-skin colour in bands
            col2 = non_skin_colour(rng, tint=scene.tint, sat=(0.0, 0.8), val=(0.05, 0.9))
            band = max(3, int(rng.uniform(4, 30)))
            sub = img[y1:y2, x1:x2]
            stripes = ((np.arange(y2 - y1)[:, None] // band) % 2 == 0) & np.ones((1, x2 - x1), bool)
            sub[stripes] = col2
        edge = 0.6
        cv2.rectangle(img, (x1, y1), (x2 - 1, y2 - 1), tuple(float(c * edge) for c in col), 2)
    # wheelchair headrest: a dark pad behind the head
    cam = scene.camera
    head = scene.head_position()
    hx = cam.cx + cam.focal * head[0] / -head[2]
    hy = cam.cy - cam.focal * head[1] / -head[2]
    k = cam.focal / (scene.distance_cm + 12.0)
    level = (0.35 + 0.45 * scene.light_level) * 1.1
    if (
        scene.backdrop != "room"
    ):  # a skin-coloured room instead (its own random stream: the room's stays)
        _skin_room(img, scene, level, grad)
    bare = img.copy()
    rest = np.zeros((h, w), np.float32)
    if rng.random() < 0.6 and scene.indicator == "head":
        pad = non_skin_colour(rng, tint=scene.tint, sat=(0.0, 0.2), val=(0.03, 0.18))
        cv2.ellipse(
            img,
            (int(hx), int(hy + 3 * k)),
            (int(13 * k), int(9 * k)),
            0,
            0,
            360,
            tuple(float(c) for c in pad),
            -1,
            cv2.LINE_AA,
        )
        cv2.ellipse(
            rest,
            (int(hx), int(hy + 3 * k)),
            (int(13 * k), int(9 * k)),
            0,
            0,
            360,
            1.0,
            -1,
            cv2.LINE_AA,
        )
    sigma = float(rng.uniform(1.0, 2.5))
    vig = 1.0 - 0.25 * (((xx - w / 2) / (w / 2)) ** 2 + ((yy - h / 2) / (h / 2)) ** 2) / 2
    finish = vig[..., None] * scene.tint * level

    def encode(im: np.ndarray) -> np.ndarray:
        out = srgb_encode(cv2.GaussianBlur(im, (0, 0), sigma) * finish)
        return np.ascontiguousarray(
            (_remove_skin_tones(out) if scene.backdrop == "room" else out)[..., ::-1]
        )

    with_rest = encode(img)
    if not rest.any():
        return with_rest, with_rest, rest
    return with_rest, encode(bare), cv2.GaussianBlur(rest, (0, 0), sigma)


def _remove_skin_tones(rgb: np.ndarray) -> np.ndarray:
    """Turn any skin-like pixel (a warm grey wall under warm light, say) into a cool grey of its lightness."""
    lin = (rgb.astype(np.float32) / 255.0) ** 2.2
    mask = is_skin_like(lin).astype(np.uint8)
    if not mask.any():
        return rgb
    mask = cv2.dilate(mask, np.ones((3, 3), np.uint8)).astype(bool)
    y = (0.299 * rgb[..., 0] + 0.587 * rgb[..., 1] + 0.114 * rgb[..., 2]).astype(np.float32)
    cool = np.stack([y - 6, y, y + 8], axis=-1)
    out = rgb.copy()
    out[mask] = np.clip(cool[mask], 0, 255).astype(np.uint8)
    return out


@lru_cache(maxsize=8)
def clothing(
    scene: SceneConfig, clothes_rgb: tuple[float, float, float]
) -> tuple[np.ndarray, np.ndarray]:
    """The subject's shoulders and shirt in front of the neck: (BGR uint8, alpha float32)."""
    h, w = scene.size
    cam = scene.camera
    head = scene.head_position()
    k = cam.focal / (scene.distance_cm + 4.0)
    hx = cam.cx + cam.focal * head[0] / -head[2]
    hy = cam.cy - cam.focal * head[1] / -head[2]
    neck_y = hy + 14.5 * k
    shoulder_y = hy + 17.5 * k
    pts = np.array(
        [
            [hx - 7.5 * k, neck_y],
            [hx - 17 * k, shoulder_y],
            [hx - 24 * k, shoulder_y + 6 * k],
            [hx - 26 * k, h + 10],
            [hx + 26 * k, h + 10],
            [hx + 24 * k, shoulder_y + 6 * k],
            [hx + 17 * k, shoulder_y],
            [hx + 7.5 * k, neck_y],
        ],
        np.float32,
    )
    alpha = np.zeros((h, w), np.float32)
    cv2.fillPoly(alpha, [np.round(pts * 8).astype(np.int32)], 1.0, cv2.LINE_AA, shift=3)
    # neckline: a scoop that shows the base of the neck
    cv2.ellipse(
        alpha,
        (int(hx), int(neck_y - 0.5 * k)),
        (int(6.2 * k), int(3.2 * k)),
        0,
        0,
        180,
        0.0,
        -1,
        cv2.LINE_AA,
    )
    rng = np.random.default_rng([scene.seed, 13])
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    lv = scene.light_vector
    shade = (
        0.55
        + 0.45 * np.clip(1 - ((xx - hx) / (26 * k)) ** 2, 0, 1)
        + 0.25 * lv[0] * (xx - hx) / (26 * k)
    )
    folds = 1 + 0.12 * (_value_noise(rng, h, w, 18) - 0.5)
    col = np.asarray(clothes_rgb, np.float32) * (shade * folds)[..., None] * scene.light_rgb * 0.9
    col += scene.ambient_rgb * np.asarray(clothes_rgb, np.float32) * 0.6
    bgr = np.ascontiguousarray(srgb_encode(col)[..., ::-1])
    alpha = cv2.GaussianBlur(alpha, (0, 0), 0.8)
    return bgr, alpha


@lru_cache(maxsize=4)
def _noise_tile(h: int, w: int, seed: int, sigma_centi: int) -> np.ndarray:
    """A cached tile of Gaussian sensor noise (int16 levels), a little larger than the frame."""
    rng = np.random.default_rng([seed, 17])
    n = rng.standard_normal((h + 32, w + 32, 3)) * (sigma_centi / 100.0)
    return np.round(n).astype(np.int16)


def add_sensor_noise(img: np.ndarray, scene: SceneConfig, rng: np.random.Generator) -> np.ndarray:
    """Add per-frame Gaussian sensor noise (a randomly shifted window of a cached noise tile)."""
    h, w = img.shape[:2]
    tile = _noise_tile(h, w, scene.seed % 1000, int(round(scene.noise_sigma * 100)))
    dy, dx = (int(v) for v in rng.integers(0, 32, size=2))
    n = tile[dy : dy + h, dx : dx + w]
    return cv2.add(img, n, dtype=cv2.CV_8U)


def encode_jpeg(img: np.ndarray, quality: int) -> bytes:
    """JPEG bytes of a BGR image (baseline, no extra metadata: same bytes for the same pixels)."""
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise RuntimeError("JPEG encoding failed")
    return buf.tobytes()
