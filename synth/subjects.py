"""Random synthetic subjects: skin tone, face and hand shape, hair, eyes, glasses, clothing.

Skin tones are drawn from the ten swatches of the Monk Skin Tone scale (Monk 2019, used by
Google's MST), which spans the whole human range from very light to very dark; consecutive
subjects are spread over the scale so that even a 2-4 subject set covers dark and light.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: The Monk Skin Tone scale swatches, sRGB hex, MST-1 (lightest) .. MST-10 (darkest).
MONK_SCALE = (
    "f6ede4",
    "f3e7db",
    "f7ead0",
    "eadaba",
    "d7bd96",
    "a07e56",
    "825c43",
    "604134",
    "3a312a",
    "292420",
)

#: Order in which subjects 0, 1, 2, ... visit the scale (1-based MST), so small sets span it.
_TONE_ORDER = (3, 9, 6, 1, 8, 5, 10, 2, 7, 4)

HAIR_STYLES = ("bald", "buzz", "short", "medium", "long")

#: Hair colours, linear RGB: black, dark brown, brown, auburn, dark blond, grey, white-grey.
_HAIR_COLOURS = (
    (0.012, 0.010, 0.009),
    (0.030, 0.018, 0.011),
    (0.070, 0.040, 0.022),
    (0.110, 0.040, 0.018),
    (0.200, 0.130, 0.060),
    (0.200, 0.195, 0.190),
    (0.45, 0.44, 0.42),
)
_HAIR_WEIGHTS = (0.30, 0.22, 0.16, 0.07, 0.08, 0.11, 0.06)

#: Iris colours, linear RGB: dark brown, brown, hazel, green, blue, grey.
_IRIS = (
    (0.025, 0.012, 0.006),
    (0.06, 0.03, 0.012),
    (0.10, 0.07, 0.025),
    (0.05, 0.09, 0.04),
    (0.06, 0.10, 0.18),
    (0.12, 0.13, 0.14),
)

#: Clothing colours, linear RGB, none of them skin-like (blues, greens, greys, purples, black).
_CLOTHES = (
    (0.02, 0.04, 0.12),
    (0.01, 0.06, 0.03),
    (0.10, 0.10, 0.11),
    (0.012, 0.012, 0.014),
    (0.07, 0.02, 0.10),
    (0.20, 0.22, 0.26),
    (0.02, 0.09, 0.10),
    (0.30, 0.32, 0.36),
    (0.13, 0.01, 0.02),
)


def _hex_to_linear(h: str) -> tuple[float, float, float]:
    """sRGB hex to linear RGB (gamma 2.2)."""
    v = [int(h[i : i + 2], 16) / 255.0 for i in (0, 2, 4)]
    return tuple(float(c**2.2) for c in v)  # type: ignore[return-value]


@dataclass(frozen=True)
class Subject:
    """One synthetic person: everything that stays the same across their frames."""

    subject_id: str
    index: int
    monk_tone: int  # 1 (lightest) .. 10 (darkest)
    skin: tuple[float, float, float]  # linear RGB albedo
    # head shape, multiplicative factors around 1
    head_width: float
    head_height: float
    head_depth: float
    jaw_width: float
    chin: float
    cheek: float
    nose_length: float
    nose_width: float
    nose_projection: float
    lip_fullness: float
    mouth_width: float
    eye_size: float
    eye_spacing: float
    brow_height: float
    brow_thickness: float
    ear_size: float
    # hair and face colour
    hair_style: str
    hair_rgb: tuple[float, float, float]
    hairline: float  # cm above the brows at the forehead
    beard: float  # 0 none .. 1 full stubble
    iris_rgb: tuple[float, float, float]
    lip_rgb: tuple[float, float, float]
    glasses: bool
    glasses_rgb: tuple[float, float, float]
    glasses_round: float  # 0 rectangular .. 1 round
    clothes_rgb: tuple[float, float, float]
    # hand shape
    hand_length: float
    hand_width: float
    finger_length: float
    finger_thickness: float
    forearm_width: float
    sleeve: bool
    # behaviour
    sway_deg: float
    blink_rate: float  # blinks per second
    talk_prob: float
    texture_seed: int


def make_subject(index: int, seed: int, indicator: str = "head") -> Subject:
    """Draw subject number ``index`` (global: train/test offsets give disjoint ids) for ``seed``."""
    rng = np.random.default_rng([seed, index, 7919])
    tone = _TONE_ORDER[index % len(_TONE_ORDER)]
    base = np.array(_hex_to_linear(MONK_SCALE[tone - 1]))
    # Swatches are display colours of lit skin; albedo is a little lower, with jitter in
    # brightness and in the red/yellow balance.
    # lit skin is more saturated than the flat swatch: more so for the lightest tones
    warm = np.array([1.0, 0.90, 0.80]) ** (1.0 if tone <= 5 else 0.5)
    skin = (
        base
        * warm
        * rng.uniform(0.62, 0.76)
        * np.array([1.0, rng.uniform(0.94, 1.02), rng.uniform(0.9, 1.02)])
    )
    n = rng.normal

    def f(sd: float) -> float:
        return float(np.clip(1.0 + n(0, sd), 1 - 2.5 * sd, 1 + 2.5 * sd))

    style = str(rng.choice(HAIR_STYLES, p=[0.10, 0.18, 0.32, 0.22, 0.18]))
    hair = _HAIR_COLOURS[int(rng.choice(len(_HAIR_COLOURS), p=_HAIR_WEIGHTS))]
    hair = tuple(float(c * rng.uniform(0.85, 1.15)) for c in hair)
    beard = float(rng.uniform(0.3, 1.0)) if rng.random() < 0.2 else 0.0
    lip = tuple(float(c) for c in skin * np.array([1.05, 0.62, 0.66]) * rng.uniform(0.8, 0.95))
    glasses = bool(rng.random() < 0.35)
    gl = ((0.01, 0.01, 0.01), (0.05, 0.03, 0.02), (0.25, 0.25, 0.27), (0.02, 0.02, 0.06))
    return Subject(
        subject_id=f"synth-{indicator}-s{index:03d}",
        index=index,
        monk_tone=tone,
        skin=tuple(float(c) for c in skin),  # type: ignore[arg-type]
        head_width=f(0.05),
        head_height=f(0.04),
        head_depth=f(0.04),
        jaw_width=f(0.08),
        chin=f(0.15),
        cheek=f(0.12),
        nose_length=f(0.08),
        nose_width=f(0.12),
        nose_projection=f(0.12),
        lip_fullness=f(0.18),
        mouth_width=f(0.08),
        eye_size=f(0.07),
        eye_spacing=f(0.04),
        brow_height=f(0.08),
        brow_thickness=f(0.25),
        ear_size=f(0.08),
        hair_style=style,
        hair_rgb=hair,
        hairline=float(rng.uniform(5.9, 7.5)),
        beard=beard,  # type: ignore[arg-type]
        iris_rgb=_IRIS[int(rng.integers(len(_IRIS)))] if tone <= 5 else _IRIS[int(rng.integers(2))],
        lip_rgb=lip,
        glasses=glasses,
        glasses_rgb=gl[int(rng.integers(len(gl)))],  # type: ignore[arg-type]
        glasses_round=float(rng.uniform(0, 1)),
        clothes_rgb=_CLOTHES[int(rng.integers(len(_CLOTHES)))],
        hand_length=f(0.06),
        hand_width=f(0.07),
        finger_length=f(0.06),
        finger_thickness=f(0.08),
        forearm_width=f(0.08),
        sleeve=bool(rng.random() < 0.6),
        sway_deg=float(rng.uniform(0.4, 1.6)),
        blink_rate=float(rng.uniform(0.15, 0.45)),
        talk_prob=float(rng.uniform(0.2, 0.6)),
        texture_seed=int(rng.integers(2**31)),
    )
