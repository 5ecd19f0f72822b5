"""Long-clip evaluation: intents fired per minute and wrong-family intents (clips.csv).

A clip carries only a tag (stationary / rotation / vertical / mixed). 10-frame windows are slid
over it at the bundle's nominal frame rate (a clip at another rate is resampled by nearest
frame index, as the runtime does), one window every ``stride`` frames. A method *fires* when its
window's motion class maps to an intent other than ``centre``; consecutive windows with the same
intent count as one firing (one motion spans several overlapping windows), so the count is of
fired intents, not of windows. Wrong family: on a ``stationary`` clip every firing is wrong, on a
``rotation`` clip a vertical intent, on a ``vertical`` clip a rotation intent; ``mixed`` clips
have no wrong family. The combined system applies the decision order of 3.1: rotation first,
vertical only if the rotation method reports no rotation.
"""

from __future__ import annotations

import sys
from collections import deque
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from wheelintent.dataset import Dataset
from wheelintent.dataset.format import ClipRecord
from wheelintent.training.methods import Method

WINDOW = 10
INTENT_FAMILY = {"right": "rotation", "left": "rotation", "up": "vertical", "down": "vertical"}


class ClipError(ValueError):
    """A clip that cannot be read."""


def clip_rate(path: Path, dataset_rate: float | None) -> float:
    """The clip's frame rate: the video's own, else the dataset's; refuse a clip with neither."""
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            raise ClipError(f"{path}: not a video OpenCV can open")
        fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
    finally:
        cap.release()
    if fps > 0 and np.isfinite(fps):
        return fps
    if dataset_rate:
        return float(dataset_rate)
    raise ClipError(f"{path}: the video states no frame rate and dataset.json has no frame_rate")


def clip_windows(path: Path, rate: float, nominal_rate: float, stride: int) -> Iterator[tuple[float, list[np.ndarray]]]:
    """Yield (start time in s, 10 frames at the nominal rate) every ``stride`` nominal frames."""
    if stride < 1:
        raise ValueError("stride must be at least 1 frame")
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise ClipError(f"{path}: not a video OpenCV can open")
    buf: deque[np.ndarray] = deque(maxlen=WINDOW)
    src = -1
    frame: np.ndarray | None = None
    k = 0  # index of the next nominal-rate frame
    try:
        while True:
            want = int(round(k * rate / nominal_rate))
            while src < want:
                ok, frame = cap.read()
                if not ok or frame is None:
                    return
                src += 1
            assert frame is not None
            buf.append(frame)
            k += 1
            if len(buf) == WINDOW and (k - WINDOW) % stride == 0:
                yield (k - WINDOW) / nominal_rate, list(buf)
    finally:
        cap.release()


def count_frames(path: Path) -> int:
    """Frames in a video, by reading it (container counts are unreliable)."""
    cap = cv2.VideoCapture(str(path))
    n = 0
    try:
        while cap.grab():
            n += 1
    finally:
        cap.release()
    return n


def fired_events(intents: Sequence[str | None]) -> list[str]:
    """Intents fired over successive windows: a run of one non-centre intent fires once."""
    events: list[str] = []
    prev: str | None = None
    for it in intents:
        active = it if it not in (None, "centre") else None
        if active is not None and active != prev:
            events.append(active)
        prev = active
    return events


def wrong_family(events: Sequence[str], content: str) -> int:
    """Firings not allowed by the clip's tag (all of them on a stationary clip)."""
    if content == "stationary":
        return len(events)
    if content in ("rotation", "vertical"):
        return sum(1 for e in events if INTENT_FAMILY.get(e) != content)
    return 0


def combine(rotation: Sequence[str | None], vertical: Sequence[str | None]) -> list[str | None]:
    """Decision order of 3.1 on intents: rotation first, vertical only if no rotation."""
    out: list[str | None] = []
    for r, v in zip(rotation, vertical, strict=True):
        if r is not None and r != "centre":
            out.append(r)
        elif r is None and v in (None, "centre"):
            out.append(None)
        else:
            out.append(v)
    return out


def default_pairs(methods: Sequence[Method], results: Sequence[dict[str, Any]]) -> list[tuple[str, str]]:
    """(rotation, vertical) systems to run: the best of each by intent accuracy, and the learned pair."""
    rot = [m.name for m in methods if m.task == "head_rotation"]
    ver = [m.name for m in methods if m.task == "head_vertical"]
    if not rot or not ver:
        return []

    def best(names: list[str], task: str) -> str:
        acc = {r["method"]: r.get("intent_accuracy") or 0.0 for r in results
               if r["task"] == task and r["level"] == "intent" and r["method"] in names}
        # highest intent accuracy; on a tie, the method listed first
        return max(names, key=lambda n: (acc.get(n, -1.0), -names.index(n)))

    pairs = [(best(rot, "head_rotation"), best(ver, "head_vertical"))]
    lr = [n for n in rot if n.startswith("learned")]
    lv = [n for n in ver if n.startswith("learned")]
    if lr and lv and (lr[0], lv[0]) not in pairs:
        pairs.append((lr[0], lv[0]))
    return pairs


def _window_intents(methods: Sequence[Method], windows: list[list[np.ndarray]]) -> dict[str, list[str | None]]:
    from wheelintent.training.evaluate import MOTION_INTENT, CurveMethod

    out: dict[str, list[str | None]] = {}
    curves: dict[int, list[np.ndarray | None]] = {}
    for m in methods:
        if isinstance(m, CurveMethod):
            src = id(getattr(m, "curve_source", m))
            if src not in curves:
                curves[src] = list(m.intent_curves(windows))
            pred = list(m.predict_curves(curves[src]))
        else:
            pred = list(m.predict_intent(windows))
        if len(pred) != len(windows):
            raise ValueError(f"method {m.name}: {len(pred)} answers for {len(windows)} windows")
        out[m.name] = [MOTION_INTENT.get(p) if p is not None else None for p in pred]
    return out


def evaluate_clip(methods: Sequence[Method], path: Path, rate: float, content: str,
                  nominal_rate: float = 25.0, stride: int = 5, batch: int = 16,
                  pairs: Sequence[tuple[str, str]] = ()) -> list[dict[str, Any]]:
    """Fired intents per minute and wrong-family firings of each method (and pair) on one clip."""
    intents: dict[str, list[str | None]] = {m.name: [] for m in methods}
    pending: list[list[np.ndarray]] = []
    n_windows = 0

    def flush() -> None:
        if pending:
            for name, got in _window_intents(methods, pending).items():
                intents[name].extend(got)
            pending.clear()

    for _, win in clip_windows(path, rate, nominal_rate, stride):
        pending.append(win)
        n_windows += 1
        if len(pending) >= batch:
            flush()
    flush()
    duration = count_frames(path) / rate
    if n_windows == 0 or duration <= 0:
        raise ClipError(f"{path}: shorter than one {WINDOW}-frame window at {nominal_rate:g} fps")
    systems: dict[str, tuple[list[str | None], str]] = {}
    task_of = {m.name: m.task for m in methods}
    for name, seq in intents.items():
        systems[name] = (seq, task_of[name])
    for r, v in pairs:
        if r in intents and v in intents:
            systems[f"{r}+{v}"] = (combine(intents[r], intents[v]), "head")
    rows = []
    for name, (seq, task) in systems.items():
        events = fired_events(seq)
        rows.append({
            "method": name, "task": task, "windows": n_windows, "duration_s": round(duration, 3),
            "fired": len(events), "fired_per_min": len(events) / (duration / 60.0),
            "wrong_family": wrong_family(events, content),
            "undecided_windows": sum(1 for s in seq if s is None),
            "fired_intents": {k: events.count(k) for k in sorted(set(events))},
        })
    return rows


def evaluate_clips(methods: Sequence[Method], clips: Sequence[tuple[Dataset, ClipRecord]],
                   nominal_rate: float = 25.0, stride: int = 5,
                   results: Sequence[dict[str, Any]] = (), pairs: Sequence[tuple[str, str]] | None = None,
                   progress: bool = False) -> list[dict[str, Any]]:
    """:func:`evaluate_clip` over every head clip, one row per clip and method (or pair)."""
    if pairs is None:
        pairs = default_pairs(methods, results)
    rows: list[dict[str, Any]] = []
    for i, (ds, clip) in enumerate(clips):
        if progress:
            print(f"clip {i + 1}/{len(clips)}: {clip.path.name} ({clip.content})", file=sys.stderr)
        try:
            rate = clip_rate(clip.path, ds.frame_rate)
            got = evaluate_clip(methods, clip.path, rate, clip.content, nominal_rate, stride, pairs=pairs)
        except ClipError as exc:
            from wheelintent.training.evaluate import EvaluationError

            raise EvaluationError(f"clips.csv line {clip.line}: {exc}") from exc
        rel = clip.path.relative_to(ds.root).as_posix() if clip.path.is_relative_to(ds.root) else str(clip.path)
        for row in got:
            rows.append({"clip": rel, "dataset": ds.name, "subject": clip.subject, "content": clip.content,
                         "frame_rate": rate, **row})
    return rows
