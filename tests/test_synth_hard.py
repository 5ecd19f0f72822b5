"""Tests of the hard synthetic scenes: each hard feature is really in the rendered pixels and labelled."""

from __future__ import annotations

import csv
import hashlib
import io
from pathlib import Path

import cv2
import numpy as np
import pytest
from testkit import video_frames

from wheelintent.core.skin import CHAI_NGAN, classify_pixels
from wheelintent.dataset import load_dataset, read_image, scan_dataset
from wheelintent.progress import LineBar
from wheelintent.synth import SceneConfig, generate_dataset, make_subject, render_head
from wheelintent.synth.generate import _frame
from wheelintent.synth.hard import Events, Style, draw_events, streaks, styled_scene
from wheelintent.synth.head_render import Expression
from wheelintent.synth.motion import clip_track, window_track
from wheelintent.synth.scene import SKIN_BACKDROPS, background

SIZE = (288, 384)


# renders or trains on synthetic data: the full suite (CI) runs it, the fast lane skips it
pytestmark = pytest.mark.slow


def _rows(path: Path) -> list[dict]:
    with path.open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _skin_share(bgr: np.ndarray) -> float:
    """Share of pixels that the Chai-Ngan YCrCb rule (core/skin.py) takes for skin."""
    return float(classify_pixels(bgr.reshape(-1, 3), "ycrcb_rule", CHAI_NGAN).mean())


@pytest.fixture(scope="module")
def hard_set(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("hard") / "set"
    return generate_dataset(
        out,
        "head",
        subjects=2,
        seed=7,
        frames_per_pose=2,
        sequences_per_class=1,
        clips=3,
        clip_seconds=2.0,
        size=SIZE,
        scene="hard",
    )


def test_hard_set_passes_the_checker_and_labels_every_recording(hard_set: Path) -> None:
    ds, problems = scan_dataset(hard_set)
    assert problems == [] and ds is not None
    scenes = _rows(hard_set / "scenes.csv")
    assert len(scenes) == len(ds.frames) + len(ds.sequences) + len(ds.clips)
    assert {r["scene"] for r in scenes} == {"hard"}
    truth = _rows(hard_set / "truth.csv")
    assert len(truth) == len(ds.frames) + 10 * len(ds.sequences) + 3 * 2 * 50
    # the hard features all occur in a hard set
    assert {r["backdrop"] for r in scenes} - {"room"}
    assert {r["framing"] for r in scenes} == {"chair", "selfie"}
    assert {r["background_person"] for r in scenes} >= {"none", "still"}
    assert "1" in {r["hand_on_face"] for r in scenes}
    assert "partial" in {r["placement"] for r in scenes}
    assert any(float(r["in_view"]) < 0.95 for r in truth if r["in_view"])
    assert any(float(r["streak_px"]) > 1.0 for r in truth)


def test_same_arguments_same_bytes_in_hard_scenes(tmp_path: Path) -> None:
    kw = dict(
        subjects=1,
        frames_per_pose=1,
        sequences_per_class=0,
        clips=1,
        clip_seconds=0.4,
        size=(192, 256),
        scene="hard",
    )

    def digest(root: Path) -> dict[str, str]:
        return {
            str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*"))
            if p.is_file()
        }

    assert digest(generate_dataset(tmp_path / "a", "head", seed=3, **kw)) == digest(
        generate_dataset(tmp_path / "b", "head", seed=3, **kw)
    )


def test_plain_scenes_hold_no_hard_feature(tmp_path: Path) -> None:
    out = generate_dataset(
        tmp_path / "plain",
        "head",
        subjects=1,
        seed=3,
        frames_per_pose=1,
        sequences_per_class=1,
        clips=1,
        clip_seconds=0.8,
        size=(192, 256),
    )
    scenes = _rows(out / "scenes.csv")
    assert {
        (
            r["scene"],
            r["backdrop"],
            r["framing"],
            r["placement"],
            r["background_person"],
            r["hand_on_face"],
        )
        for r in scenes
    } == {("plain", "room", "chair", "centre", "none", "0")}
    truth = _rows(out / "truth.csv")
    assert all(
        r["bg_box_x"] == "" and float(r["hand_cover"]) == 0 and float(r["gain"]) == 1 for r in truth
    )


@pytest.mark.parametrize("name", sorted(SKIN_BACKDROPS))
def test_skin_coloured_backdrops_are_skin_to_the_skin_rule(name: str) -> None:
    rng = np.random.default_rng(SKIN_BACKDROPS[name][0])
    shares = []
    for _ in range(3):
        scene = SceneConfig.random(rng, SIZE).with_(backdrop=name)
        shares.append(_skin_share(background(scene)))
    # the room is mostly wall, and the wall is skin-coloured to the YCrCb rule under any light
    assert min(shares) > 0.5, (
        f"{name}: only {min(shares):.0%} of the room is skin to the YCrCb rule"
    )
    plain = SceneConfig.random(rng, SIZE)
    assert _skin_share(background(plain)) < 0.1


def test_backdrop_pixels_of_a_rendered_hard_frame_are_skin(hard_set: Path) -> None:
    scenes = {r["ref"]: r for r in _rows(hard_set / "scenes.csv")}
    truth = {r["ref"]: r for r in _rows(hard_set / "truth.csv")}
    checked = 0
    for ref, sc in scenes.items():
        if sc["kind"] != "frame" or sc["backdrop"] == "room" or sc["background_person"] != "none":
            continue
        img = read_image(hard_set / ref)
        t = truth[ref]
        keep = np.ones(img.shape[:2], bool)
        x, y, w, h = (int(t[k]) for k in ("box_x", "box_y", "box_w", "box_h"))
        keep[:, max(0, x - w // 2) : x + w + w // 2] = False  # the head, neck and shoulders
        keep[y + h :, :] = False
        if keep.sum() < 500:
            continue
        assert _skin_share(img[keep]) > 0.4, (
            f"{ref}: backdrop {sc['backdrop']} is not skin-like in the frame"
        )
        checked += 1
    assert checked >= 2


def test_sand_shirt_is_skin_to_the_skin_rule() -> None:
    s = make_subject(0, 0)
    base = SceneConfig(size=SIZE, noise_sigma=0.0)
    sc = styled_scene(base, Style(mode="hard", sand_shirt=True), np.random.default_rng(0), s)
    img, t = render_head(s, 0.0, 0.0, sc, np.random.default_rng(0), noise=False)
    plain, _ = render_head(s, 0.0, 0.0, base, np.random.default_rng(0), noise=False)
    assert t.box is not None
    x, y, w, h = t.box
    band = (slice(SIZE[0] - 12, SIZE[0]), slice(x, x + w))  # the shirt below the neck
    assert _skin_share(img[band]) > 0.8
    assert _skin_share(plain[band]) < 0.2


def _head_pixels(s, scene: SceneConfig, yaw: float = 0.0) -> tuple[np.ndarray, object]:
    """Pixels where the rendered subject differs from the empty room, and the truth."""
    img, t = render_head(s, yaw, 0.0, scene, np.random.default_rng(0), noise=False)
    room = background(scene)
    return np.abs(img.astype(int) - room.astype(int)).sum(axis=2) > 30, t


def test_selfie_framing_puts_a_big_face_low_in_the_frame() -> None:
    for size in ((1280, 720), (360, 640)):
        for seed in range(3):
            s = make_subject(seed, 1)
            rng = np.random.default_rng(seed)
            sc = styled_scene(
                SceneConfig.random(rng, size), Style(mode="hard", framing="selfie"), rng, s
            )
            _, t = render_head(
                s, 0.0, 0.0, sc.with_(noise_sigma=0.0), np.random.default_rng(0), noise=False
            )
            assert t.face_box is not None
            fx, fy, fw, fh = t.face_box
            assert 0.35 <= fw / size[1] <= 0.65, f"face {fw / size[1]:.0%} of the width"
            assert 0.75 * size[0] <= fy + fh <= 1.02 * size[0], (
                f"chin at {(fy + fh) / size[0]:.0%} of the height"
            )


def test_partial_view_label_matches_the_pixels() -> None:
    s = make_subject(2, 0)
    base = SceneConfig(size=SIZE, noise_sigma=0.0)
    for seed in range(4):
        rng = np.random.default_rng(seed)
        sc = styled_scene(base, Style(mode="hard", placement="partial"), rng, s)
        px, t = _head_pixels(s, sc)
        assert t.face_box is not None
        fx, _, fw, _ = t.face_box
        assert 0.5 < t.in_view < 0.9, f"in_view {t.in_view:.2f}"
        side = 0 if fx < 0 else SIZE[1] - 1  # the edge the face box crosses
        assert fx < 0 or fx + fw > SIZE[1]
        assert px[:, side].sum() > 10, (
            "the label says the face leaves the frame but no head pixel is at that edge"
        )
        # the fraction of the face box in view is what the label says
        inside = (min(fx + fw, SIZE[1]) - max(fx, 0)) / fw
        assert abs(inside - t.in_view) < 0.02
    px, t = _head_pixels(s, base)
    assert t.in_view == 1.0 and px[:, 0].sum() == 0 and px[:, -1].sum() == 0


def test_off_centre_faces_are_off_centre() -> None:
    s = make_subject(1, 0)
    base = SceneConfig(size=SIZE, noise_sigma=0.0)
    offs = []
    for seed in range(4):
        sc = styled_scene(
            base, Style(mode="hard", placement="offcentre"), np.random.default_rng(seed), s
        )
        _, t = render_head(s, 0.0, 0.0, sc, np.random.default_rng(0), noise=False)
        assert t.face_box is not None and t.in_view == 1.0
        offs.append(abs(t.face_box[0] + t.face_box[2] / 2 - SIZE[1] / 2) / SIZE[1])
    assert min(offs) > 0.12


def _events_with_person(kind: str, t: np.ndarray, scene: SceneConfig) -> Events:
    for seed in range(200):
        ev = draw_events(np.random.default_rng(seed), "hard", t, scene, 0)
        if ev.person == kind:
            return ev
    raise AssertionError(f"no background person of kind {kind}")


def test_a_second_smaller_head_is_drawn_behind_and_labelled() -> None:
    s = make_subject(0, 0)
    scene = SceneConfig(size=SIZE, noise_sigma=0.0, head_offset_cm=(6.0, 2.0))
    t = np.arange(50) / 25.0
    ev = _events_with_person("still", t, scene)
    ev.person_x_cm[:] = (
        -0.5 * SIZE[1] / 2 / scene.camera.focal * ev.person_scene.distance_cm
    )  # left of the subject
    rng = np.random.default_rng(0)
    ex = Expression()
    alone, t_alone, none = _frame(
        lambda *a: render_head(*a[:5], a[5], noise=False), s, 0.0, 0.0, scene, rng, ex, None, 0
    )
    both, t_both, far = _frame(
        lambda *a: render_head(*a[:5], a[5], noise=False), s, 0.0, 0.0, scene, rng, ex, ev, 0
    )
    assert none is None and far is not None and far.box is not None and t_alone.box is not None
    fx, fy, fw, fh = far.box
    assert fw * fh < 0.5 * t_alone.box[2] * t_alone.box[3]  # smaller: further back
    diff = np.abs(both.astype(int) - alone.astype(int)).sum(axis=2) > 20
    assert diff[fy : fy + fh, fx : fx + fw].mean() > 0.3  # the head is there in the pixels
    assert t_both == t_alone  # and the subject in front is unchanged


def test_a_walking_background_person_crosses_the_view() -> None:
    scene = SceneConfig(size=SIZE)
    t = np.arange(100) / 25.0
    ev = _events_with_person("walks", t, scene)
    x = ev.person_x_cm
    assert np.all(np.diff(x) > 0) or np.all(np.diff(x) < 0)
    half = SIZE[1] / 2 / scene.camera.focal * ev.person_scene.distance_cm
    assert x.max() - x.min() > half


def test_background_person_in_a_set_is_in_truth_and_scenes(hard_set: Path) -> None:
    scenes = {r["ref"]: r for r in _rows(hard_set / "scenes.csv")}
    truth = _rows(hard_set / "truth.csv")
    with_person = 0
    for r in truth:
        ref = r["ref"].split("#")[0]
        unit = scenes.get(ref) or scenes.get(Path(ref).parent.name)
        assert unit is not None, ref
        if unit["background_person"] == "none":
            assert r["bg_box_x"] == "", f"{r['ref']}: a background box where scenes.csv says nobody"
        elif r["bg_box_x"] != "":
            with_person += 1
            assert int(r["bg_box_w"]) < float(r["face_w"])  # a smaller head, further back
    assert with_person > 0


def test_a_hand_on_the_face_covers_it() -> None:
    s = make_subject(3, 0)
    scene = SceneConfig(size=SIZE, noise_sigma=0.0)
    plain, t0 = render_head(s, 0.0, 0.0, scene, np.random.default_rng(0), noise=False)
    for spot in range(4):
        img, t = render_head(
            s,
            0.0,
            0.0,
            scene,
            np.random.default_rng(0),
            Expression(hand=1.0, hand_spot=spot),
            noise=False,
        )
        assert t.hand_cover > 0.08, (
            f"spot {spot}: the hand covers {t.hand_cover:.0%} of the face box"
        )
        x, y, w, h = (int(v) for v in t.face_box)
        diff = np.abs(img.astype(int) - plain.astype(int)).sum(axis=2)[y : y + h, x : x + w] > 20
        assert abs(diff.mean() - t.hand_cover) < 0.15
        # the hand is skin, as skin-like as the face it touches
        assert _skin_share(img[y : y + h, x : x + w][diff]) > 0.5 or s.monk_tone >= 8
    assert t0.hand_cover == 0.0


def test_exposure_steps_change_the_frame_and_are_labelled() -> None:
    s = make_subject(0, 0)
    scene = SceneConfig(size=SIZE, noise_sigma=0.0)
    a, _ = render_head(s, 0.0, 0.0, scene, np.random.default_rng(0), noise=False)
    b, _ = render_head(
        s, 0.0, 0.0, scene, np.random.default_rng(0), Expression(gain=1.5), noise=False
    )
    ratio = float(np.mean((b / 255.0) ** 2.2) / np.mean((a / 255.0) ** 2.2))
    assert 1.3 < ratio < 1.55
    t = np.arange(200) / 25.0
    steps = [draw_events(np.random.default_rng(i), "hard", t, scene, 0).gain for i in range(20)]
    jumps = [np.abs(np.diff(g)).max() for g in steps]
    assert max(jumps) > 0.1 and min(jumps) < 1e-9  # some recordings step, some do not


def test_motion_blur_smears_a_fast_turn() -> None:
    s = make_subject(4, 0)
    scene = SceneConfig(size=SIZE, noise_sigma=0.0)
    tr = window_track("rotation", "centre_to_right", 25.0, np.random.default_rng(1))
    st = streaks(tr, scene, 1 / 30, 25.0)
    i = int(np.argmax(np.abs(st[:, 0])))
    # an own-right turn moves the face to the image's left: a horizontal streak, longer for a longer exposure
    assert st[i, 0] < -1.0 and abs(st[i, 0]) > 3 * abs(st[i, 1])
    assert np.allclose(streaks(tr, scene, 1 / 15, 25.0), 2 * st)
    assert not streaks(tr, scene, 0.0, 25.0).any()
    streak = (8 * float(st[i, 0]), 8 * float(st[i, 1]))  # a dim room: a long exposure
    sharp, t = render_head(s, float(tr.yaw[i]), 0.0, scene, np.random.default_rng(0), noise=False)
    blurred, _ = render_head(
        s,
        float(tr.yaw[i]),
        0.0,
        scene,
        np.random.default_rng(0),
        Expression(streak_px=streak),
        noise=False,
    )
    x, y, w, h = t.box
    g0 = np.abs(
        np.diff(cv2.cvtColor(sharp, cv2.COLOR_BGR2GRAY)[y : y + h, x : x + w].astype(float), axis=1)
    ).mean()
    g1 = np.abs(
        np.diff(
            cv2.cvtColor(blurred, cv2.COLOR_BGR2GRAY)[y : y + h, x : x + w].astype(float), axis=1
        )
    ).mean()
    assert g1 < 0.8 * g0


def test_talking_moves_the_jaw() -> None:
    s = make_subject(5, 0)
    scene = SceneConfig(size=SIZE, noise_sigma=0.0)
    _, shut = render_head(s, 0.0, 0.0, scene, np.random.default_rng(0), noise=False)
    _, open_ = render_head(
        s, 0.0, 0.0, scene, np.random.default_rng(0), Expression(mouth=1.0, jaw=1.0), noise=False
    )
    assert open_.face_box[3] > shut.face_box[3] + 2  # the chin drops


def test_portrait_and_30_fps_clips(tmp_path: Path) -> None:
    out = generate_dataset(
        tmp_path / "phone",
        "head",
        subjects=1,
        seed=4,
        frames_per_pose=0,
        sequences_per_class=0,
        clips=1,
        clip_seconds=0.5,
        frame_rate=30.0,
        size=(1280, 720),
        scene="hard",
    )
    ds = load_dataset(out)
    assert ds.frame_rate == 30.0
    cap = cv2.VideoCapture(str(ds.clips[0].path))
    assert cap.get(cv2.CAP_PROP_FPS) == pytest.approx(30.0)
    cap.release()
    frames = video_frames(ds.clips[0].path)
    assert len(frames) == 15 and frames[0].shape == (1280, 720, 3)


def test_still_heads_have_truth_that_says_still() -> None:
    rng = np.random.default_rng(0)
    still = clip_track("stationary", 8.0, 30.0, rng, talk_prob=1.0)
    assert not still.intended.any()
    assert np.ptp(still.yaw) < 5 and np.ptp(still.pitch) < 5
    moving = clip_track("rotation", 8.0, 30.0, rng)
    assert moving.intended.any() and not moving.intended.all()
    assert not window_track("vertical", "centre", 25.0, rng).intended.any()
    assert window_track("vertical", "centre_to_up", 25.0, rng).intended.any()


def test_stationary_clips_in_a_set_are_still_in_truth(hard_set: Path) -> None:
    ds = load_dataset(hard_set)
    truth = _rows(hard_set / "truth.csv")
    for clip in ds.clips:
        rel = clip.path.relative_to(hard_set).as_posix()
        rows = [r for r in truth if r["ref"].startswith(rel + "#")]
        intended = [int(r["intended"]) for r in rows]
        if clip.content == "stationary":
            assert not any(intended), rel
        else:
            assert any(intended), rel


def test_small_motions_are_drawn_too() -> None:
    from wheelintent.synth.motion import amplitude

    a = np.array([amplitude(np.random.default_rng(i), "rotation") for i in range(200)])
    assert ((a >= 10) & (a <= 20)).mean() > 0.3 and (a > 20).mean() > 0.3


def test_line_progress_bar_without_tqdm() -> None:
    buf = io.StringIO()
    now = [0.0]
    bar = LineBar(100, "synth head", stream=buf, clock=lambda: now[0], every_s=1.0)
    bar.update(10)
    now[0] = 0.5
    bar.update(10)  # too soon: no line
    now[0] = 2.0
    bar.update(30)
    bar.update(50)  # done: always a line
    lines = buf.getvalue().splitlines()
    assert len(lines) == 3
    assert lines[0].startswith("synth head:  10% 10/100 frames")
    assert "about 2 s left" in lines[1] and lines[2].startswith("synth head: 100% 100/100")


def test_bad_scene_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="scene"):
        generate_dataset(tmp_path / "x", "head", scene="dark")
    with pytest.raises(
        ValueError, match="scene"
    ):  # hands take hard scenes (test_synth_hand_scene.py)
        generate_dataset(tmp_path / "y", "hand", scene="dark")
