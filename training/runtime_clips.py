"""The one clip evaluator: the edge runtime on labelled long clips, what the chair would have been
told.

It runs a bundle exactly as on the chair (:func:`wheelintent.runtime.loop.run` over
:func:`wheelintent.runtime.capture.open_video`: the ONNX graphs, the neutral pose learned at
start, the window resampling, the safety gate of the bundle's policy, the box-drift guard) over
every clip of clips.csv, and counts:

- per clip: the share of frames with a face observed (and, where truth.csv gives the visible
  fraction, among the frames with the face fully in view);
- intents fired, and per minute; intents of the wrong family for the clip's tag
  (:func:`wrong_family`); on a clip tagged ``stationary`` every one is false;
- with synthetic truth (truth.csv: per-frame yaw and pitch), the clip's true motions
  (:func:`true_motions`): a fired intent *hits* a motion of its family and direction when it
  fires between the motion's start and ``late_s`` after its end; recall = motions hit / motions,
  and a fired intent that hits none is false. Motions that start while the runtime still learns
  the user's neutral pose (the policy's ``neutral_seconds``, the chair stopped) are not counted:
  the user is asked to hold still then.

Clips tagged ``stationary`` have no intended motion (the synthetic "leaves" clips turn the head as
the body leaves the view: those turns are not intents), so all their fired intents are false.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from wheelintent.core.decision import ANGLE_FAMILIES
from wheelintent.core.intents import DIRECTION, SPEED
from wheelintent.dataset import Dataset, DatasetError, load_datasets
from wheelintent.dataset.truth import TruthError, read_truth_angles, read_truth_visible
from wheelintent.errors import CliError
from wheelintent.runtime.bundle import Bundle, BundleError, load_bundle
from wheelintent.runtime.capture import CaptureError, open_video
from wheelintent.runtime.cli import default_bundle
from wheelintent.runtime.loop import Runtime, run
from wheelintent.runtime.recogniser import OnnxRecogniser
from wheelintent.runtime.safety import Command
from wheelintent.runtime.trust import Trust, TrustError

#: (family, sign of the angle change) -> the command word it asks for (direction for rotation, speed
#: for
#: vertical): that of the away motion to the side a positive / negative change moves to
#: (core.decision,
#: core.intents); the fired commands are compared with it
SIGN_COMMAND = {
    (fam, sign): (DIRECTION if fam == "rotation" else SPEED)[
        ANGLE_FAMILIES[fam]["away"][ANGLE_FAMILIES[fam]["sides"][k]]
    ]
    for fam in ANGLE_FAMILIES
    for k, sign in ((0, 1), (1, -1))
}
_AXIS = {"rotation": 0, "vertical": 1}


class ClipRunError(ValueError):
    """Clips that cannot be evaluated (no clips.csv rows, an unreadable video): the message names
    it."""


@dataclass(frozen=True)
class Motion:
    """One true head motion of a clip: its family, what it asks for, when (s), and by how much
    (degrees)."""

    family: str
    intent: str
    t0: float
    t1: float
    degrees: float


def true_motions(
    angles: np.ndarray, rate: float, speed_deg_s: float = 8.0, min_deg: float = 5.0, smooth: int = 5
) -> list[Motion]:
    """The motions in per-frame (yaw, pitch) truth: runs faster than speed_deg_s, moving at least
    min_deg.

    The angle is smoothed by a ``smooth``-frame moving average (breathing, sway and talking are
    slower or smaller); a run is a maximal stretch of frames whose speed exceeds ``speed_deg_s``
    with one sign; runs moving less than ``min_deg`` in all are dropped.
    """
    a = np.asarray(angles, np.float64)
    if a.ndim != 2 or a.shape[1] != 2:
        raise ValueError(f"true_motions: angles must be (n, 2) yaw/pitch, got {a.shape}")
    if rate <= 0:
        raise ValueError(f"true_motions: frame rate {rate} must be positive")
    out: list[Motion] = []
    if len(a) < 3:
        return out
    k = max(1, min(int(smooth), len(a)))
    kernel = np.ones(k) / k
    for family, j in _AXIS.items():
        s = np.convolve(
            np.pad(a[:, j], (k // 2, k - 1 - k // 2), mode="edge"), kernel, mode="valid"
        )
        v = np.gradient(s) * rate
        sign = np.where(v > speed_deg_s, 1, np.where(v < -speed_deg_s, -1, 0))
        i = 0
        while i < len(sign):
            if sign[i] == 0:
                i += 1
                continue
            e = i
            while e + 1 < len(sign) and sign[e + 1] == sign[i]:
                e += 1
            moved = float(s[e] - s[i])
            if abs(moved) >= min_deg:
                out.append(
                    Motion(family, SIGN_COMMAND[(family, int(sign[i]))], i / rate, e / rate, moved)
                )
            i = e + 1
    return sorted(out, key=lambda m: m.t0)


#: the clip tag -> the family whose intents are wrong on it (None: every intent is wrong; mixed:
#: none is)
WRONG_FAMILY = {"rotation": "vertical", "vertical": "rotation"}
#: a frame whose truth.csv ``visible`` fraction reaches this has the face fully in view
FULLY_IN_VIEW = 0.999


def wrong_family(families: Sequence[str | None], content: str) -> int:
    """Fired intents the clip's tag does not allow: all on a stationary clip, the other family's on
    a one-family clip."""
    if content == "stationary":
        return len(families)
    if content in WRONG_FAMILY:
        return sum(1 for f in families if f != content)
    return 0


class _Recorder:
    """A sink that keeps, per frame, whether a face was observed, and every command that fired."""

    def __init__(self) -> None:
        self.observed: list[bool] = []
        self.events: list[tuple[float, str | None, str | None]] = []
        self.classes: list[str | None] = []

    def window(self, record: dict[str, Any], command: Command, received: float) -> None:
        self.observed.append(bool((record.get("observation") or {}).get("ok")))
        if command.fired:
            raw = record.get("raw") or {}
            fam = raw.get("family")
            self.events.append(
                (float(record["t"]), fam, command.direction if fam == "rotation" else command.speed)
            )
            self.classes.append(command.motion_class)

    def stop(self, reason: str) -> None:
        pass

    def close(self) -> None:
        pass


def score_clip(
    fired: Sequence[tuple[float, str | None, str | None]],
    motions: Sequence[Motion],
    stationary: bool,
    late_s: float = 0.8,
    uncounted: Sequence[Motion] = (),
) -> dict[str, Any]:
    """Hits, misses and false intents of one clip's fired (t, family, intent) against its true
    motions.

    An intent that matches one of the ``uncounted`` motions (begun while the neutral pose was
    learned) is neither a hit nor false.
    """

    def match(ms: Sequence[Motion], t: float, fam: str | None, intent: str | None) -> int | None:
        return next(
            (
                i
                for i, m in enumerate(ms)
                if m.family == fam and m.intent == intent and m.t0 <= t <= m.t1 + late_s
            ),
            None,
        )

    hit: set[int] = set()
    false = skipped = 0
    for t, fam, intent in fired:
        got = None if stationary else match(motions, t, fam, intent)
        if got is not None:
            hit.add(got)
        elif not stationary and match(uncounted, t, fam, intent) is not None:
            skipped += 1
        else:
            false += 1
    n = 0 if stationary else len(motions)
    return {
        "fired": len(fired),
        "false": false,
        "of_uncounted_motions": skipped,
        "motions": n,
        "hit": len(hit) if n else 0,
    }


def skin_calibration_seconds(bundle: Bundle) -> float:
    """Seconds of the hand stage's skin calibration box at start-up (0 when the bundle has none)."""
    calib = (bundle.meta["stage"].get("params") or {}).get("calibration") or {}
    return float(calib.get("seconds", 0.0)) if calib.get("enabled") else 0.0


def run_clip(bundle: Bundle, path: str | Path) -> tuple[_Recorder, float, int]:
    """One clip through the runtime loop as ``wheelintent run --source CLIP`` runs it: (records,
    rate, frames)."""
    try:
        source = open_video(path)
    except CaptureError as exc:
        raise ClipRunError(str(exc)) from None
    rec = _Recorder()
    rt = Runtime(OnnxRecogniser(bundle), [rec], source_rate=source.frame_rate)
    try:
        summary = run(rt, source, watchdog=False)
    finally:
        source.close()
    return rec, source.frame_rate, summary.frames


def _observed(rec: _Recorder, visible: list[float | None]) -> dict[str, Any]:
    """Share of frames with a face observed, and among the frames with the face fully in view (if
    known)."""
    n = len(rec.observed)
    out: dict[str, Any] = {
        "observed_frames": sum(rec.observed),
        "observed_share": sum(rec.observed) / n if n else None,
        "in_view_frames": None,
        "observed_in_view": None,
        "observed_in_view_share": None,
    }
    if n and all(v is not None for v in visible):
        inview = [o for o, v in zip(rec.observed, visible, strict=True) if v >= FULLY_IN_VIEW]  # type: ignore[operator]
        out.update(
            in_view_frames=len(inview),
            observed_in_view=sum(inview),
            observed_in_view_share=sum(inview) / len(inview) if inview else None,
        )
    return out


def evaluate_clips(
    bundle: Bundle, datasets: Sequence[Dataset], *, late_s: float = 0.8, progress: bool = False
) -> dict[str, Any]:
    """Run the bundle over every head clip of the datasets; per-clip rows and totals per clip
    content."""

    clips = [(ds, c) for ds in datasets for c in ds.clips if c.indicator == bundle.indicator]
    if not clips:
        raise ClipRunError(f"the data holds no {bundle.indicator} clips (clips.csv)")
    rows: list[dict[str, Any]] = []
    try:
        truths = {str(ds.root): read_truth_angles(ds.root) for ds in datasets}
        visibles = {str(ds.root): read_truth_visible(ds.root) for ds in datasets}
    except TruthError as exc:
        raise ClipRunError(str(exc)) from None
    calibrating = float(bundle.policy.get("neutral_seconds", 0.0)) + skin_calibration_seconds(
        bundle
    )
    for ds, clip in clips:
        rec, rate, frames = run_clip(bundle, clip.path)
        resolved = str(Path(clip.path).resolve())
        got = [truths[str(ds.root)].get((resolved, i)) for i in range(frames)]
        has_truth = bool(got) and all(g is not None for g in got)
        motions = true_motions(np.array(got, np.float64), rate) if has_truth else []
        early = [m for m in motions if m.t0 < calibrating]
        motions = [m for m in motions if m.t0 >= calibrating]
        stationary = clip.content == "stationary"
        s = score_clip(rec.events, motions, stationary, late_s, early)
        minutes = frames / rate / 60.0
        rows.append(
            {
                "clip": str(Path(clip.path).name),
                "dataset": ds.name,
                "line": clip.line,
                "subject": clip.subject,
                "content": clip.content,
                "frames": frames,
                "frame_rate": rate,
                "minutes": minutes,
                **_observed(
                    rec, [visibles[str(ds.root)].get((resolved, i)) for i in range(frames)]
                ),
                "truth": has_truth,
                **s,
                "wrong_family": wrong_family([f for _, f, _ in rec.events], clip.content),
                "motions_while_calibrating": len(early),
                "fired_per_min": s["fired"] / minutes if minutes else 0.0,
                "intents": [
                    {"t": round(t, 2), "family": f, "intent": i, "motion_class": c}
                    for (t, f, i), c in zip(rec.events, rec.classes, strict=True)
                ],
                "true_motions": [
                    {
                        "family": m.family,
                        "intent": m.intent,
                        "t0": round(m.t0, 2),
                        "t1": round(m.t1, 2),
                        "degrees": round(m.degrees, 1),
                    }
                    for m in motions
                ],
            }
        )
        if progress:
            r = rows[-1]
            obs = "-" if r["observed_share"] is None else f"{100 * r['observed_share']:.0f}%"
            print(
                f"{r['clip']}: face in {obs} of frames, fired "
                f"{s['fired']} (false {s['false']}, wrong family "
                f"{r['wrong_family']}), motions hit {s['hit']}/{s['motions']}",
                file=sys.stderr,
            )
    return {
        "format": "wheelintent.runtime_clips/2",
        "bundle": str(bundle.root),
        "late_s": late_s,
        "policy": bundle.policy,
        "clips": rows,
        "totals": clip_totals(rows),
    }


def clip_totals(rows: Sequence[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per clip content: clips, minutes, frames observed, fired / false / wrong-family intents,
    recall."""
    totals: dict[str, dict[str, Any]] = {}
    keys = (
        "minutes",
        "frames",
        "observed_frames",
        "fired",
        "false",
        "wrong_family",
        "motions",
        "hit",
    )
    for r in rows:
        t = totals.setdefault(
            r["content"],
            {"clips": 0, **dict.fromkeys(keys, 0), "in_view_frames": 0, "observed_in_view": 0},
        )
        for key in keys:
            t[key] += r[key]
        for key in ("in_view_frames", "observed_in_view"):
            t[key] += r[key] or 0
        t["clips"] += 1
    for t in totals.values():
        t["observed_share"] = t["observed_frames"] / t["frames"] if t["frames"] else None
        t["observed_in_view_share"] = (
            t["observed_in_view"] / t["in_view_frames"] if t["in_view_frames"] else None
        )
        t["fired_per_min"] = t["fired"] / t["minutes"] if t["minutes"] else 0.0
        t["false_per_min"] = t["false"] / t["minutes"] if t["minutes"] else 0.0
        t["recall"] = t["hit"] / t["motions"] if t["motions"] else None
    return totals


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.1f}%"


def clip_markdown(rep: dict[str, Any]) -> list[str]:
    """The clip tables (per content, per clip) as Markdown lines."""
    lines = [
        "| content | clips | minutes | face observed | "
        "face observed, fully in view | fired | fired/min "
        "| wrong family | false | false/min | true motions | hit | recall |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for c, t in sorted(rep["totals"].items()):
        lines.append(
            f"| {c} | {t['clips']} | {t['minutes']:.2f} | {_pct(t['observed_share'])} "
            f"| {_pct(t['observed_in_view_share'])} | {t['fired']} | {t['fired_per_min']:.1f} "
            f"| {t['wrong_family']} | {t['false']} | "
            f"{t['false_per_min']:.1f} | {t['motions']} | {t['hit']} "
            f"| {_pct(t['recall'])} |"
        )
    lines += [
        "",
        "| clip | content | face observed | fired | wrong family | false | hit / motions |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rep["clips"]:
        lines.append(
            f"| {r['clip']} | {r['content']} | {_pct(r['observed_share'])} "
            f"| {r['fired']} | {r['wrong_family']} "
            f"| {r['false']} | {r['hit']} / {r['motions']} |"
        )
    return lines


def render_markdown(rep: dict[str, Any]) -> str:
    """The clip report as a Markdown table per content and one per clip."""
    lines = [
        "# The runtime on long clips",
        "",
        f"Bundle: `{rep['bundle']}`; policy: `{rep['policy']}`",
        "",
        *clip_markdown(rep),
    ]
    return "\n".join(lines) + "\n"


def register(sub: Any) -> None:
    """Add ``wheelintent evaluate-clips``."""
    p = sub.add_parser(
        "evaluate-clips",
        help=(
            "run a bundle as on the chair over every long clip "
            "of labelled data; count fired and false intents"
        ),
        description=(
            "Run the edge runtime (the bundle's ONNX graphs, neutral-pose learning, safety gate "
            "and policy) over every head clip of clips.csv, as on a camera, and report the intents "
            "it fired: per clip, per minute, false ones (every intent on a clip tagged stationary; "
            "with synthetic truth.csv, an intent that matches no true motion of its family and "
            "direction), and the recall of the true motions. Writes OUT/clips_report.json and "
            "clips_report.md."
        ),
    )
    p.add_argument(
        "--bundle", default=None, help="bundle directory (default: the shipped models/head-default)"
    )
    p.add_argument(
        "--data",
        action="append",
        required=True,
        metavar="DIR",
        help="dataset with clips.csv (repeat for several)",
    )
    p.add_argument(
        "--report",
        required=True,
        metavar="OUT_DIR",
        help="directory for clips_report.json and clips_report.md",
    )
    p.add_argument(
        "--late",
        type=float,
        default=0.8,
        help="seconds after a motion's end an intent still counts for it (default 0.8)",
    )
    p.add_argument("--quiet", action="store_true", help="no per-clip lines on stderr")
    p.add_argument(
        "--trusted-key",
        action="append",
        default=[],
        metavar="PUB.pem",
        help="a public key whose signature of the bundle is trusted (as for `wheelintent run`)",
    )
    p.add_argument(
        "--allow-unsigned",
        action="store_true",
        help=(
            "evaluate a bundle no trusted key signed (a "
            "freshly exported one; evaluation drives no chair)"
        ),
    )
    p.set_defaults(func=_evaluate_clips)


def _evaluate_clips(args: Any) -> int:
    root = args.bundle or default_bundle()
    if root is None:
        raise CliError("no --bundle given and the shipped models/head-default is not installed")
    try:
        bundle = load_bundle(
            root, trust=Trust.from_files(args.trusted_key, allow_unsigned=args.allow_unsigned)
        )
    except (BundleError, TrustError) as exc:
        raise CliError(str(exc)) from None
    try:
        datasets = load_datasets(args.data)
    except DatasetError as exc:
        raise CliError(str(exc)) from None
    try:
        rep = evaluate_clips(bundle, datasets, late_s=args.late, progress=not args.quiet)
    except ClipRunError as exc:
        raise CliError(str(exc)) from None
    out = Path(args.report)
    out.mkdir(parents=True, exist_ok=True)
    (out / "clips_report.json").write_text(json.dumps(rep, indent=1), encoding="utf-8")
    (out / "clips_report.md").write_text(render_markdown(rep), encoding="utf-8")
    for c, t in sorted(rep["totals"].items()):
        rec = "-" if t["recall"] is None else f"{100 * t['recall']:.1f}%"
        print(
            f"{c}: {t['clips']} clips, {t['minutes']:.2f} "
            f"min, fired {t['fired']}, false {t['false']} "
            f"({t['false_per_min']:.1f}/min), true motions hit {t['hit']}/{t['motions']} ({rec})"
        )
    print(f"wrote {out}/clips_report.json and clips_report.md")
    return 0
