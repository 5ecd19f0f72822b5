"""training.jia_hu: Jia and Hu's method (thesis 3.5), original and modified."""

from __future__ import annotations

import numpy as np
import pytest

from wheelintent.training.jia_hu import (
    CascadeAnswer,
    JiaHuObservation,
    JiaHuParams,
    JiaHuRotation,
    JiaHuTracker,
    JiaHuVertical,
    frame_pose,
    largest_margin,
    learn_lambda,
    original_intent,
    rotation_curves,
    score_curve_rule,
    table_3_6,
    vertical_curves,
)
from wheelintent.training.methods import Method

ROT = ("right", "left")
VER = ("up", "down")


# renders or trains on synthetic data: the full suite (CI) runs it, the fast lane skips it
pytestmark = pytest.mark.slow


class _NoseLeftCascade:
    """A stand-in for the profile cascade: fires where a bright blob sits in the left half.

    OpenCV's profile cascade finds faces whose nose points to the image's LEFT edge (checked
    on CMU Faces); this stub does the same with a blob, so the test exercises the flip, the
    mapping of boxes back and the naming of sides, not OpenCV.
    """

    def detectMultiScale3(
        self, img, scaleFactor, minNeighbors, minSize, maxSize, outputRejectLevels
    ):  # noqa: N802
        h, w = img.shape[:2]
        ys, xs = np.nonzero(img > 200)
        if len(xs) == 0 or xs.mean() >= w / 2:
            return (), (), ()
        cx, cy = int(xs.mean()), int(ys.mean())
        s = max(minSize[0], 30)
        rects = np.array([[cx - s // 2 + d, cy - s // 2, s, s] for d in (-1, 0, 1, 2)])
        return rects, np.full(len(rects), 25), np.ones(len(rects))


class _Never:
    def detectMultiScale3(self, img, **kw):  # noqa: N802
        return (), (), ()


def _blob_frame(x: int) -> np.ndarray:
    frame = np.full((288, 384, 3), 60, np.uint8)
    frame[130:150, x - 10 : x + 10] = 250
    return frame


@pytest.mark.parametrize("x, side", [(80, "right"), (300, "left")])
def test_profile_flip_gives_the_subjects_own_side(x: int, side: str) -> None:
    tr = JiaHuTracker(JiaHuParams(), templates=None, cascades=(_Never(), _NoseLeftCascade()))
    obs = tr.step(_blob_frame(x))
    # nose towards the image's left edge = the subject turned to their own right
    assert obs.rotation_pose == side
    hit = obs.right if side == "right" else obs.left
    other = obs.left if side == "right" else obs.right
    assert hit is not None and hit.box is not None and hit.margin == 4
    assert other is not None and other.box is None and other.margin == 0
    bx, _, bw, _ = hit.box
    assert bx <= x <= bx + bw  # the box is mapped back onto the blob, also from the flipped image


def test_table_3_6() -> None:
    none = CascadeAnswer(None, 0)
    small, big = CascadeAnswer((0, 0, 10, 10), 3), CascadeAnswer((0, 0, 20, 20), 5)
    assert table_3_6(big, small, small) == "centre"
    assert table_3_6(none, small, none) == "right"
    assert table_3_6(none, none, small) == "left"
    assert table_3_6(none, small, big) == "left"
    assert table_3_6(none, big, small) == "right"
    assert table_3_6(none, small, small) == "centre"
    assert table_3_6(none, none, none) is None
    # the variant: the largest margin among the cascades that fired (ties -> centre)
    assert (
        largest_margin(small, big, none) == "right"
        and largest_margin(big, small, small) == "centre"
    )
    assert largest_margin(none, small, CascadeAnswer((0, 0, 5, 5), 3)) == "centre"
    assert largest_margin(none, none, none) is None


def _curve(a: float, b: float, n: int = 10) -> np.ndarray:
    return np.linspace(a, b, n)


@pytest.mark.parametrize("sides", [ROT, VER])
def test_rule_gives_the_five_classes(sides: tuple[str, str]) -> None:
    a, b = sides
    flat = _curve(0.5, 0.5)
    cases = {
        "centre": [_curve(0.9, 0.88), _curve(0.2, 0.22), _curve(0.3, 0.29)],
        f"centre_to_{a}": [_curve(0.9, 0.4), _curve(0.1, 0.8), flat],
        f"centre_to_{b}": [_curve(0.9, 0.4), flat, _curve(0.1, 0.8)],
        f"{a}_to_centre": [_curve(0.4, 0.9), _curve(0.8, 0.1), flat],
        f"{b}_to_centre": [_curve(0.4, 0.9), flat, _curve(0.8, 0.1)],
    }
    for label, curves in cases.items():
        got, strength = score_curve_rule(np.stack(curves), 0.35, sides)
        assert got == label, (label, got, strength)
    # a larger lambda turns the same motion into "no motion"
    assert score_curve_rule(np.stack(cases[f"centre_to_{a}"]), 1.5, sides)[0] == "centre"
    with pytest.raises(ValueError, match="3, N"):
        score_curve_rule(np.zeros((2, 10)), 0.35, sides)
    with pytest.raises(ValueError, match="NaN"):
        score_curve_rule(np.full((3, 10), np.nan), 0.35, sides)


def _obs(
    pose: str, margins: tuple[float, float, float], scores: tuple[float, float, float] | None = None
) -> JiaHuObservation:
    fr, ri, le = (CascadeAnswer((0, 0, 10, 10) if m >= 3 else None, m) for m in margins)
    return JiaHuObservation(
        True, "ok", (0, 0, 10, 10), fr, ri, le, pose, None if scores is None else np.array(scores)
    )


def test_original_misreads_back_motions_and_modified_does_not() -> None:
    # right_to_centre: margins of the right profile fall, the frontal's rise; last frame centre
    margins = [(2 * i, 20 - 2 * i, 0) for i in range(10)]
    obs = [_obs("right" if i < 5 else "centre", m) for i, m in enumerate(margins)]
    assert original_intent(obs, "head_rotation") == "centre"  # wrong, by construction
    curves = rotation_curves(obs)
    assert curves is not None and curves.max() == pytest.approx(1.0)
    assert score_curve_rule(curves, 0.8, ROT)[0] == "right_to_centre"
    # the away motion the original does read right
    rev = list(reversed(obs))
    assert original_intent(rev, "head_rotation") == "centre_to_right"
    assert score_curve_rule(rotation_curves(rev), 0.8, ROT)[0] == "centre_to_right"


def test_vertical_original_and_modified_on_nose_scores() -> None:
    # up_to_centre: the up template's match falls, the centre's rises; all frames frontal
    obs = [_obs("centre", (10, 0, 0), (0.5 + 0.04 * i, 0.9 - 0.05 * i, 0.4)) for i in range(10)]
    assert original_intent(obs, "head_vertical", threshold=0.3) == "centre"
    assert score_curve_rule(vertical_curves(obs), 0.35, VER)[0] == "up_to_centre"
    # the original reads a window ending on the down template as centre_to_down
    obs_down = [
        _obs("centre", (10, 0, 0), (0.9 - 0.05 * i, 0.4, 0.4 + 0.05 * i)) for i in range(10)
    ]
    assert original_intent(obs_down, "head_vertical", threshold=0.3) == "centre_to_down"
    # below the learned NCC threshold: no pose, no guess
    assert original_intent(obs_down, "head_vertical", threshold=0.95) is None
    # not frontal in the last frame: the nose templates are not used (table 3-6)
    assert (
        original_intent(
            obs_down[:-1] + [_obs("left", (0, 0, 5), (0.1, 0.9, 0.1))], "head_vertical", 0.3
        )
        is None
    )
    # a frame without nose scores is interpolated from its neighbours; three missing: no curve
    gap = obs[:4] + [_obs("centre", (10, 0, 0))] + obs[5:]
    np.testing.assert_allclose(vertical_curves(gap)[:, 4], [0.66, 0.70, 0.4])
    assert vertical_curves(obs[:7] + [_obs("centre", (10, 0, 0))] * 3) is None


def test_learn_lambda_separates_still_from_moving() -> None:
    rng = np.random.default_rng(0)
    cs, ys = [], []
    for _ in range(20):
        cs.append(np.stack([_curve(0.9, 0.9)] * 3) + rng.normal(0, 0.03, (3, 10)))
        ys.append("centre")
        cs.append(
            np.stack([_curve(0.9, 0.3), _curve(0.2, 0.8), _curve(0.5, 0.5)])
            + rng.normal(0, 0.03, (3, 10))
        )
        ys.append("centre_to_up")
    lam = learn_lambda(cs, ys, VER)
    assert 0.1 < lam < 1.1
    assert all(score_curve_rule(c, lam, VER)[0] == y for c, y in zip(cs, ys, strict=True))


def test_methods_follow_the_interface_and_say_none_without_a_face() -> None:
    rot = JiaHuRotation(modified=False).fit([], [])
    rot_m = JiaHuRotation(modified=True).fit([], [])
    assert isinstance(rot, Method) and rot.task == "head_rotation"
    assert rot.name == "jia_hu" and rot_m.name == "jia_hu_modified"
    assert (
        JiaHuVertical(modified=True).name == "jia_hu_modified"
        and JiaHuVertical().task == "head_vertical"
    )
    rng = np.random.default_rng(1)
    blank = np.full((576, 768, 3), 90, np.uint8)
    noise = rng.integers(0, 256, (576, 768, 3), dtype=np.uint8)
    assert rot.predict_pose([blank, noise]) == [None, None]
    assert rot.predict_intent([[blank] * 10]) == [None]
    assert rot_m.predict_intent([[noise] * 10]) == [None]
    with pytest.raises(ValueError, match="empty"):
        rot.predict_pose([np.zeros((0, 0, 3), np.uint8)])


def test_vertical_fit_refuses_data_without_vertical_poses() -> None:
    with pytest.raises(ValueError, match="centre/up/down"):
        JiaHuVertical().fit([], [])


def test_save_and_load_round_trip(tmp_path) -> None:
    from wheelintent.training.jia_hu import load_method, load_methods

    rot = JiaHuRotation(modified=True, lam=0.6).fit([], [])
    rot.save(tmp_path)
    ver = JiaHuVertical(modified=True)
    ver.templates_ = [np.arange(12, dtype=np.float32).reshape(3, 4) * (i + 1) for i in range(3)]
    ver.threshold_, ver.template_subject_, ver.lambda_ = 0.42, "s01", 0.35
    ver.save(tmp_path)
    got = {m.task: m for m in load_methods(tmp_path)}
    assert got["head_rotation"].lambda_ == 0.6 and got["head_rotation"].modified
    v = got["head_vertical"]
    assert v.threshold_ == 0.42 and v.template_subject_ == "s01" and v.name == "jia_hu_modified"
    np.testing.assert_array_equal(v.templates_[2], ver.templates_[2])
    assert v.params == ver.params
    (tmp_path / "jia_hu__bad.json").write_text('{"format": "other"}')
    with pytest.raises(ValueError, match="not a wheelintent.jia_hu/1"):
        load_method(tmp_path / "jia_hu__bad.json")
    with pytest.raises(ValueError, match="fit before save"):
        JiaHuRotation().save(tmp_path)


def _render(yaws: list[float], pitch: float = 0.0, subject: int = 0) -> list[np.ndarray]:
    import wheelintent.synth as synth

    rng = np.random.default_rng(0)
    s = synth.make_subject(subject, 0)
    scene = synth.SceneConfig.random(np.random.default_rng(3))
    return [synth.render_head(s, y, pitch, scene, rng)[0] for y in yaws]


def test_real_cascades_on_rendered_heads_give_the_subjects_own_side() -> None:
    # yaw > 0: turned to the subject's own right (nose towards the image's left)
    centre, right, left = _render([0.0, 45.0, -45.0], subject=2)
    tr = JiaHuTracker(JiaHuParams())
    got = []
    for im in (centre, right, left):
        tr.reset()
        got.append(tr.step(im))
    assert [frame_pose(o, "largest_margin") for o in got] == ["centre", "right", "left"]
    assert (
        got[0].rotation_pose == "centre"
    )  # table 3-6: the frontal cascade fires on the centred face
    assert got[1].right.margin > 3 * max(1.0, got[1].left.margin)
    assert got[2].left.margin > 3 * max(1.0, got[2].right.margin)


def test_back_motion_on_rendered_window() -> None:
    frames = _render(list(np.linspace(45.0, 0.0, 10)))  # right_to_centre
    orig, mod = JiaHuRotation(modified=False).fit([], []), JiaHuRotation(modified=True).fit([], [])
    assert orig.predict_intent([frames]) == ["centre"]  # the last frame is centred: misread
    assert mod.predict_intent([frames]) == ["right_to_centre"]
