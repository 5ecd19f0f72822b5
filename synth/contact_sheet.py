"""A contact sheet: one labelled row of 10 frames per motion class, to check data by eye."""

from __future__ import annotations

import csv
from pathlib import Path

import cv2
import numpy as np

from wheelintent.dataset import LABELS, load_dataset, read_window


def _truth_boxes(root: Path) -> dict[str, tuple[int, int, int, int]]:
    """Boxes of the head/hand per frame from a synthetic set's truth.csv (empty if there is none)."""
    path = root / "truth.csv"
    out: dict[str, tuple[int, int, int, int]] = {}
    if not path.is_file():
        return out
    with path.open(newline="", encoding="utf-8") as fh:
        for r in csv.DictReader(fh):
            try:
                out[r["ref"]] = (int(r["box_x"]), int(r["box_y"]), int(r["box_w"]), int(r["box_h"]))
            except (KeyError, ValueError):
                continue
    return out


def _window_crop(
    boxes: list[tuple[int, int, int, int]], shape: tuple[int, int], aspect: float
) -> tuple[int, int, int, int]:
    """One crop (x, y, w, h) around the union of a window's boxes, padded, with the given w/h aspect."""
    h, w = shape
    x0 = min(b[0] for b in boxes)
    y0 = min(b[1] for b in boxes)
    x1 = max(b[0] + b[2] for b in boxes)
    y1 = max(b[1] + b[3] for b in boxes)
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    bh = max(y1 - y0, (x1 - x0) / aspect) * 1.4
    bw = bh * aspect
    bw, bh = min(bw, w), min(bh, h)
    x = int(np.clip(cx - bw / 2, 0, w - bw))
    y = int(np.clip(cy - bh / 2, 0, h - bh))
    return x, y, int(bw), int(bh)


def write_contact_sheet(
    data: str | Path,
    out: str | Path,
    subject: str | None = None,
    width: int = 1600,
    mix_subjects: bool = False,
    full_frame: bool = False,
) -> Path:
    """Draw one row per motion class (rotation, then vertical) with the 10 frames of one of its windows.

    Frames are zoomed on the head or hand (from truth.csv) unless ``full_frame``, which shows
    the whole scene (the room, the framing, anyone behind).
    """
    ds = load_dataset(data)
    if not ds.sequences:
        raise ValueError(f"{data}: has no sequences.csv rows to show")
    subjects = sorted({s.subject for s in ds.sequences})
    subj = subject or subjects[0]
    if subj not in subjects:
        raise ValueError(f"{data}: no sequences of subject {subj!r} (have {', '.join(subjects)})")
    root = Path(data)
    truth = {} if full_frame else _truth_boxes(root)
    label_w = 230
    tile_w = max(32, (width - label_w) // 10)
    rows = []
    for family, labels in LABELS.items():
        for label in labels:
            if mix_subjects:  # a different person on each row, to show the variety
                subj = subjects[len(rows) % len(subjects)]
            seqs = [
                s
                for s in ds.sequences
                if s.subject == subj and s.family == family and s.label == label
            ]
            if not seqs:
                seqs = [s for s in ds.sequences if s.family == family and s.label == label]
            if not seqs:
                continue
            seq = seqs[0]
            frames = read_window(seq.frames)
            h0, w0 = frames[0].shape[:2]
            refs = [
                f.path.relative_to(ds.root).as_posix() + ("" if f.index is None else f"#{f.index}")
                for f in seq.frames
            ]
            boxes = [truth[r] for r in refs if r in truth]
            if boxes:  # zoom in on the head or hand: one crop for the whole window, so motion shows
                cx, cy, cw, ch = _window_crop(boxes, (h0, w0), 4 / 3)
                frames = [f[cy : cy + ch, cx : cx + cw] for f in frames]
                h0, w0 = frames[0].shape[:2]
            tile_h = int(round(tile_w * h0 / w0))
            tiles = [
                cv2.resize(
                    f if f.ndim == 3 else cv2.cvtColor(f, cv2.COLOR_GRAY2BGR),
                    (tile_w, tile_h),
                    interpolation=cv2.INTER_AREA,
                )
                for f in frames
            ]
            for i, t in enumerate(tiles):
                cv2.putText(
                    t,
                    str(i),
                    (4, 16),
                    cv2.FONT_HERSHEY_SIMPLEX,
                    0.45,
                    (255, 255, 255),
                    1,
                    cv2.LINE_AA,
                )
            lab = np.full((tile_h, label_w, 3), 255, np.uint8)
            cv2.putText(
                lab, family, (8, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (90, 90, 90), 1, cv2.LINE_AA
            )
            cv2.putText(
                lab, label, (8, 52), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 2, cv2.LINE_AA
            )
            cv2.putText(
                lab,
                seq.subject,
                (8, 78),
                cv2.FONT_HERSHEY_SIMPLEX,
                0.45,
                (90, 90, 90),
                1,
                cv2.LINE_AA,
            )
            if rows and rows[0].shape[0] != tile_h:
                tiles = [
                    cv2.resize(t, (tile_w, rows[0].shape[0]), interpolation=cv2.INTER_AREA)
                    for t in tiles
                ]
                tile_h = rows[0].shape[0]
            lab = lab if lab.shape[0] == tile_h else cv2.resize(lab, (label_w, tile_h))
            rows.append(np.hstack([lab] + tiles))
    head = np.full((40, rows[0].shape[1], 3), 255, np.uint8)
    what = (
        "own right turn: nose to the image's left"
        if ds.sequences[0].indicator == "head"
        else "right: back of the hand turns to the subject's right; up: it tilts up"
    )
    cv2.putText(
        head,
        f"{ds.name}: one window per class; subject's own left/right ({what})",
        (8, 26),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.5,
        (0, 0, 0),
        1,
        cv2.LINE_AA,
    )
    sheet = np.vstack([head] + rows)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(out), sheet):
        raise OSError(f"{out}: cannot write the image")
    return out
