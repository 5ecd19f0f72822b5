"""`wheelintent train --indicator hand` then `wheelintent evaluate` on a tiny synthetic set, held-out subjects."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from wheelintent.cli import main
from wheelintent.synth.generate import generate_dataset
from wheelintent.training.hand_methods import METHOD_NAMES, load_methods
from wheelintent.training.hand_recogniser import HandRecogniser

SIZE = (144, 192)


# renders or trains on synthetic data: the full suite (CI) runs it, the fast lane skips it
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("hand")
    opts = dict(frames_per_pose=3, sequences_per_class=1, clips=1, clip_seconds=1.6, size=SIZE)
    train = generate_dataset(root / "train", "hand", subjects=2, seed=7, subject_offset=0, **opts)
    test = generate_dataset(root / "test", "hand", subjects=1, seed=8, subject_offset=50, **opts)
    state = root / "state"
    assert (
        main(
            [
                "train",
                "--indicator",
                "hand",
                "--data",
                str(train),
                "--out",
                str(state),
                "--quiet",
                "--mlp-epochs",
                "300",
            ]
        )
        == 0
    )
    return {"train": train, "test": test, "state": state, "root": root}


def test_train_writes_a_hand_state_without_pickles(trained: dict[str, Path]) -> None:
    state = trained["state"]
    meta = json.loads((state / "state.json").read_text())
    assert meta["format"] == "wheelintent.hand_state/1" and meta["indicator"] == "hand"
    assert meta["training_subjects"] == ["synth-hand-s000", "synth-hand-s001"]
    assert {p.suffix for p in state.iterdir()} <= {".json", ".npy"}
    for fam in ("rotation", "vertical"):
        assert np.load(state / f"templates_{fam}.npy").shape[0] == 3
    # the learned Hp comes from truth.csv: the visible hand's box width over the frame width
    assert 0.3 < meta["hand_params"]["hand_length_frac"] < 0.8
    # the stationary clip's windows are centre examples of every rule
    assert meta["summary"]["still_windows_measured"] >= 1
    assert meta["summary"]["windows"] == {"rotation": 10, "vertical": 10}  # labelled windows only


def test_saved_state_loads_measures_and_holds_on_a_lost_frame(trained: dict[str, Path]) -> None:
    from wheelintent.dataset import load_dataset, read_image, read_window

    rec = HandRecogniser.load(trained["state"])
    methods = {m.name: m for m in load_methods(trained["state"])}
    assert set(METHOD_NAMES) <= set(methods)
    ds = load_dataset(trained["test"])
    img = read_image(ds.frames[0].path)
    f = rec.frame_features(img)
    assert f is not None and np.all(np.isfinite(f))
    win = read_window(ds.sequences[0].frames)
    c = methods["ellipse"].intent_curves([win])[0]
    assert c is not None and c.shape == (10, len(methods["ellipse"].feature_names))
    for name in (
        "mlp_mean",
        "svm_gauss",
        "kmeans_mean",
        "height",
        "templates_rotation",
        "ellipse",
        "hog",
    ):
        m = methods[name]
        out = m.predict_curves([c])
        assert len(out) == 1 and (out[0] is None or isinstance(out[0], str))
    # a frame without a hand in the window: the window is not measured and every method holds (None)
    lost = [*win[:5], np.full_like(win[0], 90), *win[6:]]
    assert methods["ellipse"].intent_curves([lost]) == [None]
    for m in methods.values():
        assert m.predict_intent([lost]) == [None], m.name


def test_evaluate_reports_both_hand_tasks_on_held_out_subjects(
    trained: dict[str, Path], tmp_path: Path
) -> None:
    out = tmp_path / "report"
    rc = main(
        [
            "evaluate",
            "--bundle",
            str(trained["state"]),
            "--data",
            str(trained["test"]),
            "--report",
            str(out),
            "--quiet",
            "--skip",
            "1",
            "2",
        ]
    )
    assert rc == 0
    rep = json.loads((out / "report.json").read_text())
    assert rep["tasks"] == ["hand_rotation", "hand_vertical"]
    names = {(r["method"], r["task"], r["level"]) for r in rep["results"]}
    for m in ("mlp_mean", "svm_mean", "kmeans_mean", "templates_rotation", "height"):
        assert (m, "hand_rotation", "pose") in names and (m, "hand_rotation", "intent") in names
    for m in ("ellipse", "templates_vertical", "hog", "hog_mean"):
        assert (m, "hand_vertical", "pose") in names and (m, "hand_vertical", "intent") in names
    assert ("learned_rotation", "hand_rotation", "intent") in names
    for r in rep["results"]:
        assert r["n"] > 0 and 0.0 <= r["accuracy"] <= 1.0
    assert {r["n"] for r in rep["frame_skipping"]} == {1, 2}
    md = (out / "report.md").read_text()
    for table in ("Table 5-6", "Table 5-7", "Table 5-8", "Table 5-9"):
        assert table in md
    assert all(r["windows"] > 0 for r in rep["stationary"])


def test_evaluate_refuses_training_subjects(
    trained: dict[str, Path], tmp_path: Path, capsys
) -> None:
    rc = main(
        [
            "evaluate",
            "--bundle",
            str(trained["state"]),
            "--data",
            str(trained["train"]),
            "--report",
            str(tmp_path / "r"),
            "--quiet",
        ]
    )
    assert rc != 0
    assert "held-out" in capsys.readouterr().err


def test_train_hand_refuses_data_without_hands(tmp_path: Path, capsys) -> None:
    head = generate_dataset(
        tmp_path / "head",
        "head",
        subjects=1,
        seed=1,
        frames_per_pose=1,
        sequences_per_class=0,
        clips=0,
        size=SIZE,
    )
    rc = main(
        [
            "train",
            "--indicator",
            "hand",
            "--data",
            str(head),
            "--out",
            str(tmp_path / "s"),
            "--quiet",
        ]
    )
    assert rc != 0
    assert "no hand pose frames" in capsys.readouterr().err
