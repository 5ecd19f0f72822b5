"""A contact sheet: one labelled row of 10 frames per motion class, to check data by eye."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from wheelintent.dataset import LABELS, load_dataset, read_window


def write_contact_sheet(data: str | Path, out: str | Path, subject: str | None = None, width: int = 1600) -> Path:
    """Draw one row per motion class (rotation, then vertical) with the 10 frames of one of its windows."""
    ds = load_dataset(data)
    if not ds.sequences:
        raise ValueError(f"{data}: has no sequences.csv rows to show")
    subjects = sorted({s.subject for s in ds.sequences})
    subj = subject or subjects[0]
    if subj not in subjects:
        raise ValueError(f"{data}: no sequences of subject {subj!r} (have {', '.join(subjects)})")
    label_w = 230
    tile_w = max(32, (width - label_w) // 10)
    rows = []
    for family, labels in LABELS.items():
        for label in labels:
            seqs = [s for s in ds.sequences if s.subject == subj and s.family == family and s.label == label]
            if not seqs:
                seqs = [s for s in ds.sequences if s.family == family and s.label == label]
            if not seqs:
                continue
            seq = seqs[0]
            frames = read_window(seq.frames)
            h0, w0 = frames[0].shape[:2]
            tile_h = int(round(tile_w * h0 / w0))
            tiles = [cv2.resize(f if f.ndim == 3 else cv2.cvtColor(f, cv2.COLOR_GRAY2BGR), (tile_w, tile_h),
                                interpolation=cv2.INTER_AREA) for f in frames]
            for i, t in enumerate(tiles):
                cv2.putText(t, str(i), (4, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
            lab = np.full((tile_h, label_w, 3), 255, np.uint8)
            cv2.putText(lab, family, (8, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (90, 90, 90), 1, cv2.LINE_AA)
            cv2.putText(lab, label, (8, 52), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 2, cv2.LINE_AA)
            cv2.putText(lab, seq.subject, (8, 78), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (90, 90, 90), 1, cv2.LINE_AA)
            rows.append(np.hstack([lab] + tiles))
    head = np.full((40, rows[0].shape[1], 3), 255, np.uint8)
    cv2.putText(head, f"{ds.name}: one window per motion class; left/right are the subject's own "
                      "(a turn to the subject's right moves the nose to the image's left)",
                (8, 26), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
    sheet = np.vstack([head] + rows)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(out), sheet):
        raise OSError(f"{out}: cannot write the image")
    return out
