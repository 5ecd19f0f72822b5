"""Human-like motion: minimum-jerk turns and nods, sway, breathing, blinks and talking.

Every motion is defined in seconds and sampled at the frame times, so any frame rate
works. An intended motion follows the minimum-jerk profile of Flash and Hogan (1985),
s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5, the bell-shaped velocity of human point-to-point
movements; durations (0.35-1.3 s) and amplitudes (10-40 degrees, half of them small,
10-20 degrees, as seated users make) vary. On top ride involuntary sway (a few slow
sinusoids, about a degree), breathing (a slow pitch/shift cycle), blinks (Poisson, about
0.25 s each) and talking (a 3-6 Hz mouth opening in bursts).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wheelintent.core.intents import WINDOW

#: The motion classes of each family (docs/DATASET.md), with the pose at each end.
CLASSES: dict[str, dict[str, tuple[str, str]]] = {
    "rotation": {
        "centre": ("centre", "centre"),
        "centre_to_right": ("centre", "right"),
        "centre_to_left": ("centre", "left"),
        "right_to_centre": ("right", "centre"),
        "left_to_centre": ("left", "centre"),
    },
    "vertical": {
        "centre": ("centre", "centre"),
        "centre_to_up": ("centre", "up"),
        "centre_to_down": ("centre", "down"),
        "up_to_centre": ("up", "centre"),
        "down_to_centre": ("down", "centre"),
    },
}
#: Sign of the angle of each side pose: yaw > 0 = subject's own right, pitch > 0 = up.
SIDE_SIGN = {"right": 1.0, "left": -1.0, "up": 1.0, "down": -1.0, "centre": 0.0}


def min_jerk(tau: np.ndarray) -> np.ndarray:
    """Minimum-jerk position profile s(tau) on [0,1] (Flash & Hogan 1985); clipped outside."""
    t = np.clip(tau, 0.0, 1.0)
    return t**3 * (10 - 15 * t + 6 * t * t)


@dataclass(frozen=True)
class Move:
    """One point-to-point motion of an angle: from ``a0`` to ``a1`` degrees, starting at ``t0`` s."""

    t0: float
    duration: float
    a0: float
    a1: float

    def at(self, t: np.ndarray) -> np.ndarray:
        return self.a0 + (self.a1 - self.a0) * min_jerk((t - self.t0) / self.duration)


def piecewise(moves: list[Move], t: np.ndarray, start: float = 0.0) -> np.ndarray:
    """An angle track made of consecutive moves (each holds its end value until the next)."""
    out = np.full(t.shape, start, np.float64)
    for m in sorted(moves, key=lambda m: m.t0):
        after = t >= m.t0
        out[after] = m.at(t[after])
    return out


@dataclass
class Track:
    """Per-frame values of everything that moves, sampled at the frame times."""

    t: np.ndarray
    yaw: np.ndarray
    pitch: np.ndarray
    roll: np.ndarray
    shift: np.ndarray  # (n,3) cm
    blink: np.ndarray
    mouth: np.ndarray
    intended: np.ndarray | None = None  # True while an intended motion (a turn or nod) is under way


def _during(moves: list[Move], t: np.ndarray) -> np.ndarray:
    """True at the times ``t`` inside any of the moves."""
    out = np.zeros(t.shape, bool)
    for m in moves:
        out |= (t >= m.t0) & (t <= m.t0 + m.duration)
    return out


def amplitude(rng: np.random.Generator, family: str) -> float:
    """Amplitude (deg) of an intended motion: half small (10-20), half large (20-40; nods to 35)."""
    hi = 40.0 if family == "rotation" else 35.0
    return float(rng.uniform(10, 20) if rng.random() < 0.5 else rng.uniform(20, hi))


def involuntary(
    t: np.ndarray, rng: np.random.Generator, sway_deg: float, blink_rate: float, talk_prob: float
) -> Track:
    """Still-but-alive motion: sway, breathing, blinks and talking over times ``t`` (s)."""
    n = t.size

    def sines(amp: float, k: int = 3) -> np.ndarray:
        out = np.zeros(n)
        for _ in range(k):
            f = rng.uniform(0.08, 0.7)
            out += amp / k * 1.6 * np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi))
        return out

    breath_f = rng.uniform(0.2, 0.33)
    breath = np.sin(2 * np.pi * breath_f * t + rng.uniform(0, 2 * np.pi))
    yaw = sines(sway_deg)
    pitch = sines(sway_deg * 0.8) + 0.35 * breath
    roll = sines(sway_deg * 0.6)
    shift = np.stack([sines(0.25), sines(0.15) + 0.12 * breath, sines(0.3)], axis=1)
    blink = np.zeros(n)
    span = float(t[-1] - t[0]) + 1.0 if n else 1.0
    k = rng.poisson(blink_rate * span)
    for tb in rng.uniform(t[0] - 0.3, t[0] + span, size=k) if n else []:
        dur = rng.uniform(0.18, 0.32)
        x = (t - tb) / dur
        shape = np.where(x < 0.35, x / 0.35, np.where(x < 0.5, 1.0, 1 - (x - 0.5) / 0.5))
        blink = np.maximum(blink, np.clip(shape, 0, 1) * ((x >= 0) & (x <= 1)))
    mouth = np.zeros(n)
    if rng.random() < talk_prob:
        f = rng.uniform(3.0, 6.0)
        env = np.clip(
            np.sin(2 * np.pi * rng.uniform(0.2, 0.5) * t + rng.uniform(0, 6.3)) + 0.3, 0, 1
        )
        mouth = (
            env
            * np.clip(np.sin(2 * np.pi * f * t + rng.uniform(0, 6.3)), 0, 1)
            * rng.uniform(0.4, 1.0)
        )
        yaw = yaw + 0.4 * env * np.sin(2 * np.pi * 1.3 * t)
        pitch = pitch + 0.6 * env * np.sin(2 * np.pi * f / 2 * t)
    return Track(t, yaw, pitch, roll, shift, blink, mouth)


def window_track(
    family: str,
    label: str,
    frame_rate: float,
    rng: np.random.Generator,
    sway_deg: float = 1.0,
    blink_rate: float = 0.3,
    talk_prob: float = 0.3,
) -> Track:
    """The 10 frames of one labelled window: the intended motion plus involuntary motion.

    Windows may start or end mid-motion: the motion (0.35-1.3 s) is placed so that at
    least half of its amplitude and at least 6 degrees fall inside the window.
    """
    if family not in CLASSES or label not in CLASSES[family]:
        raise ValueError(f"unknown motion class {family}/{label}")
    start_pose, end_pose = CLASSES[family][label]
    t = np.arange(WINDOW) / frame_rate
    span = (WINDOW - 1) / frame_rate
    rest = rng.uniform(-2.5, 2.5, size=2)  # the person's own "straight ahead"
    base = involuntary(t, rng, sway_deg, blink_rate, talk_prob)
    main = np.full(WINDOW, rest[0] if family == "rotation" else rest[1])
    if label != "centre":
        side = end_pose if start_pose == "centre" else start_pose
        amp = amplitude(rng, family) * SIDE_SIGN[side]
        c = main[0]
        a0, a1 = (c, c + amp) if start_pose == "centre" else (c + amp, c + rng.uniform(-2, 2))
        for _ in range(200):
            dur = float(rng.uniform(0.35, 1.3))
            t0 = float(rng.uniform(-0.45 * dur, span - 0.4 * dur))
            mv = Move(t0, dur, a0, a1)
            inside = abs(mv.at(np.array([span]))[0] - mv.at(np.array([0.0]))[0])
            if inside >= max(0.5 * abs(amp), 6.0):
                break
        else:  # pragma: no cover - the loop above almost always succeeds
            mv = Move(0.0, span, a0, a1)
        main = mv.at(t)
        base.roll = base.roll + 0.06 * (main - main[0]) * rng.uniform(-1, 1)
    other = rng.uniform(-2.0, 2.0)
    if family == "rotation":
        yaw = base.yaw * 0.7 + main
        pitch = base.pitch * 0.7 + other
    else:
        pitch = base.pitch * 0.7 + main
        yaw = base.yaw * 0.7 + other
    intended = _during([mv], t) if label != "centre" else np.zeros(t.shape, bool)
    return Track(t, yaw, pitch, base.roll, base.shift, base.blink, base.mouth, intended)


def pose_angles(pose: str, rng: np.random.Generator) -> tuple[float, float]:
    """(yaw, pitch) of a single-frame pose: centre within 4 deg; left/right yaw 12-40; up/down pitch 12-35."""
    if pose == "centre":
        return float(rng.uniform(-3.5, 3.5)), float(rng.uniform(-3.5, 3.5))
    if pose in ("left", "right"):
        return float(SIDE_SIGN[pose] * rng.uniform(12, 40)), float(rng.uniform(-5, 5))
    if pose in ("up", "down"):
        return float(rng.uniform(-5, 5)), float(SIDE_SIGN[pose] * rng.uniform(12, 35))
    raise ValueError(f"unknown pose {pose!r}")


CLIP_KINDS = ("stationary", "rotation", "vertical", "mixed", "leaves")


def clip_track(
    kind: str,
    seconds: float,
    frame_rate: float,
    rng: np.random.Generator,
    sway_deg: float = 1.0,
    blink_rate: float = 0.3,
    talk_prob: float = 0.3,
) -> Track:
    """A long recording: stationary, turning only, nodding only, mixed, or leaving the frame."""
    if kind not in CLIP_KINDS:
        raise ValueError(f"unknown clip kind {kind!r}")
    n = max(1, int(round(seconds * frame_rate)))
    t = np.arange(n) / frame_rate
    base = involuntary(t, rng, sway_deg, blink_rate, talk_prob)
    yaw_moves: list[Move] = []
    pitch_moves: list[Move] = []
    now = float(rng.uniform(0.3, 1.2))
    cur = {"yaw": 0.0, "pitch": 0.0}
    while kind in ("rotation", "vertical", "mixed") and now < seconds - 0.5:
        fam = kind if kind != "mixed" else ("rotation" if rng.random() < 0.5 else "vertical")
        axis = "yaw" if fam == "rotation" else "pitch"
        dur = float(rng.uniform(0.4, 1.2))
        if abs(cur[axis]) > 3:  # go back to centre
            target = float(rng.uniform(-2, 2))
        else:
            target = amplitude(rng, fam) * (1 if rng.random() < 0.5 else -1)
        (yaw_moves if axis == "yaw" else pitch_moves).append(Move(now, dur, cur[axis], target))
        cur[axis] = target
        now += dur + float(rng.uniform(0.4, 1.8))
    yaw = piecewise(yaw_moves, t) + base.yaw
    pitch = piecewise(pitch_moves, t) + base.pitch
    shift = base.shift.copy()
    if kind == "leaves":
        side = 1 if rng.random() < 0.5 else -1
        t_out = float(rng.uniform(0.15, 0.35)) * seconds
        t_back = t_out + float(rng.uniform(0.3, 0.45)) * seconds
        away = Move(t_out, float(rng.uniform(0.8, 1.5)), 0.0, side * float(rng.uniform(45, 60)))
        back = Move(t_back, float(rng.uniform(0.8, 1.5)), away.a1, 0.0)
        shift[:, 0] += piecewise([away, back], t)
        yaw = yaw + piecewise(
            [
                Move(away.t0, away.duration, 0, -side * 15.0),
                Move(back.t0, back.duration, -side * 15.0, 0),
            ],
            t,
        )
    return Track(
        t, yaw, pitch, base.roll, shift, base.blink, base.mouth, _during(yaw_moves + pitch_moves, t)
    )
