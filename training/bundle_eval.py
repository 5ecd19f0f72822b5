"""Score an exported bundle exactly as the runtime runs it: windows, single frames, long clips.

``wheelintent evaluate --bundle BUNDLE_DIR --data DIR --report OUT`` (docs/EVALUATION.md says
what each figure means). The bundle is loaded by the runtime's own loader
(``runtime.bundle.load_bundle``: every check and refusal of ``wheelintent run`` applies) and
every image goes through the runtime's classes (``OnnxRecogniser``, ``Runtime`` with the
user's neutral pose and the bundle's safety gate), so that the figures are the chair's:

- **Windows** (sequences.csv): each window fed, with fresh tracking, to a fresh ``Runtime``;
  the answer is its last frame's record. Undecided (the gate refused, no face) counts as wrong.
- **Poses** (frames.csv): each image alone through ``OnnxRecogniser.frame``: faces observed,
  yaw / pitch error where the data gives angles, the pose class relative to the subject's neutral.
- **Clips** (clips.csv): training/runtime_clips.py, the one clip evaluator.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from wheelintent.dataset import (
    FAMILIES,
    LABELS,
    POSES,
    Dataset,
    FrameRecord,
    ImageReadError,
    SequenceRecord,
)
from wheelintent.dataset.io import read_video_frames
from wheelintent.dataset.truth import TruthError, read_truth_cover, read_truth_visible
from wheelintent.progress import open_bar
from wheelintent.runtime.bundle import Bundle, BundleError, load_bundle
from wheelintent.runtime.capture import Frame
from wheelintent.runtime.loop import Runtime
from wheelintent.runtime.neutral import NeutralPose
from wheelintent.runtime.recogniser import OnnxRecogniser
from wheelintent.runtime.safety import Command, Policy
from wheelintent.runtime.trust import Trust
from wheelintent.training import runtime_clips
from wheelintent.training.clip_eval import ClipError, clip_rate
from wheelintent.training.scoring import (
    EvaluationError,
    read_frame_record,
    read_sequence_record,
    score,
)

#: gate actions that take a window's decision (the others refuse it: hold or stop)
ACCEPTED = ("none", "drive")
NEUTRAL_MODES = ("subject", "bundle")
DEFAULT_POSE_THRESHOLD = 8.0


def _task(bundle: Bundle, family: str) -> str:
    """The report's task name of a family: head_rotation, hand_vertical, ... (the bundle's indicator)."""
    return f"{bundle.indicator}_{family}"


#: an evaluation scores a bundle and drives nothing: a bundle fresh from `wheelintent export`, not yet signed,
#: is scored too (every other check of the loader holds), and the report says how it was trusted
EVALUATION_TRUST = Trust(allow_unsigned=True)


def open_bundle(root: str | Path, threads: int = 1) -> tuple[Bundle, OnnxRecogniser]:
    """The bundle through the runtime's own loader and recogniser; a clear error if refused.

    Trust: :data:`EVALUATION_TRUST` (pinned, signed or unsigned; ``bundle.trust`` says which).
    """
    root = Path(root)
    if not (root / "bundle.json").is_file():
        raise EvaluationError(
            f"{root}: holds no bundle.json: not an exported bundle "
            "(`wheelintent export` writes one)"
        )
    try:
        bundle = load_bundle(root, threads=threads, trust=EVALUATION_TRUST)
        return bundle, OnnxRecogniser(bundle)
    except BundleError as exc:
        raise EvaluationError(f"bundle refused: {exc}") from None


class _Last:
    """A sink that keeps the last record the loop sent."""

    record: dict[str, Any] | None = None

    def window(self, record: dict[str, Any], command: Command, received: float) -> None:
        self.record = record

    def stop(self, reason: str) -> None:
        pass

    def close(self) -> None:
        pass


def run_frames(
    recogniser: OnnxRecogniser,
    policy: Policy,
    images: Sequence[np.ndarray],
    rate: float,
    neutral: NeutralPose | None,
    skin: Any = None,
) -> dict[str, Any]:
    """Frames through a fresh Runtime (fresh tracking, no neutral learning); the last record.

    ``neutral``: the user's learned neutral pose (None = the bundle's training centre), what
    ``wheelintent run --neutral-seconds 0 --source FOLDER --fps RATE`` does without one.
    ``skin``: the user's skin calibration for the hand stage (:func:`subject_neutrals` learns it).
    """
    recogniser.recentre()  # a new recording: fresh tracking and, for the landmark stage, a new driver
    if skin is not None:
        recogniser.stage.set_user_skin(
            skin
        )  # the subject's calibration box, learned once (hand stage)
    sink = _Last()
    rt = Runtime(recogniser, [sink], policy=replace(policy, neutral_seconds=0.0), source_rate=rate)
    if neutral is not None:
        # the runtime has no public way to hand it a learned neutral (hook wanted)
        rt.neutral = neutral
    for i, image in enumerate(images):
        rt.process(Frame(i, i / rate, image, "" if image is not None else "unreadable"))
    assert sink.record is not None
    return sink.record


# ---------------------------------------------------------------------------------------------
# the user's neutral pose


def _features(
    recogniser: OnnxRecogniser, images: Sequence[np.ndarray], reset_each: bool, skin: Any = None
) -> list[np.ndarray]:
    """The features of the frames where the face was found (tracking reset per image, or once)."""
    recogniser.recentre()
    if skin is not None:
        recogniser.stage.set_user_skin(skin)
    out = []
    for image in images:
        if reset_each:
            recogniser.recentre()
            if skin is not None:
                recogniser.stage.set_user_skin(skin)
        r = recogniser.frame(image)
        if r.ok and r.features is not None:
            out.append(r.features)
    return out


def learned_neutral(features: Sequence[np.ndarray], rate: float) -> NeutralPose | None:
    """The runtime's NeutralPose learned from exactly these features (None if there are none)."""
    if not features:
        return None
    # labelled still frames, not a live stream: a subject with 1-2 centre frames still gets their
    # median
    n = NeutralPose((len(features) - 0.5) / rate, rate, min_samples=min(3, len(features)))
    for i, f in enumerate(features):
        n.update(f, i / rate)  # source time: the frames as if filmed one after another at ``rate``
    return n if n.value is not None else None


def subject_neutrals(
    recogniser: OnnxRecogniser, datasets: Sequence[Dataset], subjects: Sequence[str], rate: float
) -> dict[str, dict[str, Any]]:
    """Per subject: the NeutralPose from its centre frames, else its centre windows; its source."""
    out: dict[str, dict[str, Any]] = {}
    ind = recogniser.bundle.indicator
    for subj in subjects:
        frames = [
            f
            for ds in datasets
            for f in ds.frames
            if f.subject == subj and f.indicator == ind and f.pose == "centre"
        ]
        images = [read_frame_record(f) for f in frames]
        skin, skin_note = _subject_skin(recogniser, images)
        feats = _features(recogniser, images, reset_each=True, skin=skin)
        source = f"{len(feats)} of {len(frames)} centre frames (frames.csv)"
        if not feats:
            wins = [
                s
                for ds in datasets
                for s in ds.sequences
                if s.subject == subj and s.indicator == ind and s.label == "centre"
            ]
            for w in wins:
                feats += _features(recogniser, read_sequence_record(w), reset_each=False, skin=skin)
            source = f"{len(feats)} frames of {len(wins)} centre windows (sequences.csv)"
        neutral = learned_neutral(feats, rate)
        out[subj] = {
            "neutral": neutral,
            "source": source
            if neutral is not None
            else "the bundle's training centre (no centre frame of the subject with a face)",
        }
        if skin_note is not None:
            out[subj].update(skin=skin, skin_source=skin_note)
    return out


def _subject_skin(
    recogniser: OnnxRecogniser, images: Sequence[np.ndarray]
) -> tuple[Any, str | None]:
    """The hand stage's skin calibration from a subject's centre frames (the hand at rest in the box).

    (None, None) for a stage without calibration; (None, why) when it is refused (the windows are then
    observed with the bundle's fixed skin model, as a chair would not be: it would stay stopped).
    """
    stage = recogniser.stage
    if not getattr(getattr(stage, "calibration", None), "enabled", False):
        return None, None
    usable = [im for im in images if im is not None]
    hists, problem = stage.calibrate_images(usable) if usable else (None, "no centre frames")
    if hists is None:
        return None, f"skin calibration refused: {problem}"
    return hists, f"skin calibrated on {len(usable)} centre frames (frames.csv)"


# ---------------------------------------------------------------------------------------------
# windows


def _video_rate(path: Path, fallback: float | None) -> float:
    try:
        return clip_rate(path, fallback)
    except ClipError as exc:
        raise EvaluationError(str(exc)) from exc


def context_frames(rate: float, nominal: float, size: int, tolerance: float = 0.05) -> int:
    """Frames before a window the runtime needs to resample it at ``nominal`` (0: same rate)."""
    if abs(rate - nominal) <= tolerance * nominal:
        return 0
    return max(0, math.ceil((size - 1) / nominal * rate) - (size - 1) + 1)


def window_images(
    rec: SequenceRecord, ds: Dataset, bundle: Bundle
) -> tuple[list[np.ndarray], float, int]:
    """The images to feed for one window, their rate, and how many of them are held copies.

    A window at another rate than the bundle's spans less time than the runtime's window
    (ten frames at 30 fps: 0.30 s; a 25 fps bundle needs 0.36 s). A ``VIDEO#N`` window gets
    the frames before it from its video; where there are none (an image-file window, or a
    window at the start of its video) the first frame is held for the missing ones, as if
    the head rested there just before the labelled motion (docs/EVALUATION.md).
    """
    first = rec.frames[0]
    if first.index is None:
        rate = float(ds.frame_rate or bundle.frame_rate)
        images = read_sequence_record(rec)
        need, have = context_frames(rate, bundle.frame_rate, bundle.window), 0
    else:
        rate = _video_rate(first.path, ds.frame_rate)
        need = context_frames(rate, bundle.frame_rate, bundle.window)
        have = min(first.index, need)
        idx = list(range(first.index - have, first.index)) + [int(f.index) for f in rec.frames]  # type: ignore[arg-type]
        try:
            images = read_video_frames(first.path, idx)
        except ImageReadError as exc:
            raise EvaluationError(
                f"sequences.csv line {rec.line} ({rec.sequence_id}): {exc}"
            ) from exc
    held = need - have
    return [images[0]] * held + list(images), rate, held


#: a hand over less than this share of the face counts as none (truth.csv hand_cover)
UNCOVERED = 0.05


def _every_frame(rec: SequenceRecord, truth: dict, holds: Callable[[float], bool]) -> bool | None:
    """Whether a truth.csv column ``holds`` in every frame of a window (None: no truth for some frame)."""
    vs = [truth.get((str(f.path.resolve()), f.index)) for f in rec.frames]
    if any(v is None for v in vs):
        return None
    return all(holds(v) for v in vs)


def _in_view(v: float) -> bool:
    return v >= runtime_clips.FULLY_IN_VIEW


def _uncovered(c: float) -> bool:
    return c < UNCOVERED


def window_answer(record: dict[str, Any]) -> tuple[str | None, str | None]:
    """(raw decision, the decision the safety gate took) of a window's record; None = undecided."""
    raw = record.get("raw") or {}
    decided = raw.get("motion_class")
    return decided, decided if record["command"]["action"] in ACCEPTED else None


def score_windows(
    bundle: Bundle,
    recogniser: OnnxRecogniser,
    pairs: Sequence[tuple[Dataset, SequenceRecord]],
    neutrals: dict[str, dict[str, Any]],
    progress: bool = False,
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Per family: 3-intent and 5-class accuracy of the gated (and raw) decision; per-window
    rows."""
    policy = Policy.from_dict(bundle.policy)
    rows: list[dict[str, Any]] = []
    visibles: dict[str, dict] = {}
    covers: dict[str, dict] = {}
    bar = open_bar(len(pairs), "windows", progress)
    for ds, rec in pairs:
        if str(ds.root) not in visibles:
            try:
                visibles[str(ds.root)] = read_truth_visible(ds.root)
                covers[str(ds.root)] = read_truth_cover(ds.root)
            except TruthError as exc:
                raise EvaluationError(str(exc)) from exc
        images, rate, held = window_images(rec, ds, bundle)
        neutral = (neutrals.get(rec.subject) or {}).get("neutral")
        skin = (neutrals.get(rec.subject) or {}).get("skin")
        record = run_frames(recogniser, policy, images, rate, neutral, skin)
        decided, gated = window_answer(record)
        raw = record.get("raw") or {}
        rows.append(
            {
                "sequence_id": rec.sequence_id,
                "dataset": ds.name,
                "subject": rec.subject,
                "family": rec.family,
                "label": rec.label,
                "decided": decided,
                "gated": gated,
                "action": record["command"]["action"],
                "reason": record["reason"],
                "window": record["window"]["reason"] or "ok",
                "confidence": raw.get("confidence"),
                "frame_rate": rate,
                "held_frames": held,
                "in_view": _every_frame(rec, visibles[str(ds.root)], _in_view),
                "uncovered": _every_frame(rec, covers[str(ds.root)], _uncovered),
            }
        )
        bar.update(1)
    bar.close()
    out: dict[str, Any] = {}
    for fam in FAMILIES:
        fr = [r for r in rows if r["family"] == fam]
        if not fr:
            continue
        truth = [r["label"] for r in fr]

        def in_family(p: str | None) -> str | None:
            return p if p in LABELS[fam] else None  # noqa: B023 - used at once

        entry = score(
            "bundle",
            _task(bundle, fam),
            "intent",
            truth,
            [in_family(r["gated"]) for r in fr],
            LABELS[fam],
        )
        raw_entry = score(
            "bundle",
            _task(bundle, fam),
            "intent",
            truth,
            [in_family(r["decided"]) for r in fr],
            LABELS[fam],
        )
        entry["other_family"] = sum(
            1 for r in fr if r["gated"] is not None and r["gated"] not in LABELS[fam]
        )
        entry["undecided"] -= entry["other_family"]
        entry["decision_only"] = {
            "accuracy": raw_entry["accuracy"],
            "intent_accuracy": raw_entry["intent_accuracy"],
            "undecided": raw_entry["undecided"],
        }
        entry["refused_by"] = _count(r["reason"] for r in fr if r["gated"] is None)
        entry["held_windows"] = sum(1 for r in fr if r["held_frames"])

        def subset(sel: list[dict[str, Any]], f: str = fam) -> dict[str, Any]:
            """n and the 3-intent accuracy (None without a window) of a subset of this family's rows."""
            if not sel:
                return {"n": 0, "intent_accuracy": None}
            sc = score(
                "bundle",
                _task(bundle, f),
                "intent",
                [r["label"] for r in sel],
                [in_family(r["gated"]) for r in sel],
                LABELS[f],
            )
            return {"n": len(sel), "intent_accuracy": sc["intent_accuracy"]}

        seen = [r for r in fr if r["in_view"]]
        if any(r["in_view"] is not None for r in fr):
            entry["face_in_view"] = subset(seen)
            bare = [r for r in seen if r.get("uncovered")]
            if bare and any(r.get("uncovered") is not None for r in seen):
                entry["face_in_view"]["no_hand_on_it"] = subset(bare)
        out[fam] = entry
    return out, rows


def _count(items: Any) -> dict[str, int]:
    out: dict[str, int] = {}
    for k in items:
        out[k] = out.get(k, 0) + 1
    return dict(sorted(out.items(), key=lambda kv: -kv[1]))


# ---------------------------------------------------------------------------------------------
# single-frame poses


@dataclass(frozen=True)
class PoseReading:
    """One frames.csv image through the runtime: face observed, estimated yaw / pitch (or NaN)."""

    record: FrameRecord
    dataset: str
    ok: bool
    reason: str
    yaw: float
    pitch: float


def read_poses(
    recogniser: OnnxRecogniser,
    pairs: Sequence[tuple[Dataset, FrameRecord]],
    progress: bool = False,
    skins: dict[str, Any] | None = None,
) -> list[PoseReading]:
    """Every image alone (fresh tracking) through OnnxRecogniser.frame; its yaw / pitch features.

    ``skins``: per subject, the hand stage's skin calibration (:func:`subject_neutrals`).
    """
    names = list(recogniser.bundle.feature_names)
    iy, ip = (names.index(n) if n in names else None for n in ("yaw", "pitch"))
    out = []
    bar = open_bar(len(pairs), "poses", progress)
    for ds, rec in pairs:
        recogniser.recentre()
        skin = (skins or {}).get(rec.subject)
        if skin is not None:
            recogniser.stage.set_user_skin(skin)
        r = recogniser.frame(read_frame_record(rec))
        f = r.features if r.ok else None
        yaw = float(f[iy]) if f is not None and iy is not None else math.nan
        pitch = float(f[ip]) if f is not None and ip is not None else math.nan
        out.append(PoseReading(rec, ds.name, r.ok, r.reason, yaw, pitch))
        bar.update(1)
    bar.close()
    return out


def pose_class(
    yaw: float, pitch: float, neutral: tuple[float, float], threshold: float
) -> str | None:
    """Pose relative to the neutral: centre within ``threshold`` on both axes, else the larger
    axis' side."""
    if not (math.isfinite(yaw) and math.isfinite(pitch)):
        return None
    dy, dp = yaw - neutral[0], pitch - neutral[1]
    if max(abs(dy), abs(dp)) <= threshold:
        return "centre"
    if abs(dy) >= abs(dp):
        return "right" if dy > 0 else "left"
    return "up" if dp > 0 else "down"


def _training_centre(bundle: Bundle) -> tuple[float, float]:
    rules = bundle.meta["decision"]["rules"]
    out = []
    for fam, feat in (("rotation", "yaw"), ("vertical", "pitch")):
        r = rules.get(fam) or {}
        out.append(
            float(r["centre_level"]) if r.get("feature") == feat and "centre_level" in r else 0.0
        )
    return out[0], out[1]


def score_poses(
    bundle: Bundle, readings: Sequence[PoseReading], threshold: float
) -> dict[str, Any]:
    """Face observed, angle errors and pose class (vs the subject's other centre frames), per
    dataset
    and in all."""
    centre = _training_centre(bundle)
    preds = []
    for i, r in enumerate(readings):
        others = [
            (o.yaw, o.pitch)
            for j, o in enumerate(readings)
            if j != i
            and o.record.subject == r.record.subject
            and o.record.pose == "centre"
            and math.isfinite(o.yaw)
            and math.isfinite(o.pitch)
        ]
        neutral = tuple(np.median(np.array(others), axis=0)) if others else centre
        preds.append(pose_class(r.yaw, r.pitch, neutral, threshold))  # type: ignore[arg-type]
    out: dict[str, Any] = {
        "threshold_deg": threshold,
        "measures_angles": "yaw" in bundle.feature_names,
    }
    groups = {"all": list(range(len(readings)))}
    for name in sorted({r.dataset for r in readings}):
        groups[name] = [i for i, r in enumerate(readings) if r.dataset == name]
    for name, idx in groups.items():
        rs = [readings[i] for i in idx]
        g: dict[str, Any] = {
            "n": len(rs),
            "observed": sum(r.ok for r in rs),
            "observed_share": sum(r.ok for r in rs) / len(rs) if rs else None,
            "not_observed": _count(r.reason for r in rs if not r.ok),
        }
        g["pose"] = score(
            "bundle",
            "head_pose",
            "pose",
            [r.record.pose for r in rs],
            [preds[i] for i in idx],
            POSES,
        )
        for axis, col in (("yaw", "yaw_deg"), ("pitch", "pitch_deg")):
            lab = [r for r in rs if getattr(r.record, col) is not None]
            err = np.array(
                [
                    getattr(r, axis) - getattr(r.record, col)
                    for r in lab
                    if math.isfinite(getattr(r, axis))
                ]
            )
            g[f"{axis}_deg"] = {
                "labelled": len(lab),
                "measured": int(err.size),
                "mae": float(np.mean(np.abs(err))) if err.size else None,
                "bias": float(np.mean(err)) if err.size else None,
            }
        out[name] = g
    return out


# ---------------------------------------------------------------------------------------------
# the whole evaluation


def evaluate_bundle(
    bundle: Bundle,
    recogniser: OnnxRecogniser,
    datasets: Sequence[Dataset],
    *,
    neutral: str = "subject",
    pose_threshold: float = DEFAULT_POSE_THRESHOLD,
    late_s: float = 0.8,
    progress: bool = False,
) -> dict[str, Any]:
    """Windows, poses and clips of the datasets through the runtime; the report dictionary."""
    if neutral not in NEUTRAL_MODES:
        raise EvaluationError(f"neutral {neutral!r}: one of {', '.join(NEUTRAL_MODES)}")
    if not pose_threshold > 0:
        raise EvaluationError(f"pose threshold {pose_threshold}: must be > 0 degrees")
    ind = bundle.indicator
    frames = [(ds, f) for ds in datasets for f in ds.frames if f.indicator == ind]
    seqs = [(ds, s) for ds in datasets for s in ds.sequences if s.indicator == ind]
    clips = [c for ds in datasets for c in ds.clips if c.indicator == ind]
    if not (frames or seqs or clips):
        raise EvaluationError(
            f"nothing to evaluate: the data has no {ind} rows in frames.csv, sequences.csv "
            "or clips.csv"
        )
    rep: dict[str, Any] = {
        "format": "wheelintent.bundle_report/1",
        "bundle": str(bundle.root),
        "bundle_trust": bundle.trust.how if bundle.trust else None,
        "bundle_state_sha256": (bundle.meta.get("provenance") or {}).get("state_sha256"),
        "policy": bundle.policy,
        "datasets": [str(d.root) for d in datasets],
        "subjects": sorted({s for d in datasets for s in d.subjects}),
        "neutral": neutral,
        "indicator": ind,
    }
    neutrals: dict[str, dict[str, Any]] = {}
    if seqs:
        subjects = sorted({s.subject for _, s in seqs})
        neutrals = (
            subject_neutrals(recogniser, datasets, subjects, bundle.frame_rate)
            if neutral == "subject"
            else {s: {"neutral": None, "source": "the bundle's training centre"} for s in subjects}
        )
        if (
            neutral != "subject"
        ):  # the hand stage's skin calibration is the user's, whatever the neutral
            for subj in subjects:
                images = [
                    read_frame_record(f)
                    for ds in datasets
                    for f in ds.frames
                    if f.subject == subj and f.indicator == ind and f.pose == "centre"
                ]
                skin, note = _subject_skin(recogniser, images)
                if note is not None:
                    neutrals[subj].update(skin=skin, skin_source=note)
        rep["neutral_sources"] = {s: v["source"] for s, v in neutrals.items()}
        skins = {s: v["skin_source"] for s, v in neutrals.items() if "skin_source" in v}
        if skins:
            rep["skin_sources"] = skins
        rep["windows"], rep["window_rows"] = score_windows(
            bundle, recogniser, seqs, neutrals, progress
        )
        rep["tasks"] = [_task(bundle, fam) for fam in rep["windows"]]
    if frames:
        skins = {s: v["skin"] for s, v in neutrals.items() if v.get("skin") is not None}
        rep["poses"] = score_poses(
            bundle, read_poses(recogniser, frames, progress, skins), pose_threshold
        )
    if clips:
        rep["clips"] = runtime_clips.evaluate_clips(
            bundle, datasets, late_s=late_s, progress=progress
        )
    return rep


def _what(rep: dict[str, Any]) -> str:
    """What the bundle observes: "face" (head bundles) or "hand"."""
    return "hand" if rep.get("indicator") == "hand" else "face"


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.1f}%"


def _deg(x: float | None) -> str:
    return "-" if x is None else f"{x:.1f}"


def _confusion_md(c: dict[str, Any]) -> list[str]:
    """A confusion matrix (rows true, columns decided + none) as Markdown lines."""
    lines = [
        "| true \\ decided | " + " | ".join(c["columns"]) + " |",
        "|" + " --- |" * (len(c["columns"]) + 1),
    ]
    lines += [
        f"| {r} | " + " | ".join(str(v) for v in row) + " |"
        for r, row in zip(c["rows"], c["matrix"], strict=True)
    ]
    return lines


def render_markdown(rep: dict[str, Any]) -> str:
    """report.md of a bundle evaluation."""
    out = [
        "# A bundle scored as the runtime runs it",
        "",
        f"Bundle: `{rep['bundle']}` ({rep.get('bundle_trust') or 'trust unknown'}); policy: `{rep['policy']}`",
        f"Data: {', '.join(f'`{d}`' for d in rep['datasets'])}; {len(rep['subjects'])} subject(s)",
        "",
    ]
    if "windows" in rep:
        out += [
            "## Labelled windows (sequences.csv)",
            "",
            f"Neutral pose: {rep['neutral']}. Undecided (no face, refused by the safety gate) "
            "and the other "
            "family's motions count as wrong. A window shorter than the bundle's (another frame "
            "rate, nothing before it) has its first frame held for the missing time.",
            "",
            "| family | windows | intent, 3 intents | motion, 5 classes | undecided | other family "
            "| decision alone (before the gate), 3 intents |",
            "| --- | --- | --- | --- | --- | --- | --- |",
        ]
        for fam, e in rep["windows"].items():
            out.append(
                f"| {fam} | {e['n']} | **{_pct(e['intent_accuracy'])}** "
                f"| {_pct(e['accuracy'])} | {e['undecided']} "
                f"| {e['other_family']} | {_pct(e['decision_only']['intent_accuracy'])} |"
            )
        for fam, e in rep["windows"].items():
            c = e["intent_confusion"]
            out += ["", f"{fam}, 3 intents (rows true, columns decided):", "", *_confusion_md(c)]
            if e.get("face_in_view"):
                v = e["face_in_view"]
                out += [
                    "",
                    f"Windows with the face (or hand) fully in view in every frame (truth.csv): {v['n']}, "
                    f"intent accuracy **{_pct(v['intent_accuracy'])}**",
                ]
                if v.get("no_hand_on_it"):
                    u = v["no_hand_on_it"]
                    out += [
                        "",
                        f"... of them with no hand over the face (truth.csv hand_cover < {UNCOVERED}): {u['n']}, "
                        f"intent accuracy **{_pct(u['intent_accuracy'])}**",
                    ]
            if e.get("held_windows"):
                out += ["", f"Windows with the first frame held: {e['held_windows']}"]
            if e["refused_by"]:
                out.append("")
                out.append(
                    "Undecided because: "
                    + ", ".join(f"{k} ({v})" for k, v in e["refused_by"].items())
                )
        out.append("")
    if "poses" in rep:
        p = rep["poses"]
        out += [
            "## Single frames (frames.csv)",
            "",
            f"Pose class relative to the subject's other centre frames, threshold "
            f"{p['threshold_deg']:g} degrees; "
            "no face counts as wrong. Angle errors over the frames with a face (degrees).",
            "",
            f"| data | frames | {_what(rep)} observed | pose accuracy | yaw MAE (n) | yaw bias "
            "| pitch MAE (n) | pitch bias |",
            "| --- | --- | --- | --- | --- | --- | --- | --- |",
        ]
        for name, g in p.items():
            if not isinstance(g, dict):
                continue
            y, q = g["yaw_deg"], g["pitch_deg"]
            out.append(
                f"| {name} | {g['n']} | {_pct(g['observed_share'])} "
                f"| {_pct(g['pose']['accuracy'])} "
                f"| {_deg(y['mae'])} ({y['measured']}/{y['labelled']}) | {_deg(y['bias'])} "
                f"| {_deg(q['mae'])} ({q['measured']}/{q['labelled']}) | {_deg(q['bias'])} |"
            )
        for name, g in p.items():
            if isinstance(g, dict) and g["not_observed"]:
                out.append(
                    f"\n{name}: no face because "
                    + ", ".join(f"{k} ({v})" for k, v in g["not_observed"].items())
                )
        out += ["", "Pose classes over all frames (rows true, columns read; none = no face):", ""]
        out += _confusion_md(p["all"]["pose"]["confusion"])
        out.append("")
    if "clips" in rep:
        out += [
            "## Long clips (clips.csv), the runtime loop with neutral learning and the safety gate",
            "",
            *runtime_clips.clip_markdown(rep["clips"]),
            "",
        ]
    return "\n".join(out)


def summary_lines(rep: dict[str, Any]) -> list[str]:
    """The headline figures, one line each."""
    lines = []
    for fam, e in (rep.get("windows") or {}).items():
        lines.append(
            f"windows {fam}: {e['n']}, intent accuracy (3 intents) {_pct(e['intent_accuracy'])}, "
            f"undecided {e['undecided']}, other family {e['other_family']}"
            + (
                f"; fully in view: {e['face_in_view']['n']}, "
                f"{_pct(e['face_in_view']['intent_accuracy'])}"
                if e.get("face_in_view")
                else ""
            )
            + (
                f"; in view, no hand on it: {e['face_in_view']['no_hand_on_it']['n']}, "
                f"{_pct(e['face_in_view']['no_hand_on_it']['intent_accuracy'])}"
                if (e.get("face_in_view") or {}).get("no_hand_on_it")
                else ""
            )
        )
    for name, g in (rep.get("poses") or {}).items():
        if isinstance(g, dict):
            lines.append(
                f"poses {name}: {g['n']} frames, {_what(rep)} observed {_pct(g['observed_share'])}, "
                f"pose accuracy {_pct(g['pose']['accuracy'] if rep['poses'].get('measures_angles') else None)}, "
                f"yaw MAE {_deg(g['yaw_deg']['mae'])}, "
                f"pitch MAE {_deg(g['pitch_deg']['mae'])}"
            )
    for c, t in sorted(((rep.get("clips") or {}).get("totals") or {}).items()):
        lines.append(
            f"clips {c}: {t['clips']}, {_what(rep)} observed {_pct(t['observed_share'])} (fully in view "
            f"{_pct(t['observed_in_view_share'])}), fired "
            f"{t['fired']} ({t['fired_per_min']:.1f}/min), "
            f"wrong family {t['wrong_family']}, recall {_pct(t['recall'])}"
        )
    return lines


def write_report(rep: dict[str, Any], out_dir: str | Path) -> Path:
    """OUT/report.json and OUT/report.md; the path of report.md."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "report.json").write_text(json.dumps(rep, indent=1), encoding="utf-8")
    md = out / "report.md"
    md.write_text(render_markdown(rep), encoding="utf-8")
    return md
