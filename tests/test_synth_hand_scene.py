"""`generate_dataset(..., indicator="hand", scene="hard"|"mixed")` renders hard hand scenes (issue 10).

One HandHard per recording (synth.hand_hard) from a stream of its own: the hard set's frames
differ from the plain set's, its scenes.csv says what each recording holds, the motions (and so
the plain streams) are the plain set's, and a mixed set's plain recordings are the plain set's
bytes.
"""

from __future__ import annotations

import csv
import hashlib
from pathlib import Path

import cv2
import numpy as np
import pytest

from wheelintent.cli import main
from wheelintent.synth import generate_dataset
from wheelintent.synth.generate import HAND_COLUMNS, SCENE_COLUMNS
from wheelintent.synth.hand_hard import BEHIND

pytestmark = pytest.mark.slow

KW = dict(
    subjects=1,
    seed=4,
    frames_per_pose=2,
    sequences_per_class=1,
    clips=1,
    clip_seconds=0.4,
    size=(144, 192),
)


def _rows(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    with path.open(newline="", encoding="utf-8") as fh:
        rd = csv.DictReader(fh)
        return list(rd.fieldnames or []), list(rd)


def _digest(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def _files(ref: str) -> str:
    """The path prefix of a scenes.csv ref's files (a window's ref is its sequence id)."""
    return ref if "/" in ref else f"frames/{ref}/"


@pytest.fixture(scope="module")
def sets(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("hand_scene")
    return {
        mode: generate_dataset(root / mode, "hand", scene=mode, **KW)
        for mode in ("plain", "hard", "mixed")
    }


def test_hard_scenes_csv_says_what_each_recording_holds(sets) -> None:
    cols, rows = _rows(sets["hard"] / "scenes.csv")
    assert cols == list(
        SCENE_COLUMNS + HAND_COLUMNS
    )  # the head's columns, then the hand's at the end
    plain_cols, plain_rows = _rows(sets["plain"] / "scenes.csv")
    assert plain_cols == list(SCENE_COLUMNS)
    assert len(rows) == len(plain_rows) > 10
    for r in rows:
        assert r["scene"] == "hard"
        # the armrest and the sleeve (always worn in hard scenes) have a colour of their own
        for col in ("backdrop", "shirt"):
            assert r[col] == "skin-like" or (r[col].startswith("#") and len(r[col]) == 7), r
        assert r["behind"].split()[0] in BEHIND
        assert 0.0 <= float(r["window"]) <= 1.0 and r["window_side"] in ("left", "right")
        assert 0.0 <= float(r["other_hand"]) <= 1.0
    # drawn per recording: the styles vary across the set
    assert len({(r["backdrop"], r["shirt"], r["behind"]) for r in rows}) > len(rows) // 2
    assert {r["backdrop"] for r in rows} & {"skin-like"}
    assert all(r["backdrop"] == "room" and r["shirt"] == "own" for r in plain_rows)


def test_hard_frames_differ_and_the_motions_are_the_plain_ones(sets) -> None:
    plain, hard = _digest(sets["plain"]), _digest(sets["hard"])
    assert plain.keys() == hard.keys()
    images = [k for k in plain if k.endswith((".jpg", ".mp4"))]
    assert images and all(plain[k] != hard[k] for k in images)
    diffs = [
        np.abs(
            cv2.imread(str(sets["plain"] / k)).astype(int)
            - cv2.imread(str(sets["hard"] / k)).astype(int)
        ).mean()
        for k in images
        if k.endswith(".jpg")
    ]
    print("mean |hard - plain| per frame:", np.percentile(diffs, [0, 50, 100]).round(1))
    assert min(diffs) > 2.0  # another scene, not JPEG noise
    # the recordings' motions come from the plain streams, which the hard scene does not touch
    for name in ("frames.csv", "sequences.csv", "clips.csv"):
        assert (sets["plain"] / name).read_bytes() == (sets["hard"] / name).read_bytes(), name
    _, tp = _rows(sets["plain"] / "truth.csv")
    _, th = _rows(sets["hard"] / "truth.csv")
    assert [(r["ref"], r["yaw_deg"], r["pitch_deg"], r["intended"]) for r in tp] == [
        (r["ref"], r["yaw_deg"], r["pitch_deg"], r["intended"]) for r in th
    ]


def test_mixed_plain_recordings_are_the_plain_sets_bytes(sets) -> None:
    plain, mixed = _digest(sets["plain"]), _digest(sets["mixed"])
    _, rows = _rows(sets["mixed"] / "scenes.csv")
    assert all(r["scene"] == "mixed" for r in rows)
    is_hard = {r["ref"]: r["backdrop"] != "room" for r in rows}
    assert 0 < sum(is_hard.values()) < len(rows)  # some recordings hard, some plain
    for ref, hard in is_hard.items():
        files = [k for k in plain if k.startswith(_files(ref))]
        assert files, ref
        same = [plain[k] == mixed[k] for k in files]
        assert (not any(same)) if hard else all(same), ref


def test_hard_and_mixed_sets_pass_data_check(sets) -> None:
    for mode in ("hard", "mixed"):
        assert main(["data", "check", str(sets[mode])]) == 0, mode


def test_cli_keeps_hands_plain_by_default_and_renders_hard_on_request(tmp_path) -> None:
    args = ["--indicator", "hand", "--subjects", "1", "--seed", "4", "--small", "--size", "96x128"]
    assert main(["synth", *args, "--out", str(tmp_path / "d")]) == 0
    assert main(["synth", *args, "--scene", "hard", "--out", str(tmp_path / "h")]) == 0
    _, d = _rows(tmp_path / "d" / "scenes.csv")
    _, h = _rows(tmp_path / "h" / "scenes.csv")
    assert {r["scene"] for r in d} == {"plain"} and {r["scene"] for r in h} == {"hard"}
