"""wheelintent evaluate-clips: the runtime over long clips, true motions from truth, hits / false intents."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from wheelintent.training.runtime_clips import Motion, score_clip, true_motions


def test_true_motions_finds_turns_and_nods_not_sway() -> None:
    rate = 25.0
    t = np.arange(200) / rate
    yaw = 0.8 * np.sin(2 * np.pi * 0.3 * t)  # sway and breathing: slow, small
    pitch = 0.5 * np.sin(2 * np.pi * 0.2 * t)
    yaw += np.interp(t, [2.0, 2.6], [0.0, 12.0])  # a 12 degree turn to the right in 0.6 s
    pitch += np.interp(t, [5.0, 5.8], [0.0, -10.0])  # a 10 degree nod down in 0.8 s
    got = true_motions(np.stack([yaw, pitch], axis=1), rate)
    assert [(m.family, m.intent) for m in got] == [("rotation", "right"), ("vertical", "faster")]
    assert 1.8 <= got[0].t0 <= 2.2 and 2.4 <= got[0].t1 <= 2.8 and 10 <= got[0].degrees <= 13
    assert true_motions(np.stack([yaw * 0, pitch * 0], axis=1), rate) == []
    with pytest.raises(ValueError, match="yaw/pitch"):
        true_motions(np.zeros((10, 3)), rate)


def test_score_counts_hits_once_and_false_intents() -> None:
    motions = [
        Motion("rotation", "right", 2.0, 2.6, 12.0),
        Motion("vertical", "faster", 5.0, 5.8, -10.0),
    ]
    fired = [
        (2.4, "rotation", "right"),
        (3.0, "rotation", "right"),
        (5.5, "rotation", "left"),
        (6.2, "vertical", "faster"),
    ]
    s = score_clip(fired, motions, stationary=False, late_s=0.8)
    assert s == {"fired": 4, "false": 1, "of_uncounted_motions": 0, "motions": 2, "hit": 2}
    assert score_clip(fired, motions, stationary=True)["false"] == 4
    early = [Motion("rotation", "left", 1.0, 2.2, -10.0)]
    s = score_clip([(2.3, "rotation", "left")], motions, stationary=False, uncounted=early)
    assert (s["false"], s["of_uncounted_motions"]) == (0, 1)


import wheelintent.synth as synth  # noqa: E402


@pytest.mark.slow
def test_cli_runs_the_shipped_bundle_over_clips(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    from wheelintent.cli import main

    data = synth.generate_dataset(
        tmp_path / "d",
        "head",
        subjects=1,
        seed=9,
        subject_offset=90,
        clips=2,
        clip_seconds=5.0,
        frames_per_pose=0,
        sequences_per_class=0,
        size=(288, 384),
    )
    assert (
        main(["evaluate-clips", "--data", str(data), "--report", str(tmp_path / "r"), "--quiet"])
        == 0
    )
    rep = json.loads((tmp_path / "r" / "clips_report.json").read_text())
    rows = {r["content"]: r for r in rep["clips"]}
    assert set(rows) == {"stationary", "rotation"} and all(r["truth"] for r in rows.values())
    assert rows["stationary"]["fired"] == 0  # a still head fires nothing
    assert rows["rotation"]["motions"] >= 1 and rows["rotation"]["true_motions"]
    assert "stationary: 1 clips" in capsys.readouterr().out
    assert (
        (tmp_path / "r" / "clips_report.md").read_text().startswith("# The runtime on long clips")
    )
    # no clips: a clear error
    empty = synth.generate_dataset(
        tmp_path / "e",
        "head",
        subjects=1,
        seed=9,
        clips=0,
        frames_per_pose=1,
        sequences_per_class=0,
        size=(96, 128),
    )
    assert main(["evaluate-clips", "--data", str(empty), "--report", str(tmp_path / "x")]) == 1
    assert "no head clips" in capsys.readouterr().err
