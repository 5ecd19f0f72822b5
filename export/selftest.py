"""The behavioural self-test a bundle carries (runtime/selftest.py runs it): crops and windows with their commands.

The crops come from rendered synthetic frames (``wheelintent.synth``, a subject no bundle is
trained on) of a still head with a little sway, a head turned to each side and a head
nodding each way, localised and cut by the bundle's own stage. Each window is ten frames:

- ``still``: four still-head crops in turn (jitter of under half a degree) -> straight / keep;
- ``turn_right`` / ``turn_left``: five still frames, then five turned by ``turn_deg`` -> right / left;
- ``nod_down`` / ``nod_up``: five still frames, then five pitched by ``nod_deg`` -> faster / slower.

The expected commands follow from what was rendered (synth's yaw > 0 is a turn to the
subject's right, pitch > 0 looks up; core.intents: down = faster), never from what the
bundle decides, so the exporter refuses a bundle that gets them wrong.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from wheelintent.runtime.selftest import encode_crops

#: (name, yaw_deg, pitch_deg) of the rendered frames, in crop order
SELFTEST_POSES = (
    ("still_a", 0.0, 0.0),
    ("still_b", 0.4, -0.3),
    ("still_c", -0.3, 0.3),
    ("still_d", 0.2, 0.2),
    ("right", None, 0.0),
    ("left", None, 0.0),
    ("down", 0.0, None),
    ("up", 0.0, None),
)


def selftest_pose(
    name: str, yaw: float | None, pitch: float | None, turn_deg: float, nod_deg: float
) -> tuple[float, float]:
    """(yaw, pitch) in degrees of one :data:`SELFTEST_POSES` entry: a turn or nod takes the given size."""
    y = turn_deg if name == "right" else -turn_deg if name == "left" else yaw
    p = nod_deg if name == "up" else -nod_deg if name == "down" else pitch
    if y is None or p is None:
        raise ValueError(f"self-test pose {name!r} has no angle")
    return float(y), float(p)


#: window name -> (crop indices, expected command)
SELFTEST_WINDOWS: dict[str, tuple[list[int], dict[str, str]]] = {
    "still": ([0, 1, 2, 3, 0, 1, 2, 3, 0, 1], {"direction": "straight", "speed": "keep"}),
    "turn_right": ([0, 1, 2, 3, 0, 4, 4, 4, 4, 4], {"direction": "right", "speed": "keep"}),
    "turn_left": ([0, 1, 2, 3, 0, 5, 5, 5, 5, 5], {"direction": "left", "speed": "keep"}),
    "nod_down": ([0, 1, 2, 3, 0, 6, 6, 6, 6, 6], {"direction": "straight", "speed": "faster"}),
    "nod_up": ([0, 1, 2, 3, 0, 7, 7, 7, 7, 7], {"direction": "straight", "speed": "slower"}),
}


class SelfTestError(ValueError):
    """The self-test frames could not be made (the stage found no face in one)."""


def selftest_block(
    crops: np.ndarray,
    windows: dict[str, tuple[list[int], dict[str, str]]],
    source: str,
    vertical: bool = True,
) -> dict[str, Any]:
    """The ``selftest`` block of bundle.json from a (K, s, s) crop stack and named windows."""
    return {
        "description": "windows of these crops and the command each must give; the runtime refuses a bundle "
        "that gives another (runtime/selftest.py)",
        "source": source,
        "crops": encode_crops(crops),
        "windows": [
            {"name": n, "frames": list(idx), "expect": dict(exp)}
            for n, (idx, exp) in windows.items()
            if vertical or exp["speed"] == "keep"
        ],
    }


def selftest_scene(
    image_size: tuple[int, int], subject: int, seed: int
) -> tuple[Any, Any, np.random.Generator]:
    """The scene, the synthetic subject and the random stream every exporter renders its self-test samples with."""
    from wheelintent.synth import SceneConfig, make_subject

    h, w = (int(v) for v in image_size)
    return (
        SceneConfig(size=(h, w), seed=seed),
        make_subject(subject, seed),
        np.random.default_rng(seed),
    )


def rendered_crops(
    observe: Callable[[np.ndarray], np.ndarray | None],
    image_size: tuple[int, int],
    *,
    turn_deg: float = 15.0,
    nod_deg: float = 12.0,
    subject: int = 977,
    seed: int = 7,
) -> np.ndarray:
    """Crops of :data:`SELFTEST_POSES` rendered at ``image_size`` and cut by ``observe`` (frame -> crop or None)."""
    from wheelintent.synth import render_head

    h, w = (int(v) for v in image_size)
    scene, subj, rng = selftest_scene(image_size, subject, seed)
    crops = []
    for name, yaw0, pitch0 in SELFTEST_POSES:
        yaw, pitch = selftest_pose(name, yaw0, pitch0, turn_deg, nod_deg)
        image, _ = render_head(subj, yaw, pitch, scene, rng)
        crop = observe(image)
        if crop is None:
            raise SelfTestError(
                f"self-test frame {name!r} (yaw {yaw}, pitch {pitch}, {w}x{h}): the stage found no face"
            )
        crops.append(np.asarray(crop, dtype=np.float32))
    return np.stack(crops)


def numpy_observer(state: Any) -> Callable[[np.ndarray], np.ndarray | None]:
    """Frame -> crop with a HeadState's numpy stage (core.face.observe_head and its eigenface check)."""
    from wheelintent.core.eigenspace import reconstruction_distance
    from wheelintent.core.face import TrackState, observe_head
    from wheelintent.core.skin import default_skin_model

    face = state.features.face
    dist = (
        (lambda c: reconstruction_distance(c, face))
        if face is not None and state.params.face_threshold
        else None
    )
    skin = state.skin if state.skin is not None else default_skin_model()

    def observe(image: np.ndarray) -> np.ndarray | None:
        obs, _ = observe_head(image, state.params, TrackState(), dist, skin)
        return obs.crop if obs.ok else None

    return observe


#: the command each motion class of a labelled sequence must give
def _expect(label: str) -> dict[str, str]:
    from wheelintent.core.intents import intent_of

    d, s = intent_of(label)
    return {"direction": d or "straight", "speed": s or "keep"}


def sequence_selftest(state: Any, data_dir: Any, vertical: bool = True) -> dict[str, Any]:
    """A self-test from a labelled dataset's sequences instead of rendered frames (real faces, ``--selftest-data``).

    For each command the self-test needs (straight/keep, right, left, and faster, slower with a
    vertical rule), the first sequence (in the dataset's order) whose label gives that command
    and which the state's numpy recogniser decides correctly; its ten crops go in. Raises
    SelfTestError if a command has no such sequence: the bundle cannot show it recognises it.
    """
    from wheelintent.core.decision import decide
    from wheelintent.core.features import head_frame_features
    from wheelintent.core.intents import learned_choice
    from wheelintent.dataset import load_dataset, read_window
    from wheelintent.export.bundle_writer import learned_probabilities

    observe = numpy_observer(state)
    classifiers = {}
    for fam in ("rotation", "vertical"):
        rule = state.rules.get(fam)
        if isinstance(rule, dict) and rule.get("kind") == "learned":
            lstate = (state.learned or {})[rule["graph"][len("learned_") :]]
            classifiers[fam] = lambda w, ls=lstate, r=rule: learned_choice(
                learned_probabilities(ls, w), r["classes"], float(r["min_confidence"])
            )
    needed = [
        {"direction": "straight", "speed": "keep"},
        {"direction": "right", "speed": "keep"},
        {"direction": "left", "speed": "keep"},
    ]
    if vertical:
        needed += [
            {"direction": "straight", "speed": "faster"},
            {"direction": "straight", "speed": "slower"},
        ]
    crops: list[np.ndarray] = []
    windows: dict[str, tuple[list[int], dict[str, str]]] = {}
    for seq in load_dataset(data_dir).sequences:
        exp = _expect(seq.label)
        if exp not in needed:
            continue
        maybe = [observe(img) for img in read_window(seq.frames)]
        cut = [c for c in maybe if c is not None]
        if len(cut) != len(maybe) or len(cut) != state.window:
            continue
        feats = np.stack([head_frame_features(c, state.features) for c in cut])
        d = decide(feats, state.rules, None, classifiers=classifiers)
        if d.motion_class is None or _expect(d.motion_class) != exp:
            continue
        windows[f"{seq.label}:{seq.sequence_id}"] = (
            list(range(len(crops), len(crops) + len(cut))),
            exp,
        )
        crops += cut
        needed.remove(exp)
        if not needed:
            break
    if needed:
        raise SelfTestError(
            f"{data_dir}: no sequence that the state decides correctly gives "
            + ", ".join(f"{n['direction']}/{n['speed']}" for n in needed)
        )
    return selftest_block(
        np.stack(crops), windows, f"labelled sequences of {data_dir}", vertical=vertical
    )
