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
  method first, the up/straight rule only when it says centre. T. Mitchell's textbook network
  reached 90% on this 4-way task with a random (not subject-held-out) split.

``python -m wheelintent.training.cmu_eval DATA_DIR --report OUT_DIR`` writes cmu_report.json
and cmu_report.md.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from wheelintent.core.eigenspace import class_distance, reconstruction_distance
from wheelintent.dataset import ImageReadError, load_dataset, read_image
from wheelintent.training.eigen_fit import fit_eigenspace
from wheelintent.training.evaluate import EvaluationError, require_classes, score
from wheelintent.training.methods import PoseSample

ROTATION_METHODS = ("cog_mean", "cog_gauss", "intercept_mean", "intercept_gauss")
ROTATION_POSES = ("centre", "left", "right")
UP_POSES = ("centre", "up")
POSES4 = ("centre", "left", "right", "up")
UP_RULES = ("pca_within", "pca_reconstruction")
#: beyond the thesis, for reference against Mitchell's network: HOG + logistic regression
LEARNED = "learned_hog"


def hog_features(image: np.ndarray) -> np.ndarray:
    """HOG (Dalal & Triggs; OpenCV) of the grey image area-resized to 32x32: 8x8 blocks, 4x4 cells, 9 bins."""
    import cv2

    grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    hog = cv2.HOGDescriptor((32, 32), (8, 8), (4, 4), (4, 4), 9)
    return hog.compute(cv2.resize(grey, (32, 32), interpolation=cv2.INTER_AREA)).ravel()


def hog_classifier(images: Sequence[np.ndarray], labels: Sequence[str], c: float = 0.003) -> Any:
    """Standardised HOG + multinomial logistic regression (a reference, not a thesis method)."""
    from sklearn.linear_model import LogisticRegression
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    x = np.stack([hog_features(im) for im in images])
    return make_pipeline(StandardScaler(), LogisticRegression(C=c, max_iter=3000)).fit(x, list(labels))


def random_split_accuracy(samples: Sequence[PoseSample], seed: int = 0) -> float:
    """The reference classifier on Mitchell's kind of split: images halved at random (subjects shared)."""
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
    """Eq 3-35 on two poses: the pose whose eigenspace distance is smallest (within-space or reconstruction)."""
    dist = class_distance if rule == "pca_within" else reconstruction_distance
    d = [dist(crop, s) for s in spaces]
    return UP_POSES[int(np.argmin(d))]


def loso(samples: Sequence[PoseSample], crop_size: int = 32, k: int | None = None, components: int = 10,
         progress: bool = False) -> dict[str, Any]:
    """Leave-one-subject-out predictions for every method; returns the report dictionary."""
    from wheelintent.training.head_recogniser import HeadRecogniser

    subjects = sorted({s.subject for s in samples})
    if len(subjects) < 2:
        raise EvaluationError(f"leave-one-subject-out needs at least two subjects, got {len(subjects)}")
    require_classes((s.pose for s in samples if s.pose in ROTATION_POSES), "rotation poses")
    truth: list[str] = []
    subj_of: list[str] = []
    pred: dict[str, list[str | None]] = {m: [] for m in ROTATION_METHODS}
    pred.update({r: [] for r in UP_RULES})
    pred[LEARNED] = []
    used_k = None
    for i, held in enumerate(subjects):
        if progress:
            print(f"fold {i + 1}/{len(subjects)}: {held}", file=sys.stderr)
        train = [s for s in samples if s.subject != held]
        test = [s for s in samples if s.subject == held]
        rec = HeadRecogniser(crop_size=crop_size, k=k, localise="none", skin="default", verify_face=False)
        rec.fit_samples(train, [])
        used_k = rec.feature_model_.k
        crops = {p: np.stack([o.crop for o in (rec.observe(s.image)[0] for s in train if s.pose == p) if o.ok])
                 for p in UP_POSES}
        spaces = [fit_eigenspace(crops[p], components) for p in UP_POSES]
        clf = hog_classifier([s.image for s in train], [s.pose for s in train])
        for s in test:
            obs, _ = rec.observe(s.image)
            truth.append(s.pose)
            subj_of.append(s.subject)
            feats = rec.frame_features(s.image)[0]
            for m in ROTATION_METHODS:
                pred[m].append(rec.pose_from_features(feats, m))
            for r in UP_RULES:
                pred[r].append(up_straight(obs.crop, spaces, r) if obs.ok else None)
            pred[LEARNED].append(str(clf.predict(hog_features(s.image)[None, :])[0]))
    results: list[dict[str, Any]] = []
    rot_idx = [j for j, t in enumerate(truth) if t in ROTATION_POSES]
    up_idx = [j for j, t in enumerate(truth) if t in UP_POSES]
    for m in ROTATION_METHODS:
        results.append(score(m, "head_rotation", "pose", [truth[j] for j in rot_idx],
                             [pred[m][j] for j in rot_idx], ROTATION_POSES))
    if any(truth[j] == "up" for j in up_idx):
        for r in UP_RULES:
            results.append(score(r, "head_vertical", "pose", [truth[j] for j in up_idx],
                                 [pred[r][j] for j in up_idx], UP_POSES))
        for m in ROTATION_METHODS:
            for r in UP_RULES:
                four = [p if p in ("left", "right") or p is None else pred[r][j] for j, p in enumerate(pred[m])]
                res = score(f"{m}+{r}", "head_pose4", "pose", truth, four, POSES4)
                res["per_subject"] = _per_subject(truth, four, subj_of)
                results.append(res)
    learned = score(LEARNED, "head_pose4", "pose", truth, pred[LEARNED], sorted(set(truth), key=POSES4.index))
    learned["per_subject"] = _per_subject(truth, pred[LEARNED], subj_of)
    results.append(learned)
    for r in results:
        if r["task"] == "head_rotation":
            r["per_subject"] = _per_subject([truth[j] for j in rot_idx], [pred[r["method"]][j] for j in rot_idx],
                                            [subj_of[j] for j in rot_idx])
    return {"format": "wheelintent.cmu_report/1", "subjects": subjects, "n_images": len(truth),
            "crop_size": crop_size, "k": used_k, "components": components, "results": results,
            "reference_random_split": {"method": LEARNED, "accuracy": random_split_accuracy(samples),
                                       "note": "images halved at random, subjects in both halves "
                                               "(Mitchell's setting); not a held-out result"}}


def _per_subject(truth: Sequence[str], pred: Sequence[str | None], subj: Sequence[str]) -> dict[str, float]:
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
    lines = ["# Leave-one-subject-out pose evaluation", "",
             f"{rep['n_images']} images of {len(rep['subjects'])} subjects; each subject is held out in "
             f"turn and the methods are fitted on the others. Crop {rep['crop_size']}x{rep['crop_size']} "
             f"(whole image), k = {rep['k']}, M' = {rep['components']} eigenfaces per pose.", "",
             "| Method | Task | n | Accuracy | Per class (correct / n) | Worst subject |",
             "| --- | --- | --- | --- | --- | --- |"]
    for r in rep["results"]:
        per = ", ".join(f"{k} {v['correct']}/{v['n']}" for k, v in r["per_class"].items())
        ps = r.get("per_subject") or {}
        worst = min(ps.items(), key=lambda kv: kv[1]) if ps else None
        w = f"{worst[0]} {100 * worst[1]:.0f}%" if worst else ""
        lines.append(f"| {r['method']} | {r['task']} | {r['n']} | {100 * r['accuracy']:.1f}% | {per} | {w} |")
    ref = rep.get("reference_random_split")
    if ref:
        lines += ["", f"For comparison with Mitchell's random split: {ref['method']} on images halved at random "
                  f"(subjects in both halves, not held out): {100 * ref['accuracy']:.1f}%."]
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m wheelintent.training.cmu_eval",
                                description="Leave-one-subject-out pose evaluation (four rotation methods, "
                                            "up/straight separation, 4-way pose) on grey whole-scene faces.")
    p.add_argument("data", help="dataset directory (docs/DATASET.md), e.g. cmu-faces-dev")
    p.add_argument("--report", required=True, metavar="OUT_DIR", help="where to write cmu_report.json/.md")
    p.add_argument("--crop-size", type=int, default=32, help="crop side (default 32: native resolution)")
    p.add_argument("--k", type=int, default=None, help="symmetry half-width k (default: 9 scaled to the crop)")
    p.add_argument("--components", type=int, default=10, help="eigenfaces per pose space (default 10)")
    p.add_argument("--quiet", action="store_true")
    args = p.parse_args(argv)
    try:
        rep = loso(load_samples(args.data), args.crop_size, args.k, args.components, progress=not args.quiet)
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
