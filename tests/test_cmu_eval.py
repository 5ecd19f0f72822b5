"""cmu_eval and the learned pose classifier on generated grey faces (no /work/shared data)."""

from __future__ import annotations

import json
from collections.abc import Sequence

import numpy as np
import pytest

from wheelintent.training import cmu_eval
from wheelintent.training.evaluate import EvaluationError
from wheelintent.training.methods import PoseSample
from wheelintent.training.pose_classifier import (
    FLIP_LABEL,
    POSES4,
    CnnConfig,
    CnnPoseClassifier,
    PoseClassifierError,
    _augment,
    prepare_images,
    standardise,
)

#: where each pose puts the bright "face" (column, row offset from the image centre)
_OFFSET = {"centre": (0, 0), "left": (7, 0), "right": (-7, 0), "up": (0, -7)}


# renders or trains on synthetic data: the full suite (CI) runs it, the fast lane skips it
pytestmark = pytest.mark.slow


def _face(pose: str, subject: int, rng: np.random.Generator) -> np.ndarray:
    """A 30x32 grey scene: dark background, a bright head blob whose position (and dark 'nose') follows the pose."""
    yy, xx = np.mgrid[0:30, 0:32].astype(np.float32)
    dx, dy = _OFFSET[pose]
    cx, cy = 16 + dx + rng.uniform(-1, 1), 14 + dy + rng.uniform(-1, 1)
    head = np.exp(-(((xx - cx) / 6.0) ** 2 + ((yy - cy) / 7.0) ** 2))
    nose = np.exp(-(((xx - cx - dx / 2.0) / 1.5) ** 2 + ((yy - cy - dy / 2.0) / 1.5) ** 2))
    level = 60 + 15 * subject
    img = 20 + level * head - 0.5 * level * nose + rng.normal(0, 4, head.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


def _samples(n_subjects: int = 3, per_pose: int = 4, seed: int = 0) -> list[PoseSample]:
    rng = np.random.default_rng(seed)
    return [
        PoseSample(_face(p, s, rng), f"s{s}", p)
        for s in range(n_subjects)
        for p in POSES4
        for _ in range(per_pose)
    ]


_FAST = CnnConfig(epochs=12, seeds=(0,), max_rotation_deg=5.0)


def test_cnn_fits_and_predicts_unseen_subject() -> None:
    train = _samples(3, 6, seed=1)
    test = [
        s for s in _samples(4, 3, seed=2) if s.subject == "s3"
    ]  # a brightness level never trained on
    clf = CnnPoseClassifier(_FAST).fit(
        [s.image for s in train], [s.pose for s in train], [s.subject for s in train]
    )
    assert clf.fit_subjects_ == ("s0", "s1", "s2")
    proba = clf.predict_proba([s.image for s in test])
    assert proba.shape == (len(test), 4)
    np.testing.assert_allclose(proba.sum(1), 1.0, atol=1e-5)
    pred = clf.predict([s.image for s in test])
    acc = np.mean([p == s.pose for p, s in zip(pred, test, strict=True)])
    assert acc >= 0.75, (
        f"the CNN should separate four well-separated synthetic poses, got {acc:.2f}"
    )
    assert clf.predict([s.image for s in test], min_confidence=1.01) == [None] * len(test)


def test_cnn_is_seeded() -> None:
    train = _samples(2, 3, seed=3)
    imgs, labs = [s.image for s in train], [s.pose for s in train]
    cfg = CnnConfig(epochs=2, seeds=(5,))
    a = CnnPoseClassifier(cfg).fit(imgs, labs).predict_proba(imgs)
    b = CnnPoseClassifier(cfg).fit(imgs, labs).predict_proba(imgs)
    np.testing.assert_array_equal(a, b)


def test_cnn_refuses_bad_input() -> None:
    good = _samples(2, 1)
    imgs, labs = [s.image for s in good], [s.pose for s in good]
    clf = CnnPoseClassifier(CnnConfig(epochs=1, seeds=(0,)))
    with pytest.raises(PoseClassifierError, match="predict before fit"):
        clf.predict(imgs)
    with pytest.raises(PoseClassifierError, match=r"labels: unknown pose\(s\) \['down'\]"):
        clf.fit(imgs, labs[:-1] + ["down"])
    with pytest.raises(PoseClassifierError, match="7 labels for 8 images"):
        clf.fit(imgs, labs[:-1])
    with pytest.raises(PoseClassifierError, match="at least two different poses"):
        clf.fit(imgs, ["up"] * len(imgs))
    with pytest.raises(PoseClassifierError, match=r"images\[2\]: expected a grey HxW image"):
        clf.fit(imgs[:2] + [np.zeros((30, 32, 2), np.uint8)] + imgs[3:], labs)
    with pytest.raises(PoseClassifierError, match=r"images\[0\]: contains NaN"):
        prepare_images([np.full((30, 32), np.nan, np.float32)])
    with pytest.raises(PoseClassifierError, match="images: empty"):
        clf.fit([], [])
    with pytest.raises(PoseClassifierError, match="subject ids for 8 images"):
        clf.fit(imgs, labs, ["s0"])
    with pytest.raises(PoseClassifierError, match="epochs"):
        CnnConfig(epochs=0)


def test_prepare_resizes_and_standardise_normalises() -> None:
    x = prepare_images(
        [
            np.full((60, 64), 255, np.uint8),
            np.arange(30 * 32, dtype=np.float32).reshape(30, 32) / 960,
        ]
    )
    assert x.shape == (2, 30, 32)
    assert x[0].max() == pytest.approx(1.0)
    z = standardise(x)
    assert np.allclose(z[0], 0.0)  # a flat image stays zero, no division by zero
    assert z[1].mean() == pytest.approx(0.0, abs=1e-5) and z[1].std() == pytest.approx(
        1.0, rel=1e-4
    )


def test_flip_swaps_left_and_right() -> None:
    import torch

    cfg = CnnConfig(
        max_shift_px=0, max_scale=0, max_rotation_deg=0, max_log_gamma=0, noise_std=0, flip=True
    )
    rng = np.random.default_rng(0)
    x = torch.from_numpy(rng.uniform(0.1, 1, (64, 1, 30, 32)).astype(np.float32))
    y = torch.tensor([i % 4 for i in range(64)])
    xa, ya = _augment(x, y, cfg, torch.Generator().manual_seed(0))
    plain, mirrored = (
        torch.from_numpy(standardise(x.numpy())),
        torch.from_numpy(standardise(x.flip(-1).numpy())),
    )
    n_flipped = 0
    for i in range(64):
        if torch.allclose(xa[i], mirrored[i], atol=1e-4) and not torch.allclose(
            xa[i], plain[i], atol=1e-4
        ):
            n_flipped += 1
            assert POSES4[int(ya[i])] == FLIP_LABEL[POSES4[int(y[i])]]
        else:
            assert torch.allclose(xa[i], plain[i], atol=1e-4)
            assert int(ya[i]) == int(y[i])
    assert 10 < n_flipped < 54


class _Spy:
    """A learned classifier that records whom it was trained on and predicts the training majority."""

    calls: list[set[str]] = []

    def fit(
        self, images: Sequence[np.ndarray], labels: Sequence[str], subjects: Sequence[str]
    ) -> _Spy:
        assert len(images) == len(labels) == len(subjects)
        _Spy.calls.append(set(subjects))
        self.label = max(set(labels), key=list(labels).count)
        return self

    def predict(self, images: Sequence[np.ndarray]) -> list[str]:
        return [self.label] * len(images)


def test_loso_never_trains_on_the_held_out_subject() -> None:
    samples = _samples(3, 3)
    _Spy.calls = []
    rep = cmu_eval.loso(samples, k="inner", pose_fitter=_Spy)
    subjects = {"s0", "s1", "s2"}
    assert len(_Spy.calls) == 3
    for held, seen in zip(sorted(subjects), _Spy.calls, strict=True):
        assert seen == subjects - {held}
    assert rep["learned_cnn"]["fitted_subjects_per_fold"] == {
        h: sorted(subjects - {h}) for h in sorted(subjects)
    }
    assert set(rep["k_inner"]["chosen_per_fold"]) == subjects
    for ch in rep["k_inner"]["chosen_per_fold"].values():
        assert set(ch.values()) <= set(cmu_eval.K_CANDIDATES)
    row = next(r for r in rep["results"] if r["method"] == cmu_eval.CNN)
    assert row["n"] == len(samples) and set(row["per_subject"]) == subjects
    assert row["mean_over_subjects"] == pytest.approx(np.mean(list(row["per_subject"].values())))
    md = cmu_eval.render_markdown(json.loads(json.dumps(rep)))
    assert "| learned_cnn | head_pose4 |" in md and "mean over subjects" in md


def test_inner_k_uses_only_the_given_subjects() -> None:
    # k=2's feature separates the poses on subject "a" only (noise elsewhere), k=3's on "b" and "c" only:
    # with "a" not among the given subjects, k=3 must win.
    poses = ["centre", "left", "right"] * 6
    subjects = np.array(["a"] * 6 + ["b"] * 6 + ["c"] * 6)
    sep = np.array([{"centre": 0.0, "left": 1.0, "right": -1.0}[p] for p in poses])
    rng = np.random.default_rng(0)
    noise, junk = rng.normal(0, 0.05, len(poses)), rng.normal(0, 1.0, len(poses))
    good_on_a = np.where(subjects == "a", sep + noise, junk)
    good_off_a = np.where(subjects == "a", junk, sep + noise)
    f = {2: np.stack([good_on_a, good_on_a], 1), 3: np.stack([good_off_a, good_off_a], 1)}
    keep = [j for j, s in enumerate(subjects) if s != "a"]
    chosen = cmu_eval.choose_k_inner(
        {k: v[keep] for k, v in f.items()},
        [poses[j] for j in keep],
        [subjects[j] for j in keep],
        "cog_mean",
    )
    assert chosen == 3
    acc2 = cmu_eval.rotation_rule_accuracy(
        f[2][keep, 0], [poses[j] for j in keep], list(subjects[keep]), "mean"
    )
    acc3 = cmu_eval.rotation_rule_accuracy(
        f[3][keep, 0], [poses[j] for j in keep], list(subjects[keep]), "mean"
    )
    assert acc3 > 0.9 > acc2


def test_loso_refuses_one_subject_and_bad_k() -> None:
    with pytest.raises(EvaluationError, match="at least two subjects"):
        cmu_eval.loso(_samples(1, 2), pose_fitter=None)
    with pytest.raises(EvaluationError, match="'outer'"):
        cmu_eval.loso(_samples(2, 2), k="outer", pose_fitter=None)


def test_cli_writes_report_without_cnn(tmp_path) -> None:
    data = tmp_path / "data"
    _write_dataset(data, _samples(2, 2))
    out = tmp_path / "rep"
    assert cmu_eval.main([str(data), "--report", str(out), "--no-cnn", "--quiet", "--k", "3"]) == 0
    rep = json.loads((out / "cmu_report.json").read_text())
    assert rep["k"] == 3 and cmu_eval.CNN not in {r["method"] for r in rep["results"]}
    with pytest.raises(SystemExit):
        cmu_eval.main([str(data), "--report", str(out), "--k", "zero"])


def _write_dataset(root, samples: Sequence[PoseSample]) -> None:
    import cv2

    from wheelintent.dataset import DatasetWriter

    (root / "images").mkdir(parents=True)
    w = DatasetWriter(root, name="t", source="generated by tests", license="test", frame_rate=25)
    for i, s in enumerate(samples):
        cv2.imwrite(str(root / "images" / f"{i}.png"), s.image)
        w.add_frame(f"images/{i}.png", s.subject, "head", s.pose)
    w.close()
