"""The evaluator: scoring, refusals, report layout, frame skipping, long clips (with fake methods)."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
import pytest

from wheelintent.dataset import DatasetWriter
from wheelintent.training import clip_eval, frame_skip, report
from wheelintent.training.evaluate import (
    CurveMethod,
    EvaluationError,
    evaluate,
    load_eval_data,
    require_held_out,
    score,
    training_subjects,
)
from wheelintent.training.methods import Method

H, W = 40, 48
OFFSETS = {"centre": 0.0, "left": 8.0, "right": -8.0, "up": -6.0, "down": 6.0}
MOTION_ENDS = {
    "centre": ("centre", "centre"),
    "centre_to_right": ("centre", "right"),
    "centre_to_left": ("centre", "left"),
    "right_to_centre": ("right", "centre"),
    "left_to_centre": ("left", "centre"),
    "centre_to_up": ("centre", "up"),
    "centre_to_down": ("centre", "down"),
    "up_to_centre": ("up", "centre"),
    "down_to_centre": ("down", "centre"),
}


# renders or trains on synthetic data: the full suite (CI) runs it, the fast lane skips it
pytestmark = pytest.mark.slow


def blob(dx: float, dy: float) -> np.ndarray:
    """A dark scene with one bright square whose centre is shifted by (dx, dy)."""
    img = np.full((H, W, 3), 20, np.uint8)
    cx, cy = W / 2 + dx, H / 2 + dy
    cv2.rectangle(img, (int(cx - 5), int(cy - 5)), (int(cx + 5), int(cy + 5)), (200, 200, 200), -1)
    return img


def centroid(img: np.ndarray) -> tuple[float, float]:
    g = img[..., 0] > 100 if img.ndim == 3 else img > 100
    ys, xs = np.nonzero(g)
    return float(xs.mean() - W / 2), float(ys.mean() - H / 2)


def make_dataset(
    root: Path,
    subjects: Sequence[str],
    families: Sequence[str] = ("rotation", "vertical"),
    frames_per_pose: int = 3,
    seqs_per_class: int = 2,
    clips: Sequence[str] = (),
    grey: bool = False,
) -> Path:
    """A tiny labelled set of blob scenes; grey images make the head recogniser use the whole image."""

    def save(rel: str, img: np.ndarray) -> None:
        cv2.imwrite(str(root / rel), img[..., 0] if grey else img)

    w = DatasetWriter(root, "fake", "tests", "MIT", 25)
    rng = np.random.default_rng(0)
    (root / "img").mkdir(parents=True, exist_ok=True)
    for s in subjects:
        poses = ["centre"] + [
            p for f in families for p in (("left", "right") if f == "rotation" else ("up", "down"))
        ]
        for p in poses:
            for k in range(frames_per_pose):
                rel = f"img/{s}_{p}_{k}.png"
                off = OFFSETS[p] + rng.uniform(-1, 1)
                dx, dy = (off, 0.0) if p in ("left", "right", "centre") else (0.0, off)
                save(rel, blob(dx, dy))
                w.add_frame(rel, s, "head", p)
        for fam in families:
            labels = [
                lbl
                for lbl, (a, b) in MOTION_ENDS.items()
                if lbl == "centre"
                or (
                    a in OFFSETS
                    and ({a, b} - {"centre"})
                    <= ({"left", "right"} if fam == "rotation" else {"up", "down"})
                )
            ]
            for lbl in labels:
                a, b = MOTION_ENDS[lbl]
                for k in range(seqs_per_class):
                    rels = []
                    for i in range(10):
                        t = i / 9
                        off = OFFSETS[a] * (1 - t) + OFFSETS[b] * t
                        dx, dy = (off, 0.0) if fam == "rotation" else (0.0, off)
                        rel = f"img/{s}_{fam}_{lbl}_{k}_{i}.png"
                        save(rel, blob(dx, dy))
                        rels.append(rel)
                    w.add_sequence(f"{s}-{fam}-{lbl}-{k}", s, "head", fam, lbl, rels)
    for i, content in enumerate(clips):
        rel = f"clip_{i}_{content}.avi"
        write_clip(root / rel, content)
        w.add_clip(rel, subjects[0], "head", content)
    w.close()
    return root


def write_clip(path: Path, content: str, seconds: float = 4.0, fps: float = 25.0) -> None:
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (W, H))
    assert vw.isOpened()
    n = int(seconds * fps)
    for i in range(n):
        t = i / fps
        if content == "stationary":
            dx, dy = (
                0.6 * np.sin(2 * np.pi * 0.3 * t),
                0.4 * np.sin(2 * np.pi * 0.2 * t),
            )  # small sway
        elif content == "rotation":
            dx, dy = 8.0 * np.sin(2 * np.pi * 0.25 * t), 0.0
        else:
            dx, dy = 0.0, 6.0 * np.sin(2 * np.pi * 0.25 * t)
        vw.write(blob(dx, dy))
    vw.release()


class FakeFrameMethod:
    """A Method without curves: pose from the blob's position, intent from first vs last frame."""

    def __init__(self, task: str, name: str | None = None, undecided_every: int = 0) -> None:
        self.task = task
        self.name = name or f"fake_{task}"
        self.undecided_every = undecided_every
        self._calls = 0

    def fit(self, poses, windows):  # noqa: ANN001, ANN201
        return self

    def _coord(self, img: np.ndarray) -> float:
        dx, dy = centroid(img)
        return dx if self.task == "head_rotation" else dy

    def _pose(self, v: float) -> str:
        if self.task == "head_rotation":
            return "left" if v > 4 else "right" if v < -4 else "centre"
        return "down" if v > 3 else "up" if v < -3 else "centre"

    def predict_pose(self, images):  # noqa: ANN001, ANN201
        out = []
        for img in images:
            self._calls += 1
            if self.undecided_every and self._calls % self.undecided_every == 0:
                out.append(None)
            else:
                out.append(self._pose(self._coord(img)))
        return out

    def predict_intent(self, windows):  # noqa: ANN001, ANN201
        return [self._rule(self._coord(w[0]), self._coord(w[-1])) for w in windows]

    def _rule(self, first: float, last: float) -> str:
        a, b = self._pose(first), self._pose(last)
        if a == b:
            return "centre"
        return (
            f"centre_to_{b}" if a == "centre" else f"{a}_to_centre" if b == "centre" else "centre"
        )


class FakeCurveMethod(FakeFrameMethod):
    """The same, exposing its (10, 2) curves so that frame skipping thins the curve."""

    feature_names = ("x", "y")

    def intent_curves(self, windows):  # noqa: ANN001, ANN201
        return [np.array([centroid(f) for f in w]) for w in windows]

    def predict_curves(self, curves):  # noqa: ANN001, ANN201
        col = 0 if self.task == "head_rotation" else 1
        return [None if c is None else self._rule(c[0, col], c[-1, col]) for c in curves]


@pytest.fixture(scope="module")
def test_data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_dataset(
        tmp_path_factory.mktemp("eval"), ["s9", "s10"], clips=("stationary", "rotation", "vertical")
    )


def test_fakes_follow_the_protocols() -> None:
    assert isinstance(FakeFrameMethod("head_rotation"), Method)
    assert not isinstance(FakeFrameMethod("head_rotation"), CurveMethod)
    assert isinstance(FakeCurveMethod("head_rotation"), CurveMethod)


def test_score_counts_confusion_and_undecided() -> None:
    truth = ["centre", "left", "left", "right", "right"]
    pred = ["centre", "left", None, "left", "right"]
    r = score("m", "head_rotation", "pose", truth, pred, ("centre", "left", "right"))
    assert r["n"] == 5 and r["accuracy"] == pytest.approx(3 / 5) and r["undecided"] == 1
    assert r["per_class"] == {
        "centre": {"n": 1, "correct": 1},
        "left": {"n": 2, "correct": 1},
        "right": {"n": 2, "correct": 1},
    }
    conf = r["confusion"]
    assert conf["columns"] == ["centre", "left", "right", "none"]
    assert conf["matrix"][conf["rows"].index("left")] == [0, 1, 0, 1]
    assert conf["matrix"][conf["rows"].index("right")] == [0, 1, 1, 0]
    with pytest.raises(EvaluationError, match="predicted 'up'"):
        score("m", "head_rotation", "pose", ["centre"], ["up"], ("centre", "left", "right"))


def test_intent_level_also_scores_the_three_intents() -> None:
    truth = ["centre_to_right", "left_to_centre", "centre_to_left", "centre"]
    pred = ["left_to_centre", "left_to_centre", "right_to_centre", "centre"]
    r = score(
        "m",
        "head_rotation",
        "intent",
        truth,
        pred,
        ("centre", "centre_to_right", "centre_to_left", "right_to_centre", "left_to_centre"),
    )
    assert r["accuracy"] == pytest.approx(2 / 4)
    # a back motion is the opposite intent: left->centre is "right"
    assert r["intent_accuracy"] == pytest.approx(4 / 4)
    assert r["per_intent"]["right"] == {"n": 2, "correct": 2}


def test_held_out_and_training_subjects() -> None:
    require_held_out(["s1", "s2"], ["s3"])
    require_held_out(None, ["s3"])
    with pytest.raises(EvaluationError, match="s2"):
        require_held_out(["s1", "s2"], ["s2", "s3"])
    assert training_subjects({"training_subjects": ["a", "b"]}) == ["a", "b"]
    assert training_subjects({"training": {"subjects": ["a"]}}) == ["a"]
    assert training_subjects({}) is None


def test_single_class_data_is_refused(tmp_path: Path) -> None:
    w = DatasetWriter(tmp_path, "one", "tests", "MIT", 25)
    (tmp_path / "img").mkdir()
    for k in range(3):
        cv2.imwrite(str(tmp_path / f"img/{k}.png"), blob(8, 0))
        w.add_frame(f"img/{k}.png", "s1", "head", "left")
    w.close()
    data = load_eval_data([tmp_path])
    with pytest.raises(EvaluationError, match="only one class"):
        evaluate([FakeFrameMethod("head_rotation")], data)


def test_unreadable_image_is_named(tmp_path: Path) -> None:
    make_dataset(tmp_path, ["s1"], families=("rotation",), seqs_per_class=1)
    bad = tmp_path / "img" / "s1_left_1.png"
    bad.write_bytes(b"not a png")
    data = load_eval_data([tmp_path])
    with pytest.raises(EvaluationError, match="s1_left_1.png"):
        evaluate([FakeFrameMethod("head_rotation")], data, skips=(1,))


def test_full_evaluation_and_report(test_data: Path, tmp_path: Path) -> None:
    methods = [
        FakeCurveMethod("head_rotation", "curve_rot"),
        FakeFrameMethod("head_rotation", "frame_rot", undecided_every=4),
        FakeCurveMethod("head_vertical", "curve_ver"),
    ]
    data = load_eval_data([test_data])
    rep = evaluate(methods, data)
    res = {(r["method"], r["level"]): r for r in rep["results"]}
    assert set(res) == {(m.name, lv) for m in methods for lv in ("pose", "intent")}
    for r in rep["results"]:
        assert {"method", "task", "level", "n", "accuracy", "per_class", "confusion"} <= set(r)
    # the curve method is right on these clean fakes; the frame method loses every 4th pose to None
    assert res[("curve_rot", "intent")]["accuracy"] == 1.0
    assert res[("curve_ver", "pose")]["accuracy"] == 1.0
    fr = res[("frame_rot", "pose")]
    assert fr["undecided"] == fr["n"] // 4 and fr["accuracy"] == pytest.approx(
        1 - fr["undecided"] / fr["n"]
    )
    assert res[("curve_rot", "pose")]["per_class"]["left"]["n"] == 2 * 3
    assert res[("curve_rot", "intent")]["per_class"]["centre_to_left"]["n"] == 2 * 2
    # frame skipping: n = 1..5 for each intent method, curve refill vs frame blending
    skip = [r for r in rep["frame_skipping"] if r["method"] == "curve_rot"]
    assert [r["kept_frames"] for r in skip] == [10, 5, 3, 2, 2]
    assert {
        r["refill"] for r in rep["frame_skipping"] if r["method"] == "frame_rot" and r["n"] > 1
    } == {"frame_blend"}
    # clips are scored only by the runtime's loop on an exported bundle (tests/test_evaluate_bundle.py)
    assert "clips" not in rep

    out = report.write_report(rep, tmp_path / "rep")
    j = json.loads((tmp_path / "rep" / "report.json").read_text())
    assert len(j["results"]) == 6 and "_figures" not in j
    md = out.read_text()
    for needle in (
        "Table 5-2",
        "Table 5-3",
        "Table 5-4",
        "Table 5-5",
        "Frame skipping",
        "n=5 (2 frames)",
    ):
        assert needle in md
    for fig in (
        "curves_head_rotation.png",
        "curves_head_vertical.png",
        "frame_skipping.png",
        "accuracy.png",
    ):
        assert (tmp_path / "rep" / fig).stat().st_size > 1000
        assert fig in j["figures"]


def test_duplicate_method_names_are_refused(test_data: Path) -> None:
    data = load_eval_data([test_data])
    with pytest.raises(EvaluationError, match="share the name"):
        evaluate(
            [FakeCurveMethod("head_rotation", "m"), FakeCurveMethod("head_vertical", "m")], data
        )


def test_tasks_without_labels_are_left_out(tmp_path: Path) -> None:
    make_dataset(tmp_path, ["s1"], families=("rotation",), seqs_per_class=1)
    data = load_eval_data([tmp_path])
    rep = evaluate(
        [FakeCurveMethod("head_rotation"), FakeCurveMethod("head_vertical")], data, skips=(1,)
    )
    assert {r["task"] for r in rep["results"]} == {"head_rotation"}


def test_frame_skip_kept_frames_and_refill() -> None:
    assert [frame_skip.kept_count(n) for n in range(1, 6)] == [10, 5, 3, 2, 2]
    assert frame_skip.kept_indices(3) == [2, 5, 8]
    with pytest.raises(ValueError):
        frame_skip.kept_indices(6)
    curve = np.stack([np.arange(10.0), -np.arange(10.0) * 2], axis=1)
    for n in range(1, 6):
        a = frame_skip.skip_curve(curve, n, np.random.default_rng(3))
        b = frame_skip.skip_curve(curve, n, np.random.default_rng(3))
        assert a.shape == (10, 2) and np.array_equal(a, b)
        # refilled points lie between their neighbours: a monotone curve stays monotone
        assert np.all(np.diff(a[:, 0]) >= 0) and np.all(np.diff(a[:, 1]) <= 0)
        kept = curve[frame_skip.kept_indices(n)]
        assert np.isin(kept[:, 0], a[:, 0]).all()
    assert not np.array_equal(
        frame_skip.skip_curve(curve, 5, np.random.default_rng(1)),
        frame_skip.skip_curve(curve, 5, np.random.default_rng(2)),
    )
    frames = [np.full((4, 4, 3), 10 * i, np.uint8) for i in range(10)]
    out = frame_skip.skip_frames(frames, 4, np.random.default_rng(0))
    assert (
        len(out) == 10
        and out[0].dtype == np.uint8
        and out[0][0, 0, 0] == 30
        and out[-1][0, 0, 0] == 70
    )


def test_wrong_family_of_fired_intents() -> None:
    from wheelintent.training.runtime_clips import wrong_family

    fams = ["rotation", "rotation", "rotation", "vertical"]
    assert wrong_family(fams, "rotation") == 1
    assert wrong_family(fams, "vertical") == 3
    assert wrong_family(fams, "stationary") == 4
    assert wrong_family(fams, "mixed") == 0


def test_clip_windows_resample_other_rates(tmp_path: Path) -> None:
    p = tmp_path / "c.avi"
    write_clip(p, "rotation", seconds=2.0, fps=50.0)
    rate = clip_eval.clip_rate(p, None)
    assert rate == pytest.approx(50.0)
    wins = list(clip_eval.clip_windows(p, rate, 25.0, stride=5))
    # 100 frames at 50 fps = 50 frames at 25 fps -> windows start at 0, 5, ..., 40
    assert len(wins) == 9 and wins[1][0] == pytest.approx(0.2)
    assert all(len(w) == 10 for _, w in wins)
    # the first windows of a clip (at the clip's own rate), as the still-clip 'centre' examples take them
    first = clip_eval.first_windows(p, None, 25.0, 5, 4)
    assert len(first) == 4 and all(
        np.array_equal(a, b)
        for f, (_, w) in zip(first, wins, strict=False)
        for a, b in zip(f, w, strict=True)
    )
    assert len(clip_eval.first_windows(p, None, 25.0, 5, 100)) == 9
    assert clip_eval.first_windows(p, None, 25.0, 5, 0) == []


def cmu_like(root: Path, subjects: int = 4, per_pose: int = 6) -> Path:
    """Grey 32x30 whole scenes of a cartoon face whose eyes and nose move with the pose."""
    rng = np.random.default_rng(5)
    w = DatasetWriter(root, "cmu-like", "tests", "MIT", 25)
    (root / "img").mkdir(parents=True, exist_ok=True)
    shift = {"centre": (0, 0), "left": (4, 0), "right": (-4, 0), "up": (0, -3)}
    for s in range(subjects):
        cx0 = 16 + rng.integers(-1, 2)
        for pose, (sx, sy) in shift.items():
            for k in range(per_pose):
                img = rng.integers(10, 25, (30, 32)).astype(np.uint8)
                cx, cy = cx0 + rng.integers(-1, 2), 13
                cv2.ellipse(img, (int(cx + sx), cy), (7, 9), 0, 0, 360, 170, -1)
                for ex in (-3, 3):
                    cv2.circle(img, (int(cx + ex + sx), cy - 2 + sy), 1, 60, -1)
                cv2.line(img, (int(cx + sx), cy + sy), (int(cx + 1.5 * sx), cy + 3 + sy), 110, 1)
                rel = f"img/s{s}_{pose}_{k}.pgm"
                cv2.imwrite(str(root / rel), img)
                w.add_frame(rel, f"s{s}", "head", pose)
    w.close()
    return root


def test_cmu_leave_one_subject_out(tmp_path: Path) -> None:
    from wheelintent.training import cmu_eval

    root = cmu_like(tmp_path / "cmu")
    rep = cmu_eval.loso(cmu_eval.load_samples(root), crop_size=32, k=3)
    res = {r["method"]: r for r in rep["results"]}
    assert set(cmu_eval.ROTATION_METHODS) | set(cmu_eval.UP_RULES) | {cmu_eval.LEARNED} <= set(res)
    assert res["cog_mean"]["n"] == 4 * 3 * 6 and res["pca_reconstruction"]["n"] == 4 * 2 * 6
    assert res["cog_mean+pca_reconstruction"]["n"] == 4 * 4 * 6
    assert max(res[m]["accuracy"] for m in cmu_eval.ROTATION_METHODS) > 0.6  # chance is 1/3
    assert set(res["cog_mean"]["per_subject"]) == {"s0", "s1", "s2", "s3"}
    assert "Leave-one-subject-out" in cmu_eval.render_markdown(rep)
    with pytest.raises(EvaluationError, match="two subjects"):
        cmu_eval.loso([s for s in cmu_eval.load_samples(root) if s.subject == "s0"])
    (root / "img" / "s1_up_2.pgm").write_bytes(b"")
    with pytest.raises(EvaluationError, match="s1_up_2.pgm"):
        cmu_eval.load_samples(root)
