"""Motion class -> wheelchair command (thesis tables 3-2, 3-3; THESIS_NOTES "Intents").

A back motion counts as the opposite intent: right->centre is "left", left->centre is
"right", up->centre is "down" (faster), down->centre is "up" (slower).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

ROTATION_CLASSES = (
    "centre",
    "centre_to_right",
    "centre_to_left",
    "right_to_centre",
    "left_to_centre",
)
VERTICAL_CLASSES = ("centre", "centre_to_up", "centre_to_down", "up_to_centre", "down_to_centre")
#: frames in one window at the nominal rate: a motion class is judged over this many (thesis 3.3.5)
WINDOW = 10

#: rotation motion class -> direction intent
DIRECTION = {
    "centre": "straight",
    "centre_to_right": "right",
    "left_to_centre": "right",
    "centre_to_left": "left",
    "right_to_centre": "left",
}
#: vertical motion class -> speed intent (down = faster, up = slower)
SPEED = {
    "centre": "keep",
    "centre_to_down": "faster",
    "up_to_centre": "faster",
    "centre_to_up": "slower",
    "down_to_centre": "slower",
}
#: rotation intent group -> the motion classes that give it (derived from DIRECTION)
ROTATION_GROUPS: dict[str, tuple[str, ...]] = {
    g: tuple(c for c in ROTATION_CLASSES if DIRECTION[c] == g)
    for g in ("straight", "right", "left")
}


def command_for(family: str | None, motion_class: str | None) -> tuple[str | None, str | None]:
    """(direction, speed) for a decided motion class; (None, None) when undecided (hold)."""
    if motion_class is None:
        return None, None
    if family == "rotation":
        if motion_class not in DIRECTION:
            raise ValueError(
                f"{motion_class!r} is not a rotation class ({', '.join(ROTATION_CLASSES)})"
            )
        return DIRECTION[motion_class], "keep"
    if family == "vertical":
        if motion_class not in SPEED:
            raise ValueError(
                f"{motion_class!r} is not a vertical class ({', '.join(VERTICAL_CLASSES)})"
            )
        return "straight", SPEED[motion_class]
    if motion_class == "centre":
        return "straight", "keep"
    raise ValueError(f"command_for: family {family!r} with class {motion_class!r}")


def intent_of(motion_class: str) -> tuple[str | None, str | None]:
    """The command a motion class gives, as its intent group's key: centre->right and left->centre are one intent."""
    if motion_class not in DIRECTION and motion_class not in SPEED:
        raise ValueError(
            f"{motion_class!r} is not a motion class ({', '.join(ROTATION_CLASSES + VERTICAL_CLASSES[1:])})"
        )
    return DIRECTION.get(motion_class), SPEED.get(motion_class)


def learned_choice(
    proba: Iterable[float], classes: Sequence[str], min_confidence: float
) -> tuple[str | None, float]:
    """A learned curve classifier's decision: the arg-max class, if its intent's summed probability
    reaches min_confidence.

    The confidence is the probability of the *command* (the arg-max class plus the classes giving
    the same command); (None, 0.0) when it is under ``min_confidence`` or any probability is not
    finite: unsure, hold. The one meaning of ``min_confidence`` for training and the runtime.
    """
    p = [float(x) for x in proba]
    if len(p) != len(classes) or not p or not all(math.isfinite(x) for x in p):
        return None, 0.0
    top = max(range(len(p)), key=p.__getitem__)
    key = intent_of(classes[top])
    conf = sum(x for x, c in zip(p, classes, strict=True) if intent_of(c) == key)
    if conf < min_confidence:
        return None, 0.0
    return str(classes[top]), float(min(conf, 1.0))
