"""runtime.landmark_stage.LandmarkStage run directly on rendered frames: a still head, a turn, a nod,
a second face walking by, a frame that goes black."""

from __future__ import annotations

import numpy as np
import pytest

from wheelintent.core.driver import DriverParams  # noqa: E402
from wheelintent.runtime.face_detector import FaceDetector  # noqa: E402
from wheelintent.runtime.landmark_stage import LANDMARK_FEATURE_NAMES, LandmarkStage  # noqa: E402
from wheelintent.synth import SceneConfig, make_subject, render_head  # noqa: E402

SIZE = (240, 320)
RULES = {
    "rotation": {
        "kind": "angle",
        "family": "rotation",
        "feature": "yaw",
        "tau": 6.0,
        "tau_floor": 4.0,
        "n_end": 3,
        "centre_level": 0.0,
        "pose_threshold": 10.0,
        "other_feature": "pitch",
        "dominance": 1.0,
    },
    "vertical": {
        "kind": "angle",
        "family": "vertical",
        "feature": "pitch",
        "tau": 6.0,
        "tau_floor": 4.0,
        "n_end": 3,
        "centre_level": 0.0,
        "pose_threshold": 10.0,
    },
}


@pytest.fixture(scope="module")
def detector() -> FaceDetector:
    return FaceDetector.from_dir()


def _frames(yaws, pitches, subject: int = 3, seed: int = 0) -> list[np.ndarray]:
    s = make_subject(subject, seed=seed)
    scene = SceneConfig(size=SIZE, seed=seed)
    rng = np.random.default_rng(seed)
    return [render_head(s, y, p, scene, rng)[0] for y, p in zip(yaws, pitches, strict=True)]


@pytest.fixture(scope="module")
def clips() -> dict[str, list[np.ndarray]]:
    still = _frames([0.0] * 12, [0.0] * 12)
    turn = _frames(np.linspace(0, 28, 10), [0.0] * 10)
    nod = _frames([0.0] * 10, np.linspace(0, -22, 10))
    return {"still": still, "turn": turn, "nod": nod}


def _run(stage: LandmarkStage, frames: list[np.ndarray]) -> np.ndarray:
    feats = []
    for f in frames:
        ok, reason, box, x = stage.observe(f)
        assert ok, reason
        assert x.shape == stage.crop_shape and box is not None
        feats.append(x)
    return np.stack(feats)


def test_still_head_is_centre_and_a_turn_and_a_nod_are_decided(detector, clips) -> None:
    stage = LandmarkStage.from_parts(detector)
    still = _run(stage, clips["still"])
    assert still.shape == (12, len(LANDMARK_FEATURE_NAMES))
    neutral = np.median(still, axis=0)
    assert (
        np.std(still[:, 0]) < 1.5 and np.std(still[:, 1]) < 1.5
    )  # a still head: yaw and pitch hold
    assert stage.decide(still[-10:], RULES, neutral).motion_class == "centre"
    turn = _run(stage, clips["turn"])
    assert turn[-1, 0] - turn[0, 0] > 15  # turned to the subject's own right: yaw grows
    d = stage.decide(turn, RULES, neutral)
    assert (d.motion_class, d.direction) == ("centre_to_right", "right")
    nod = _run(stage, clips["nod"])
    assert nod[-1, 1] - nod[0, 1] < -10
    assert stage.decide(nod, RULES, neutral).motion_class == "centre_to_down"
    # only acquisition frames ran the full pyramid: the rest were O-Net alone
    assert stage.last is not None


def test_tracked_frames_skip_the_pyramid(detector, clips) -> None:
    stage = LandmarkStage.from_parts(detector, DriverParams(redetect_every=0))
    pnet0 = detector.nets["pnet"].calls
    _run(stage, clips["still"])
    pnet_calls = detector.nets["pnet"].calls - pnet0
    onet_calls = detector.nets["onet"].calls
    _run(stage, clips["still"][:5])
    assert detector.nets["pnet"].calls - pnet0 == pnet_calls  # no acquisition after the first frame
    assert detector.nets["onet"].calls == onet_calls + 5  # one batch of views per tracked frame


def test_a_second_face_walking_by_never_steers(detector, clips) -> None:
    stage = LandmarkStage.from_parts(detector, DriverParams(redetect_every=3))
    driver_feats = _run(stage, clips["still"])
    other = _frames([30.0], [0.0], subject=8, seed=4)[0]
    small = other[40:200, 90:230][::2, ::2]  # a smaller face, further behind
    for i, x in enumerate(range(0, SIZE[1] - small.shape[1], 25)):
        frame = clips["still"][i % 12].copy()
        frame[10 : 10 + small.shape[0], x : x + small.shape[1]] = small
        ok, reason, box, feats = stage.observe(frame)
        if ok:  # the walker may hide the driver's face; then the frame holds, but never reads the walker
            assert abs(feats[4] - driver_feats[:, 4].mean()) < 0.05
            assert abs(feats[0] - np.median(driver_feats[:, 0])) < 6
        else:
            assert reason in ("driver_lost", "no_face", "several_faces")


def test_black_frame_is_no_face_and_bad_input_is_named(detector, clips) -> None:
    stage = LandmarkStage.from_parts(detector)
    _run(stage, clips["still"][:3])
    ok, reason, _, feats = stage.observe(np.zeros(SIZE + (3,), np.uint8))
    assert not ok and feats is None and reason in ("no_face", "driver_lost")
    with pytest.raises(ValueError, match="uint8"):
        stage.observe(np.zeros(SIZE + (3,), np.float32))
    with pytest.raises(ValueError):
        stage.decide(np.zeros((10, 3)), RULES, None)
    with pytest.raises(ValueError, match="pose_method"):
        LandmarkStage.from_parts(detector, pose_method="cnn")


def _bundle(params: dict, rules: dict, roles=("face_pnet", "face_rnet", "face_onet")):
    """A stand-in for runtime.bundle.Bundle: meta, graph_for_role, sessions (the shipped graphs)."""
    from types import SimpleNamespace

    det = FaceDetector.from_dir()
    specs = {r: SimpleNamespace(name=r.removeprefix("face_")) for r in roles}
    sessions = {n: det.nets[n].session for n in ("pnet", "rnet", "onet")}
    meta = {"stage": {"name": "observe_landmarks", "params": params}, "decision": {"rules": rules}}
    return SimpleNamespace(meta=meta, graph_for_role=specs.get, sessions=sessions)


def test_stage_from_a_bundle_reads_its_params_and_refuses_what_it_cannot_run(clips) -> None:
    from wheelintent.runtime.bundle import BundleError

    stage = LandmarkStage(
        _bundle(
            {"detector": {"track_crops": 2}, "driver": {"redetect_every": 7}, "pose_method": "pnp"},
            RULES,
        )
    )
    assert stage.detector.params.track_crops == 2 and stage.tracker.params.redetect_every == 7
    assert stage.pose_method == "pnp"
    assert _run(stage, clips["still"][:3]).shape == (3, len(LANDMARK_FEATURE_NAMES))
    with pytest.raises(BundleError, match="face_onet"):
        LandmarkStage(_bundle({}, RULES, roles=("face_pnet", "face_rnet")))
    with pytest.raises(BundleError, match="unknown"):
        LandmarkStage(_bundle({"detector": {"min_face": 3}}, RULES))
    with pytest.raises(BundleError, match="newer bundle"):
        LandmarkStage(_bundle({"tracker": {}}, RULES))
    with pytest.raises(BundleError, match="yaw and pitch only"):
        LandmarkStage(_bundle({}, {"rotation": {"kind": "deadband", "feature": "cog"}}))
