"""The hand methods of thesis chapter 4 as ``training.methods.Method`` wrappers.

Every wrapper shares one fitted :class:`HandRecogniser` and picks its own single-frame and
window rule (core.hand_decision; docs/HAND_METHODS.md; the two-curve rules read the printed tendency):

| method | task | single frame | window |
| --- | --- | --- | --- |
| mlp_mean / svm_mean / kmeans_mean | hand_rotation | MLP / SVM / k-means on (mean, std) | rule 4-30 (nearest mean) |
| mlp_gauss / svm_gauss / kmeans_gauss | hand_rotation | the same | rule 4-31 (Gaussian) |
| <above>_robust | hand_rotation | the same | the same rule on the robust tendency |
| templates_rotation(_robust) | hand_rotation | finger templates, best NCC (4.3.6) | rebuilt rule 3-50 on M_m(i) |
| height (beyond the thesis) | hand_rotation | hand height / Hp near the centre | angle rule on the hand-height curve |
| ellipse(_robust) | hand_vertical | ellipse mask, eq 4-33 | rebuilt rule 4-35 |
| templates_vertical(_robust) | hand_vertical | finger templates (4.4.1) | rebuilt rule 3-50 |
| hog(_robust) | hand_vertical | largest of horizontal / diagonal 1 / diagonal 2 (4.5) | rebuilt rule 4-39 on S_n(i) |
| hog_mean | hand_vertical | nearest mean of the 3 HOG components (beyond the thesis) | as hog |
| learned_rotation / learned_vertical (+ _any) | both | — | the learned curve classifier (beyond the thesis) |
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from wheelintent.core.hand_features import HAND_FEATURE_NAMES
from wheelintent.training import clip_eval
from wheelintent.training.curve_classifier import LearnedCurveMethod
from wheelintent.training.hand_recogniser import CLASSIFIERS, HandRecogniser
from wheelintent.training.methods import TASK_FAMILY, PoseSample, WindowSample


def _table() -> tuple[tuple[str, str, str | None, str | None], ...]:
    rows: list[tuple[str, str, str | None, str | None]] = []
    for kind in CLASSIFIERS:
        for rk in ("mean", "gauss"):
            for suffix in ("", "_robust"):
                rows.append((f"{kind}_{rk}{suffix}", "hand_rotation", kind, f"{kind}_{rk}{suffix}"))
    rows += [
        ("templates_rotation", "hand_rotation", "templates_rotation", "templates_rotation"),
        (
            "templates_rotation_robust",
            "hand_rotation",
            "templates_rotation",
            "templates_rotation_robust",
        ),
        ("height", "hand_rotation", "height", "height"),
        ("ellipse", "hand_vertical", "ellipse", "ellipse"),
        ("ellipse_robust", "hand_vertical", "ellipse", "ellipse_robust"),
        ("templates_vertical", "hand_vertical", "templates_vertical", "templates_vertical"),
        (
            "templates_vertical_robust",
            "hand_vertical",
            "templates_vertical",
            "templates_vertical_robust",
        ),
        ("hog", "hand_vertical", "hog", "hog"),
        ("hog_robust", "hand_vertical", "hog", "hog_robust"),
        ("hog_mean", "hand_vertical", "hog_mean", "hog"),
    ]
    return tuple(rows)


#: (name, task, single-frame rule, window rule)
METHOD_TABLE = _table()
METHOD_NAMES = tuple(m[0] for m in METHOD_TABLE)


class HandMethod:
    """One chapter-4 method over a shared, fitted HandRecogniser (a Method, CurveMethod and
    FeatureMethod)."""

    feature_names = tuple(HAND_FEATURE_NAMES)

    def __init__(self, name: str, recogniser: HandRecogniser | None = None, **params: Any) -> None:
        rows = {m[0]: m for m in METHOD_TABLE}
        if name not in rows:
            raise ValueError(f"unknown hand method {name!r}; known: {', '.join(METHOD_NAMES)}")
        _, self.task, self.pose_rule, self.intent_rule = rows[name]
        self.family = TASK_FAMILY[self.task]
        self.name = name
        self.params = params
        if recogniser is not None:
            self.recogniser_ = recogniser
            self.curve_source = recogniser

    def fit(self, poses: Sequence[PoseSample], windows: Sequence[WindowSample]) -> HandMethod:
        """Fit a recogniser on the training subjects' frames and windows."""
        self.recogniser_ = HandRecogniser(**self.params).fit_samples(poses, windows)
        self.curve_source = self.recogniser_
        return self

    def _rec(self) -> HandRecogniser:
        if not hasattr(self, "recogniser_"):
            raise RuntimeError(f"hand method {self.name!r} is not fitted")
        return self.recogniser_

    # FeatureMethod
    def pose_features(self, images: Sequence[np.ndarray]) -> list[np.ndarray | None]:
        return [self._rec().frame_features(im) for im in images]

    def predict_pose_features(self, features: Sequence[np.ndarray | None]) -> list[str | None]:
        rec = self._rec()
        if self.pose_rule not in rec.rules_[f"{self.family}_pose"]:
            return [None] * len(features)
        return [rec.pose_from_features(f, self.family, self.pose_rule) for f in features]

    def predict_pose(self, images: Sequence[np.ndarray]) -> list[str | None]:
        """Single-frame pose of each whole frame (None: no hand found, or below the rule's
        threshold)."""
        return self.predict_pose_features(self.pose_features(images))

    # CurveMethod
    def intent_curves(self, windows: Sequence[Sequence[np.ndarray]]) -> list[np.ndarray | None]:
        return [self._rec().window_features(w) for w in windows]

    def predict_curves(self, curves: Sequence[np.ndarray | None]) -> list[str | None]:
        rec = self._rec()
        if self.intent_rule not in rec.rules_[f"{self.family}_intent"]:
            return [None] * len(curves)
        return [rec.intent_from_features(c, self.family, self.intent_rule) for c in curves]

    def predict_intent(self, windows: Sequence[Sequence[np.ndarray]]) -> list[str | None]:
        """Motion class of each 10-frame window (None: the hand was lost in a frame, or no rule
        accepts it)."""
        return self.predict_curves(self.intent_curves(windows))


def hand_methods(recogniser: HandRecogniser, names: Sequence[str] | None = None) -> list[Any]:
    """Every hand method (or the named ones) over a fitted recogniser, the learned curve classifiers
    included."""
    out: list[Any] = [HandMethod(n, recogniser) for n in (names or METHOD_NAMES)]
    for task, clf in getattr(recogniser, "learned_", {}).items():
        src = next(
            (m for m in out if isinstance(m, HandMethod) and m.task == task), None
        ) or HandMethod(next(n for n, t, _, _ in METHOD_TABLE if t == task), recogniser)
        m = LearnedCurveMethod(
            src, task, clf.min_confidence, clf, name=f"learned_{TASK_FAMILY[task]}"
        )
        if names is None or m.name in names:
            out.append(m)
        if clf.min_confidence > 0 and (names is None or f"{m.name}_any" in names):
            out.append(m.always_deciding())
    return out


def load_methods(state_dir: str | Path) -> list[Any]:
    """Every hand method of a saved state directory, ready to predict."""
    return hand_methods(HandRecogniser.load(state_dir))


def stationary_report(
    methods: Sequence[Any],
    clips: Sequence[tuple[Any, Any]],
    stride: int = 10,
    per_clip: int = 40,
    nominal_rate: float = 25.0,
) -> list[dict[str, Any]]:
    """On windows slid over stationary hand clips: per method, the windows that fire a motion
    (should be 0)."""
    wins = []
    for ds, clip in clips:
        if clip.content != "stationary":
            continue
        wins += clip_eval.first_windows(clip.path, ds.frame_rate, nominal_rate, stride, per_clip)
    if not wins:
        return []
    rows = []
    curves: dict[int, list] = {}
    for m in methods:
        if not hasattr(m, "predict_curves"):
            continue
        src = id(getattr(m, "curve_source", m))
        if src not in curves:
            curves[src] = list(m.intent_curves(wins))
        pred = m.predict_curves(curves[src])
        fired = sum(1 for p in pred if p is not None and p != "centre")
        rows.append(
            {
                "method": m.name,
                "task": m.task,
                "windows": len(wins),
                "fired": fired,
                "undecided": sum(1 for p in pred if p is None),
            }
        )
    return rows
