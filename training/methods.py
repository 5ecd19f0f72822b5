"""The interface every recognition method implements, so that one evaluator runs them all.

A method is a scikit-learn-style estimator: parameters in ``__init__``, ``fit`` learns
state into attributes ending in ``_``, ``predict_*`` classify. Inputs are whole camera
frames (BGR uint8, any size), so that each method does its own localisation; a method
that cannot decide (no face found, tracking lost, low confidence) returns ``None`` for
that item: the evaluator counts it as wrong and never guesses for it.
"""

from __future__ import annotations

import inspect
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

#: Evaluation tasks and the labels each one predicts.
TASK_POSES: dict[str, tuple[str, ...]] = {
    "head_rotation": ("centre", "left", "right"),
    "head_vertical": ("centre", "up", "down"),
    "hand_rotation": ("centre", "left", "right"),
    "hand_vertical": ("centre", "up", "down"),
}
TASK_FAMILY = {
    "head_rotation": "rotation",
    "head_vertical": "vertical",
    "hand_rotation": "rotation",
    "hand_vertical": "vertical",
}
#: the indicator (dataset column ``indicator``) each task reads
TASK_INDICATOR = {
    "head_rotation": "head",
    "head_vertical": "head",
    "hand_rotation": "hand",
    "hand_vertical": "hand",
}


def constructor_params(estimator: object) -> dict[str, Any]:
    """scikit-learn's ``get_params``: every ``__init__`` parameter (keyword-only too) and its
    value."""
    sig = inspect.signature(type(estimator).__init__)
    return {
        name: getattr(estimator, name)
        for name, p in sig.parameters.items()
        if name != "self" and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
    }


@dataclass
class PoseSample:
    """A labelled still frame: the whole scene, its subject and its pose label."""

    image: np.ndarray
    subject: str
    pose: str


@dataclass
class WindowSample:
    """A labelled 10-frame window: the whole frames, its subject, family and motion class."""

    frames: list[np.ndarray]
    subject: str
    family: str
    label: str


@runtime_checkable
class Method(Protocol):
    """A head (or hand) recognition method as the evaluator sees it."""

    #: short id used in reports, e.g. ``"cog_mean"``
    name: str
    #: a key of ``TASK_POSES``: ``"head_rotation"``, ``"head_vertical"``, ``"hand_rotation"``,
    #: ``"hand_vertical"``
    task: str

    def fit(self, poses: Sequence[PoseSample], windows: Sequence[WindowSample]) -> Method:
        """Learn from the training subjects' labelled frames and windows; return self."""
        ...

    def predict_pose(self, images: Sequence[np.ndarray]) -> list[str | None]:
        """Single-frame pose for each image (a label of ``TASK_POSES[task]``) or None."""
        ...

    def predict_intent(self, windows: Sequence[Sequence[np.ndarray]]) -> list[str | None]:
        """Motion class for each 10-frame window (a label of the task's family) or None."""
        ...
