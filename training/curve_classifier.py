"""Beyond the thesis: a learned classifier of intention curves beside the hand-set tendency rules.

Input: the (10, F) window of per-frame head features (``core.features.HEAD_FEATURE_NAMES``)
that the head recogniser measures. Of the task's features (rotation: cog, intercept, slope,
and yaw when measured; vertical: d_centre, d_up, d_down, and pitch when measured) it sees a
**descriptor that is linear in the curve**, so that export/ can compute it with one MatMul: for each
feature v(1..10)

  start = mean v(1..3), end = mean v(8..10), end - start, mid = mean v(4..7) - (start + end)/2,
  printed tendency v(1) - v(10) (eq 3-27), robust tendency -(9) x least-squares slope.

The model is fitted as a scikit-learn ``Pipeline(StandardScaler, LogisticRegression)``
(multinomial) over the five motion classes of the family, ``centre`` (no motion) included,
trained on the training subjects' windows plus, when the training data has stationary clips,
windows slid over them as extra ``centre`` examples (so that a still, talking, swaying head
fires nothing). The regularisation C is chosen by leave-subjects-out cross-validation, and the
confidence is calibrated by temperature scaling on the out-of-fold probabilities; the
temperature is folded into the coefficients. The learned numbers (scaler mean and scale,
coefficients, intercepts) are then kept in this class's own arrays and predicted with numpy,
so that a saved classifier needs no scikit-learn and no version of it. A window whose highest
calibrated probability *of its intent* (the argmax class plus the class giving the same command,
e.g. centre->right + left->centre = "right") is below ``min_confidence`` gets None (unsure: hold);
``core.intents.learned_choice`` is that rule's one home, used by the runtime's learned graphs too.

State is JSON only (no pickles): ``learned_<task>.json`` in the state directory.
"""

from __future__ import annotations

import copy
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from wheelintent.core.intents import WINDOW, learned_choice
from wheelintent.dataset import load_dataset, read_window
from wheelintent.dataset.format import LABELS
from wheelintent.training import clip_eval
from wheelintent.training.methods import TASK_FAMILY, Method, PoseSample, WindowSample
from wheelintent.training.scoring import EvaluationError, require_held_out

TASK_FEATURES: dict[str, tuple[str, ...]] = {
    "head_rotation": ("cog", "intercept", "slope"),
    "head_vertical": ("d_centre", "d_up", "d_down"),
    # the hand recogniser's per-frame features (core.hand_features.HAND_FEATURE_NAMES)
    "hand_rotation": ("sym_mean", "sym_std", "mr_centre", "mr_right", "mr_left", "hand_height"),
    "hand_vertical": ("phi", "hog_h", "hog_d1", "hog_d2", "mv_centre", "mv_up", "mv_down"),
}
#: used as well when the recogniser measures them (core.pose: the learned per-frame head angles)
OPTIONAL_FEATURES: dict[str, tuple[str, ...]] = {
    "head_rotation": ("yaw",),
    "head_vertical": ("pitch",),
    "hand_rotation": (),
    "hand_vertical": (),
}
DESCRIPTOR_NAMES = (
    "start",
    "end",
    "end_minus_start",
    "mid_bulge",
    "tendency_printed",
    "tendency_robust",
)
STATE_FORMAT = "wheelintent.learned_curve/1"


class CurveClassifierError(ValueError):
    """Training data or state the learned classifier cannot use."""


def descriptor_weights(length: int = WINDOW) -> np.ndarray:
    """(length, 6) matrix W so that v @ W is the descriptor of one curve v (module docstring)."""
    n_end = 3
    w = np.zeros((length, len(DESCRIPTOR_NAMES)))
    w[:n_end, 0] = 1.0 / n_end
    w[-n_end:, 1] = 1.0 / n_end
    w[:, 2] = w[:, 1] - w[:, 0]
    mid = slice(n_end, length - n_end)
    w[mid, 3] = 1.0 / (length - 2 * n_end)
    w[:, 3] -= 0.5 * (w[:, 0] + w[:, 1])
    w[0, 4], w[-1, 4] = 1.0, -1.0
    i = np.arange(length) - (length - 1) / 2.0
    w[:, 5] = -(length - 1) * i / (i * i).sum()  # core.curves.tendency_robust
    return w


def curve_descriptors(curves: np.ndarray, feature_idx: Sequence[int]) -> np.ndarray:
    """(N, 10, F) curves -> (N, len(feature_idx) * 6) linear descriptors (feature-major)."""
    c = np.asarray(curves, dtype=np.float64)
    if c.ndim != 3 or c.shape[1] != WINDOW:
        raise CurveClassifierError(f"curves must be (N, {WINDOW}, F), got shape {c.shape}")
    w = descriptor_weights(c.shape[1])
    sel = c[:, :, list(feature_idx)]  # (N, 10, k)
    return np.einsum("ntk,td->nkd", sel, w).reshape(len(c), -1)


def _nll(logits: np.ndarray, y: np.ndarray, t: float) -> float:
    z = logits / t
    z = z - z.max(axis=1, keepdims=True)
    logp = z - np.log(np.exp(z).sum(axis=1, keepdims=True))
    return float(-logp[np.arange(len(y)), y].mean())


def _two_d_logits(decision: np.ndarray) -> np.ndarray:
    """Logits (N, classes) of a scikit-learn decision function; a binary model's one column z
    becomes [0, z].

    softmax([0, z]) is sigmoid(z), scikit-learn's binary probability, so one softmax serves every
    model.
    """
    d = np.asarray(decision, dtype=np.float64)
    return np.column_stack([np.zeros(len(d)), d]) if d.ndim == 1 else d


def softmax_rows(logits: np.ndarray) -> np.ndarray:
    """Row-wise softmax, shifted by each row's maximum (as scikit-learn's ``extmath.softmax``)."""
    z = logits - logits.max(axis=1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=1, keepdims=True)


def fit_temperature(logits: np.ndarray, y: np.ndarray) -> float:
    """Temperature T minimising the log loss of softmax(logits / T) (Guo et al. 2017), T in [0.05,
    20]."""
    grid = np.exp(np.linspace(np.log(0.05), np.log(20.0), 121))
    losses = [_nll(logits, y, t) for t in grid]
    return float(grid[int(np.argmin(losses))])


class CurveClassifier:
    """Logistic regression over curve descriptors, with leave-subjects-out C and temperature."""

    def __init__(
        self,
        task: str,
        feature_names: Sequence[str],
        min_confidence: float = 0.5,
        cs: Sequence[float] = (0.1, 1.0, 10.0),
        folds: int = 4,
        seed: int = 0,
        features: Sequence[str] | None = None,
    ) -> None:
        if task not in TASK_FEATURES:
            raise CurveClassifierError(f"task {task!r} is not one of {', '.join(TASK_FEATURES)}")
        self.auto_features = features is None
        if features is None:
            features = [
                *TASK_FEATURES[task],
                *[f for f in OPTIONAL_FEATURES[task] if f in feature_names],
            ]
        missing = [f for f in (*TASK_FEATURES[task], *features) if f not in feature_names]
        if missing:
            raise CurveClassifierError(
                f"{task}: the curves lack feature(s) {', '.join(dict.fromkeys(missing))}"
            )
        self.task = task
        self.features = tuple(features)
        self.feature_names = tuple(feature_names)
        self.min_confidence = min_confidence
        self.cs = tuple(cs)
        self.folds = folds
        self.seed = seed

    @property
    def feature_idx(self) -> list[int]:
        return [self.feature_names.index(f) for f in self.features]

    def _pipeline(self, c: float) -> Any:
        from sklearn.linear_model import LogisticRegression
        from sklearn.pipeline import make_pipeline
        from sklearn.preprocessing import StandardScaler

        return make_pipeline(StandardScaler(), LogisticRegression(C=c, max_iter=2000))

    def fit(
        self, curves: np.ndarray, labels: Sequence[str], groups: Sequence[str]
    ) -> CurveClassifier:
        """Learn from (N, 10, F) curves, their motion classes and their subjects."""
        from sklearn.model_selection import GroupKFold

        classes = LABELS[TASK_FAMILY[self.task]]
        bad = sorted({lbl for lbl in labels if lbl not in classes})
        if bad:
            raise CurveClassifierError(
                f"{self.task}: label(s) {', '.join(bad)} are not {TASK_FAMILY[self.task]} classes"
            )
        curves = np.asarray(curves, dtype=np.float64)
        if self.auto_features:  # an optional feature the recogniser does not measure is dropped
            keep = [
                f
                for f in self.features
                if f in TASK_FEATURES[self.task]
                or np.isfinite(curves[:, :, self.feature_names.index(f)]).all(axis=1).mean() >= 0.9
            ]
            self.features = tuple(keep)
        x = curve_descriptors(curves, self.feature_idx)
        ok = np.all(np.isfinite(x), axis=1)
        x = x[ok]
        y_lbl = np.asarray(labels)[ok]
        g = np.asarray(groups)[ok]
        present = [c for c in classes if c in set(y_lbl)]
        if len(present) < 2:
            raise CurveClassifierError(
                f"{self.task}: training curves hold fewer than two classes ({present})"
            )
        if "centre" not in present:
            raise CurveClassifierError(
                f"{self.task}: no 'centre' (still) training curves: a still head must be learned"
            )
        y = np.array([present.index(v) for v in y_lbl])
        n_groups = len(set(g))
        best_c, oof_logits = self.cs[len(self.cs) // 2], None
        if n_groups >= 2:
            folds = GroupKFold(n_splits=min(self.folds, n_groups))
            best = None
            for c in self.cs:
                logits = np.zeros((len(y), len(present)))
                for tr, te in folds.split(x, y, g):
                    if len(set(y[tr])) < len(present):
                        continue
                    model = self._pipeline(c).fit(x[tr], y[tr])
                    logits[te] = _two_d_logits(model.decision_function(x[te]))
                loss = _nll(logits, y, fit_temperature(logits, y))
                if best is None or loss < best:
                    best, best_c, oof_logits = loss, c, logits
        model = self._pipeline(best_c).fit(x, y)
        self.temperature_ = fit_temperature(oof_logits, y) if oof_logits is not None else 1.0
        scaler, lr = model[0], model[-1]
        self._set_numbers(
            scaler.mean_,
            scaler.scale_,
            lr.coef_ / self.temperature_,
            lr.intercept_ / self.temperature_,
        )
        self.classes_ = tuple(present)
        self.C_ = best_c
        self.n_train_ = int(len(y))
        return self

    def _set_numbers(self, mean: Any, scale: Any, coef: Any, intercept: Any) -> None:
        """The learned numbers, in this class's own arrays: scaler mean and scale, (classes, D)
        coef, intercept.

        A binary model's single row w, b (scikit-learn's sigmoid) is kept as rows [0, w], [0, b]:
        its softmax is the same probability, and every model is one matrix of the class count.
        """
        self.scaler_mean_ = np.asarray(mean, dtype=np.float64)
        self.scaler_scale_ = np.asarray(scale, dtype=np.float64)
        coef = np.asarray(coef, dtype=np.float64)
        intercept = np.asarray(intercept, dtype=np.float64).reshape(-1)
        if coef.ndim == 2 and coef.shape[0] == 1 and intercept.shape == (1,):
            coef = np.vstack([np.zeros_like(coef), coef])
            intercept = np.concatenate([[0.0], intercept])
        self.coef_, self.intercept_ = coef, intercept

    def predict_proba(self, curves: np.ndarray) -> np.ndarray:
        """Calibrated class probabilities (N, classes); rows of NaN where a curve has NaN."""
        x = curve_descriptors(curves, self.feature_idx)
        out = np.full((len(x), len(self.classes_)), np.nan)
        ok = np.all(np.isfinite(x), axis=1)
        if ok.any():
            z = (x[ok] - self.scaler_mean_) / self.scaler_scale_
            out[ok] = softmax_rows(z @ self.coef_.T + self.intercept_)
        return out

    def intent_confidence(self, proba: np.ndarray) -> np.ndarray:
        """Probability of the argmax class's *intent* (its class plus the one giving the same
        command).

        Centre->right and left->centre both mean "right": the command is what must be sure,
        so the confidence of a window is the summed probability of its intent group
        (``core.intents.learned_choice``, the runtime's rule too); NaN where a row is not finite.
        """
        return np.array(
            [
                learned_choice(row, self.classes_, 0.0)[1] if np.all(np.isfinite(row)) else np.nan
                for row in proba
            ]
        )

    def predict(self, curves: Sequence[np.ndarray | None]) -> list[str | None]:
        """Motion class per curve, None where unmeasured or its intent is less sure than
        min_confidence."""
        idx = [i for i, c in enumerate(curves) if c is not None]
        out: list[str | None] = [None] * len(curves)
        if not idx:
            return out
        p = self.predict_proba(np.stack([np.asarray(curves[i], dtype=np.float64) for i in idx]))
        for i, row in zip(idx, p, strict=True):
            out[i] = learned_choice(row, self.classes_, self.min_confidence)[0]
        return out

    # -- state (JSON only) ---------------------------------------------------------------
    def to_state(self) -> dict[str, Any]:
        """JSON-able learned state."""
        return {
            "format": STATE_FORMAT,
            "task": self.task,
            "feature_names": list(self.feature_names),
            "features": list(self.features),
            "descriptor": list(DESCRIPTOR_NAMES),
            "descriptor_weights": descriptor_weights().tolist(),
            "min_confidence": self.min_confidence,
            "classes": list(self.classes_),
            "C": self.C_,
            "temperature": self.temperature_,
            "n_train": self.n_train_,
            "scaler_mean": self.scaler_mean_.tolist(),
            "scaler_scale": self.scaler_scale_.tolist(),
            "coef": self.coef_.tolist(),
            "intercept": self.intercept_.tolist(),
        }

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> CurveClassifier:
        """Rebuild a fitted classifier from :meth:`to_state` output (numpy only: no scikit-learn
        needed)."""
        if state.get("format") != STATE_FORMAT:
            raise CurveClassifierError(
                "learned classifier state: format "
                f"{state.get('format')!r}, expected {STATE_FORMAT!r}"
            )
        try:
            self = cls(
                state["task"],
                state["feature_names"],
                float(state["min_confidence"]),
                features=state["features"],
            )
            self._set_numbers(
                state["scaler_mean"], state["scaler_scale"], state["coef"], state["intercept"]
            )
            self.classes_ = tuple(state["classes"])
            self.C_ = float(state["C"])
            self.temperature_ = float(state["temperature"])
            self.n_train_ = int(state["n_train"])
        except (KeyError, TypeError, ValueError) as exc:
            raise CurveClassifierError(
                f"learned classifier state is incomplete or malformed: {exc}"
            ) from exc
        n = len(self.features) * len(DESCRIPTOR_NAMES)
        shapes = (
            self.scaler_mean_.shape,
            self.scaler_scale_.shape,
            self.coef_.shape,
            self.intercept_.shape,
        )
        if shapes != ((n,), (n,), (len(self.classes_), n), (len(self.classes_),)):
            raise CurveClassifierError(
                f"learned classifier state: scaler/coef/intercept shapes {shapes} do not "
                f"match {len(self.classes_)} classes x {n} descriptors"
            )
        return self


class LearnedCurveMethod:
    """A Method: the head recogniser's per-frame features, then the learned curve classifier.

    ``source`` is any method exposing ``intent_curves`` and ``feature_names`` (the head
    recogniser's methods); windows are measured through it, so the learned classifier and the
    hand-set rules see exactly the same curves.
    """

    levels = ("intent",)

    def __init__(
        self,
        source: Any,
        task: str,
        min_confidence: float = 0.5,
        classifier: CurveClassifier | None = None,
        name: str | None = None,
    ) -> None:
        if not hasattr(source, "intent_curves"):
            raise CurveClassifierError(
                f"{source!r} exposes no intent_curves: cannot measure curves"
            )
        self.source = source
        self.curve_source = getattr(source, "curve_source", source)
        self.task = task
        self.name = name or f"learned_{TASK_FAMILY[task]}"
        self.feature_names = tuple(source.feature_names)
        self.min_confidence = min_confidence
        self.classifier_ = classifier

    def fit(
        self,
        poses: Sequence[PoseSample],
        windows: Sequence[WindowSample],
        extra_centre: Sequence[Sequence[np.ndarray]] = (),
        extra_subjects: Sequence[str] = (),
    ) -> LearnedCurveMethod:
        """Fit on the training subjects' windows of the task's family (plus still windows as
        centre)."""
        family = TASK_FAMILY[self.task]
        mine = [w for w in windows if w.family == family]
        curves = list(self.source.intent_curves([w.frames for w in mine]))
        labels = [w.label for w in mine]
        groups = [w.subject for w in mine]
        if extra_centre:
            curves += list(self.source.intent_curves(list(extra_centre)))
            labels += ["centre"] * len(extra_centre)
            groups += list(extra_subjects)
        return self.fit_curves(curves, labels, groups)

    def fit_curves(
        self, curves: Sequence[np.ndarray | None], labels: Sequence[str], groups: Sequence[str]
    ) -> LearnedCurveMethod:
        keep = [i for i, c in enumerate(curves) if c is not None]
        if not keep:
            raise CurveClassifierError(f"{self.name}: no training window could be measured")
        arr = np.stack([np.asarray(curves[i], dtype=np.float64) for i in keep])
        self.classifier_ = CurveClassifier(self.task, self.feature_names, self.min_confidence).fit(
            arr, [labels[i] for i in keep], [groups[i] for i in keep]
        )
        return self

    def intent_curves(self, windows: Sequence[Sequence[np.ndarray]]) -> list[np.ndarray | None]:
        return list(self.source.intent_curves(windows))

    def predict_curves(self, curves: Sequence[np.ndarray | None]) -> list[str | None]:
        if self.classifier_ is None:
            raise CurveClassifierError(f"{self.name} is not fitted")
        return self.classifier_.predict(curves)

    def predict_intent(self, windows: Sequence[Sequence[np.ndarray]]) -> list[str | None]:
        return self.predict_curves(self.intent_curves(windows))

    def predict_pose(self, images: Sequence[np.ndarray]) -> list[str | None]:
        """The learned classifier is of curves only: single frames are the rules' job (all None)."""
        return [None] * len(images)

    def always_deciding(self) -> LearnedCurveMethod:
        """The same fitted classifier without the confidence bar, named ``<name>_any``."""
        if self.classifier_ is None:
            raise CurveClassifierError(f"{self.name} is not fitted")
        clf = copy.copy(self.classifier_)
        clf.min_confidence = 0.0
        return LearnedCurveMethod(self.source, self.task, 0.0, clf, name=f"{self.name}_any")

    def save(self, state_dir: str | Path) -> Path:
        if self.classifier_ is None:
            raise CurveClassifierError(f"{self.name} is not fitted")
        p = Path(state_dir) / f"learned_{self.task}.json"
        p.write_text(json.dumps(self.classifier_.to_state(), indent=1) + "\n", encoding="utf-8")
        return p


def _pick_source(methods: Sequence[Method], task: str) -> Any | None:
    """The first method of ``task`` that exposes intention curves with the task's features."""
    for m in methods:
        names = getattr(m, "feature_names", ())
        if (
            m.task == task
            and hasattr(m, "intent_curves")
            and all(f in names for f in TASK_FEATURES[task])
            and not isinstance(m, LearnedCurveMethod)
        ):
            return m
    return None


def load_learned_methods(
    state_dir: str | Path, methods: Sequence[Method]
) -> list[LearnedCurveMethod]:
    """The learned classifiers saved in a state directory, wired to the loaded head methods."""
    out = []
    for task in TASK_FEATURES:
        p = Path(state_dir) / f"learned_{task}.json"
        if not p.is_file():
            continue
        try:
            state = json.loads(p.read_text(encoding="utf-8"))
        except ValueError as exc:
            raise CurveClassifierError(f"{p}: not valid JSON: {exc}") from exc
        clf = CurveClassifier.from_state(state)
        src = _pick_source(methods, task)
        if src is None:
            raise CurveClassifierError(f"{p}: no loaded {task} method measures the curves it needs")
        out.append(LearnedCurveMethod(src, task, clf.min_confidence, clf))
    return out


def _still_windows(
    ds: Any,
    stride: int = 10,
    per_clip: int = 40,
    nominal_rate: float = 25.0,
    indicator: str = "head",
) -> tuple[list, list]:
    """Windows slid over the stationary clips of one indicator of a dataset (extra 'centre' training
    curves)."""
    wins, subjects = [], []
    for clip in ds.clips:
        if clip.indicator != indicator or clip.content != "stationary":
            continue
        got = clip_eval.first_windows(clip.path, ds.frame_rate, nominal_rate, stride, per_clip)
        wins += got
        subjects += [clip.subject] * len(got)
    return wins, subjects


def fit_learned_methods(
    methods: Sequence[Method],
    train_dirs: Sequence[str | Path],
    eval_subjects: Sequence[str] = (),
    still_clips: bool = True,
    min_confidence: float = 0.5,
    always_decide: bool = True,
) -> list[LearnedCurveMethod]:
    """Fit a learned classifier per task on training data, through the loaded methods' curves.

    With ``still_clips``, windows slid over the training subjects' stationary clips are added
    as extra ``centre`` examples. With ``always_decide``, each classifier also comes as
    ``learned_<family>_any``: the same model without the confidence bar (it decides every
    measured window, as the hand-set rules do), for a like-for-like comparison.
    """
    datasets = [load_dataset(d) for d in train_dirs]
    train_subjects = sorted({s for d in datasets for s in d.subjects})
    require_held_out(train_subjects, eval_subjects)
    out = []
    for task in TASK_FEATURES:
        src = _pick_source(methods, task)
        if src is None:
            continue
        family = TASK_FAMILY[task]
        seqs = [
            s for d in datasets for s in d.sequences if s.indicator == "head" and s.family == family
        ]
        if not seqs:
            continue
        curves: list[np.ndarray | None] = []
        for i in range(0, len(seqs), 8):  # batches: never every training image in memory
            curves += list(src.intent_curves([read_window(s.frames) for s in seqs[i : i + 8]]))
        labels = [s.label for s in seqs]
        groups = [s.subject for s in seqs]
        for d in datasets if still_clips else []:
            w, subj = _still_windows(d)
            for i in range(0, len(w), 8):
                curves += list(src.intent_curves(w[i : i + 8]))
            labels += ["centre"] * len(w)
            groups += subj
        try:
            m = LearnedCurveMethod(src, task, min_confidence).fit_curves(curves, labels, groups)
        except CurveClassifierError as exc:
            raise EvaluationError(str(exc)) from exc
        out.append(m)
        if always_decide and min_confidence > 0:
            out.append(m.always_deciding())
    return out


def train_and_save(
    state_dir: str | Path, methods: Sequence[Method], train_dirs: Sequence[str | Path]
) -> list[Path]:
    """Fit the learned classifiers on training data and save them into a state directory."""
    return [m.save(state_dir) for m in fit_learned_methods(methods, train_dirs)]
