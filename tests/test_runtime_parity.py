"""Parity: the runtime's ONNX path and the training-side numpy reference agree on synthetic heads.

On every window of a small synthetic test set (``wheelintent.synth``): the per-frame features
of the ONNX graphs match ``core.features.head_frame_features`` within the bundle's stated
tolerance (relative to max(1, |value|)), and the decisions (motion class, direction, speed)
are identical. Also: the shipped default bundle fires no intent on a stationary clip of a
subject it was not trained on.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("onnx")
import wheelintent.synth as synth  # noqa: E402

if not hasattr(synth, "generate_dataset"):  # pragma: no cover - synth not landed
    pytest.skip("wheelintent.synth.generate_dataset is not available", allow_module_level=True)

from wheelintent.core.decision import decide  # noqa: E402
from wheelintent.dataset import load_dataset, read_window  # noqa: E402
from wheelintent.export.bundle_writer import write_bundle  # noqa: E402
from wheelintent.runtime.bundle import load_bundle  # noqa: E402
from wheelintent.runtime.recogniser import OnnxRecogniser  # noqa: E402
from wheelintent.runtime.trust import Trust  # noqa: E402

#: bundles this module writes itself are unsigned: load them under the development flag
DEV = Trust(allow_unsigned=True)

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    from wheelintent.training.head_recogniser import HeadRecogniser

    root = tmp_path_factory.mktemp("parity")
    data = synth.generate_dataset(
        root / "data",
        "head",
        subjects=2,
        seed=2,
        frames_per_pose=3,
        sequences_per_class=2,
        clips=1,
        clip_seconds=3.0,
        size=(288, 384),
    )
    ds = load_dataset(data)
    rec = HeadRecogniser(seed=0).fit(ds)
    state = rec.save(root / "state")
    # two training subjects make a weak recogniser: its self-test comes from its own labelled sequences
    bundle = write_bundle(
        state, root / "bundle", provenance={"training_data": []}, selftest_data=data
    )
    return ds, rec, bundle


def test_features_and_decisions_match_on_every_window(trained) -> None:
    ds, rec, bundle_dir = trained
    bundle = load_bundle(bundle_dir, trust=DEV)
    tol = bundle.meta["features"]["tolerance"]
    onnx_rec = OnnxRecogniser(bundle)
    rules = rec.decision_rules()
    assert bundle.meta["decision"]["rules"]["rotation"] == json.loads(json.dumps(rules["rotation"]))
    n_windows = n_decided = 0
    worst = 0.0
    for seq in ds.sequences:
        frames = read_window(seq.frames)
        ref = rec.window_features(frames)  # numpy reference, tracking from the first frame
        onnx_rec.reset()
        rows = []
        for f in frames:
            r = onnx_rec.frame(f)
            rows.append(r.features if r.ok else np.full(ref.shape[1], np.nan, np.float32))
        got = np.stack(rows)
        np.testing.assert_array_equal(np.isnan(got), np.isnan(ref), err_msg=seq.sequence_id)
        ok = ~np.isnan(ref)
        err = np.abs(got[ok] - ref[ok]) / np.maximum(1.0, np.abs(ref[ok]))
        worst = max(worst, float(err.max()) if err.size else 0.0)
        assert worst <= tol, f"{seq.sequence_id}: features differ by {worst:.3g} > {tol}"
        if np.isnan(ref[:, :3]).any():
            continue  # a window with a lost face: the runtime stops there (tested elsewhere)
        a = decide(ref, rules)
        b = onnx_rec.decide(got)
        assert (a.motion_class, a.family, a.direction, a.speed) == (
            b.motion_class,
            b.family,
            b.direction,
            b.speed,
        ), seq.sequence_id
        assert a.confidence == pytest.approx(b.confidence, abs=1e-3)
        n_windows += 1
        n_decided += a.motion_class is not None
    # Parity is the point here, not detection (tested in test_core_face / test_training_head): the
    # bar only keeps the test from passing on a handful of windows. A face threshold learned from
    # two tiny training subjects loses the face in about a quarter of the windows.
    assert n_windows >= 0.6 * len(ds.sequences) and n_decided > 0
    print(
        f"parity: {n_windows} windows, worst relative feature difference {worst:.2e} (tolerance {tol})"
    )


def test_cli_decides_on_a_synthetic_clip(trained, capsys) -> None:
    from wheelintent.cli import main

    ds, _, bundle_dir = trained
    clip = ds.clips[0]
    assert (
        main(
            [
                "run",
                "--bundle",
                str(bundle_dir),
                "--source",
                str(clip.path),
                "--port",
                "log:",
                "--allow-unsigned",
            ]
        )
        == 0
    )
    recs = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    assert [r["frame"] for r in recs] == list(range(len(recs))) and len(recs) >= 70
    assert sum(r["raw"] is not None for r in recs) > 0
    assert all(r["command"]["action"] == "stop" for r in recs[:50])  # 2 s learning the neutral pose


DEFAULT = Path(__file__).resolve().parents[1] / "models" / "head-default"


@pytest.mark.skipif(
    not (DEFAULT / "bundle.json").is_file(), reason="models/head-default is not built yet"
)
def test_default_bundle_fires_no_intent_on_a_new_stationary_subject(tmp_path, capsys) -> None:
    from wheelintent.cli import main

    data = synth.generate_dataset(
        tmp_path / "still",
        "head",
        subjects=1,
        seed=77,
        frames_per_pose=1,
        sequences_per_class=1,
        clips=1,
        clip_seconds=6.0,
        subject_offset=90,
    )
    clips = [c for c in load_dataset(data).clips if c.content == "stationary"]
    assert clips, "the synthetic set's first clip is expected to be stationary"
    assert main(["run", "--bundle", str(DEFAULT), "--source", str(clips[0].path)]) == 0
    recs = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    assert len(recs) >= 140 and sum(r["raw"] is not None for r in recs) > 0
    assert not any(r["fired"] for r in recs)
