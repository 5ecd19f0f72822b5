"""The head methods of thesis chapter 3 as ``training.methods.Method`` wrappers.

Every wrapper shares one fitted :class:`HeadRecogniser` (fitting the skin model, the
eigenspaces and every rule once) and picks its own single-frame and window rule:

| method | task | single frame | window |
| --- | --- | --- | --- |
| cog_mean | head_rotation | COG, nearest mean (3-21/3-22) | COG tendency as printed, nearest mean (3-27..3-29) |
| cog_gauss | head_rotation | COG, Gaussian (3-23/3-24) | COG tendency as printed, Gaussian (3-30/3-31) |
| intercept_mean / intercept_gauss | head_rotation | the same on the y-intercept | the same on the y-intercept |
| <rotation>_robust | head_rotation | as <rotation> | robust tendency (least-squares slope), same rule |
| cog_deadband / intercept_deadband | head_rotation | Gaussian | robust tendency, dead band learned on still windows |
| pca | head_vertical | three eigenspaces, eq 3-35 | rebuilt rule 3-38 on the printed tendency |
| pca_robust | head_vertical | eq 3-35 | rebuilt rule 3-38 on the robust tendency |
| pca_mean / pca_mean_robust | head_vertical | eq 3-35 | nearest class mean of the three deltas |
| yaw_angle (beyond the thesis) | head_rotation | learned yaw near the neutral | angle rule on the yaw curve |
| pitch_angle (beyond the thesis) | head_vertical | learned pitch, the same | angle rule on the pitch curve |

The angle methods need a pose net, which ``HeadRecogniser.fit`` trains when the data gives
angles (frames.csv yaw_deg / pitch_deg, synthetic truth.csv); fitted through
``Method.fit`` on bare samples (no angles) they predict None.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from wheelintent.training.head_recogniser import HeadRecogniser
from wheelintent.training.methods import PoseSample, WindowSample

#: (name, task, single-frame rule, window rule)
METHOD_TABLE: tuple[tuple[str, str, str, str], ...] = (
    ("cog_mean", "head_rotation", "cog_mean", "cog_mean"),
    ("cog_gauss", "head_rotation", "cog_gauss", "cog_gauss"),
    ("intercept_mean", "head_rotation", "intercept_mean", "intercept_mean"),
    ("intercept_gauss", "head_rotation", "intercept_gauss", "intercept_gauss"),
    ("cog_mean_robust", "head_rotation", "cog_mean", "cog_mean_robust"),
    ("cog_gauss_robust", "head_rotation", "cog_gauss", "cog_gauss_robust"),
    ("intercept_mean_robust", "head_rotation", "intercept_mean", "intercept_mean_robust"),
    ("intercept_gauss_robust", "head_rotation", "intercept_gauss", "intercept_gauss_robust"),
    ("cog_deadband", "head_rotation", "cog_gauss", "cog_deadband"),
    ("intercept_deadband", "head_rotation", "intercept_gauss", "intercept_deadband"),
    ("pca", "head_vertical", "pca", "pca"),
    ("pca_robust", "head_vertical", "pca", "pca_robust"),
    ("pca_mean", "head_vertical", "pca", "pca_mean"),
    ("pca_mean_robust", "head_vertical", "pca", "pca_mean_robust"),
    # beyond the thesis: the learned pose net's yaw / pitch with the angle rules (the trained
    # defaults)
    ("yaw_angle", "head_rotation", "yaw_angle", "yaw_angle"),
    ("pitch_angle", "head_vertical", "pitch_angle", "pitch_angle"),
)
METHOD_NAMES = tuple(m[0] for m in METHOD_TABLE)

# one fit shared by every wrapper fitted on the same sample lists with the same params
_SHARED: dict[tuple, tuple[Any, Any, HeadRecogniser]] = {}


def _shared_fit(
    poses: Sequence[PoseSample], windows: Sequence[WindowSample], params: dict[str, Any]
) -> HeadRecogniser:
    key = (id(poses), id(windows), len(poses), len(windows), tuple(sorted(params.items())))
    hit = _SHARED.get(key)
    if hit is not None and hit[0] is poses and hit[1] is windows:
        return hit[2]
    rec = HeadRecogniser(**params).fit_samples(poses, windows)
    _SHARED.clear()  # keep one fit alive (and its sample lists, so that their ids stay unique)
    _SHARED[key] = (poses, windows, rec)
    return rec


class HeadMethod:
    """One chapter-3 method (a single-frame rule and a window rule) over a shared HeadRecogniser."""

    def __init__(self, name: str, recogniser: HeadRecogniser | None = None, **params: Any) -> None:
        rows = {m[0]: m for m in METHOD_TABLE}
        if name not in rows:
            raise ValueError(f"unknown head method {name!r}; known: {', '.join(METHOD_NAMES)}")
        _, self.task, self.pose_rule, self.intent_rule = rows[name]
        self.name = name
        self.params = params
        if recogniser is not None:
            self.recogniser_ = recogniser

    def fit(self, poses: Sequence[PoseSample], windows: Sequence[WindowSample]) -> HeadMethod:
        """Fit (or reuse) the shared recogniser on the training subjects' frames and windows."""
        self.recogniser_ = _shared_fit(poses, windows, self.params)
        return self

    def _rec(self) -> HeadRecogniser:
        if not hasattr(self, "recogniser_"):
            raise RuntimeError(f"head method {self.name!r} is not fitted")
        return self.recogniser_

    def predict_pose(self, images: Sequence[np.ndarray]) -> list[str | None]:
        """Single-frame pose of each whole frame, None where no face is found or the rule is
        missing."""
        rec = self._rec()
        if self.pose_rule not in rec.pose_methods():
            return [None] * len(images)
        return rec.predict_pose(images, self.pose_rule)

    def predict_intent(self, windows: Sequence[Sequence[np.ndarray]]) -> list[str | None]:
        """Motion class of each 10-frame window, None where the face is lost or the rule is
        missing."""
        rec = self._rec()
        if self.intent_rule not in rec.intent_methods():
            return [None] * len(windows)
        return rec.predict_intent(windows, self.intent_rule)

    def intent_from_features(self, window_features: np.ndarray) -> str | None:
        """Motion class of an (N, F) window of per-frame features (reuse features across
        methods)."""
        return self._rec().intent_from_features(window_features, self.intent_rule)

    def pose_from_features(self, features: np.ndarray | None) -> str | None:
        """Single-frame pose of one per-frame feature vector."""
        return self._rec().pose_from_features(features, self.pose_rule)


def head_methods(
    recogniser: HeadRecogniser | None = None, names: Sequence[str] | None = None, **params: Any
) -> list[HeadMethod]:
    """Every head method (or the named ones), over a given fitted recogniser or unfitted with
    params."""
    return [HeadMethod(n, recogniser, **params) for n in (names or METHOD_NAMES)]


def load_methods(state_dir: str | Path) -> list[HeadMethod]:
    """Every head method whose rules a saved state directory holds, ready to predict."""
    rec = HeadRecogniser.load(state_dir)
    have_pose, have_intent = set(rec.pose_methods()), set(rec.intent_methods())
    return [HeadMethod(n, rec) for n, _, p, i in METHOD_TABLE if p in have_pose or i in have_intent]
