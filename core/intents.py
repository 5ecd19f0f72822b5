"""Motion class -> wheelchair command (thesis tables 3-2, 3-3; THESIS_NOTES "Intents").

A back motion counts as the opposite intent: right->centre is "left", left->centre is
"right", up->centre is "down" (faster), down->centre is "up" (slower).
"""

from __future__ import annotations

ROTATION_CLASSES = ("centre", "centre_to_right", "centre_to_left", "right_to_centre", "left_to_centre")
VERTICAL_CLASSES = ("centre", "centre_to_up", "centre_to_down", "up_to_centre", "down_to_centre")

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
    g: tuple(c for c in ROTATION_CLASSES if DIRECTION[c] == g) for g in ("straight", "right", "left")}


def command_for(family: str | None, motion_class: str | None) -> tuple[str | None, str | None]:
    """(direction, speed) for a decided motion class; (None, None) when undecided (hold)."""
    if motion_class is None:
        return None, None
    if family == "rotation":
        if motion_class not in DIRECTION:
            raise ValueError(f"{motion_class!r} is not a rotation class ({', '.join(ROTATION_CLASSES)})")
        return DIRECTION[motion_class], "keep"
    if family == "vertical":
        if motion_class not in SPEED:
            raise ValueError(f"{motion_class!r} is not a vertical class ({', '.join(VERTICAL_CLASSES)})")
        return "straight", SPEED[motion_class]
    if motion_class == "centre":
        return "straight", "keep"
    raise ValueError(f"command_for: family {family!r} with class {motion_class!r}")
