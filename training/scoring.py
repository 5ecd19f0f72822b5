"""Scoring helpers shared by every evaluator: accuracy, confusion, the three intents, refusals.

A leaf module (it imports nothing else of ``training``), so that the evaluators
(evaluate.py, bundle_eval.py, cmu_eval.py, jia_hu.py, curve_classifier.py) can import it
without import cycles. The class -> command vocabulary has its home in ``core.intents``;
the three intents per family that the thesis's tables 5-3 and 5-5 count are derived from it.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from wheelintent.core.intents import DIRECTION, SPEED
from wheelintent.dataset import FrameRecord, ImageReadError, SequenceRecord, read_image, read_window

NONE = "none"

#: the head side that asks for each speed command (core.intents: down = faster, up = slower)
_SPEED_SIDE = {"keep": "centre", "slower": "up", "faster": "down"}

#: motion class -> the intent it expresses, named by its side (tables 5-3 and 5-5): derived from
#: core.intents' commands, so a back motion counts as the opposite side (left->centre is "right")
MOTION_INTENT: dict[str, str] = {
    **{c: ("centre" if d == "straight" else d) for c, d in DIRECTION.items()},
    **{c: _SPEED_SIDE[s] for c, s in SPEED.items()},
}
TASK_INTENTS: dict[str, tuple[str, ...]] = {
    "head_rotation": ("centre", "right", "left"),
    "head_vertical": ("centre", "up", "down"),
    "hand_rotation": ("centre", "right", "left"),
    "hand_vertical": ("centre", "up", "down"),
}


class EvaluationError(ValueError):
    """Evaluation input that would give a meaningless or dishonest number."""


def score(
    method: str,
    task: str,
    level: str,
    truth: Sequence[str],
    pred: Sequence[str | None],
    labels: Sequence[str],
) -> dict[str, Any]:
    """Accuracy, per-class counts and confusion (rows true, columns predicted + none)."""
    if len(truth) != len(pred):
        raise EvaluationError(f"{method}: {len(pred)} predictions for {len(truth)} items")
    labels = list(labels)
    cols = [*labels, NONE]
    matrix = np.zeros((len(labels), len(cols)), dtype=int)
    for t, p in zip(truth, pred, strict=True):
        if t not in labels:
            raise EvaluationError(f"{method}: true label {t!r} is not one of {labels}")
        col = cols.index(p) if p in labels else len(labels)
        if p is not None and p not in labels:
            raise EvaluationError(f"{method}: predicted {p!r}, not one of {labels} (or None)")
        matrix[labels.index(t), col] += 1
    present = [i for i, _ in enumerate(labels) if matrix[i].sum() > 0]
    correct = int(sum(matrix[i, i] for i in range(len(labels))))
    n = int(matrix.sum())
    out: dict[str, Any] = {
        "method": method,
        "task": task,
        "level": level,
        "n": n,
        "accuracy": correct / n if n else None,
        "undecided": int(matrix[:, -1].sum()),
        "per_class": {
            labels[i]: {"n": int(matrix[i].sum()), "correct": int(matrix[i, i])} for i in present
        },
        "confusion": {
            "rows": [labels[i] for i in present],
            "columns": cols,
            "matrix": [matrix[i].tolist() for i in present],
        },
    }
    if level == "intent":
        intents = TASK_INTENTS[task]
        ti = [MOTION_INTENT[t] for t in truth]
        pi = [MOTION_INTENT.get(p) if p is not None else None for p in pred]
        sub = score(method, task, "intent3", ti, pi, intents)
        out["intent_accuracy"] = sub["accuracy"]
        out["per_intent"] = sub["per_class"]
        out["intent_confusion"] = sub["confusion"]
    return out


def require_classes(labels: Iterable[str], what: str) -> None:
    """Refuse a labelled set with fewer than two classes: its accuracy would mean nothing."""
    found = sorted(set(labels))
    if len(found) < 2:
        raise EvaluationError(
            f"{what}: only one class ({', '.join(found) or 'none'}) in the evaluation data; "
            "an accuracy over a single class is meaningless: add data of the other classes"
        )


def require_held_out(train_subjects: Iterable[str] | None, eval_subjects: Iterable[str]) -> None:
    """Refuse evaluation subjects that were also training subjects (held-out subjects only)."""
    if train_subjects is None:
        return
    both = sorted(set(train_subjects) & set(eval_subjects))
    if both:
        raise EvaluationError(
            f"subject(s) {', '.join(both)} are in the evaluation data and also in the training "
            "data recorded in the bundle: results must be on held-out subjects only"
        )


def read_frame_record(rec: FrameRecord) -> np.ndarray:
    """The image of a frames.csv row; an unreadable one is an EvaluationError naming the line."""
    try:
        return read_image(rec.path)
    except ImageReadError as exc:
        raise EvaluationError(f"frames.csv line {rec.line}: {exc}") from exc


def read_sequence_record(rec: SequenceRecord) -> list[np.ndarray]:
    """The frames of a sequences.csv row; an unreadable one is an EvaluationError naming the line."""
    try:
        return read_window(rec.frames)
    except ImageReadError as exc:
        raise EvaluationError(f"sequences.csv line {rec.line} ({rec.sequence_id}): {exc}") from exc
