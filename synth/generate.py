"""Write a synthetic labelled dataset (docs/DATASET.md) plus per-frame ground truth (truth.csv).

Layout of a generated set::

    dataset.json, frames.csv, sequences.csv, clips.csv, truth.csv
    poses/<subject>/<pose>_NNN.jpg          single-frame poses (whole scene, crop empty)
    frames/<sequence_id>/NN.jpg             the 10 frames of each labelled window
    clips/<subject>-NN-<kind>.mp4           long clips (mp4v), tagged in clips.csv

truth.csv has one row per written frame: ``ref`` (the image path, or ``clip.mp4#N``),
subject, indicator, yaw_deg, pitch_deg, the box of the visible head or hand (x, y, w, h;
empty when out of view), the nose tip or middle fingertip (point_x, point_y) and the
visible fraction. Everything is a pure function of the arguments: the same call writes
the same bytes.
"""

from __future__ import annotations

import csv
import json
import shutil
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import cv2
import numpy as np

from wheelintent.dataset import DatasetWriter
from wheelintent.synth.head_render import Expression, Truth, render_head
from wheelintent.synth.motion import (
    CLASSES,
    CLIP_KINDS,
    Track,
    clip_track,
    pose_angles,
    window_track,
)
from wheelintent.synth.scene import SceneConfig, encode_jpeg
from wheelintent.synth.subjects import Subject, make_subject

GENERATOR = "wheelintent.synth"
POSES = ("centre", "left", "right", "up", "down")
TRUTH_COLUMNS = ("ref", "subject", "indicator", "yaw_deg", "pitch_deg", "box_x", "box_y", "box_w", "box_h",
                 "point_x", "point_y", "visible")
VIDEO_FOURCC = "mp4v"
VIDEO_EXT = ".mp4"
#: Clip contents as tagged in clips.csv; a clip where the subject leaves the frame is stationary.
CLIP_CONTENT = {"stationary": "stationary", "rotation": "rotation", "vertical": "vertical",
                "mixed": "mixed", "leaves": "stationary"}

Renderer = Callable[[Subject, float, float, SceneConfig, np.random.Generator, Expression], tuple[np.ndarray, Truth]]


def auto_exposure(scene: SceneConfig, s: Subject) -> SceneConfig:
    """The camera's face-priority auto exposure: brighter for darker skin, a little darker for light skin.

    Scales the light (so the whole frame, background too) by (0.2 / mean skin albedo)^0.3,
    kept within 0.85-1.6.
    """
    f = float(np.clip((0.2 / max(float(np.mean(s.skin)), 1e-3)) ** 0.3, 0.85, 1.6))
    return scene.with_(light_level=scene.light_level * f, ambient_level=scene.ambient_level * f)


def _renderer(indicator: str) -> Renderer:
    """The frame renderer of an indicator."""
    if indicator == "head":
        return lambda s, y, p, sc, rng, ex: render_head(s, y, p, sc, rng, ex)
    if indicator == "hand":
        from wheelintent.synth.hand_render import render_hand
        return lambda s, y, p, sc, rng, ex: render_hand(s, y, p, sc, rng, ex)
    raise ValueError(f"indicator must be 'head' or 'hand', not {indicator!r}")


def _prepare(out: Path) -> None:
    """Make ``out`` ready: empty, or a previous synthetic set that we may overwrite."""
    if out.exists() and not out.is_dir():
        raise ValueError(f"{out}: exists and is not a directory")
    if out.is_dir() and any(out.iterdir()):
        meta = out / "dataset.json"
        ours = False
        if meta.is_file():
            try:
                ours = json.loads(meta.read_text(encoding="utf-8")).get("generator") == GENERATOR
            except ValueError:
                ours = False
        if not ours:
            raise ValueError(f"{out}: directory is not empty and is not a synthetic set; refusing to overwrite")
        for name in ("poses", "frames", "clips"):
            if (out / name).is_dir():
                shutil.rmtree(out / name)
        for name in ("frames.csv", "sequences.csv", "clips.csv", "truth.csv", "dataset.json"):
            (out / name).unlink(missing_ok=True)
    out.mkdir(parents=True, exist_ok=True)


def _truth_row(ref: str, subject: str, indicator: str, tr: Truth) -> dict:
    """One row of truth.csv."""
    box = tr.box or ("", "", "", "")
    pt = tr.point or ("", "")
    return {"ref": ref, "subject": subject, "indicator": indicator, "yaw_deg": f"{tr.yaw_deg:.3f}",
            "pitch_deg": f"{tr.pitch_deg:.3f}", "box_x": box[0], "box_y": box[1], "box_w": box[2], "box_h": box[3],
            "point_x": "" if pt[0] == "" else f"{pt[0]:.2f}", "point_y": "" if pt[1] == "" else f"{pt[1]:.2f}",
            "visible": f"{tr.visible:.3f}"}


def _expr(track: Track, i: int) -> Expression:
    """The face/hand motion of frame ``i`` of a track."""
    return Expression(blink=float(track.blink[i]), mouth=float(track.mouth[i]), roll_deg=float(track.roll[i]),
                      shift_cm=tuple(float(v) for v in track.shift[i]))  # type: ignore[arg-type]


def _progress(total: int, enabled: bool, desc: str):
    """A tqdm bar on stderr, or None when disabled or tqdm is missing."""
    if not enabled:
        return None
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is optional
        return None
    return tqdm(total=total, desc=desc, unit="frame", file=sys.stderr)


def _write_jpeg(path: Path, img: np.ndarray, quality: int) -> None:
    """Write a JPEG file (deterministic bytes), making its folder."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(encode_jpeg(img, quality))


def plan_counts(subjects: int, frames_per_pose: int, sequences_per_class: int, clips: int,
                clip_seconds: float, frame_rate: float) -> int:
    """Number of frames a call will render (for progress bars)."""
    per = (len(POSES) * frames_per_pose + sum(len(v) for v in CLASSES.values()) * sequences_per_class * 10
           + clips * max(1, int(round(clip_seconds * frame_rate))))
    return subjects * per


def generate_dataset(out: Path, indicator: str = "head", subjects: int = 4, seed: int = 0, *,
                     frames_per_pose: int = 20, sequences_per_class: int = 10, clips: int = 2,
                     clip_seconds: float = 8.0, frame_rate: float = 25.0, size: tuple[int, int] = (576, 768),
                     subject_offset: int = 0, progress: bool = False) -> Path:
    """Render a synthetic labelled dataset into ``out`` and return ``out``.

    Subjects are numbered ``subject_offset .. subject_offset + subjects - 1`` (ids
    ``synth-<indicator>-sNNN``), so two calls with disjoint ranges give disjoint people.
    """
    out = Path(out)
    if indicator not in ("head", "hand"):
        raise ValueError(f"indicator must be 'head' or 'hand', not {indicator!r}")
    for name, v in (("subjects", subjects), ("frames_per_pose", frames_per_pose),
                    ("sequences_per_class", sequences_per_class), ("clips", clips), ("subject_offset", subject_offset)):
        if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < 0:
            raise ValueError(f"{name} must be a non-negative integer, not {v!r}")
    if subjects < 1:
        raise ValueError("subjects must be at least 1")
    if not frame_rate > 0 or not np.isfinite(frame_rate):
        raise ValueError(f"frame_rate must be a positive number, not {frame_rate!r}")
    if clips and not clip_seconds > 0:
        raise ValueError(f"clip_seconds must be positive, not {clip_seconds!r}")
    h, w = (int(v) for v in size)
    if h < 96 or w < 128:
        raise ValueError(f"size {size!r} is too small (at least 96x128)")
    if h % 2 or w % 2:
        raise ValueError(f"size {size!r}: height and width must be even (the clips' video codec needs it)")
    if frames_per_pose == 0 and sequences_per_class == 0 and clips == 0:
        raise ValueError("nothing to write: frames_per_pose, sequences_per_class and clips are all 0")
    render = _renderer(indicator)
    _prepare(out)
    writer = DatasetWriter(
        out, name=f"synth-{indicator}-seed{seed}", source=f"{GENERATOR}: rendered 3-D {indicator} scenes",
        license="CC0-1.0 (synthetic, generated by the project)", frame_rate=float(frame_rate),
        generator=GENERATOR, seed=int(seed), indicator=indicator, size=[h, w],
        angle_convention="yaw_deg > 0: turned to the subject's own right (nose to the image's left); "
                         "pitch_deg > 0: facing up",
        notes=["truth.csv: per-frame yaw/pitch, box of the visible head or hand, nose tip or middle "
               "fingertip position, visible fraction",
               "clips whose name holds 'leaves': the subject leaves the frame and comes back, no intended motion"],
    )
    truth: list[dict] = []
    total = plan_counts(subjects, frames_per_pose, sequences_per_class, clips, clip_seconds, frame_rate)
    bar = _progress(total, progress, f"synth {indicator}")
    try:
        for k in range(subject_offset, subject_offset + subjects):
            for n in _subject(out, writer, truth, render, indicator, k, seed, frames_per_pose,
                              sequences_per_class, clips, clip_seconds, frame_rate, (h, w)):
                if bar is not None:
                    bar.update(n)
    finally:
        if bar is not None:
            bar.close()
    writer.close()
    with (out / "truth.csv").open("w", newline="", encoding="utf-8") as fh:
        wr = csv.DictWriter(fh, fieldnames=list(TRUTH_COLUMNS), lineterminator="\n")
        wr.writeheader()
        wr.writerows(truth)
    return out


def _subject(out: Path, writer: DatasetWriter, truth: list[dict], render: Renderer, indicator: str, k: int,
             seed: int, frames_per_pose: int, sequences_per_class: int, clips: int, clip_seconds: float,
             frame_rate: float, size: tuple[int, int]) -> Iterator[int]:
    """Render everything of subject ``k``; yields the number of frames rendered as it goes."""
    s = make_subject(k, seed, indicator)
    sid = s.subject_id
    code = 1 if indicator == "head" else 2
    rng = np.random.default_rng([seed, k, code, 1])
    sessions = [auto_exposure(SceneConfig.random(rng, size, indicator), s) for _ in range(2)]
    # single-frame poses
    for pose in POSES:
        for j in range(frames_per_pose):
            r = np.random.default_rng([seed, k, code, 2, POSES.index(pose), j])
            scene = sessions[j % 2]
            yaw, pitch = pose_angles(pose, r)
            tr = window_track("rotation", "centre", frame_rate, r, s.sway_deg * 0.3, s.blink_rate, s.talk_prob)
            ex = _expr(tr, int(r.integers(10)))
            img, t = render(s, yaw, pitch, scene, r, ex)
            rel = f"poses/{sid}/{pose}_{j:03d}.jpg"
            _write_jpeg(out / rel, img, scene.jpeg_quality)
            writer.add_frame(rel, sid, indicator, pose, yaw_deg=t.yaw_deg, pitch_deg=t.pitch_deg)
            truth.append(_truth_row(rel, sid, indicator, t))
        yield frames_per_pose
    # labelled 10-frame windows
    for fi, (family, labels) in enumerate(CLASSES.items()):
        for li, label in enumerate(labels):
            for j in range(sequences_per_class):
                r = np.random.default_rng([seed, k, code, 3, fi, li, j])
                scene = sessions[int(r.integers(2))]
                tr = window_track(family, label, frame_rate, r, s.sway_deg, s.blink_rate, s.talk_prob)
                seq_id = f"{sid}-{family}-{label}-{j:03d}"
                paths = []
                for i in range(len(tr.t)):
                    img, t = render(s, float(tr.yaw[i]), float(tr.pitch[i]), scene, r, _expr(tr, i))
                    rel = f"frames/{seq_id}/{i:02d}.jpg"
                    _write_jpeg(out / rel, img, scene.jpeg_quality)
                    paths.append(rel)
                    truth.append(_truth_row(rel, sid, indicator, t))
                writer.add_sequence(seq_id, sid, indicator, family, label, paths)
                yield len(tr.t)
    # long clips
    for c in range(clips):
        r = np.random.default_rng([seed, k, code, 4, c])
        kind = CLIP_KINDS[(k * max(clips, 1) + c) % len(CLIP_KINDS)]
        scene = auto_exposure(SceneConfig.random(r, size, indicator), s)
        tr = clip_track(kind, clip_seconds, frame_rate, r, s.sway_deg, s.blink_rate, s.talk_prob)
        rel = f"clips/{sid}-{c:02d}-{kind}{VIDEO_EXT}"
        (out / "clips").mkdir(parents=True, exist_ok=True)
        vw = cv2.VideoWriter(str(out / rel), cv2.VideoWriter_fourcc(*VIDEO_FOURCC), float(frame_rate),
                             (size[1], size[0]))
        if not vw.isOpened():
            raise RuntimeError(f"{out / rel}: OpenCV cannot write {VIDEO_FOURCC} video here")
        try:
            for i in range(len(tr.t)):
                img, t = render(s, float(tr.yaw[i]), float(tr.pitch[i]), scene, r, _expr(tr, i))
                vw.write(img)
                truth.append(_truth_row(f"{rel}#{i}", sid, indicator, t))
        finally:
            vw.release()
        writer.add_clip(rel, sid, indicator, CLIP_CONTENT[kind])
        yield len(tr.t)
