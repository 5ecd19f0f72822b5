"""truth.csv has one parser (dataset.truth): keys, skipped rows, and errors that name the line."""

from __future__ import annotations

from pathlib import Path

import pytest

from wheelintent.dataset.truth import TruthError, read_truth_angles, read_truth_visible


def _write(root: Path, text: str) -> None:
    (root / "truth.csv").write_text(text, encoding="utf-8")


def test_angles_and_visible_by_path_and_frame(tmp_path: Path):
    _write(
        tmp_path,
        "ref,yaw_deg,pitch_deg,visible\nimg/a.png,10,-2,1\nclip.mp4#7,3.5,4,0.5\nimg/b.png,,1,\n",
    )
    ang = read_truth_angles(tmp_path)
    assert ang == {
        (str((tmp_path / "img/a.png").resolve()), None): (10.0, -2.0),
        (str((tmp_path / "clip.mp4").resolve()), 7): (3.5, 4.0),
    }
    vis = read_truth_visible(tmp_path)
    assert vis[(str((tmp_path / "clip.mp4").resolve()), 7)] == 0.5
    assert len(vis) == 2  # the row with an empty visible is skipped


def test_no_file_and_no_visible_column_give_nothing(tmp_path: Path):
    assert read_truth_angles(tmp_path) == {}
    _write(tmp_path, "ref,yaw_deg,pitch_deg\na.png,1,2\n")
    assert read_truth_visible(tmp_path) == {}


@pytest.mark.parametrize(
    "text, match",
    [
        ("ref,yaw_deg\na.png,1\n", "missing column"),
        ("ref,yaw_deg,pitch_deg\na.png,left,2\n", "truth.csv:2"),
        ("ref,yaw_deg,pitch_deg\na.png,nan,2\n", "finite"),
        ("ref,yaw_deg,pitch_deg\nclip.mp4#x,1,2\n", "frame index"),
    ],
)
def test_bad_rows_name_the_problem(tmp_path: Path, text: str, match: str):
    _write(tmp_path, text)
    with pytest.raises(TruthError, match=match):
        read_truth_angles(tmp_path)
