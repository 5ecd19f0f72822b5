"""Records of the labelled-data format and a loader that reports every bad row (docs/DATASET.md)."""

from __future__ import annotations

import csv
import math
import unicodedata
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

from wheelintent.core.intents import ROTATION_CLASSES, VERTICAL_CLASSES, WINDOW  # noqa: F401 - WINDOW re-exported
from wheelintent.runtime.jsoncheck import StrictJSONError, loads_strict

FORMAT_ID = "wheelintent.dataset/1"
INDICATORS = ("head", "hand")
POSES = ("centre", "left", "right", "up", "down")
FAMILIES = ("rotation", "vertical")
LABELS: dict[str, tuple[str, ...]] = {"rotation": ROTATION_CLASSES, "vertical": VERTICAL_CLASSES}
CLIP_CONTENTS = ("stationary", "rotation", "vertical", "mixed")

FRAMES_COLUMNS = ("path", "subject", "indicator", "pose")
FRAMES_OPTIONAL = ("yaw_deg", "pitch_deg", "crop", "mask")
SEQUENCES_COLUMNS = ("sequence_id", "subject", "indicator", "family", "label", "frames")
CLIPS_COLUMNS = ("path", "subject", "indicator", "content")


@dataclass(frozen=True)
class Problem:
    """One thing wrong with a dataset, located as ``file:line``."""

    file: str
    line: int
    message: str

    def __str__(self) -> str:
        return (
            f"{self.file}:{self.line}: {self.message}"
            if self.line
            else f"{self.file}: {self.message}"
        )


class DatasetError(ValueError):
    """A dataset that cannot be used; ``problems`` lists every bad row."""

    def __init__(self, problems: Iterable[Problem]) -> None:
        self.problems = list(problems)
        head = "; ".join(str(p) for p in self.problems[:5])
        more = f" (and {len(self.problems) - 5} more)" if len(self.problems) > 5 else ""
        super().__init__(f"{len(self.problems)} problem(s): {head}{more}")


@dataclass(frozen=True)
class FrameRecord:
    """A labelled still image (a row of frames.csv)."""

    path: Path
    subject: str
    indicator: str
    pose: str
    yaw_deg: float | None = None
    pitch_deg: float | None = None
    crop: tuple[int, int, int, int] | None = None
    mask: Path | None = None
    line: int = 0


@dataclass(frozen=True)
class FrameRef:
    """One frame of a window: an image file, or frame ``index`` of a video file."""

    path: Path
    index: int | None = None


@dataclass(frozen=True)
class SequenceRecord:
    """A labelled 10-frame window (a row of sequences.csv)."""

    sequence_id: str
    subject: str
    indicator: str
    family: str
    label: str
    frames: tuple[FrameRef, ...]
    line: int = 0


@dataclass(frozen=True)
class ClipRecord:
    """A long video with a clip-level tag (a row of clips.csv)."""

    path: Path
    subject: str
    indicator: str
    content: str
    line: int = 0


@dataclass
class Dataset:
    """A loaded dataset: its metadata and its rows, paths made absolute."""

    root: Path
    meta: dict
    frames: list[FrameRecord] = field(default_factory=list)
    sequences: list[SequenceRecord] = field(default_factory=list)
    clips: list[ClipRecord] = field(default_factory=list)

    @property
    def name(self) -> str:
        return str(self.meta.get("name", self.root.name))

    @property
    def frame_rate(self) -> float | None:
        rate = self.meta.get("frame_rate")
        return float(rate) if rate is not None else None

    @property
    def subjects(self) -> list[str]:
        rows: list = [*self.frames, *self.sequences, *self.clips]
        return sorted({r.subject for r in rows})

    def summary(self) -> dict[str, dict[str, Counter]]:
        """Counts per subject and label, for each CSV the dataset has."""
        out: dict[str, dict[str, Counter]] = {}
        for name, rows, key in (
            ("frames", self.frames, lambda r: f"{r.indicator}/{r.pose}"),
            ("sequences", self.sequences, lambda r: f"{r.indicator}/{r.family}/{r.label}"),
            ("clips", self.clips, lambda r: f"{r.indicator}/{r.content}"),
        ):
            if rows:
                per: dict[str, Counter] = {}
                for r in rows:
                    per.setdefault(r.subject, Counter())[key(r)] += 1
                out[name] = per
        return out


def _read_csv(
    path: Path, required: tuple[str, ...], problems: list[Problem]
) -> list[tuple[int, dict]]:
    name = path.name
    try:
        with path.open(
            newline="", encoding="utf-8-sig"
        ) as fh:  # a byte-order mark (spreadsheet export) is not a column name
            reader = csv.DictReader(fh)
            header = reader.fieldnames or []
            missing = [c for c in required if c not in header]
            if missing:
                problems.append(Problem(name, 1, f"missing column(s): {', '.join(missing)}"))
                return []
            rows = []
            for row in reader:
                line = reader.line_num
                if None in row:
                    problems.append(Problem(name, line, "more fields than the header has columns"))
                    continue
                rows.append((line, {k: (v or "").strip() for k, v in row.items()}))
            return rows
    except UnicodeDecodeError as exc:
        problems.append(Problem(name, 0, f"not UTF-8 text ({exc.reason})"))
    except csv.Error as exc:
        problems.append(Problem(name, 0, f"malformed CSV: {exc}"))
    return []


def _optional_float(
    value: str, column: str, file: str, line: int, problems: list[Problem]
) -> float | None:
    if value == "":
        return None
    try:
        out = float(value)
    except ValueError:
        problems.append(Problem(file, line, f"{column} {value!r} is not a number"))
        return None
    if out != out or abs(out) > 180:
        problems.append(Problem(file, line, f"{column} {value!r} is outside [-180, 180]"))
        return None
    return out


def subject_id(raw: str) -> str:
    """The canonical spelling of a subject id: Unicode NFC, so that NFC and NFD spellings are one person."""
    return unicodedata.normalize("NFC", raw)


def _check_common(row: dict, file: str, line: int, problems: list[Problem]) -> bool:
    ok = True
    row["subject"] = subject_id(row["subject"])
    if not row["subject"]:
        problems.append(Problem(file, line, "subject is empty"))
        ok = False
    elif row["subject"] != row["subject"].lower():
        problems.append(Problem(file, line, f"subject {row['subject']!r} is not lower case"))
        ok = False
    if row["indicator"] not in INDICATORS:
        problems.append(
            Problem(
                file, line, f"indicator {row['indicator']!r} is not one of {', '.join(INDICATORS)}"
            )
        )
        ok = False
    return ok


def _check_path(
    root: Path,
    rel: str,
    what: str,
    file: str,
    line: int,
    problems: list[Problem],
    check_files: bool,
) -> Path | None:
    if not rel:
        problems.append(Problem(file, line, f"{what} is empty"))
        return None
    if "\\" in rel or rel.startswith("/") or ".." in Path(rel).parts:
        problems.append(
            Problem(
                file,
                line,
                f"{what} {rel!r} must be relative, with '/' separators, inside the dataset",
            )
        )
        return None
    path = root / rel
    if not _inside(root, path):
        problems.append(
            Problem(
                file,
                line,
                f"{what} {rel!r} leads out of the dataset (a symbolic link to "
                f"{path.resolve()}): every file must be inside it",
            )
        )
        return None
    if check_files and not path.is_file():
        problems.append(Problem(file, line, f"{what} {rel!r} does not exist"))
        return None
    return path


def _inside(root: Path, path: Path) -> bool:
    """Whether ``path``, with every symbolic link followed, is inside ``root`` (also with its links followed)."""
    try:
        return path.resolve().is_relative_to(root.resolve())
    except (OSError, RuntimeError):  # a link loop
        return False


def _parse_frames(
    root: Path, rows: list[tuple[int, dict]], problems: list[Problem], check_files: bool
) -> list[FrameRecord]:
    out = []
    seen: dict[str, int] = {}
    for line, row in rows:
        f = "frames.csv"
        ok = _check_common(row, f, line, problems)
        if row["pose"] not in POSES:
            problems.append(
                Problem(f, line, f"pose {row['pose']!r} is not one of {', '.join(POSES)}")
            )
            ok = False
        path = _check_path(root, row["path"], "path", f, line, problems, check_files)
        ok = ok and path is not None
        if row["path"] in seen:
            problems.append(
                Problem(f, line, f"path {row['path']!r} already listed on line {seen[row['path']]}")
            )
            ok = False
        seen.setdefault(row["path"], line)
        yaw = _optional_float(row.get("yaw_deg", ""), "yaw_deg", f, line, problems)
        pitch = _optional_float(row.get("pitch_deg", ""), "pitch_deg", f, line, problems)
        crop = None
        if row.get("crop"):
            try:
                crop = tuple(int(v) for v in row["crop"].split(","))
                if len(crop) != 4 or crop[0] < 0 or crop[1] < 0 or crop[2] <= 0 or crop[3] <= 0:
                    raise ValueError
            except ValueError:
                problems.append(
                    Problem(f, line, f"crop {row['crop']!r} is not x,y,w,h with w,h > 0")
                )
                ok = False
                crop = None
        mask = None
        if row.get("mask"):
            mask = _check_path(root, row["mask"], "mask", f, line, problems, check_files)
            ok = ok and mask is not None
        if ok:
            out.append(
                FrameRecord(
                    path,
                    row["subject"],
                    row["indicator"],
                    row["pose"],
                    yaw,
                    pitch,
                    crop,
                    mask,
                    line,
                )
            )  # type: ignore[arg-type]
    return out


def _parse_sequences(
    root: Path, rows: list[tuple[int, dict]], problems: list[Problem], check_files: bool
) -> list[SequenceRecord]:
    out = []
    seen: dict[str, int] = {}
    for line, row in rows:
        f = "sequences.csv"
        ok = _check_common(row, f, line, problems)
        sid = row["sequence_id"]
        if not sid:
            problems.append(Problem(f, line, "sequence_id is empty"))
            ok = False
        elif sid in seen:
            problems.append(
                Problem(f, line, f"sequence_id {sid!r} already used on line {seen[sid]}")
            )
            ok = False
        seen.setdefault(sid, line)
        family = row["family"]
        if family not in FAMILIES:
            problems.append(
                Problem(f, line, f"family {family!r} is not one of {', '.join(FAMILIES)}")
            )
            ok = False
        elif row["label"] not in LABELS[family]:
            problems.append(
                Problem(
                    f,
                    line,
                    f"label {row['label']!r} is not a {family} class ({', '.join(LABELS[family])})",
                )
            )
            ok = False
        frames: list[FrameRef] = []
        spec = row["frames"].split()
        if len(spec) == 1 and "#" in spec[0]:
            video, _, start = spec[0].rpartition("#")
            vpath = _check_path(root, video, "video", f, line, problems, check_files)
            try:
                n = int(start)
                if n < 0:
                    raise ValueError
            except ValueError:
                problems.append(
                    Problem(
                        f,
                        line,
                        f"frames {row['frames']!r}: start frame {start!r} is not a non-negative integer",
                    )
                )
                vpath = None
            if vpath is None:
                ok = False
            else:
                frames = [FrameRef(vpath, n + i) for i in range(WINDOW)]
        elif len(spec) != WINDOW:
            problems.append(
                Problem(
                    f,
                    line,
                    f"frames holds {len(spec)} paths, expected exactly {WINDOW} or one VIDEO#N",
                )
            )
            ok = False
        else:
            for rel in spec:
                p = _check_path(root, rel, "frame", f, line, problems, check_files)
                if p is None:
                    ok = False
                else:
                    frames.append(FrameRef(p))
        if ok:
            out.append(
                SequenceRecord(
                    sid, row["subject"], row["indicator"], family, row["label"], tuple(frames), line
                )
            )
    return out


def _parse_clips(
    root: Path, rows: list[tuple[int, dict]], problems: list[Problem], check_files: bool
) -> list[ClipRecord]:
    out = []
    for line, row in rows:
        f = "clips.csv"
        ok = _check_common(row, f, line, problems)
        if row["content"] not in CLIP_CONTENTS:
            problems.append(
                Problem(
                    f, line, f"content {row['content']!r} is not one of {', '.join(CLIP_CONTENTS)}"
                )
            )
            ok = False
        path = _check_path(root, row["path"], "path", f, line, problems, check_files)
        if ok and path is not None:
            out.append(ClipRecord(path, row["subject"], row["indicator"], row["content"], line))
    return out


def scan_dataset(
    root: str | Path, check_files: bool = True
) -> tuple[Dataset | None, list[Problem]]:
    """Read a dataset and collect every problem instead of stopping at the first."""
    root = Path(root)
    problems: list[Problem] = []
    if not root.is_dir():
        return None, [Problem(str(root), 0, "is not a directory")]
    meta_path = root / "dataset.json"
    meta: dict = {}
    if not meta_path.is_file():
        problems.append(Problem("dataset.json", 0, "missing"))
    else:
        try:
            if not _inside(root, meta_path):
                raise ValueError("is a symbolic link out of the dataset")
            meta = loads_strict(meta_path.read_text(encoding="utf-8-sig"))
            if not isinstance(meta, dict):
                raise ValueError("top level is not an object")
        except StrictJSONError as exc:
            problems.append(Problem("dataset.json", 0, f"not valid: {exc}"))
            meta = {}
        except (ValueError, UnicodeDecodeError) as exc:
            problems.append(Problem("dataset.json", 0, f"not valid JSON: {exc}"))
            meta = {}
        else:
            if meta.get("format") != FORMAT_ID:
                problems.append(
                    Problem(
                        "dataset.json",
                        0,
                        f"format is {meta.get('format')!r}, expected {FORMAT_ID!r}",
                    )
                )
            rate = meta.get("frame_rate")
            if rate is not None and (
                not isinstance(rate, (int, float))
                or isinstance(rate, bool)
                or not math.isfinite(rate)
                or rate <= 0
            ):
                problems.append(
                    Problem("dataset.json", 0, f"frame_rate {rate!r} is not a positive number")
                )
    ds = Dataset(root=root, meta=meta)
    present = False
    for name, cols, parse, attr in (
        ("frames.csv", FRAMES_COLUMNS, _parse_frames, "frames"),
        ("sequences.csv", SEQUENCES_COLUMNS, _parse_sequences, "sequences"),
        ("clips.csv", CLIPS_COLUMNS, _parse_clips, "clips"),
    ):
        path = root / name
        if path.is_file():
            present = True
            if not _inside(root, path):
                problems.append(
                    Problem(name, 0, f"is a symbolic link out of the dataset ({path.resolve()})")
                )
                continue
            rows = _read_csv(path, cols, problems)
            problems += _spelling_collisions(name, rows)
            setattr(ds, attr, parse(root, rows, problems, check_files))
    if not present:
        problems.append(Problem(str(root), 0, "holds none of frames.csv, sequences.csv, clips.csv"))
    return ds, problems


def _spelling_collisions(file: str, rows: list[tuple[int, dict]]) -> list[Problem]:
    """One problem per subject id written in two Unicode spellings (NFC / NFD) in one CSV: they are one subject."""
    first: dict[str, tuple[str, int]] = {}
    out = []
    for line, row in rows:
        raw = row.get("subject", "")
        key = subject_id(raw)
        if key in first and first[key][0] != raw:
            out.append(
                Problem(
                    file,
                    line,
                    f"subject {raw!r} is spelled differently (Unicode NFC/NFD) from line "
                    f"{first[key][1]} {first[key][0]!r}: they are one subject {key!r}; "
                    "write one spelling",
                )
            )
        first.setdefault(key, (raw, line))
    return out


def load_dataset(root: str | Path, check_files: bool = True) -> Dataset:
    """Load a dataset; raise :class:`DatasetError` listing every bad row if any."""
    ds, problems = scan_dataset(root, check_files=check_files)
    if problems or ds is None:
        raise DatasetError(problems)
    return ds


def load_datasets(roots: Iterable[str | Path], check_files: bool = True) -> list[Dataset]:
    """Load several datasets; one :class:`DatasetError` lists the bad rows of all of them."""
    out: list[Dataset] = []
    problems: list[Problem] = []
    for root in roots:
        ds, found = scan_dataset(root, check_files=check_files)
        problems += found
        if ds is not None and not found:
            out.append(ds)
    if problems:
        raise DatasetError(problems)
    return out
