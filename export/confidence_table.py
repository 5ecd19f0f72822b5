"""A bundle's confidence table: what share of the training windows each rule margin gets right.

``wheelintent export`` writes a bundle (hand, or head with the landmark stage) whose window confidence is
each rule's own margin (core/hand_decision.py, core/decision.py). This module scores that bundle on its
*training* windows through the runtime
(``training.bundle_eval.evaluate_bundle``: each window through a fresh ``Runtime``, the subject's skin and
neutral pose as the evaluator learns them), and fits, per kind of decision (``still``, a ``rotation`` or a
``vertical`` motion), the logistic P(the window's intent is right | margin) = sigmoid(a + b x margin), b >= 0
(a larger margin is never less sure). ``wheelintent export --confidence-table FILE`` ships it as
``decision.rules.confidence``; the runtime's confidence is then that estimate (docs/HAND_METHODS.md,
docs/FACE_DETECTOR.md).

A motion kind with fewer than ``MIN_WRONG`` wrong training decisions (typically every training motion of that
kind was right), or whose fit is flat (b = 0: the margin does not tell its right decisions from its wrong ones),
is left out and keeps its rule's margin: its fit would make every such motion nearly equally sure, and the gate
could never hold a doubtful one (the runtime's loader refuses a flat entry).

    python -m wheelintent.export.confidence_table --bundle out/hand/raw --data out/hand/train --out table.json
    python -m wheelintent.export.confidence_table --bundle out/lmk/raw --data out/lmk/tr576 --data ... --out t.json

Training windows only: the held-out subjects are never used to fit it or to choose the gate.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from wheelintent.core.decision import CONFIDENCE_KINDS

#: a motion kind is fitted only with at least this many wrong training decisions of it (else it keeps its margin)
MIN_WRONG = 3


def fit_logistic(
    x: Sequence[float], y: Sequence[bool], ridge: float = 1e-2, steps: int = 100
) -> tuple[float, float]:
    """(a, b) of the logistic P(y | x) = sigmoid(a + b x) by Newton's method with a small ridge; b >= 0."""
    xs, ys = np.asarray(x, np.float64), np.asarray(y, np.float64)
    if len(xs) == 0:
        raise ValueError("no windows to fit")
    X = np.stack([np.ones_like(xs), xs], axis=1)
    w = np.zeros(2)
    for _ in range(steps):
        p = 1.0 / (1.0 + np.exp(-np.clip(X @ w, -30, 30)))
        g = X.T @ (p - ys) + ridge * w
        H = X.T @ (X * (p * (1 - p))[:, None]) + ridge * np.eye(2)
        step = np.linalg.solve(H, g)
        w = w - step
        if float(np.max(np.abs(step))) < 1e-9:
            break
    if w[1] < 0:  # never less sure with a larger margin: the share right of all of them
        rate = float(np.clip(ys.mean(), 1e-3, 1 - 1e-3))
        w = np.array([math.log(rate / (1 - rate)), 0.0])
    return float(w[0]), float(w[1])


def window_intent(motion_class: str | None, commands: dict[str, dict[str, str]]) -> Any:
    """The intent a motion class commands ("still" for centre, None undecided): the unit the gate acts on."""
    if motion_class is None:
        return None
    if motion_class == "centre":
        return "still"
    c = commands[motion_class]
    return c["direction"], c["speed"]


def decision_kind(motion_class: str | None, commands: dict[str, dict[str, str]]) -> str:
    """The kind of decision a table calibrates (core.decision.CONFIDENCE_KINDS): still, or a motion's family."""
    if motion_class in (None, "centre"):
        return "still"
    return "vertical" if commands[motion_class]["speed"] != "keep" else "rotation"


def confidence_samples(
    rows: Sequence[dict[str, Any]], commands: dict[str, dict[str, str]]
) -> dict[str, tuple[list[float], list[bool]]]:
    """Per kind of decision: (the raw confidences, whether the intent was right) of the decided, valid windows."""
    out: dict[str, tuple[list[float], list[bool]]] = {k: ([], []) for k in CONFIDENCE_KINDS}
    for r in rows:
        if r["decided"] is None or r["window"] != "ok" or r.get("confidence") is None:
            continue
        kind = decision_kind(r["decided"], commands)
        out[kind][0].append(float(r["confidence"]))
        out[kind][1].append(
            window_intent(r["decided"], commands) == window_intent(r["label"], commands)
        )
    return out


def fit_table(
    rows: Sequence[dict[str, Any]],
    commands: dict[str, dict[str, str]],
    source: str,
    kinds: Sequence[str] = CONFIDENCE_KINDS,
) -> dict[str, Any]:
    """The decision.rules.confidence table of these training window rows for ``kinds`` (kinds without a window
    are left out; a kind left out keeps its rule's margin as its confidence in the runtime)."""
    unknown = sorted(set(kinds) - set(CONFIDENCE_KINDS))
    if unknown or "still" not in kinds:
        raise ValueError(
            f"confidence kinds {list(kinds)}: must include 'still', from {list(CONFIDENCE_KINDS)}"
        )
    table: dict[str, Any] = {}
    flat = []
    for kind, (x, y) in confidence_samples(rows, commands).items():
        if not x or kind not in kinds:
            continue
        a, b = fit_logistic(x, y)
        if kind != "still" and (b <= 0 or len(y) - sum(y) < MIN_WRONG):
            # too few wrong motions of this kind to learn where the margin stops being sure (typically every
            # training motion was right), or a margin that does not tell them apart: the fit would make each
            # such motion nearly equally sure and the gate could never hold a doubtful one, so the kind keeps
            # its rule's margin (the runtime's loader refuses a flat entry)
            flat.append(kind)
            continue
        table[kind] = [round(a, 6), round(b, 6)]
    if "still" not in table:
        raise ValueError("the training windows hold no still decision to fit the confidence on")
    kept = f"; {', '.join(flat)} kept the margin" if flat else ""
    table["fitted_on"] = source + kept
    return table


def still_clip_windows(
    ds: Any, window: int, stride_s: float = 0.2, skip_s: float = 0.0
) -> list[Any]:
    """Windows slid over a set's stationary clips (``VIDEO#N``, label centre), every ``stride_s`` seconds.

    The labelled windows hold few still heads whose curve crosses a rule's band (the band is
    learned on them), so a table fitted on them alone calls every small motion sure; these windows
    are the still heads the chair meets for most of a drive. The first ``skip_s`` seconds are left
    out (the runtime's neutral-pose seconds).
    """
    import cv2

    from wheelintent.dataset.format import FrameRef, SequenceRecord
    from wheelintent.training.clip_eval import clip_rate

    out = []
    for clip in ds.clips:
        if clip.content != "stationary":
            continue
        rate = clip_rate(clip.path, ds.frame_rate)
        cap = cv2.VideoCapture(str(clip.path))
        count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
        cap.release()
        step = max(1, int(round(stride_s * rate)))
        for i in range(int(math.ceil(skip_s * rate)), count - window + 1, step):
            frames = tuple(FrameRef(clip.path, i + k) for k in range(window))
            out.append(
                SequenceRecord(
                    f"{clip.path.stem}@{i}",
                    clip.subject,
                    clip.indicator,
                    "rotation",
                    "centre",
                    frames,
                    clip.line,
                )
            )
    return out


def fired_wrong(
    rows: Sequence[dict[str, Any]],
    commands: dict[str, dict[str, str]],
    confidence: Sequence[float],
    threshold: float,
) -> tuple[int, int]:
    """(wrong, right) motion intents the gate lets through at ``threshold`` on these windows' ``confidence``."""
    wrong = right = 0
    for r, c in zip(rows, confidence, strict=True):
        if r["decided"] in (None, "centre") or r["window"] != "ok" or c < threshold:
            continue
        if window_intent(r["decided"], commands) == window_intent(r["label"], commands):
            right += 1
        else:
            wrong += 1
    return wrong, right


def choose_gate(
    rows: Sequence[dict[str, Any]],
    commands: dict[str, dict[str, str]],
    table: dict[str, Any],
    old_gate: float,
    grid: Sequence[float] = (0.5, 0.6, 0.7, 0.8, 0.85, 0.9, 0.95, 0.98),
) -> dict[str, Any]:
    """The lowest ``min_confidence`` >= ``old_gate`` on the table's estimate that fires no more wrong intents on
    these (training) windows than ``old_gate`` on the raw margins (the hand bundle's rule, docs/HAND_METHODS.md).
    Never below the old gate: a kind the table leaves out keeps its margin, which the old gate was set for."""
    from wheelintent.core.decision import calibrated_confidence

    raw = [float(r["confidence"]) if r.get("confidence") is not None else 0.0 for r in rows]
    kinds = [decision_kind(r["decided"], commands) for r in rows]
    cal = [
        calibrated_confidence(c, table[k]) if k in table else c
        for c, k in zip(raw, kinds, strict=True)
    ]
    base_wrong, base_right = fired_wrong(rows, commands, raw, old_gate)
    grid = [t for t in grid if t >= old_gate] or [old_gate]
    tried = {}
    for t in grid:
        tried[t] = fired_wrong(rows, commands, cal, t)
    ok = [t for t in grid if tried[t][0] <= base_wrong]
    chosen = min(ok) if ok else max(grid)
    return {
        "min_confidence": chosen,
        "old_gate": old_gate,
        "old_gate_fires": {"wrong": base_wrong, "right": base_right},
        "fires": {f"{t:g}": {"wrong": w, "right": r} for t, (w, r) in tried.items()},
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--bundle", required=True, help="the bundle as exported without a table")
    p.add_argument(
        "--data", required=True, action="append", help="its TRAINING data set (repeat for several)"
    )
    p.add_argument(
        "--out", required=True, help="the table (JSON) for wheelintent export --confidence-table"
    )
    p.add_argument(
        "--still-clips",
        action="store_true",
        help="also fit on windows slid every 0.2 s over the sets' stationary clips (label centre)",
    )
    p.add_argument(
        "--gate-out",
        default=None,
        help="write the chosen min_confidence (choose_gate: no more wrong training fires than --old-gate) here",
    )
    p.add_argument(
        "--old-gate", type=float, default=0.6, help="the raw-margin gate to match (default 0.6)"
    )
    p.add_argument(
        "--kinds",
        default=",".join(CONFIDENCE_KINDS),
        help="the kinds of decision to calibrate, comma-separated (default: all; 'still' is required); the "
        "others keep their rule's margin",
    )
    a = p.parse_args(argv)
    from wheelintent.dataset import load_dataset
    from wheelintent.training.bundle_eval import open_bundle, score_windows, subject_neutrals

    bundle, rec = open_bundle(a.bundle)
    if bundle.meta["decision"]["rules"].get("confidence"):
        p.error(f"{a.bundle}: already has a confidence table: fit on the bundle's own margins")
    sets = [load_dataset(d) for d in a.data]
    seqs = [(ds, s) for ds in sets for s in ds.sequences if s.indicator == bundle.indicator]
    if a.still_clips:
        skip = float(bundle.policy.get("neutral_seconds", 0.0))
        seqs += [
            (ds, s)
            for ds in sets
            for s in still_clip_windows(ds, bundle.window, skip_s=skip)
            if s.indicator == bundle.indicator
        ]
    neutrals = subject_neutrals(rec, sets, sorted({s.subject for _, s in seqs}), bundle.frame_rate)
    _, rows = score_windows(bundle, rec, seqs, neutrals)
    names = ", ".join(Path(d).name for d in a.data)
    kinds = [k.strip() for k in a.kinds.split(",") if k.strip()]
    try:
        table = fit_table(
            rows, bundle.meta["decision"]["commands"], f"{len(rows)} windows of {names}", kinds
        )
    except ValueError as exc:
        p.error(str(exc))
    Path(a.out).write_text(json.dumps(table, indent=1) + "\n", encoding="utf-8")
    commands = bundle.meta["decision"]["commands"]
    gate = choose_gate(rows, commands, table, a.old_gate)
    print(f"gate: min_confidence {gate['min_confidence']:g} ({json.dumps(gate)})")
    if a.gate_out:
        Path(a.gate_out).write_text(json.dumps(gate, indent=1) + "\n", encoding="utf-8")
    for kind, (x, y) in confidence_samples(rows, bundle.meta["decision"]["commands"]).items():
        if kind in table:
            print(
                f"{kind}: {len(x)} windows, {sum(y)} right, sigmoid({table[kind][0]:+.3f} + {table[kind][1]:.3f} m)"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
