"""Issue 11 item 17: `data check` refuses links out of the dataset, reads a BOM, one spelling per subject,
finite rates."""

from __future__ import annotations

import json
import os
import unicodedata
from pathlib import Path

import cv2
import numpy as np
import pytest

from wheelintent.cli import main
from wheelintent.dataset import DatasetWriter, load_dataset, scan_dataset


def _dataset(root: Path, subjects=("s1",), frame_rate: float = 25.0) -> Path:
    w = DatasetWriter(root, name="t", source="test", license="CC0", frame_rate=frame_rate)
    for k, subj in enumerate(subjects):
        path = root / f"img/{k}.png"
        path.parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(path), np.full((30, 32, 3), 100, np.uint8))
        w.add_frame(f"img/{k}.png", subj, "head", "centre")
    w.close()
    return root


def _messages(root: Path) -> list[str]:
    return [str(p) for p in scan_dataset(root)[1]]


def test_a_symlink_out_of_the_dataset_is_refused(tmp_path: Path, capsys) -> None:
    root = _dataset(tmp_path / "ds")
    secret = tmp_path / "outside.png"
    cv2.imwrite(str(secret), np.zeros((4, 4, 3), np.uint8))
    (root / "img" / "0.png").unlink()
    os.symlink(secret, root / "img" / "0.png")  # a file link
    msgs = _messages(root)
    assert any("img/0.png" in m and "out of the dataset" in m for m in msgs)
    assert main(["data", "check", str(root)]) == 1
    assert "out of the dataset" in capsys.readouterr().out
    # a directory link out of the dataset, and a CSV that is a link out
    (root / "img" / "0.png").unlink()
    (root / "img").rmdir()
    (tmp_path / "elsewhere").mkdir()
    cv2.imwrite(str(tmp_path / "elsewhere" / "0.png"), np.zeros((4, 4, 3), np.uint8))
    os.symlink(tmp_path / "elsewhere", root / "img")
    assert any("out of the dataset" in m for m in _messages(root))
    csv_out = tmp_path / "frames.csv"
    csv_out.write_text((root / "frames.csv").read_text())
    (root / "frames.csv").unlink()
    os.symlink(csv_out, root / "frames.csv")
    assert any(m.startswith("frames.csv") and "out of the dataset" in m for m in _messages(root))


def test_a_symlink_inside_the_dataset_is_fine(tmp_path: Path) -> None:
    root = _dataset(tmp_path / "ds")
    os.replace(root / "img" / "0.png", root / "img" / "real.png")
    os.symlink("real.png", root / "img" / "0.png")
    assert _messages(root) == []


def test_a_csv_with_a_byte_order_mark_is_read(tmp_path: Path) -> None:
    """Before: "frames.csv:1: missing column(s): path"."""
    root = _dataset(tmp_path / "ds")
    (root / "frames.csv").write_bytes(b"\xef\xbb\xbf" + (root / "frames.csv").read_bytes())
    assert _messages(root) == []
    assert load_dataset(root).frames[0].path.name == "0.png"


def test_nfc_and_nfd_spellings_are_one_subject_and_a_mixed_set_is_refused(tmp_path: Path) -> None:
    nfc, nfd = unicodedata.normalize("NFC", "sé"), unicodedata.normalize("NFD", "sé")
    assert nfc != nfd
    a = _dataset(tmp_path / "a", subjects=(nfc,))
    b = _dataset(tmp_path / "b", subjects=(nfd,))
    assert (
        load_dataset(a).subjects == load_dataset(b).subjects == [nfc]
    )  # one person across two datasets
    mixed = _dataset(tmp_path / "m", subjects=(nfc, nfd))
    msgs = _messages(mixed)
    assert len(msgs) == 1 and "spelled differently" in msgs[0] and "frames.csv:3" in msgs[0]


@pytest.mark.parametrize(
    "rate", ["NaN", "Infinity", "-Infinity", "0", "-25", "1e999", '"25"', "true"]
)
def test_frame_rate_must_be_a_finite_positive_number(tmp_path: Path, rate: str) -> None:
    root = _dataset(tmp_path / "ds")
    meta = json.loads((root / "dataset.json").read_text())
    text = json.dumps(meta).replace('"frame_rate": 25.0', f'"frame_rate": {rate}')
    assert text != json.dumps(meta)
    (root / "dataset.json").write_text(text)
    msgs = _messages(root)
    assert any(
        m.startswith("dataset.json") and ("frame_rate" in m or "NaN" in m or "infinit" in m.lower())
        for m in msgs
    ), msgs
