"""Leave-one-subject-out pose evaluation on grey whole-scene faces (cmu-faces-dev style data).

Only the pose stage can be measured on such data (no colour, no video): for each subject in
turn, a :class:`HeadRecogniser` (``localise="none"``: the whole 32x30 image is the crop) is fitted
on every other subject's frames and the held-out subject's frames are classified by

- the four rotation methods of 3.3.4 (COG or intercept, nearest mean or Gaussian; 3-way
  centre / left / right on the centre, left and right frames),
- the up / straight separation of 3.4 (eq 3-35 with the two eigenspaces the data has, centre
  and up, M' components each; the class whose distance ||Omega^m - Omega_m|| is smallest), and,
  beyond the thesis, the same with the distance from each pose space (reconstruction distance,
  eq 3-16),
- for reference (not a thesis method), HOG + logistic regression on the 4-way pose, held out by
  subject and, as Mitchell did, on a random half split of the images,
- the 4-way pose (centre / left / right / up) by the decision order of 3.1: the rotation
  method first, the up/straight rule only when it says centre (docs/EVALUATION.md compares it
  with T. Mitchell's textbook network, which used a random, not subject-held-out, split),
- beyond the thesis, the learned 4-way classifier of training/pose_classifier.py (an ensemble of
  small CNNs, hyper-parameters fixed in advance in CnnConfig) fitted on the other subjects only.

With ``--k inner`` the symmetry half-width k of each rotation method is chosen in every outer
fold by an inner leave-one-subject-out over that fold's training subjects only (candidates
K_CANDIDATES), never on the held-out subject; the chosen k of each fold is in the report.

``python -m wheelintent.training.cmu_eval DATA_DIR --report OUT_DIR`` writes cmu_report.json
and cmu_report.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from wheelintent.core.decision import classify_rotation_pose
from wheelintent.core.eigenspace import class_distance, reconstruction_distance
from wheelintent.core.face import HeadParams, observe_head
from wheelintent.core.features import HeadFeatureModel, head_frame_features
from wheelintent.dataset import ImageReadError, load_dataset, read_image
from wheelintent.training.eigen_fit import fit_eigenspace
from wheelintent.training.head_recogniser import HeadRecogniser
from wheelintent.training.methods import PoseSample
from wheelintent.training.pose_classifier import CnnConfig, CnnPoseClassifier
from wheelintent.training.scoring import EvaluationError, require_classes, score

ROTATION_METHODS = ("cog_mean", "cog_gauss", "intercept_mean", "intercept_gauss")
ROTATION_POSES = ("centre", "left", "right")
UP_POSES = ("centre", "up")
POSES4 = ("centre", "left", "right", "up")
UP_RULES = ("pca_within", "pca_reconstruction")
#: beyond the thesis, for reference against Mitchell's network: HOG + logistic regression
LEARNED = "learned_hog"
#: beyond the thesis: the CNN ensemble of training/pose_classifier.py on the 4-way pose
CNN = "learned_cnn"
#: the k tried by the inner leave-one-subject-out of ``--k inner``
K_CANDIDATES = (1, 2, 3, 5, 8)
#: rotation method -> (feature column of rotation_features, rule kind)
_ROTATION_RULES = {
    "cog_mean": (0, "mean"),
    "cog_gauss": (0, "gauss"),
    "intercept_mean": (1, "mean"),
    "intercept_gauss": (1, "gauss"),
}


class PoseFitter:
    """What the LOSO loop needs of a learned 4-way classifier
    (training/pose_classifier.CnnPoseClassifier is one)."""

    def fit(
        self, images: Sequence[np.ndarray], labels: Sequence[str], subjects: Sequence[str]
    ) -> Any: ...
    def predict(self, images: Sequence[np.ndarray]) -> Sequence[str | None]: ...


def hog_features(image: np.ndarray) -> np.ndarray:
    """HOG (Dalal & Triggs; OpenCV) of the grey image area-resized to 32x32: 8x8 blocks, 4x4 cells,
    9 bins."""
    grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    hog = cv2.HOGDescriptor((32, 32), (8, 8), (4, 4), (4, 4), 9)
    return hog.compute(cv2.resize(grey, (32, 32), interpolation=cv2.INTER_AREA)).ravel()


def hog_classifier(images: Sequence[np.ndarray], labels: Sequence[str], c: float = 0.003) -> Any:
    """Standardised HOG + multinomial logistic regression (a reference, not a thesis method)."""
    from sklearn.linear_model import LogisticRegression
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    x = np.stack([hog_features(im) for im in images])
    return make_pipeline(StandardScaler(), LogisticRegression(C=c, max_iter=3000)).fit(
        x, list(labels)
    )


def random_split_accuracy(samples: Sequence[PoseSample], seed: int = 0) -> float:
    """The reference classifier on Mitchell's kind of split: images halved at random (subjects
    shared)."""
    rng = np.random.default_rng(seed)
    idx = rng.permutation(len(samples))
    half = len(idx) // 2
    accs = []
    for tr, te in ((idx[:half], idx[half:]), (idx[half:], idx[:half])):
        clf = hog_classifier([samples[i].image for i in tr], [samples[i].pose for i in tr])
        pred = clf.predict(np.stack([hog_features(samples[i].image) for i in te]))
        accs.append(float(np.mean(pred == np.array([samples[i].pose for i in te]))))
    return float(np.mean(accs))


def up_straight(crop: np.ndarray, spaces: Sequence[Any], rule: str) -> str:
    """Eq 3-35 on two poses: the pose whose eigenspace distance is smallest (within-space or
    reconstruction)."""
    dist = class_distance if rule == "pca_within" else reconstruction_distance
    d = [dist(crop, s) for s in spaces]
    return UP_POSES[int(np.argmin(d))]


def whole_image_crops(samples: Sequence[PoseSample], crop_size: int) -> list[np.ndarray | None]:
    """The normalised crop of each whole image (3.2.3 with no localisation): a function of the image
    alone."""
    params = HeadParams(crop_size=crop_size, localise="none", illumination="none")
    out: list[np.ndarray | None] = []
    for s in samples:
        o, _ = observe_head(s.image, params)
        out.append(o.crop if o.ok else None)
    return out


def rotation_features(crops: Sequence[np.ndarray | None], crop_size: int, k: int) -> np.ndarray:
    """(N, 2) COG (eq 3-19) and intercept (eq 3-20) of the symmetry curve with half-width k; NaN for
    no crop."""
    model = HeadFeatureModel(crop_size, k)
    out = np.full((len(crops), 2), np.nan)
    for i, c in enumerate(crops):
        if c is not None:
            out[i] = head_frame_features(c, model)[:2]
    return out


def rotation_rule_accuracy(
    values: np.ndarray, poses: Sequence[str], subjects: Sequence[str], kind: str
) -> float:
    """Leave-one-subject-out accuracy of a 3.3.4 rule (nearest mean or Gaussian, eq 3-21..3-24) on
    one feature."""
    poses_a, subj_a = np.asarray(poses), np.asarray(subjects)
    hits = []
    for held in sorted(set(subjects)):
        tr = (subj_a != held) & np.isfinite(values)
        classes = [p for p in ROTATION_POSES if np.any(tr & (poses_a == p))]
        if len(classes) < 2:
            continue
        v = [values[tr & (poses_a == p)] for p in classes]
        rule = {
            "kind": kind,
            "classes": classes,
            "mu": [float(x.mean()) for x in v],
            "sigma": [float(max(x.std(ddof=1) if len(x) > 1 else 0.0, 1e-6)) for x in v],
        }
        hits += [
            classify_rotation_pose(float(values[j]), rule)[0] == poses_a[j]
            for j in np.flatnonzero(subj_a == held)
        ]
    return float(np.mean(hits)) if hits else 0.0


def choose_k_inner(
    features_by_k: dict[int, np.ndarray], poses: Sequence[str], subjects: Sequence[str], method: str
) -> int:
    """The k whose inner leave-one-subject-out accuracy (over the given, training-only, subjects) is
    best; ties -> first."""
    col, kind = _ROTATION_RULES[method]
    keep = [j for j, p in enumerate(poses) if p in ROTATION_POSES]
    p_r, s_r = [poses[j] for j in keep], [subjects[j] for j in keep]
    accs = {
        k: rotation_rule_accuracy(f[keep, col], p_r, s_r, kind) for k, f in features_by_k.items()
    }
    return max(accs, key=lambda k: (accs[k], -list(accs).index(k)))


def default_pose_fitter() -> PoseFitter:
    """The learned classifier of the report: CnnPoseClassifier with the fixed-in-advance
    CnnConfig."""

    return CnnPoseClassifier()


def _whole_image_recogniser(crop_size: int, k: int | None) -> HeadRecogniser:
    """The head recogniser of this evaluation: the whole grey image is the crop, no skin, no face
    check."""
    return HeadRecogniser(
        crop_size=crop_size, k=k, localise="none", skin="default", verify_face=False
    )


def _fold_recognisers(
    train: Sequence[PoseSample], crop_size: int, chosen: dict[str, int]
) -> tuple[HeadRecogniser, dict[str, HeadRecogniser]]:
    """One recogniser per k chosen in the inner LOSO, fitted on the fold's training subjects; per
    method its own."""
    recs = {kk: _whole_image_recogniser(crop_size, kk) for kk in sorted(set(chosen.values()))}
    for r_ in recs.values():
        r_.fit_samples(train, [])
    return next(iter(recs.values())), {m: recs[chosen[m]] for m in ROTATION_METHODS}


def _predict_fold(
    rec: HeadRecogniser,
    rec_of: dict[str, HeadRecogniser],
    train: Sequence[PoseSample],
    test: Sequence[PoseSample],
    components: int,
    pred: dict[str, list[str | None]],
) -> None:
    """One fold: fit the up/straight spaces and the HOG reference on ``train``; append each method's
    prediction for every ``test`` image to ``pred`` (the rotation methods through their
    recognisers)."""
    crops = {
        p: np.stack(
            [o.crop for o in (rec.observe(s.image)[0] for s in train if s.pose == p) if o.ok]
        )
        for p in UP_POSES
    }
    spaces = [fit_eigenspace(crops[p], components) for p in UP_POSES]
    clf = hog_classifier([s.image for s in train], [s.pose for s in train])
    for s in test:
        obs, _ = rec.observe(s.image)
        feats = {id(r_): r_.frame_features(s.image)[0] for r_ in set(rec_of.values())}
        for m in ROTATION_METHODS:
            pred[m].append(rec_of[m].pose_from_features(feats[id(rec_of[m])], m))
        for r in UP_RULES:
            pred[r].append(up_straight(obs.crop, spaces, r) if obs.ok else None)
        pred[LEARNED].append(str(clf.predict(hog_features(s.image)[None, :])[0]))


def _score_folds(
    truth: list[str], pred: dict[str, list[str | None]], subj_of: list[str], with_cnn: bool
) -> list[dict[str, Any]]:
    """Score the pooled held-out predictions of every method: rotation, up/straight, 4-way; per
    subject too."""
    results: list[dict[str, Any]] = []
    rot_idx = [j for j, t in enumerate(truth) if t in ROTATION_POSES]
    up_idx = [j for j, t in enumerate(truth) if t in UP_POSES]
    for m in ROTATION_METHODS:
        results.append(
            score(
                m,
                "head_rotation",
                "pose",
                [truth[j] for j in rot_idx],
                [pred[m][j] for j in rot_idx],
                ROTATION_POSES,
            )
        )
    if any(truth[j] == "up" for j in up_idx):
        for r in UP_RULES:
            results.append(
                score(
                    r,
                    "head_vertical",
                    "pose",
                    [truth[j] for j in up_idx],
                    [pred[r][j] for j in up_idx],
                    UP_POSES,
                )
            )
        for m in ROTATION_METHODS:
            for r in UP_RULES:
                four = [
                    p if p in ("left", "right") or p is None else pred[r][j]
                    for j, p in enumerate(pred[m])
                ]
                res = score(f"{m}+{r}", "head_pose4", "pose", truth, four, POSES4)
                res["per_subject"] = _per_subject(truth, four, subj_of)
                results.append(res)
    for name in (LEARNED, CNN) if with_cnn else (LEARNED,):
        learned = score(
            name, "head_pose4", "pose", truth, pred[name], sorted(set(truth), key=POSES4.index)
        )
        learned["per_subject"] = _per_subject(truth, pred[name], subj_of)
        results.append(learned)
    for r in results:
        if r["task"] == "head_rotation":
            r["per_subject"] = _per_subject(
                [truth[j] for j in rot_idx],
                [pred[r["method"]][j] for j in rot_idx],
                [subj_of[j] for j in rot_idx],
            )
    for r in results:
        if r.get("per_subject"):
            r["mean_over_subjects"] = float(np.mean(list(r["per_subject"].values())))
    return results


def _empty_predictions(with_cnn: bool) -> dict[str, list[str | None]]:
    """One (empty) prediction list per scored row: the rotation methods, the up rules, learned, CNN."""
    pred: dict[str, list[str | None]] = {m: [] for m in ROTATION_METHODS}
    pred.update({r: [] for r in UP_RULES})
    pred[LEARNED] = []
    if with_cnn:
        pred[CNN] = []
    return pred


def _fold_models(
    samples: Sequence[PoseSample],
    held: str,
    crop_size: int,
    k: int | str | None,
    feats_k: dict[int, np.ndarray] | None,
) -> tuple[Any, dict[str, Any], int | str | None, dict[str, int] | None]:
    """The recogniser(s) of one fold: (recogniser, recogniser per method, k used, k chosen per method).

    With ``feats_k`` (``k == "inner"``) each method gets the k that an inner LOSO on the training
    subjects chose; otherwise one recogniser with ``k`` serves every method.
    """
    train = [s for s in samples if s.subject != held]
    if feats_k is None:
        rec = _whole_image_recogniser(crop_size, k).fit_samples(train, [])
        return rec, dict.fromkeys(ROTATION_METHODS, rec), rec.feature_model_.k, None
    tr_idx = [j for j, s in enumerate(samples) if s.subject != held]
    tr_feats = {kk: f[tr_idx] for kk, f in feats_k.items()}
    chosen = {
        m: choose_k_inner(tr_feats, [s.pose for s in train], [s.subject for s in train], m)
        for m in ROTATION_METHODS
    }
    rec, rec_of = _fold_recognisers(train, crop_size, chosen)
    return rec, rec_of, "inner", chosen


def _fold_cnn(
    pose_fitter: Callable[[], PoseFitter],
    train: Sequence[PoseSample],
    test: Sequence[PoseSample],
    held: str,
) -> tuple[list[str | None], list[str], Any]:
    """A fresh learned classifier fitted on the training subjects only: (test predictions, fitted subjects, config)."""
    learner = pose_fitter()
    learner.fit([s.image for s in train], [s.pose for s in train], [s.subject for s in train])
    fitted = sorted({s.subject for s in train})
    if held in fitted:  # pragma: no cover - the split makes this impossible
        raise EvaluationError(f"fold {held}: the learned classifier was given the held-out subject")
    return list(learner.predict([s.image for s in test])), fitted, getattr(learner, "config", None)


def loso(
    samples: Sequence[PoseSample],
    crop_size: int = 32,
    k: int | str | None = None,
    components: int = 10,
    progress: bool = False,
    pose_fitter: Callable[[], PoseFitter] | None = default_pose_fitter,
) -> dict[str, Any]:
    """Leave-one-subject-out predictions for every method; returns the report dictionary.

    ``k``: an int, None (the recogniser's default) or ``"inner"`` (chosen per fold and method by an
    inner LOSO on the training subjects). ``pose_fitter`` makes a fresh learned classifier per fold
    (None: no learned_cnn row); it is fitted on the training subjects' images only.
    """
    subjects = sorted({s.subject for s in samples})
    if len(subjects) < 2:
        raise EvaluationError(
            f"leave-one-subject-out needs at least two subjects, got {len(subjects)}"
        )
    if isinstance(k, str) and k != "inner":
        raise EvaluationError(f"k = {k!r}: must be an integer, None or 'inner'")
    feats_k = None
    if k == "inner":
        crops_all = whole_image_crops(samples, crop_size)
        feats_k = {kk: rotation_features(crops_all, crop_size, kk) for kk in K_CANDIDATES}
    require_classes((s.pose for s in samples if s.pose in ROTATION_POSES), "rotation poses")
    chosen_k: dict[str, dict[str, int]] = {}
    fitted_subjects: dict[str, list[str]] = {}
    cnn_config: Any = None
    truth: list[str] = []
    subj_of: list[str] = []
    pred = _empty_predictions(pose_fitter is not None)
    used_k: int | str | None = None
    for i, held in enumerate(subjects):
        if progress:
            print(f"fold {i + 1}/{len(subjects)}: {held}", file=sys.stderr)
        train = [s for s in samples if s.subject != held]
        test = [s for s in samples if s.subject == held]
        rec, rec_of, used_k, chosen = _fold_models(samples, held, crop_size, k, feats_k)
        if chosen is not None:
            chosen_k[held] = chosen
        _predict_fold(rec, rec_of, train, test, components, pred)
        truth += [s.pose for s in test]
        subj_of += [s.subject for s in test]
        if pose_fitter is not None:
            cnn_pred, fitted_subjects[held], cnn_config = _fold_cnn(pose_fitter, train, test, held)
            pred[CNN].extend(cnn_pred)
    results = _score_folds(truth, pred, subj_of, with_cnn=pose_fitter is not None)
    extra: dict[str, Any] = {}
    if feats_k is not None:
        extra["k_inner"] = {"candidates": list(K_CANDIDATES), "chosen_per_fold": chosen_k}
    if pose_fitter is not None:
        extra["learned_cnn"] = {
            "fitted_subjects_per_fold": fitted_subjects,
            "config": _config_dict(cnn_config),
        }
    return {
        "format": "wheelintent.cmu_report/1",
        "subjects": subjects,
        "n_images": len(truth),
        "crop_size": crop_size,
        "k": used_k,
        "components": components,
        "results": results,
        **extra,
        "reference_random_split": {
            "method": LEARNED,
            "accuracy": random_split_accuracy(samples),
            "note": "images halved at random, subjects in both halves "
            "(Mitchell's setting); not a held-out result",
        },
    }


def _config_dict(cfg: Any) -> dict[str, Any] | None:
    return dataclasses.asdict(cfg) if cfg is not None and dataclasses.is_dataclass(cfg) else None


def _per_subject(
    truth: Sequence[str], pred: Sequence[str | None], subj: Sequence[str]
) -> dict[str, float]:
    out: dict[str, list[bool]] = {}
    for t, p, s in zip(truth, pred, subj, strict=True):
        out.setdefault(s, []).append(t == p)
    return {s: float(np.mean(v)) for s, v in sorted(out.items())}


def load_samples(root: str | Path) -> list[PoseSample]:
    """The head frames of a dataset as PoseSamples (grey), naming any image that cannot be read."""
    ds = load_dataset(root)
    out = []
    for f in ds.frames:
        if f.indicator != "head":
            continue
        try:
            out.append(PoseSample(read_image(f.path, grey=True), f.subject, f.pose))
        except ImageReadError as exc:
            raise EvaluationError(f"frames.csv line {f.line}: {exc}") from exc
    if not out:
        raise EvaluationError(f"{root}: no head frames in frames.csv")
    return out


def render_markdown(rep: dict[str, Any]) -> str:
    """cmu_report.md: accuracy per method, per-class counts, and the per-subject spread."""
    lines = [
        "# Leave-one-subject-out pose evaluation",
        "",
        f"{rep['n_images']} images of {len(rep['subjects'])} subjects; each subject is held out in "
        "turn and the methods are fitted on the others. "
        f"Crop {rep['crop_size']}x{rep['crop_size']} "
        f"(whole image), k = {rep['k']}, M' = {rep['components']} eigenfaces per pose.",
        "",
        "| Method | Task | n | Accuracy | Per class (correct / n) | Worst subject |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for r in rep["results"]:
        per = ", ".join(f"{k} {v['correct']}/{v['n']}" for k, v in r["per_class"].items())
        ps = r.get("per_subject") or {}
        worst = min(ps.items(), key=lambda kv: kv[1]) if ps else None
        w = f"{worst[0]} {100 * worst[1]:.0f}%" if worst else ""
        lines.append(
            f"| {r['method']} | {r['task']} | {r['n']} | {100 * r['accuracy']:.1f}% | {per} | {w} |"
        )
    four = [r for r in rep["results"] if r["task"] == "head_pose4" and r.get("per_subject")]
    if four:
        thesis = [r for r in four if r["method"] not in (LEARNED, CNN)]
        cols = ([max(thesis, key=lambda r: r["accuracy"])] if thesis else []) + [
            r for r in four if r["method"] in (LEARNED, CNN)
        ]
        lines += [
            "",
            "## 4-way pose per held-out subject",
            "",
            "| Held-out subject | " + " | ".join(r["method"] for r in cols) + " |",
            "| --- |" + " --- |" * len(cols),
        ]
        for subj in rep["subjects"]:
            lines.append(
                f"| {subj} | "
                + " | ".join(f"{100 * r['per_subject'].get(subj, float('nan')):.1f}%" for r in cols)
                + " |"
            )
        lines.append(
            "| **mean over subjects** | "
            + " | ".join(f"**{100 * r['mean_over_subjects']:.1f}%**" for r in cols)
            + " |"
        )
        lines.append(
            "| pooled over images | "
            + " | ".join(f"{100 * r['accuracy']:.1f}%" for r in cols)
            + " |"
        )
    ki = rep.get("k_inner")
    if ki:
        lines += [
            "",
            f"k chosen per fold by an inner leave-one-subject-out on the training subjects only "
            f"(candidates {ki['candidates']}):",
            "",
            "| Held-out subject | " + " | ".join(ROTATION_METHODS) + " |",
            "| --- |" + " --- |" * len(ROTATION_METHODS),
        ]
        for subj, ch in ki["chosen_per_fold"].items():
            lines.append(f"| {subj} | " + " | ".join(str(ch[m]) for m in ROTATION_METHODS) + " |")
    cnn = rep.get("learned_cnn")
    if cnn and cnn.get("config"):
        c = cnn["config"]
        lines += [
            "",
            f"{CNN}: training/pose_classifier.py, fixed in advance: {c['epochs']} epochs, "
            f"ensemble of seeds {c['seeds']}, channels {c['channels']}, lr {c['lr']}, "
            f"flip with left/right swapped = {c['flip']}; "
            "each fold fitted on the other subjects only.",
        ]
    ref = rep.get("reference_random_split")
    if ref:
        lines += [
            "",
            "For comparison with Mitchell's random split: "
            f"{ref['method']} on images halved at random "
            f"(subjects in both halves, not held out): {100 * ref['accuracy']:.1f}%.",
        ]
    return "\n".join(lines) + "\n"


def _k_arg(text: str) -> int | str:
    if text == "inner":
        return text
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is neither an integer nor 'inner'") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"k = {v}: must be at least 1")
    return v


def _fitter(seeds: int | None) -> Callable[[], PoseFitter]:
    if seeds is None:
        return default_pose_fitter
    if seeds < 1:
        raise EvaluationError(f"--cnn-seeds {seeds}: must be at least 1")

    cfg = CnnConfig(seeds=tuple(range(seeds)))
    return lambda: CnnPoseClassifier(cfg)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m wheelintent.training.cmu_eval",
        description="Leave-one-subject-out pose evaluation (four rotation methods, "
        "up/straight separation, 4-way pose) on grey whole-scene faces.",
    )
    p.add_argument("data", help="dataset directory (docs/DATASET.md), e.g. cmu-faces-dev")
    p.add_argument(
        "--report", required=True, metavar="OUT_DIR", help="where to write cmu_report.json/.md"
    )
    p.add_argument(
        "--crop-size", type=int, default=32, help="crop side (default 32: native resolution)"
    )
    p.add_argument(
        "--k",
        type=_k_arg,
        default=None,
        help=(
            "symmetry half-width k: an integer, or 'inner' to choose it per fold and method by an "
            "inner leave-one-subject-out on the training subjects "
            f"from {K_CANDIDATES} (default: 9 scaled to the crop)"
        ),
    )
    p.add_argument(
        "--no-cnn",
        action="store_true",
        help="skip the learned CNN row (it takes ~6 min on one core)",
    )
    p.add_argument(
        "--cnn-seeds",
        type=int,
        default=None,
        metavar="N",
        help="ensemble size of the CNN (default: CnnConfig's 3; fewer is faster, for quick looks)",
    )
    p.add_argument(
        "--components", type=int, default=10, help="eigenfaces per pose space (default 10)"
    )
    p.add_argument("--quiet", action="store_true", help="no per-fold progress on stderr")
    args = p.parse_args(argv)
    try:
        fitter = None if args.no_cnn else _fitter(args.cnn_seeds)
        rep = loso(
            load_samples(args.data),
            args.crop_size,
            args.k,
            args.components,
            progress=not args.quiet,
            pose_fitter=fitter,
        )
    except EvaluationError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    out = Path(args.report)
    out.mkdir(parents=True, exist_ok=True)
    (out / "cmu_report.json").write_text(json.dumps(rep, indent=1) + "\n", encoding="utf-8")
    md = render_markdown(rep)
    (out / "cmu_report.md").write_text(md, encoding="utf-8")
    print(md)
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
