"""Writing a dataset in the labelled-data format (used by the synthetic-scene generator)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from wheelintent.dataset.format import (
    CLIPS_COLUMNS,
    FORMAT_ID,
    FRAMES_COLUMNS,
    FRAMES_OPTIONAL,
    SEQUENCES_COLUMNS,
)


class DatasetWriter:
    """Collects rows and writes dataset.json and the CSVs; paths are relative to ``root``."""

    def __init__(
        self,
        root: str | Path,
        name: str,
        source: str,
        license: str,
        frame_rate: float,
        **extra: object,
    ) -> None:
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)
        self.meta = {
            "format": FORMAT_ID,
            "name": name,
            "source": source,
            "license": license,
            "frame_rate": frame_rate,
            **extra,
        }
        self.frames: list[dict] = []
        self.sequences: list[dict] = []
        self.clips: list[dict] = []

    def add_frame(
        self,
        path: str,
        subject: str,
        indicator: str,
        pose: str,
        yaw_deg: float | None = None,
        pitch_deg: float | None = None,
        crop: tuple[int, int, int, int] | None = None,
        mask: str = "",
    ) -> None:
        self.frames.append(
            {
                "path": path,
                "subject": subject,
                "indicator": indicator,
                "pose": pose,
                "yaw_deg": "" if yaw_deg is None else f"{yaw_deg:.2f}",
                "pitch_deg": "" if pitch_deg is None else f"{pitch_deg:.2f}",
                "crop": "" if crop is None else ",".join(str(int(v)) for v in crop),
                "mask": mask,
            }
        )

    def add_sequence(
        self,
        sequence_id: str,
        subject: str,
        indicator: str,
        family: str,
        label: str,
        frames: list[str] | tuple[str, int],
    ) -> None:
        spec = f"{frames[0]}#{frames[1]}" if isinstance(frames, tuple) else " ".join(frames)
        self.sequences.append(
            {
                "sequence_id": sequence_id,
                "subject": subject,
                "indicator": indicator,
                "family": family,
                "label": label,
                "frames": spec,
            }
        )

    def add_clip(self, path: str, subject: str, indicator: str, content: str) -> None:
        self.clips.append(
            {"path": path, "subject": subject, "indicator": indicator, "content": content}
        )

    def close(self) -> Path:
        (self.root / "dataset.json").write_text(
            json.dumps(self.meta, indent=2) + "\n", encoding="utf-8"
        )
        for name, rows, cols in (
            ("frames.csv", self.frames, FRAMES_COLUMNS + FRAMES_OPTIONAL),
            ("sequences.csv", self.sequences, SEQUENCES_COLUMNS),
            ("clips.csv", self.clips, CLIPS_COLUMNS),
        ):
            if rows:
                with (self.root / name).open("w", newline="", encoding="utf-8") as fh:
                    w = csv.DictWriter(fh, fieldnames=list(cols), lineterminator="\n")
                    w.writeheader()
                    w.writerows(rows)
        return self.root
