"""The labelled-data loader and `wheelintent data check`: every bad row named, clean sets summarised."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from wheelintent.cli import main
from wheelintent.dataset import (
    DatasetError,
    DatasetWriter,
    ImageReadError,
    load_dataset,
    read_image,
    read_window,
    scan_dataset,
)


def _img(path: Path, value: int = 128) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), np.full((30, 32, 3), value, np.uint8))


@pytest.fixture()
def clean(tmp_path: Path) -> Path:
    root = tmp_path / "ds"
    w = DatasetWriter(root, name="t", source="test", license="CC0", frame_rate=30)
    for i, pose in enumerate(["centre", "left", "right", "up"]):
        _img(root / f"img/a{i}.png", 20 * i)
        w.add_frame(f"img/a{i}.png", "s1", "head", pose, yaw_deg=10.0 * i)
    frames = []
    for i in range(10):
        _img(root / f"win/{i:02d}.png", 10 * i)
        frames.append(f"win/{i:02d}.png")
    w.add_sequence("q1", "s1", "head", "rotation", "centre_to_left", frames)
    # a 12-frame video for VIDEO#N windows and a clip
    vid = root / "clip.avi"
    vw = cv2.VideoWriter(str(vid), cv2.VideoWriter_fourcc(*"MJPG"), 30, (32, 30))
    for i in range(12):
        vw.write(np.full((30, 32, 3), 20 * i, np.uint8))
    vw.release()
    w.add_sequence("q2", "s2", "head", "vertical", "up_to_centre", ("clip.avi", 2))
    w.add_clip("clip.avi", "s2", "head", "stationary")
    w.close()
    return root


def test_clean_dataset_loads_and_checks(clean: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ds = load_dataset(clean)
    assert ds.frame_rate == 30
    assert [f.pose for f in ds.frames] == ["centre", "left", "right", "up"]
    assert ds.frames[1].yaw_deg == 10.0
    assert ds.sequences[0].label == "centre_to_left" and len(ds.sequences[0].frames) == 10
    assert ds.sequences[1].frames[0].index == 2 and ds.sequences[1].frames[-1].index == 11
    assert ds.subjects == ["s1", "s2"]
    assert main(["data", "check", str(clean)]) == 0
    out = capsys.readouterr().out
    assert "ok" in out and "s1: head/centre 1, head/left 1" in out


def test_read_window_from_images_and_video(clean: Path) -> None:
    ds = load_dataset(clean)
    imgs = read_window(ds.sequences[0].frames, grey=True)
    assert [int(i[0, 0]) for i in imgs] == [10 * i for i in range(10)]
    vid = read_window(ds.sequences[1].frames, grey=True)
    assert len(vid) == 10
    # MJPG is lossy: brightness ramps in order
    means = [float(v.mean()) for v in vid]
    assert means == sorted(means) and abs(means[0] - 40) < 8


def _rewrite(root: Path, name: str, text: str) -> None:
    (root / name).write_text(text, encoding="utf-8")


def test_every_bad_row_is_reported_with_file_and_line(
    clean: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _rewrite(
        clean,
        "frames.csv",
        "path,subject,indicator,pose,yaw_deg,pitch_deg,crop,mask\n"
        "img/a0.png,s1,head,centre,,,,\n"
        "img/missing.png,s1,head,left,,,,\n"
        "img/a1.png,s1,foot,left,,,,\n"
        "img/a2.png,s1,head,sideways,,,,\n"
        "img/a3.png,s1,head,up,abc,,,\n"
        "img/a3.png,S1,head,up,,,1,2,3\n"
        "img/a0.png,s1,head,centre,,,,\n",
    )
    _rewrite(
        clean,
        "sequences.csv",
        "sequence_id,subject,indicator,family,label,frames\n"
        "q1,s1,head,rotation,centre_to_up,win/00.png\n"
        "q1,s1,head,spin,centre,clip.avi#x\n",
    )
    problems = [str(p) for p in scan_dataset(clean)[1]]
    assert "frames.csv:3: path 'img/missing.png' does not exist" in problems
    assert any(p.startswith("frames.csv:4: indicator 'foot'") for p in problems)
    assert any(p.startswith("frames.csv:5: pose 'sideways'") for p in problems)
    assert "frames.csv:6: yaw_deg 'abc' is not a number" in problems
    assert any(p.startswith("frames.csv:7:") and "more fields" in p for p in problems)
    assert any(
        p.startswith("frames.csv:8: path 'img/a0.png' already listed on line 2") for p in problems
    )
    assert any(
        p.startswith("sequences.csv:2: label 'centre_to_up' is not a rotation class")
        for p in problems
    )
    assert any(p.startswith("sequences.csv:2: frames holds 1 paths") for p in problems)
    assert any(
        p.startswith("sequences.csv:3: sequence_id 'q1' already used on line 2") for p in problems
    )
    assert any(p.startswith("sequences.csv:3: family 'spin'") for p in problems)
    assert any(p.startswith("sequences.csv:3: frames 'clip.avi#x'") for p in problems)
    with pytest.raises(DatasetError) as err:
        load_dataset(clean)
    assert len(err.value.problems) == len(problems)
    assert main(["data", "check", str(clean)]) == 1
    printed = capsys.readouterr().out.splitlines()
    assert printed == problems


def test_missing_column_and_bad_metadata(tmp_path: Path) -> None:
    root = tmp_path / "bad"
    root.mkdir()
    (root / "dataset.json").write_text(json.dumps({"format": "other/9", "frame_rate": -5}))
    _rewrite(root, "frames.csv", "path,subject,pose\n")
    problems = [str(p) for p in scan_dataset(root)[1]]
    assert "frames.csv:1: missing column(s): indicator" in problems
    assert any("format is 'other/9'" in p for p in problems)
    assert any("frame_rate -5 is not a positive number" in p for p in problems)


def test_not_json_no_csv_and_not_a_directory(tmp_path: Path) -> None:
    (tmp_path / "dataset.json").write_text("{nope")
    problems = [str(p) for p in scan_dataset(tmp_path)[1]]
    assert any(p.startswith("dataset.json: not valid JSON") for p in problems)
    assert any("holds none of frames.csv" in p for p in problems)
    assert "is not a directory" in str(scan_dataset(tmp_path / "nothing")[1][0])


def test_paths_must_stay_inside_the_dataset(clean: Path) -> None:
    _rewrite(
        clean,
        "clips.csv",
        "path,subject,indicator,content\n../x.avi,s1,head,stationary\nclip.avi,s1,head,dancing\n",
    )
    problems = [str(p) for p in scan_dataset(clean)[1]]
    assert any(p.startswith("clips.csv:2: path '../x.avi' must be relative") for p in problems)
    assert any(p.startswith("clips.csv:3: content 'dancing'") for p in problems)


def test_read_image_errors_name_the_file(tmp_path: Path) -> None:
    empty = tmp_path / "empty.png"
    empty.write_bytes(b"")
    corrupt = tmp_path / "corrupt.jpg"
    corrupt.write_bytes(b"\xff\xd8garbage" * 10)
    for path, words in (
        (tmp_path / "nope.png", "no such image"),
        (empty, "empty file"),
        (corrupt, "corrupt"),
    ):
        with pytest.raises(ImageReadError, match=words) as err:
            read_image(path)
        assert str(path) in str(err.value)


def test_video_window_past_the_end_is_an_error(clean: Path) -> None:
    _rewrite(
        clean,
        "sequences.csv",
        "sequence_id,subject,indicator,family,label,frames\nq9,s1,head,rotation,centre,clip.avi#5\n",
    )
    ds = load_dataset(clean)
    with pytest.raises(ImageReadError, match="frame 12 cannot be read"):
        read_window(ds.sequences[0].frames)


def test_load_datasets_reports_the_problems_of_every_root(tmp_path) -> None:
    from wheelintent.dataset import DatasetError, load_datasets

    with pytest.raises(DatasetError) as err:
        load_datasets([tmp_path / "a", tmp_path / "b"])
    text = str(err.value)
    assert (
        str(tmp_path / "a") in text and str(tmp_path / "b") in text and len(err.value.problems) >= 2
    )
    assert load_datasets([]) == []
