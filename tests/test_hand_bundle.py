"""The hand bundle end to end: export round trip, refusals, and the runtime loop on rendered hands.

Slow lane (it renders hands and exports a bundle): ``pytest -m slow tests/test_hand_bundle.py``.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hand_helpers import SIZE, handmade_hand_recogniser, render_hands, render_sliding
from signing import sign_for_test, trust_of

from wheelintent.runtime.bundle import BundleError, load_bundle
from wheelintent.runtime.capture import Frame
from wheelintent.runtime.loop import Runtime
from wheelintent.runtime.recogniser import OnnxRecogniser
from wheelintent.runtime.safety import Policy

pytestmark = pytest.mark.slow


class _Keep:
    def __init__(self) -> None:
        self.records: list[dict] = []

    def window(self, record, command, received) -> None:  # noqa: ANN001
        self.records.append(record)

    def stop(self, reason: str) -> None:
        pass

    def close(self) -> None:
        pass


@pytest.fixture(scope="module")
def bundle_dir(tmp_path_factory) -> Path:
    from wheelintent.export.hand_bundle import write_hand_bundle

    out = tmp_path_factory.mktemp("hand") / "bundle"
    write_hand_bundle(handmade_hand_recogniser(), out)
    sign_for_test(out)
    return out


@pytest.fixture(scope="module")
def still_frames() -> list[np.ndarray]:
    rng = np.random.default_rng(3)
    return render_hands([(float(rng.normal(0, 0.7)), float(rng.normal(0, 0.7))) for _ in range(8)])


def _runtime(bundle_dir: Path) -> tuple[Runtime, _Keep]:
    bundle = load_bundle(bundle_dir, trust=trust_of(bundle_dir))
    rec = OnnxRecogniser(bundle)
    sink = _Keep()
    policy = replace(Policy.from_dict(bundle.policy), neutral_seconds=0.4)
    return Runtime(rec, [sink], policy=policy, source_rate=bundle.frame_rate), sink


def _feed(rt: Runtime, frames: list[np.ndarray], start: int = 0) -> None:
    for i, im in enumerate(frames, start=start):
        rt.process(Frame(i, i / 25.0, im, ""))


def test_export_round_trip_ships_onnx_and_json_only_and_matches_numpy(
    bundle_dir: Path, still_frames
) -> None:
    from wheelintent.core.hand import observe_hand
    from wheelintent.export.hand_bundle import numpy_geometry

    assert sorted(p.name for p in bundle_dir.iterdir()) == [
        "bundle.json",
        "bundle.sig",
        "hand_geometry.onnx",
    ]
    meta = json.loads((bundle_dir / "bundle.json").read_text())
    assert meta["schema"] == "wheelintent.bundle/2" and meta["indicator"] == "hand"
    assert meta["stage"]["name"] == "observe_hand" and meta["decision"]["order"] == [
        "vertical",
        "rotation",
    ]
    assert meta["decision"]["rules"]["chosen"] == {
        "rotation": "height",
        "vertical": "ellipse_robust",
    }
    rec = OnnxRecogniser(load_bundle(bundle_dir, trust=trust_of(bundle_dir)))
    obs, _ = observe_hand(still_frames[0], rec.stage.params)
    assert obs.ok
    got = rec.features_of_crop(obs.points)
    assert np.allclose(got, numpy_geometry(obs.points, 0.45), atol=1e-5)


def _tampered(bundle_dir: Path, tmp_path: Path, edit) -> Path:  # noqa: ANN001
    out = tmp_path / "tampered"
    shutil.copytree(bundle_dir, out)
    (out / "bundle.sig").unlink()
    meta = json.loads((out / "bundle.json").read_text())
    edit(meta, out)
    (out / "bundle.json").write_text(json.dumps(meta))
    sign_for_test(out)  # signed by a trusted key: only the self-test can catch it
    return out


def test_a_tampered_rule_is_refused_by_the_self_test(bundle_dir: Path, tmp_path: Path) -> None:
    def flip(meta, _):  # noqa: ANN001 - turns read as the other side
        meta["decision"]["rules"]["rotation"]["sign"] *= -1
        meta["decision"]["rules"]["rotation"]["centre_level"] *= -1

    out = _tampered(bundle_dir, tmp_path, flip)
    with pytest.raises(BundleError, match="self-test.*turn_right"):
        OnnxRecogniser(load_bundle(out, trust=trust_of(out)))


def test_a_rule_the_hand_stage_cannot_feed_is_refused_by_name(
    bundle_dir: Path, tmp_path: Path
) -> None:
    def towards(meta, _):  # noqa: ANN001 - a head rule: valid schema, but the hand stage has no d_centre curves
        meta["decision"]["rules"]["vertical"] = {
            "kind": "towards",
            "tendency": "robust",
            "lambda": 0.1,
        }

    out = _tampered(bundle_dir, tmp_path, towards)
    with pytest.raises(BundleError, match="decision.rules.vertical.*ellipse"):
        OnnxRecogniser(load_bundle(out, trust=trust_of(out)))


def test_a_confidence_table_is_shipped_used_and_checked(
    bundle_dir: Path, tmp_path: Path, still_frames
) -> None:
    """Issue 10 part 2: decision.rules.confidence (export/confidence_table.py) is what the runtime's confidence is."""
    from wheelintent.core.decision import calibrated_confidence
    from wheelintent.core.hand import observe_hand

    table = {
        "still": [-1.4, 7.7],
        "rotation": [-2.0, 6.0],
        "vertical": [-0.9, 4.4],
        "fitted_on": "test",
    }
    plain = OnnxRecogniser(load_bundle(bundle_dir, trust=trust_of(bundle_dir)))
    out = _tampered(
        bundle_dir, tmp_path, lambda meta, _: meta["decision"]["rules"].update(confidence=table)
    )
    rec = OnnxRecogniser(load_bundle(out, trust=trust_of(out)))
    pts = [observe_hand(f, plain.stage.params)[0].points for f in still_frames]
    feats = np.stack([plain.features_of_crop(p) for p in (pts + pts)[:10]])  # a still hand's window
    raw, cal = plain.decide(feats), rec.decide(feats)
    assert raw.motion_class == cal.motion_class == "centre"
    assert cal.confidence == pytest.approx(calibrated_confidence(raw.confidence, table["still"]))

    def broken(meta, _):  # noqa: ANN001 - a table without the still entry
        meta["decision"]["rules"]["confidence"] = {"rotation": [5.1, 0.0]}

    out2 = _tampered(bundle_dir, tmp_path / "b", broken)
    with pytest.raises(BundleError, match="confidence"):
        load_bundle(out2, trust=trust_of(out2))

    def flat(meta, _):  # noqa: ANN001 - every rotation 99% sure whatever its margin: the gate could hold none
        meta["decision"]["rules"]["confidence"] = dict(table, rotation=[5.1, 0.0])

    out3 = _tampered(bundle_dir, tmp_path / "c", flat)
    with pytest.raises(BundleError, match=r"confidence\.rotation has slope 0\.0.*99% sure"):
        load_bundle(out3, trust=trust_of(out3))


def test_a_swapped_graph_is_refused(bundle_dir: Path, tmp_path: Path) -> None:
    import hashlib

    import onnx

    def swap(meta, out):  # noqa: ANN001 - a graph with the same inputs and outputs giving (height, phi)
        model = onnx.load(out / "hand_geometry.onnx")
        g = model.graph
        last = g.node[-1]  # Cast(Concat(phi, height)) -> features
        concat = next(n for n in g.node if n.op_type == "Concat")
        concat.input[0], concat.input[1] = concat.input[1], concat.input[0]
        assert last.output[0] == "features"
        data = model.SerializeToString()
        (out / "hand_geometry.onnx").write_bytes(data)
        meta["graphs"][0]["sha256"] = hashlib.sha256(data).hexdigest()

    out = _tampered(bundle_dir, tmp_path, swap)
    with pytest.raises(BundleError, match="self-test"):
        OnnxRecogniser(load_bundle(out, trust=trust_of(out)))
    # the graph changed after signing (SHA-256 no longer the JSON's): refused before anything runs
    (out / "hand_geometry.onnx").write_bytes((bundle_dir / "hand_geometry.onnx").read_bytes())
    with pytest.raises(BundleError, match="wrong SHA-256"):
        load_bundle(out, trust=trust_of(out))


def test_a_still_hand_fires_nothing_after_calibration(bundle_dir: Path, still_frames) -> None:
    rt, sink = _runtime(bundle_dir)
    frames = [still_frames[i % len(still_frames)] for i in range(90)]
    _feed(rt, frames)
    reasons = [r["reason"] for r in sink.records]
    n_cal = rt.recogniser.stage.calibration_frames
    assert all(r["observation"]["reason"] == "skin_calibrating" for r in sink.records[:n_cal])
    assert all(r["command"]["action"] == "stop" for r in sink.records[:n_cal])
    assert rt.recogniser.stage.user_skin is not None  # learned from the box
    assert rt.summary.fired == 0
    after = reasons[n_cal + 20 :]
    assert after and all(r == "no_intent" for r in after), after


def test_a_hand_that_leaves_the_view_stops_the_chair(bundle_dir: Path, still_frames) -> None:
    rt, sink = _runtime(bundle_dir)
    _feed(rt, [still_frames[i % len(still_frames)] for i in range(70)])
    assert sink.records[-1]["reason"] == "no_intent"
    empty = np.full_like(still_frames[0], 110)
    _feed(rt, [empty] * 5, start=70)
    gone = sink.records[-5:]
    assert all(r["command"]["action"] == "stop" for r in gone)
    assert {r["observation"]["reason"] for r in gone} <= {"lost", "no_skin"}
    assert gone[0]["reason"] in ("lost", "no_skin") and rt.summary.fired == 0


@pytest.mark.parametrize("side_cm, move_frames", [(-25.0, 30), (-25.0, 80), (25.0, 30)])
def test_a_hand_leaving_and_coming_back_fires_nothing(
    bundle_dir: Path, side_cm: float, move_frames: int
) -> None:
    """Issue 10: the hand slides out of the view and back (synth-rendered), fast and slow, left and right.

    Leaving to the left the fingertips stay in view while the cut hand shrinks against the left border:
    before the fix those frames were "ok" and the shrinking hand read as tilts (2 and 4 intents fired)."""
    shifts = (
        [0.0] * 50
        + list(np.linspace(0.0, side_cm, move_frames))
        + [side_cm] * 8
        + list(np.linspace(side_cm, 0.0, move_frames))
        + [0.0] * 20
    )
    rt, sink = _runtime(bundle_dir)
    _feed(rt, render_sliding(shifts))
    assert rt.summary.fired == 0, [
        (r["frame"], r["raw"], r["reason"]) for r in sink.records if r["fired"]
    ]
    hp = rt.recogniser.stage.params.hand_length_frac * SIZE[1]
    part = [
        r
        for r in sink.records  # at the left border and clearly shorter than a hand: partly out of view
        if r["observation"]["box"]
        and r["observation"]["box"][0] == 0
        and r["observation"]["box"][2] < 0.8 * hp
    ]
    if side_cm < 0:
        assert part, "the hand must be partly out of view on the left in this scene"
    assert all(r["observation"]["reason"] == "at_edge" for r in part)
    assert sink.records[-1]["reason"] == "no_intent"  # back in view and still: read again


def test_a_hand_region_that_jumps_in_size_fires_nothing(bundle_dir: Path, still_frames) -> None:
    """Issue 10: a still hand whose region takes in a skin-coloured armrest under it on some frames and not on
    others (the hard scenes' false intents); before the fix the size jumps read as turns and tilts (7 fired)."""
    rt, sink = _runtime(bundle_dir)
    _feed(rt, [still_frames[i % len(still_frames)] for i in range(60)])
    assert sink.records[-1]["reason"] == "no_intent"
    x, y, w, h = sink.records[-1]["observation"]["box"]

    def merged(im: np.ndarray) -> np.ndarray:
        out = im.copy()
        band = out[
            y + h // 3 : y + h // 3 + 8, x + w // 4 : x + 3 * w // 4
        ]  # the hand's own skin: any model takes it
        out[y + h - 4 : y + h + 56, x + w // 4 : x + 3 * w // 4] = np.tile(band, (8, 1, 1))[:60]
        return out

    pattern = "000111"
    frames = [
        merged(f) if pattern[i % len(pattern)] == "1" else f
        for i, f in enumerate(still_frames[i % len(still_frames)] for i in range(100))
    ]
    _feed(rt, frames, start=60)
    later = sink.records[60:]
    assert rt.summary.fired == 0, [(r["frame"], r["raw"], r["reason"]) for r in later if r["fired"]]
    assert "hand_unstable" in {r["observation"]["reason"] for r in later}
    assert all(r["command"]["action"] in ("stop", "none", "hold") for r in later)


def test_a_second_hand_stops_the_chair_with_its_reason(bundle_dir: Path, still_frames) -> None:
    rt, sink = _runtime(bundle_dir)
    _feed(rt, [still_frames[i % len(still_frames)] for i in range(70)])
    two = still_frames[0].copy()
    x, y, w, h = sink.records[-1]["observation"]["box"]
    band = two[
        y + h // 4 : y + h // 4 + 60, : x + w
    ].copy()  # a band across the arm and hand: the other arm
    top = min(two.shape[0], y + h + 8)
    two[top : top + 60, : x + w] = band[: max(0, min(60, two.shape[0] - top))]
    _feed(rt, [two] * 3, start=70)
    last = sink.records[-3:]
    assert all(r["command"]["action"] == "stop" for r in last), [
        (r["observation"], r["reason"]) for r in last
    ]
    assert "two_regions" in {r["observation"]["reason"] for r in last}
    assert rt.summary.fired == 0


def test_a_calibration_box_without_a_hand_is_refused_and_the_chair_stays_stopped(
    bundle_dir: Path,
) -> None:
    rt, sink = _runtime(bundle_dir)
    empty = np.full((*SIZE, 3), 110, np.uint8)
    _feed(rt, [empty] * 40)
    assert "skin_calibration_failed" in {r["observation"]["reason"] for r in sink.records}
    assert all(r["command"]["action"] == "stop" for r in sink.records)
    assert rt.recogniser.stage.user_skin is None
    assert "no hand" in (rt.recogniser.stage.calibration_note or "")


def test_wheelintent_run_drives_the_hand_bundle_like_the_head(
    bundle_dir: Path, still_frames, tmp_path: Path
) -> None:
    import cv2

    from wheelintent.cli import main

    folder = tmp_path / "frames"
    folder.mkdir()
    for i in range(60):
        cv2.imwrite(str(folder / f"{i:04d}.png"), still_frames[i % len(still_frames)])
    out = tmp_path / "log.jsonl"
    key = bundle_dir.parent / f"{bundle_dir.name}-keys" / "bundle-signing.pub.pem"
    assert (
        main(
            [
                "run",
                "--bundle",
                str(bundle_dir),
                "--trusted-key",
                str(key),
                "--source",
                str(folder),
                "--fps",
                "25",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    rows = [json.loads(x) for x in out.read_text().splitlines() if x.strip()]
    assert len(rows) == 60 and not any(r["fired"] for r in rows)
    assert rows[0]["observation"]["reason"] == "skin_calibrating"


_SHIPPED = Path(__file__).resolve().parents[1] / "models" / "hand-default"


@pytest.mark.skipif(
    not (_SHIPPED / "bundle.json").is_file(), reason="models/hand-default is not installed"
)
def test_evaluate_scores_the_shipped_hand_bundle_as_the_runtime_runs_it(tmp_path: Path) -> None:
    from wheelintent.cli import main
    from wheelintent.synth.generate import generate_dataset

    data = generate_dataset(
        tmp_path / "d",
        "hand",
        subjects=1,
        seed=31,
        subject_offset=930,
        frames_per_pose=2,
        sequences_per_class=1,
        clips=1,
        clip_seconds=6.0,
        size=SIZE,
        progress=False,
    )
    out = tmp_path / "rep"
    assert (
        main(
            [
                "evaluate",
                "--bundle",
                str(_SHIPPED),
                "--data",
                str(data),
                "--report",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    rep = json.loads((out / "report.json").read_text())
    assert rep["tasks"] == ["hand_rotation", "hand_vertical"]
    assert rep["skin_sources"] == {
        "synth-hand-s930": "skin calibrated on 2 centre frames (frames.csv)"
    }
    assert {r["family"] for r in rep["window_rows"]} == {"rotation", "vertical"}
    assert rep["poses"]["all"]["observed_share"] == 1.0
    (clip,) = rep["clips"]["clips"]
    assert clip["content"] == "stationary" and clip["fired"] == 0  # a still hand fires nothing
    assert "hand observed" in (out / "report.md").read_text()
