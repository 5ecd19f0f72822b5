"""Hard scenes, as real rooms are: what a recording holds besides the subject, drawn per recording.

A :class:`Style` is fixed for one recording (a session of pose frames and windows, or a
long clip): a skin-coloured room (beige, peach, cream, wood, red, orange) and a sand
shirt, selfie framing (the face 40-60% of the frame width, the chin near the bottom
edge) or chair framing, a face off-centre or partly outside the frame, the exposure time
(motion blur), and whether the person's jaw moves when they talk. :class:`Events` are
what happens over its frames: a second person further back (still, or walking across),
a hand raised to the face, auto-exposure steps. ``plain`` scenes have none of it, ``hard``
scenes have most of it, ``mixed`` scenes have it at the rates of real footage.
Everything is drawn from random streams of its own, so a plain scene stays as it was.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wheelintent.synth.head_model import geometry
from wheelintent.synth.motion import Move, Track, piecewise
from wheelintent.synth.scene import SAND_SHIRT, SKIN_BACKDROPS, SceneConfig, recorded_linear
from wheelintent.synth.subjects import Subject, make_subject

SCENE_MODES = ("plain", "hard", "mixed")

#: Probability of each hard feature per recording (``placement``: off-centre, partly out).
RATES: dict[str, dict[str, float]] = {
    "plain": {
        "skin_room": 0.0,
        "sand_shirt": 0.0,
        "selfie": 0.0,
        "offcentre": 0.0,
        "partial": 0.0,
        "second_person": 0.0,
        "walks": 0.0,
        "hand": 0.0,
        "exposure_steps": 0.0,
        "jaw": 0.0,
        "blur": 0.0,
    },
    "hard": {
        "skin_room": 0.85,
        "sand_shirt": 0.5,
        "selfie": 0.5,
        "offcentre": 0.35,
        "partial": 0.3,
        "second_person": 0.5,
        "walks": 0.5,
        "hand": 0.35,
        "exposure_steps": 0.6,
        "jaw": 1.0,
        "blur": 1.0,
    },
    "mixed": {
        "skin_room": 0.4,
        "sand_shirt": 0.2,
        "selfie": 0.35,
        "offcentre": 0.25,
        "partial": 0.12,
        "second_person": 0.2,
        "walks": 0.5,
        "hand": 0.12,
        "exposure_steps": 0.3,
        "jaw": 1.0,
        "blur": 1.0,
    },
}
#: Subject numbers of the people in the background: never one of the subjects; a small cast,
#: so that each head is built once (about 0.6 s) and cached.
BACKGROUND_PERSON_BASE = 50_000
BACKGROUND_PEOPLE = 4
_NOSE_RADIUS_CM = 9.0  # nose tip to the neck pivot, for the image speed of a turn
_FACE_CM = 13.9  # width of the face box (cm) of an average head at the face's depth


@dataclass(frozen=True)
class Style:
    """What stays fixed over one recording besides the subject and the plain scene."""

    mode: str = "plain"
    backdrop: str = "room"  # "room" or one of SKIN_BACKDROPS
    sand_shirt: bool = False
    framing: str = "chair"  # "chair" or "selfie"
    placement: str = (
        "centre"  # "centre", "offcentre" or "partial" (the face partly out of the frame)
    )
    exposure_s: float = 0.0  # exposure time (motion blur); 0 = none
    jaw: bool = False  # the jaw drops when the person talks

    def tags(self) -> dict[str, str]:
        """The style as scenes.csv columns."""
        return {
            "scene": self.mode,
            "backdrop": self.backdrop,
            "shirt": "sand" if self.sand_shirt else "own",
            "framing": self.framing,
            "placement": self.placement,
            "exposure_ms": f"{self.exposure_s * 1000:.1f}",
            "jaw": str(int(self.jaw)),
        }


def draw_style(rng: np.random.Generator, mode: str) -> Style:
    """The style of one recording in a scene ``mode`` (plain, hard or mixed)."""
    if mode not in RATES:
        raise ValueError(f"scene must be one of {', '.join(SCENE_MODES)}, not {mode!r}")
    if mode == "plain":
        return Style()
    p = RATES[mode]
    u = rng.random(8)
    backdrop = str(rng.choice(list(SKIN_BACKDROPS))) if u[0] < p["skin_room"] else "room"
    placement = (
        "partial" if u[3] < p["partial"] else ("offcentre" if u[4] < p["offcentre"] else "centre")
    )
    exposure = (
        float(np.exp(rng.uniform(np.log(1 / 250), np.log(1 / 30)))) if u[5] < p["blur"] else 0.0
    )
    return Style(
        mode,
        backdrop,
        bool(u[1] < p["sand_shirt"]),
        "selfie" if u[2] < p["selfie"] else "chair",
        placement,
        exposure,
        bool(u[6] < p["jaw"]),
    )


def styled_scene(
    base: SceneConfig, style: Style, rng: np.random.Generator, s: Subject
) -> SceneConfig:
    """The plain scene ``base`` with the style's room, shirt, framing and placement."""
    if style.mode == "plain":
        return base
    h, w = base.size
    sc = base.with_(backdrop=style.backdrop)
    if style.sand_shirt:
        level = 0.9 * sc.light_level + 0.6 * sc.ambient_level
        sc = sc.with_(clothes_rgb=tuple(float(c) for c in recorded_linear(SAND_SHIRT, sc, level)))
    focal, dist, (ox, oy) = sc.camera.focal, sc.distance_cm, sc.head_offset_cm
    face_cm = _FACE_CM * s.head_width
    if style.framing == "selfie":
        hfov = np.radians(rng.uniform(48, 60) if w < h else rng.uniform(60, 75))
        focal = w / 2 / np.tan(hfov / 2)
        frac = rng.uniform(0.4, 0.6)
        dist = focal * face_cm / (frac * w) + 6.0
        chin_row = h * rng.uniform(0.82, 0.97)
        chin_y, chin_z = geometry(s).chin_y - 0.6, 5.5  # the face box's lower edge, head-local cm
        oy = float((h / 2 - chin_row) * (dist - chin_z) / focal - chin_y)
        ox = float(rng.uniform(-0.1, 0.1) * w / focal * dist)
    half_w_cm = w / 2 / focal * dist
    if style.placement == "offcentre":
        ox = float((1 if rng.random() < 0.5 else -1) * rng.uniform(0.35, 0.6) * half_w_cm)
    elif style.placement == "partial":  # 15-45% of the face box outside the left or right edge
        out = rng.uniform(0.15, 0.45)
        hw = face_cm / 2 * focal / (dist - 6.0)
        centre_px = w - hw + 2 * out * hw
        ox = float((1 if rng.random() < 0.5 else -1) * (centre_px - w / 2) / focal * dist)
    return sc.with_(
        focal_px=float(focal * 576.0 / h), distance_cm=float(dist), head_offset_cm=(ox, float(oy))
    )


@dataclass
class Events:
    """Per-frame happenings of a recording besides the subject's own motion."""

    gain: np.ndarray  # auto-exposure gain per frame
    hand: np.ndarray  # 0 no hand .. 1 the hand touches the face
    hand_spot: int
    person: str  # background person: "none", "still" or "walks"
    person_subject: Subject | None
    person_scene: SceneConfig | None
    person_x_cm: np.ndarray  # their sideways shift per frame (walking)
    person_yaw: np.ndarray
    person_pitch: np.ndarray

    def tags(self) -> dict[str, str]:
        """The events as scenes.csv columns."""
        return {
            "background_person": self.person,
            "hand_on_face": str(int(self.hand.max(initial=0) > 0.5)),
            "exposure_steps": str(int(np.ptp(self.gain) > 0.05 if self.gain.size else 0)),
        }


def _ramp(t: np.ndarray, t0: float, rise: float, hold: float, fall: float) -> np.ndarray:
    """0 -> 1 over ``rise`` s from ``t0``, 1 for ``hold`` s, back to 0 over ``fall`` s (smooth)."""
    up = piecewise([Move(t0, rise, 0.0, 1.0), Move(t0 + rise + hold, fall, 1.0, 0.0)], t)
    return np.clip(up, 0, 1)


def draw_events(
    rng: np.random.Generator,
    mode: str,
    t: np.ndarray,
    scene: SceneConfig,
    unit: int,
    still: bool = False,
) -> Events:
    """What happens over frame times ``t`` of a recording (``still``: one frame, nothing moves)."""
    n = t.size
    p = RATES[mode]
    gain = np.ones(n)
    hand = np.zeros(n)
    u = rng.random(5)
    span = float(t[-1] - t[0]) if n > 1 else 0.0
    if u[0] < p["exposure_steps"]:
        if still:
            gain[:] = rng.uniform(0.7, 1.4)
        else:
            for _ in range(max(1, rng.poisson(0.25 * span))):
                t0 = rng.uniform(t[0], t[0] + max(span, 1e-3))
                f = rng.uniform(0.55, 0.85) if rng.random() < 0.5 else rng.uniform(1.2, 1.6)
                tau = rng.uniform(0.25, 0.9)
                gain *= 1 + (f - 1) * np.exp(-np.clip(t - t0, 0, None) / tau) * (t >= t0)
    spot = int(rng.integers(4))
    if u[1] < p["hand"]:
        if still or span < 1.5:
            hand[:] = 1.0 if rng.random() < 0.7 else rng.uniform(0.6, 1.0)
        else:
            t0 = rng.uniform(t[0], t[0] + 0.6 * span)
            hand = _ramp(t, t0, rng.uniform(0.4, 0.7), rng.uniform(1.0, 3.0), rng.uniform(0.4, 0.7))
    person, ps, psc = "none", None, None
    px = np.zeros(n)
    pyaw = np.zeros(n)
    ppitch = np.zeros(n)
    if u[2] < p["second_person"]:
        person = "walks" if (u[3] < p["walks"] and not still) else "still"
        ps = make_subject(BACKGROUND_PERSON_BASE + int(rng.integers(BACKGROUND_PEOPLE)), 0)
        d2 = scene.distance_cm + rng.uniform(90, 220)
        half = scene.size[1] / 2 / scene.camera.focal * d2
        psc = scene.with_(
            distance_cm=float(d2),
            head_offset_cm=(0.0, float(rng.uniform(-5, 30))),
            blur_sigma=float(rng.uniform(1.0, 2.2)),
            clothes_rgb=None,
        )
        if person == "walks":
            side = 1 if rng.random() < 0.5 else -1
            speed = rng.uniform(50, 120)
            start = rng.uniform(t[0] - 0.3 * span, t[0] + 0.3 * span) if span else t[0]
            x_start = -side * (half + 25)
            px = x_start + side * speed * (t - start)
            if span < 1.5:  # a short window: they are in view while it lasts
                px = side * rng.uniform(-0.6, 0.6) * half + side * speed * (t - t[0])
            pyaw = np.full(n, -side * rng.uniform(55, 85))
            ppitch = np.full(n, rng.uniform(-5, 5))
        else:
            px = np.full(n, (1 if rng.random() < 0.5 else -1) * rng.uniform(0.25, 0.8) * half)
            turns = [
                Move(
                    float(rng.uniform(t[0], t[0] + max(span, 1e-3))),
                    float(rng.uniform(0.4, 1.0)),
                    0.0,
                    float(rng.uniform(-35, 35)),
                )
                for _ in range(int(rng.integers(0, 3)) if span else 0)
            ]
            turns.sort(key=lambda m: m.t0)
            prev = float(rng.uniform(-30, 30))
            moves = []
            for m in turns:
                moves.append(Move(m.t0, m.duration, prev, m.a1))
                prev = m.a1
            pyaw = piecewise(moves, t, start=moves[0].a0 if moves else prev)
            ppitch = np.full(n, rng.uniform(-10, 10))
    return Events(gain, hand, spot, person, ps, psc, px, pyaw, ppitch)


def streaks(track: Track, scene: SceneConfig, exposure_s: float, frame_rate: float) -> np.ndarray:
    """Image motion (dx, dy px) of the face during each frame's exposure, from the track's speeds."""
    n = track.t.size
    if exposure_s <= 0 or n < 2:
        return np.zeros((n, 2))
    k = scene.px_per_cm()
    dt = 1.0 / frame_rate
    dyaw = np.radians(np.gradient(track.yaw, dt))
    dpitch = np.radians(np.gradient(track.pitch, dt))
    dshift = np.gradient(track.shift, dt, axis=0)
    vx = -dyaw * _NOSE_RADIUS_CM * k + dshift[:, 0] * k
    vy = -dpitch * _NOSE_RADIUS_CM * k - dshift[:, 1] * k
    return np.stack([vx, vy], axis=1) * exposure_s
