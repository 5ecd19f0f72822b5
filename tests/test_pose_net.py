"""The learned head-pose CNN: numpy reference, torch training, ONNX graph (beyond the thesis).

Fast tests use toy crops (a bright blob whose position encodes the angles); the slow tests
train the whole HeadRecogniser on small synthetic sets (``wheelintent.synth``) and measure
on subjects it never saw.
"""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")
ort = pytest.importorskip("onnxruntime")

from testkit import video_frames  # noqa: E402

from wheelintent.core.pose import PoseNetWeights, pose_forward  # noqa: E402
from wheelintent.export import graphs  # noqa: E402
from wheelintent.training.pose_net import PoseNet  # noqa: E402

# renders or trains on synthetic data: the full suite (CI) runs it, the fast lane skips it
pytestmark = pytest.mark.slow


def _toy(n: int, seed: int, size: int = 32) -> tuple[np.ndarray, np.ndarray]:
    """Crops with a blob at (centre + yaw/2, centre - pitch/2) pixels, normalised like observe_head's crops."""
    rng = np.random.default_rng(seed)
    y = rng.uniform(-20, 20, size=(n, 2)).astype(np.float32)
    yy, xx = np.mgrid[0:size, 0:size]
    x = np.empty((n, size, size), np.float32)
    for i in range(n):
        cx, cy = size / 2 + y[i, 0] / 2.5, size / 2 - y[i, 1] / 2.5
        img = np.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / 18.0) + rng.normal(0, 0.05, (size, size))
        x[i] = (img - img.mean()) / img.std()
    return x, y


@pytest.fixture(scope="module")
def toy_net() -> tuple[PoseNet, np.ndarray, np.ndarray]:
    x, y = _toy(600, 0)
    net = PoseNet(
        channels=(8, 16, 16),
        hidden=32,
        input_pool=1,
        epochs=12,
        max_rot_deg=0.0,
        max_shift=0.0,
        max_scale=0.0,
        seed=0,
    ).fit(x, y)
    return net, x, y


def test_pose_net_learns_toy_angles(toy_net) -> None:
    net, _, _ = toy_net
    xt, yt = _toy(200, 1)
    err = np.abs(net.predict(xt) - yt).mean(axis=0)
    base = np.abs(yt - yt.mean(axis=0)).mean(axis=0)
    print(
        f"toy held-out MAE yaw {err[0]:.2f}, pitch {err[1]:.2f} deg (predicting the mean: {base[0]:.1f}, {base[1]:.1f})"
    )
    assert err.max() < 0.35 * base.min()
    assert net.loss_curve_[-1] < net.loss_curve_[0]
    assert net.weights_.n_params < 100_000


def test_numpy_torch_and_onnx_agree(toy_net) -> None:
    net, x, _ = toy_net
    model = graphs.pose_net_graph(net.weights_)
    sess = ort.InferenceSession(model.SerializeToString(), providers=["CPUExecutionProvider"])
    ref = net.predict(x[:20])
    got_t = net.predict_torch(x[:20])
    got_o = np.stack([sess.run(None, {"crop": c})[0] for c in x[:20]])
    assert got_o.shape == (20, 2)
    np.testing.assert_allclose(got_t, ref, atol=1e-3, rtol=1e-4)
    np.testing.assert_allclose(got_o, ref, atol=1e-3, rtol=1e-4)


def test_training_is_seeded() -> None:
    x, y = _toy(64, 3, size=16)
    a = (
        PoseNet(channels=(4, 8), hidden=8, input_pool=1, epochs=2, seed=5)
        .fit(x, y)
        .weights_.arrays()
    )
    b = (
        PoseNet(channels=(4, 8), hidden=8, input_pool=1, epochs=2, seed=5)
        .fit(x, y)
        .weights_.arrays()
    )
    c = (
        PoseNet(channels=(4, 8), hidden=8, input_pool=1, epochs=2, seed=6)
        .fit(x, y)
        .weights_.arrays()
    )
    assert all(np.array_equal(a[k], b[k]) for k in a)
    assert not all(np.array_equal(a[k], c[k]) for k in a)


def test_input_pool_matches_onnx_average_pool() -> None:
    rng = np.random.default_rng(0)
    w = PoseNetWeights(
        24,
        (
            (
                rng.normal(size=(4, 1, 3, 3)).astype(np.float32),
                rng.normal(size=4).astype(np.float32),
            ),
        ),
        (
            (
                rng.normal(size=(2, 4 * 6 * 6)).astype(np.float32),
                rng.normal(size=2).astype(np.float32),
            ),
        ),
        2,
    )
    sess = ort.InferenceSession(
        graphs.pose_net_graph(w).SerializeToString(), providers=["CPUExecutionProvider"]
    )
    for _ in range(5):
        c = rng.normal(size=(24, 24)).astype(np.float32)
        np.testing.assert_allclose(
            sess.run(None, {"crop": c})[0], pose_forward(c, w), atol=1e-4, rtol=1e-4
        )
    again = PoseNetWeights.from_arrays(24, w.arrays(), 2)
    c = rng.normal(size=(24, 24)).astype(np.float32)
    np.testing.assert_array_equal(pose_forward(c, again), pose_forward(c, w))


def test_bad_weights_and_inputs_are_refused() -> None:
    good_conv = (np.zeros((4, 1, 3, 3), np.float32), np.zeros(4, np.float32))
    with pytest.raises(ValueError, match="fc 0"):
        PoseNetWeights(16, (good_conv,), ((np.zeros((2, 5), np.float32), np.zeros(2, np.float32)),))
    with pytest.raises(ValueError, match="2 outputs|expected 2"):
        PoseNetWeights(
            16, (good_conv,), ((np.zeros((3, 4 * 8 * 8), np.float32), np.zeros(3, np.float32)),)
        )
    w = PoseNetWeights(
        16, (good_conv,), ((np.zeros((2, 4 * 8 * 8), np.float32), np.zeros(2, np.float32)),)
    )
    with pytest.raises(ValueError, match="expects 16x16"):
        pose_forward(np.zeros((20, 20), np.float32), w)
    with pytest.raises(ValueError, match="finite"):
        PoseNet(epochs=1).fit(
            np.zeros((10, 16, 16), np.float32), np.full((10, 2), np.nan, np.float32)
        )


# ------------------------------------------------------------------ synthetic subjects (slow)
import wheelintent.synth as synth  # noqa: E402


@pytest.fixture(scope="module")
def held_out(tmp_path_factory):
    """A HeadRecogniser trained on 12 synthetic subjects (few frames each), its bundle, and 2 other subjects."""
    from wheelintent.dataset import load_dataset
    from wheelintent.export.bundle_writer import write_bundle
    from wheelintent.training.head_recogniser import HeadRecogniser

    root = tmp_path_factory.mktemp("pose")
    # the net generalises with the number of subjects far more than with frames per subject
    train = synth.generate_dataset(
        root / "train",
        "head",
        subjects=12,
        seed=21,
        clips=0,
        frames_per_pose=3,
        sequences_per_class=1,
        size=(192, 256),
    )
    test = synth.generate_dataset(
        root / "test",
        "head",
        subjects=2,
        seed=22,
        subject_offset=60,
        clips=1,
        clip_seconds=3.0,
        frames_per_pose=4,
        sequences_per_class=2,
        size=(192, 256),
    )
    rec = HeadRecogniser(pose_epochs=12, seed=0).fit(load_dataset(train))
    state = rec.save(root / "state")
    # a small training set: the bundle's self-test comes from its own labelled sequences
    bundle = write_bundle(
        state, root / "bundle", provenance={"training_data": []}, selftest_data=train
    )
    return rec, state, bundle, load_dataset(test)


def _test_windows(rec, ds):
    from wheelintent.dataset import read_window
    from wheelintent.dataset.truth import read_truth_angles

    truth = read_truth_angles(ds.root)
    out = []
    for seq in ds.sequences:
        w = rec.window_features(read_window(seq.frames))
        t = np.array([truth[(str(f.path.resolve()), f.index)] for f in seq.frames])
        out.append((seq, w, t))
    return out


@pytest.mark.slow
def test_held_out_pose_error_and_intents(held_out) -> None:
    from wheelintent.core.decision import rotation_intent_of_window, vertical_intent_of_window

    rec, _, _, ds = held_out
    assert rec.rules_["default"] == {"rotation": "yaw_angle", "vertical": "pitch_angle"}
    wins = _test_windows(rec, ds)
    ok = [(s, w, t) for s, w, t in wins if not np.isnan(w).any()]
    assert len(ok) >= 0.8 * len(wins)
    # the runtime judges angles against the user's own neutral pose, so a subject's constant offset
    # (a bias of the absolute estimate) does not steer: score the error with each subject's bias removed
    by_subject: dict[str, list[np.ndarray]] = {}
    for s, w, t in ok:
        by_subject.setdefault(s.subject, []).append(w[:, 7:9] - t)
    diffs = [np.concatenate(v) for v in by_subject.values()]
    abs_mae = np.abs(np.concatenate(diffs)).mean(axis=0)
    err = np.abs(np.concatenate([d - d.mean(axis=0) for d in diffs]))
    truths = [np.concatenate([t for s2, _, t in ok if s2.subject == subj]) for subj in by_subject]
    spread = np.abs(np.concatenate([t - t.mean(axis=0) for t in truths])).mean(
        axis=0
    )  # predicting the mean
    mae = err.mean(axis=0)
    acc = {}
    for fam, fn, name in (
        ("rotation", rotation_intent_of_window, "yaw_angle"),
        ("vertical", vertical_intent_of_window, "pitch_angle"),
    ):
        rule = rec.rules_[f"{fam}_intent"][name]
        got = [(s.label, fn(w, rule)[0]) for s, w, _ in ok if s.family == fam]
        acc[fam] = float(np.mean([a == b for a, b in got]))
        assert all(b == "centre" for a, b in got if a == "centre"), f"{fam}: a still window fired"
    print(
        f"held-out (2 subjects, 12 training subjects): yaw/pitch MAE {mae[0]:.2f} / {mae[1]:.2f} deg "
        f"without each subject's bias ({abs_mae[0]:.2f} / {abs_mae[1]:.2f} absolute) "
        f"(spread {spread[0]:.1f} / {spread[1]:.1f}); intent accuracy rotation {acc['rotation']:.3f}, "
        f"vertical {acc['vertical']:.3f}"
    )
    # measured: MAE 3.3 / 4.0 deg (predicting the mean: 4.5 / 4.6), accuracy 0.90 / 0.75; on 24 training
    # subjects and 4 held out (docs/HEAD_METHODS.md "Learned pose") 2.6 / 3.0 deg, 87.5 / 89.2%
    assert mae[0] < 5.0 and mae[1] < 6.0
    assert mae[0] < 0.85 * spread[0] and mae[1] < 0.95 * spread[1]
    assert acc["rotation"] >= 0.75 and acc["vertical"] >= 0.6


@pytest.mark.slow
def test_held_out_stationary_clip_fires_nothing(held_out) -> None:
    rec, _, _, ds = held_out
    clips = [c for c in ds.clips if c.content == "stationary"]
    assert clips
    for clip in clips:
        frames = video_frames(clip.path)
        assert len(frames) >= 20
        got = [rec.decide(frames[i : i + 10]).motion_class for i in range(0, len(frames) - 9, 2)]
        fired = [c for c in got if c not in (None, "centre")]
        print(f"{clip.path.name}: {len(fired)} of {len(got)} windows fired {fired}")
        assert "centre" in got
        assert not fired, fired


@pytest.mark.slow
def test_bundle_pose_graph_matches_the_reference(held_out) -> None:
    import json

    from wheelintent.runtime.bundle import load_bundle
    from wheelintent.runtime.recogniser import OnnxRecogniser
    from wheelintent.training.head_recogniser import HeadRecogniser

    rec, state, bundle_dir, ds = held_out
    meta = json.loads((bundle_dir / "bundle.json").read_text())
    roles = {g["name"]: g["role"] for g in meta["graphs"]}
    assert roles.get("pose_net") == "pose_net" and meta["features"]["pose_graph"] == "pose_net"
    assert meta["decision"]["rules"]["chosen"] == {
        "rotation": "yaw_angle",
        "vertical": "pitch_angle",
    }
    from wheelintent.runtime.trust import Trust

    onnx_rec = OnnxRecogniser(load_bundle(bundle_dir, trust=Trust(allow_unsigned=True)))
    again = HeadRecogniser.load(state)
    from wheelintent.dataset import read_image

    n = 0
    for r in ds.frames[:12]:
        o, _ = rec.observe(read_image(r.path))
        if not o.ok:
            continue
        ref = rec.frame_features(read_image(r.path))[0]
        np.testing.assert_allclose(onnx_rec.features_of_crop(o.crop)[7:], ref[7:], atol=1e-3)
        np.testing.assert_array_equal(again.frame_features(read_image(r.path))[0], ref)
        n += 1
    assert n >= 6
