"""`wheelintent evaluate` end to end: train the real head methods, evaluate held-out subjects."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from test_evaluate import make_dataset

from wheelintent.cli import main

# renders or trains on synthetic data: the full suite (CI) runs it, the fast lane skips it
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("cli")
    train = make_dataset(
        root / "train",
        ["a1", "a2", "a3"],
        frames_per_pose=4,
        seqs_per_class=3,
        clips=("stationary",),
        grey=True,
    )
    test = make_dataset(
        root / "test",
        ["b1", "b2"],
        frames_per_pose=3,
        seqs_per_class=2,
        clips=("stationary", "rotation"),
        grey=True,
    )
    state = root / "state"
    assert (
        main(["train", "--indicator", "head", "--data", str(train), "--out", str(state), "--quiet"])
        == 0
    )
    return {"root": root, "train": train, "test": test, "state": state}


def test_evaluate_writes_the_report(
    trained: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    out = trained["root"] / "report"
    rc = main(
        [
            "evaluate",
            "--bundle",
            str(trained["state"]),
            "--data",
            str(trained["test"]),
            "--report",
            str(out),
            "--train-data",
            str(trained["train"]),
            "--skip",
            "1",
            "3",
            "--quiet",
        ]
    )
    assert rc == 0
    rep = json.loads((out / "report.json").read_text())
    names = {r["method"] for r in rep["results"]}
    assert {"cog_mean", "cog_gauss", "intercept_mean", "intercept_gauss", "pca"} <= names
    assert {"learned_rotation", "learned_vertical"} <= names
    assert {r["level"] for r in rep["results"] if r["method"] == "learned_rotation"} == {"intent"}
    for r in rep["results"]:
        assert r["task"] in ("head_rotation", "head_vertical") and r["n"] > 0
        assert sum(v["n"] for v in r["per_class"].values()) == r["n"]
        assert r["confusion"]["columns"][-1] == "none"
    assert sorted({r["n"] for r in rep["frame_skipping"]}) == [1, 3]
    assert "clips" not in rep  # clips are scored by the runtime's loop on an exported bundle only
    assert rep["default_rules"]["rotation"] and rep["default_rules"]["vertical"]
    assert rep["training_subjects"] == ["a1", "a2", "a3"]
    assert rep["training_counts"]["head_rotation"]["pose"] == {
        "centre": 12,
        "left": 12,
        "right": 12,
    }
    md = (out / "report.md").read_text()
    assert "Table 5-2" in md and "Table 5-5" in md
    out_err = capsys.readouterr()
    assert "cog_mean" in out_err.out and "clip(s) of clips.csv are not scored" in out_err.err


def test_evaluate_refuses_training_subjects(
    trained: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    rc = main(
        [
            "evaluate",
            "--bundle",
            str(trained["state"]),
            "--data",
            str(trained["train"]),
            "--report",
            str(trained["root"] / "bad"),
            "--quiet",
        ]
    )
    assert rc != 0
    err = capsys.readouterr().err
    assert "a1" in err and "held-out" in err
    rc = main(
        [
            "evaluate",
            "--bundle",
            str(trained["state"]),
            "--data",
            str(trained["test"]),
            "--report",
            str(trained["root"] / "bad2"),
            "--train-data",
            str(trained["test"]),
            "--quiet",
        ]
    )
    assert rc != 0 and "b1" in capsys.readouterr().err


def test_evaluate_names_a_bad_bundle(
    tmp_path: Path, trained: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    rc = main(
        [
            "evaluate",
            "--bundle",
            str(tmp_path),
            "--data",
            str(trained["test"]),
            "--report",
            str(tmp_path / "r"),
        ]
    )
    err = capsys.readouterr().err
    assert rc != 0 and "state.json" in err and "bundle.json" in err
