"""Hard hand scenes (issue 10), as real armrests are: what a hand recording holds besides the hand.

A :class:`HandHard` is fixed for one recording and passed to ``render_hand(..., hard=)``; the
default (``None``) is the plain scene, unchanged. It holds:

- the armrest pad's colour, in any colour including skin-like ones (wood, beige plastic);
- the sleeve's colour (a sleeve is then always worn, its cuff 3.5-9 cm from the wrist, in view),
  in any colour including skin-like ones;
- what lies behind the hand: the room (as plain scenes), a lap (trousers or a skirt of any
  colour filling the lower part of the view) or the floor (a wood or tiled floor);
- window light: daylight from one side of the view, brighter towards the window, with a
  blown-out patch of sun;
- the other (left) hand, entering from the image's right edge: ``other_hand`` 0 is out of
  view, 1 is well inside; callers ramp it over a recording's frames (``with_other_hand``).

Partial exits of the hand from the view are already drawn by callers, through
``Expression.shift_cm`` (synth.generate's ``leaves`` clips).
"""

from __future__ import annotations

import colorsys
from dataclasses import dataclass, replace

import numpy as np

from wheelintent.synth.scene import SKIN_BACKDROPS, is_skin_like
from wheelintent.synth.subjects import MONK_SCALE

BEHIND = ("room", "lap", "floor")
#: skin-like surface colours (sRGB): the skin backdrops of the head scenes and the Monk swatches
SKIN_LIKE: tuple[tuple[int, int, int], ...] = tuple(SKIN_BACKDROPS.values()) + tuple(
    (int(h[0:2], 16), int(h[2:4], 16), int(h[4:6], 16)) for h in MONK_SCALE
)


@dataclass(frozen=True)
class HandHard:
    """One recording's hard-scene style (module docstring); colours are sRGB as the camera records them."""

    armrest_srgb: tuple[int, int, int] | None = None
    sleeve_srgb: tuple[int, int, int] | None = None
    behind: str = "room"
    behind_srgb: tuple[int, int, int] = (90, 90, 90)
    window: float = 0.0  # 0 no window .. 1 strong daylight
    window_side: int = 1  # +1 the window is at the image's right, -1 at its left
    other_hand: float = 0.0  # 0 out of view .. 1 well inside the view
    sleeve_from_cm: float = (
        -6.0
    )  # the sleeve's cuff, cm up the forearm from the wrist (with sleeve_srgb)
    seed: int = 0  # the texture of the lap / floor and the sun patch

    def __post_init__(self) -> None:
        if self.behind not in BEHIND:
            raise ValueError(
                f"HandHard.behind = {self.behind!r}: must be one of {', '.join(BEHIND)}"
            )
        if not 0.0 <= self.window <= 1.0 or not 0.0 <= self.other_hand <= 1.0:
            raise ValueError(
                f"HandHard.window = {self.window}, other_hand = {self.other_hand}: must be in [0, 1]"
            )
        if not -30.0 <= self.sleeve_from_cm <= -2.0:
            raise ValueError(
                f"HandHard.sleeve_from_cm = {self.sleeve_from_cm}: must be in [-30, -2]"
            )
        if self.window_side not in (-1, 1):
            raise ValueError(f"HandHard.window_side = {self.window_side}: must be -1 or 1")

    @classmethod
    def random(
        cls, rng: np.random.Generator, skin_like: float = 0.5, other_hand: float = 0.25
    ) -> HandHard:
        """A random style: each surface skin-like with probability ``skin_like``; the other hand in
        view (a random depth) with probability ``other_hand``."""

        def colour() -> tuple[int, int, int]:
            if rng.random() < skin_like:
                base = np.asarray(SKIN_LIKE[int(rng.integers(len(SKIN_LIKE)))], float)
                c = base * rng.uniform(0.85, 1.1)
            else:
                c = (
                    np.asarray(
                        colorsys.hsv_to_rgb(
                            rng.random(), rng.uniform(0, 0.9), rng.uniform(0.08, 0.95)
                        )
                    )
                    * 255
                )
            return tuple(int(v) for v in np.clip(c, 0, 255))  # type: ignore[return-value]

        return cls(
            armrest_srgb=colour(),
            sleeve_srgb=colour(),
            behind=str(rng.choice(BEHIND)),
            behind_srgb=colour(),
            window=float(rng.uniform(0.3, 1.0)) if rng.random() < 0.5 else 0.0,
            window_side=int(rng.choice([-1, 1])),
            other_hand=float(rng.uniform(0.3, 1.0)) if rng.random() < other_hand else 0.0,
            sleeve_from_cm=float(rng.uniform(-9.0, -3.5)),
            seed=int(rng.integers(2**31)),
        )

    def tags(self) -> dict[str, str]:
        """The style as scenes.csv columns (docs/SYNTH.md): the armrest as ``backdrop`` and the
        sleeve as ``shirt`` ("skin-like" or "#rrggbb"), plus the hand columns ``behind``,
        ``window``, ``window_side`` and ``other_hand``."""
        return {
            "backdrop": colour_tag(self.armrest_srgb, "room"),
            "shirt": colour_tag(self.sleeve_srgb, "own"),
            "behind": self.behind
            if self.behind == "room"
            else f"{self.behind} {colour_tag(self.behind_srgb, '')}",
            "window": f"{self.window:.2f}",
            "window_side": "right" if self.window_side > 0 else "left",
            "other_hand": f"{self.other_hand:.2f}",
        }

    def with_other_hand(self, amount: float) -> HandHard:
        """The same style with the other hand ``amount`` (0..1) into the view."""
        return replace(self, other_hand=float(np.clip(amount, 0.0, 1.0)))


def colour_tag(srgb: tuple[int, int, int] | None, none: str) -> str:
    """A surface colour for scenes.csv: "skin-like" (synth.scene.is_skin_like), else "#rrggbb"; ``none`` if unset."""
    if srgb is None:
        return none
    if bool(is_skin_like((np.asarray(srgb, np.float32) / 255.0) ** 2.2)):
        return "skin-like"
    return "#{:02x}{:02x}{:02x}".format(*srgb)
