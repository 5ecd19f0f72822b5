"""Tests of the synthetic head generator: determinism, format, labels that are true, variety."""

from __future__ import annotations

import csv
import hashlib
from pathlib import Path

import cv2
import numpy as np
import pytest
from testkit import video_frames

from wheelintent.dataset import LABELS, load_dataset, read_image, scan_dataset
from wheelintent.synth import SceneConfig, generate_dataset, make_subject, render_head
from wheelintent.synth.scene import background, is_skin_like
from wheelintent.synth.subjects import MONK_SCALE

SIZE = (288, 384)


# renders or trains on synthetic data: the full suite (CI) runs it, the fast lane skips it
pytestmark = pytest.mark.slow


def _truth(root: Path) -> dict[str, dict]:
    with (root / "truth.csv").open(newline="", encoding="utf-8") as fh:
        return {r["ref"]: r for r in csv.DictReader(fh)}


def _digest(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


@pytest.fixture(scope="module")
def small_set(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("synth") / "set"
    return generate_dataset(
        out,
        "head",
        subjects=2,
        seed=5,
        frames_per_pose=3,
        sequences_per_class=2,
        clips=1,
        clip_seconds=1.2,
        size=SIZE,
    )


def test_set_passes_the_checker_and_has_every_class(small_set: Path) -> None:
    ds, problems = scan_dataset(small_set)
    assert problems == []
    assert ds is not None
    assert len(ds.frames) == 2 * 5 * 3
    assert {(s.family, s.label) for s in ds.sequences} == {
        (f, lab) for f, labs in LABELS.items() for lab in labs
    }
    assert all(len(s.frames) == 10 for s in ds.sequences)
    assert {f.pose for f in ds.frames} == {"centre", "left", "right", "up", "down"}
    assert len(ds.clips) == 2
    assert ds.frame_rate == 25.0
    assert read_image(ds.frames[0].path).shape == (*SIZE, 3)
    assert all(f.crop is None for f in ds.frames)
    # one truth row per rendered frame
    truth = _truth(small_set)
    assert len(truth) == len(ds.frames) + 10 * len(ds.sequences) + 2 * 30


def test_same_seed_same_bytes_other_seed_other_bytes(tmp_path: Path) -> None:
    kw = dict(
        subjects=1,
        frames_per_pose=1,
        sequences_per_class=1,
        clips=1,
        clip_seconds=0.4,
        size=(192, 256),
    )
    a = _digest(generate_dataset(tmp_path / "a", "head", seed=11, **kw))
    b = _digest(generate_dataset(tmp_path / "b", "head", seed=11, **kw))
    c = _digest(generate_dataset(tmp_path / "c", "head", seed=12, **kw))
    assert a == b
    assert a.keys() == c.keys()
    images = [k for k in a if k.endswith(".jpg")]
    assert sum(a[k] != c[k] for k in images) == len(images)


def _dark_feature_offset(grey: np.ndarray, box: tuple[int, int, int, int]) -> float:
    """Horizontal centroid of the face's dark features (eyes, brows, nostrils, mouth) from the box centre.

    Pixels darker than their blurred surroundings, in the eyes-to-mouth band of the head box,
    weighted by how much darker; in box widths, negative = towards the image's left.
    """
    x, y, w, h = box
    band = grey[y + int(0.38 * h) : y + int(0.72 * h), x + int(0.2 * w) : x + int(0.8 * w)].astype(
        np.float32
    )
    dark = np.clip(cv2.GaussianBlur(band, (0, 0), 6) - band - 4, 0, None)
    cols = np.arange(band.shape[1])[None, :]
    cx = float((dark * cols).sum() / max(float(dark.sum()), 1e-6))
    return (cx - band.shape[1] / 2) / band.shape[1]


def test_turned_heads_show_the_nose_on_the_labelled_side(small_set: Path) -> None:
    ds = load_dataset(small_set)
    truth = _truth(small_set)
    checked = 0
    img_ok = 0
    shifts: list[float] = []
    for fr in ds.frames:
        rel = fr.path.relative_to(small_set).as_posix()
        t = truth[rel]
        bx, bw = float(t["box_x"]), float(t["box_w"])
        nose_rel = (float(t["point_x"]) - (bx + bw / 2)) / bw
        if fr.pose == "right":
            assert fr.yaw_deg is not None and fr.yaw_deg >= 12
            assert nose_rel < -0.05, (
                f"{rel}: nose at {nose_rel:+.2f} of the box, not left of centre"
            )
        elif fr.pose == "left":
            assert fr.yaw_deg is not None and fr.yaw_deg <= -12
            assert nose_rel > 0.05, (
                f"{rel}: nose at {nose_rel:+.2f} of the box, not right of centre"
            )
        else:
            continue
        checked += 1
        grey = cv2.cvtColor(read_image(fr.path), cv2.COLOR_BGR2GRAY)
        box = tuple(int(t[k]) for k in ("box_x", "box_y", "box_w", "box_h"))
        off = _dark_feature_offset(grey, box)  # type: ignore[arg-type]
        img_ok += (off < 0) if fr.pose == "right" else (off > 0)
        shifts.append(-off if fr.pose == "right" else off)
    assert checked == 2 * 2 * 3
    # from the pixels alone: the eyes, nostrils and mouth sit on the side the label says
    assert img_ok >= 0.75 * checked, (
        f"features on the labelled side in only {img_ok}/{checked} frames"
    )
    assert float(np.mean(shifts)) > 0.03


def test_pitch_up_moves_the_nose_up(small_set: Path) -> None:
    ds = load_dataset(small_set)
    truth = _truth(small_set)
    rel_y: dict[str, list[float]] = {"up": [], "down": [], "centre": []}
    for fr in ds.frames:
        if fr.pose in rel_y:
            t = truth[fr.path.relative_to(small_set).as_posix()]
            rel_y[fr.pose].append((float(t["point_y"]) - float(t["box_y"])) / float(t["box_h"]))
    assert max(rel_y["up"]) < min(rel_y["centre"])
    assert min(rel_y["down"]) > max(rel_y["centre"])


def test_render_head_left_right_convention() -> None:
    s = make_subject(0, 0)
    scene = SceneConfig(size=SIZE)
    rng = np.random.default_rng(0)
    img0, straight = render_head(s, 0.0, 0.0, scene, rng, noise=False)
    img_r, right = render_head(s, 25.0, 0.0, scene, rng, noise=False)
    img_l, left = render_head(s, -25.0, 0.0, scene, rng, noise=False)
    _, up = render_head(s, 0.0, 20.0, scene, rng)
    assert straight.point and right.point and left.point and up.point and straight.box
    assert right.point[0] < straight.point[0] - 5  # own right turn: nose to the image's left
    assert left.point[0] > straight.point[0] + 5
    assert up.point[1] < straight.point[1] - 5  # facing up: nose higher in the image
    # the pixels agree: the face's dark features move the same way
    grey = [cv2.cvtColor(i, cv2.COLOR_BGR2GRAY) for i in (img_r, img0, img_l)]
    off = [_dark_feature_offset(g, straight.box) for g in grey]
    assert off[0] < off[1] < off[2]


def test_sequence_truth_follows_its_label(small_set: Path) -> None:
    ds = load_dataset(small_set)
    truth = _truth(small_set)
    for seq in ds.sequences:
        key = "yaw_deg" if seq.family == "rotation" else "pitch_deg"
        other = "pitch_deg" if seq.family == "rotation" else "yaw_deg"
        v = np.array(
            [float(truth[f.path.relative_to(small_set).as_posix()][key]) for f in seq.frames]
        )
        o = np.array(
            [float(truth[f.path.relative_to(small_set).as_posix()][other]) for f in seq.frames]
        )
        change = v[-1] - v[0]
        towards = {
            "centre_to_right": 1,
            "centre_to_up": 1,
            "centre_to_left": -1,
            "centre_to_down": -1,
        }
        back = {"right_to_centre": 1, "up_to_centre": 1, "left_to_centre": -1, "down_to_centre": -1}
        if seq.label == "centre":
            assert np.ptp(v) < 5, f"{seq.sequence_id}: a centre window moves {np.ptp(v):.1f} deg"
            assert abs(v).max() < 8
        elif seq.label in towards:
            sgn = towards[seq.label]
            assert sgn * change >= 5, f"{seq.sequence_id}: {key} changes {change:+.1f}"
            assert abs(v[0]) < 8
        else:
            sgn = back[seq.label]
            assert -sgn * change >= 5, f"{seq.sequence_id}: {key} changes {change:+.1f}"
            assert sgn * v[0] > 5
        assert np.ptp(o) < 6, f"{seq.sequence_id}: the other axis moves {np.ptp(o):.1f} deg"
        # smooth: no frame-to-frame jump bigger than a fast human turn allows (~400 deg/s at 25 fps)
        assert np.abs(np.diff(v)).max() < 16


def test_any_frame_rate_works(tmp_path: Path) -> None:
    out = generate_dataset(
        tmp_path / "slow",
        "head",
        subjects=1,
        seed=2,
        frames_per_pose=1,
        sequences_per_class=1,
        clips=1,
        clip_seconds=1.0,
        frame_rate=10.0,
        size=(192, 256),
    )
    ds = load_dataset(out)
    assert ds.frame_rate == 10.0
    cap = cv2.VideoCapture(str(ds.clips[0].path))
    n = 0
    while cap.read()[0]:
        n += 1
    cap.release()
    assert n == 10


def test_clip_video_reads_back_with_its_frame_count(small_set: Path) -> None:
    ds = load_dataset(small_set)
    truth = _truth(small_set)
    for clip in ds.clips:
        rel = clip.path.relative_to(small_set).as_posix()
        frames = video_frames(clip.path)
        assert len(frames) == 30  # 1.2 s at 25 fps
        assert frames[0].shape == (*SIZE, 3)
        assert sum(k.startswith(rel + "#") for k in truth) == 30


def test_subjects_span_dark_to_light_skin(small_set: Path) -> None:
    lum = [float(np.mean(make_subject(i, 0).skin)) for i in range(4)]
    assert len({make_subject(i, 0).monk_tone for i in range(4)}) == 4
    assert max(lum) > 5 * min(lum)
    tones = {make_subject(i, 0).monk_tone for i in range(10)}
    assert tones == set(range(1, len(MONK_SCALE) + 1))
    # and in the rendered pixels: the skin around the nose tip differs strongly between the two subjects
    ds = load_dataset(small_set)
    truth = _truth(small_set)
    med = {}
    for fr in ds.frames:
        if fr.pose != "centre":
            continue
        t = truth[fr.path.relative_to(small_set).as_posix()]
        img = read_image(fr.path)
        x, y, w, h = (int(t[k]) for k in ("box_x", "box_y", "box_w", "box_h"))
        patch = img[y + int(0.55 * h) : y + int(0.7 * h), x + int(0.1 * w) : x + int(0.3 * w)]
        med.setdefault(fr.subject, []).append(float(np.median(patch)))
    values = sorted(np.mean(v) for v in med.values())
    assert values[-1] > values[0] + 40


def test_subject_offset_gives_disjoint_subjects(tmp_path: Path) -> None:
    kw = dict(frames_per_pose=1, sequences_per_class=0, clips=0, size=(192, 256))
    a = load_dataset(generate_dataset(tmp_path / "train", "head", subjects=2, seed=0, **kw))
    b = load_dataset(
        generate_dataset(tmp_path / "test", "head", subjects=2, seed=0, subject_offset=2, **kw)
    )
    assert a.subjects == ["synth-head-s000", "synth-head-s001"]
    assert b.subjects == ["synth-head-s002", "synth-head-s003"]


def test_backgrounds_hold_no_skin_coloured_clutter() -> None:
    from wheelintent.synth.hand_render import _hand_base

    rng = np.random.default_rng(1)
    for i in range(8):
        scene = SceneConfig.random(rng, SIZE, "head" if i % 2 else "hand")
        bg = background(scene) if scene.indicator == "head" else _hand_base(scene)
        lin = (bg[..., ::-1].astype(np.float32) / 255.0) ** 2.2
        frac = float(is_skin_like(lin).mean())
        assert frac < 0.01, f"{frac:.1%} of a background is skin-like"


def test_bad_arguments_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="indicator"):
        generate_dataset(tmp_path / "x", "foot")
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="not empty"):
        generate_dataset(other, "head", subjects=1)
    with pytest.raises(ValueError, match="frame_rate"):
        generate_dataset(tmp_path / "y", "head", frame_rate=0)
    with pytest.raises(ValueError, match="even"):
        generate_dataset(tmp_path / "z", "head", size=(191, 256))
    with pytest.raises(ValueError, match="nothing to write"):
        generate_dataset(tmp_path / "w", "head", frames_per_pose=0, sequences_per_class=0, clips=0)


def test_overwrites_a_previous_synthetic_set(small_set: Path, tmp_path: Path) -> None:
    kw = dict(subjects=1, frames_per_pose=1, sequences_per_class=0, clips=0, size=(192, 256))
    out = generate_dataset(tmp_path / "again", "head", seed=1, **kw)
    generate_dataset(out, "head", seed=2, **kw)
    assert len(load_dataset(out).frames) == 5


def test_contact_sheet_command(small_set: Path, tmp_path: Path) -> None:
    from wheelintent.cli import main

    png = tmp_path / "sheet.png"
    assert (
        main(["contact-sheet", "--data", str(small_set), "--out", str(png), "--width", "800"]) == 0
    )
    sheet = cv2.imread(str(png))
    assert sheet is not None and sheet.shape[1] >= 700
    # ten rows of tiles (one per class) plus a title strip
    tile_h = round((800 - 230) // 10 * SIZE[0] / SIZE[1])
    assert sheet.shape[0] == 40 + 10 * tile_h


def test_synth_command_writes_a_checked_set(tmp_path: Path) -> None:
    from wheelintent.cli import main

    out = tmp_path / "cli"
    assert (
        main(
            [
                "synth",
                "--indicator",
                "head",
                "--subjects",
                "1",
                "--seed",
                "3",
                "--out",
                str(out),
                "--frames-per-pose",
                "1",
                "--sequences-per-class",
                "1",
                "--clips",
                "0",
                "--size",
                "192x256",
            ]
        )
        == 0
    )
    assert main(["data", "check", str(out)]) == 0
    with pytest.raises(SystemExit):
        main(["synth", "--out", str(out), "--size", "bad"])


def test_still_heads_look_alive_but_stay_still() -> None:
    from wheelintent.synth.motion import involuntary

    t = np.arange(250) / 25.0
    tr = involuntary(t, np.random.default_rng(3), sway_deg=1.0, blink_rate=0.4, talk_prob=1.0)
    assert tr.blink.max() > 0.9  # it blinks
    assert tr.mouth.max() > 0.2  # it talks
    assert (
        0.3 < np.ptp(tr.yaw) < 5 and 0.3 < np.ptp(tr.pitch) < 5
    )  # it sways, a few degrees at most


def test_a_leaving_subject_goes_out_of_view() -> None:
    from wheelintent.synth.head_render import Expression
    from wheelintent.synth.motion import clip_track

    tr = clip_track("leaves", 8.0, 25.0, np.random.default_rng(0))
    i = int(np.argmax(np.abs(tr.shift[:, 0])))
    assert abs(tr.shift[i, 0]) > 40
    s = make_subject(1, 0)
    scene = SceneConfig(size=SIZE)
    _, gone = render_head(
        s,
        float(tr.yaw[i]),
        float(tr.pitch[i]),
        scene,
        np.random.default_rng(0),
        Expression(shift_cm=tuple(float(v) for v in tr.shift[i])),
    )  # type: ignore[arg-type]
    _, here = render_head(s, float(tr.yaw[0]), float(tr.pitch[0]), scene, np.random.default_rng(0))
    assert here.visible == 1.0 and here.box is not None
    assert gone.visible < 0.2


def test_cast_shadows_darken_the_side_away_from_a_side_light() -> None:
    s = make_subject(4, 0)
    light = (0.85, 0.25, 0.45)  # from the image's right
    plain = SceneConfig(size=SIZE, light_dir=light, noise_sigma=0.0)
    shadowed = plain.with_(cast_shadows=True)
    img0, t0 = render_head(s, 0.0, 0.0, plain, np.random.default_rng(0), noise=False)
    img1, t1 = render_head(s, 0.0, 0.0, shadowed, np.random.default_rng(0), noise=False)
    assert t0 == t1 and t0.box is not None
    x, y, w, h = t0.box
    diff = img0.astype(int).sum(axis=2) - img1.astype(int).sum(
        axis=2
    )  # > 0 where the shadow darkens
    assert (diff >= -3).all()  # shadows only ever darken
    left = diff[y : y + h, x : x + w // 2].sum()
    right = diff[y : y + h, x + w // 2 : x + w].sum()
    assert left > 2 * max(right, 1)  # the nose and head shade the side away from the light
