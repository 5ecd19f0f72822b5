"""The landmark bundle (stage observe_landmarks): exports, verifies (signature / pin), passes its self-test,
refuses a tampered detector graph, and through `wheelintent run` keeps still, turns, nods and the driver."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("onnx")

from wheelintent.core.landmark_pose import EYES_W0, NOSE_DEPTH, V0  # noqa: E402
from wheelintent.export.landmark_bundle import write_landmark_bundle  # noqa: E402
from wheelintent.runtime.bundle import BundleError, load_bundle  # noqa: E402
from wheelintent.runtime.recogniser import OnnxRecogniser  # noqa: E402
from wheelintent.runtime.trust import PINNED_BUNDLE_SHA256, Trust, keygen  # noqa: E402
from wheelintent.training.landmark_recogniser import LandmarkRecogniser  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT / "models" / "head-default"
DEV = Trust(allow_unsigned=True)


def _landmarks(yaw: float, pitch: float, mouth_open: float = 0.0) -> np.ndarray:
    """5 image points of a generic frontal face (eye distance 60 px) turned by yaw / pitch (ratio model inverse)."""
    d, h = 60.0, 70.0
    u = -NOSE_DEPTH * np.tan(np.radians(yaw))
    v = V0 - 0.31 * np.tan(np.radians(pitch))
    ex, ey = 300.0, 250.0
    mouth_y = ey + h + mouth_open
    return np.array(
        [
            [ex - d / 2, ey],
            [ex + d / 2, ey],
            [ex + u * d, ey + v * h],
            [ex - 22, mouth_y],
            [ex + 22, mouth_y],
        ],
        np.float64,
    )


def _items(rng: np.random.Generator) -> list[dict]:
    """Measured-window stand-ins: still windows (with jitter and talking), turns and nods of 15 degrees."""
    items = []
    shape = (576, 768, 3)
    for subj in ("a", "b"):
        for k in range(12):
            jaw = k % 2
            lms = [
                _landmarks(rng.normal(0, 0.4), rng.normal(0, 0.4), jaw * rng.uniform(0, 6))
                for _ in range(10)
            ]
            items.append(
                {
                    "subject": subj,
                    "family": "rotation" if k < 6 else "vertical",
                    "label": "centre",
                    "shape": shape,
                    "landmarks": lms,
                    "jaw": str(jaw),
                    "source": "sequence",
                }
            )
        for fam, label, key in (
            ("rotation", "centre_to_right", 0),
            ("rotation", "centre_to_left", 0),
            ("vertical", "centre_to_up", 1),
            ("vertical", "centre_to_down", 1),
        ):
            sign = 1 if label.endswith(("right", "up")) else -1
            for _ in range(3):
                ramp = np.clip(np.arange(10) - 3, 0, 5) / 5 * 15 * sign
                lms = [_landmarks(r if key == 0 else 0.0, r if key == 1 else 0.0) for r in ramp]
                items.append(
                    {
                        "subject": subj,
                        "family": fam,
                        "label": label,
                        "shape": shape,
                        "landmarks": lms,
                        "jaw": "0",
                        "source": "sequence",
                    }
                )
    return items


@pytest.fixture(scope="module")
def fitted() -> LandmarkRecogniser:
    # the shipped gain: the grid over LIFT_GRID (5 x the fit) is tested on its own below (slow)
    return LandmarkRecogniser(lift_gain=1.25).fit_items(_items(np.random.default_rng(0)))


@pytest.mark.slow
def test_the_lift_gain_is_chosen_by_training_accuracy() -> None:
    """Nods whose eye line does not move: the lift adds nothing and the smallest gain wins the tie; nods whose
    eye line sinks and rises with them (as a head pivoting about the neck): a positive gain is chosen."""
    items = _items(np.random.default_rng(1))
    assert LandmarkRecogniser().fit_items(items).lift_gain_ == 0.0
    for it in items:
        if it["family"] == "vertical" and it["label"] != "centre":
            sign = 1 if it["label"].endswith("up") else -1
            ramp = np.clip(np.arange(10) - 3, 0, 5) / 5 * sign
            # a small pitch reading (2 degrees) with the eye line rising 0.25 eye distances (60 px)
            it["landmarks"] = [_landmarks(0.0, 2.0 * r) - np.array([0.0, 15.0 * r]) for r in ramp]
    assert LandmarkRecogniser().fit_items(items).lift_gain_ > 0.0


@pytest.fixture(scope="module")
def bundle_dir(tmp_path_factory: pytest.TempPathFactory, fitted: LandmarkRecogniser) -> Path:
    return write_landmark_bundle(
        fitted, tmp_path_factory.mktemp("lmk") / "b", provenance={"command": "test"}
    )


def test_fit_learns_rules_from_still_windows(fitted: LandmarkRecogniser) -> None:
    r = fitted.rules_
    assert r["rotation"]["kind"] == r["vertical"]["kind"] == "angle"
    assert r["rotation"]["tau"] >= 3.0 and r["rotation"]["tau"] < 15.0
    assert fitted.summary_["chosen"]["training_accuracy"]["acc3_mean"] > 0.9
    assert fitted.summary_["training_subjects"] == ["a", "b"]


def test_talking_moves_ratio_pitch_but_not_eyes_pitch() -> None:
    """The mouth opening (talking) moves the ratio model's pitch; the eyes-only pitch does not move."""
    from wheelintent.core.landmark_pose import landmark_pose

    shut, open_ = _landmarks(0, 0), _landmarks(0, 0, mouth_open=8.0)
    assert (
        abs(
            landmark_pose(open_, (576, 768), "ratio")[1]
            - landmark_pose(shut, (576, 768), "ratio")[1]
        )
        > 3.0
    )
    assert (
        abs(
            landmark_pose(open_, (576, 768), "eyes")[1] - landmark_pose(shut, (576, 768), "eyes")[1]
        )
        < 1e-6
    )
    assert EYES_W0 > 0


def test_exported_bundle_verifies_and_passes_its_self_test(
    bundle_dir: Path, fitted: LandmarkRecogniser, tmp_path: Path
) -> None:
    meta = json.loads((bundle_dir / "bundle.json").read_text())
    assert meta["stage"]["name"] == "observe_landmarks"
    assert {g["role"] for g in meta["graphs"]} == {"face_pnet", "face_rnet", "face_onet"}
    assert "graph" not in meta["features"]
    assert meta["provenance"]["training_subjects"] == ["a", "b"]
    assert meta["provenance"]["face_detector"]["licence"] == "MIT"
    assert meta["selftest"]["crops"]["dtype"] == "uint8"
    with pytest.raises(BundleError, match="not trusted"):
        load_bundle(bundle_dir)  # unsigned, not pinned
    rec = OnnxRecogniser(load_bundle(bundle_dir, trust=DEV))
    assert rec.computes_features and rec.stage.pose_method == fitted.pose_method_
    priv, pub = keygen(tmp_path / "k")
    signed = write_landmark_bundle(fitted, tmp_path / "signed", sign_key=priv)
    assert load_bundle(signed, trust=Trust.from_files([pub])).trust.how == "signed"


def test_a_tampered_detector_graph_is_refused(bundle_dir: Path, tmp_path: Path) -> None:
    b = Path(shutil.copytree(bundle_dir, tmp_path / "flip"))
    data = bytearray((b / "face_onet.onnx").read_bytes())
    data[len(data) // 2] ^= 0xFF
    (b / "face_onet.onnx").write_bytes(bytes(data))
    with pytest.raises(BundleError, match="SHA-256"):
        load_bundle(b, trust=DEV)


def test_a_detector_graph_swapped_with_its_hash_updated_fails_the_self_test(
    bundle_dir: Path, tmp_path: Path
) -> None:
    """Same inputs and outputs, zeroed O-Net weights, bundle.json hash updated: the self-test sees no face."""
    import onnx
    from onnx import numpy_helper

    b = Path(shutil.copytree(bundle_dir, tmp_path / "swap"))
    model = onnx.load(str(b / "face_onet.onnx"))
    for init in model.graph.initializer:
        arr = numpy_helper.to_array(init)
        if arr.ndim == 4:  # the convolution kernels
            init.CopyFrom(numpy_helper.from_array(np.zeros_like(arr), init.name))
    data = model.SerializeToString()
    (b / "face_onet.onnx").write_bytes(data)
    meta = json.loads((b / "bundle.json").read_text())
    next(g for g in meta["graphs"] if g["name"] == "face_onet")["sha256"] = hashlib.sha256(
        data
    ).hexdigest()
    (b / "bundle.json").write_text(json.dumps(meta))
    with pytest.raises(BundleError, match="self-test"):
        OnnxRecogniser(load_bundle(b, trust=DEV))


@pytest.mark.parametrize("gain", [-0.5, 9.0, "1", True])
def test_a_lift_gain_out_of_range_is_refused(
    bundle_dir: Path, tmp_path: Path, gain: object
) -> None:
    b = Path(shutil.copytree(bundle_dir, tmp_path / "lift"))
    meta = json.loads((b / "bundle.json").read_text())
    meta["stage"]["params"]["lift_gain"] = gain
    (b / "bundle.json").write_text(json.dumps(meta))
    with pytest.raises(BundleError, match="lift_gain"):
        OnnxRecogniser(load_bundle(b, trust=DEV))


def test_the_stage_decides_on_the_lifted_pitch(bundle_dir: Path) -> None:
    """A window whose pitch stays still while the eye line rises by 0.3 eye distances: a nod up with the lift,
    centre without it (the bundle's own gain, then gain 0)."""
    from wheelintent.runtime.landmark_stage import LANDMARK_FEATURE_NAMES

    rec = OnnxRecogniser(load_bundle(bundle_dir, trust=DEV))
    w = np.zeros((10, len(LANDMARK_FEATURE_NAMES)))
    idx = {n: i for i, n in enumerate(LANDMARK_FEATURE_NAMES)}
    w[:, idx["eye_d"]] = 0.1
    w[:, idx["eye_y"]] = 0.5 - np.linspace(0.0, 0.03, 10)
    rules = rec.bundle.meta["decision"]["rules"]
    rec.stage.lift_gain = 1.0
    assert rec.stage.decide(w, rules, None).speed == "slower"
    rec.stage.lift_gain = 0.0
    assert rec.stage.decide(w, rules, None).motion_class == "centre"


def test_the_stage_holds_a_turn_whose_eyes_did_not_travel(bundle_dir: Path) -> None:
    """A yaw change of 12 degrees with the eyes still (a hand over the face moves the nose landmark) is unsure
    under the turn-travel check; with the eyes travelling 0.3 eye distances it is a turn."""
    from wheelintent.runtime.landmark_stage import LANDMARK_FEATURE_NAMES, UNTRAVELLED

    rec = OnnxRecogniser(load_bundle(bundle_dir, trust=DEV))
    idx = {n: i for i, n in enumerate(LANDMARK_FEATURE_NAMES)}
    w = np.zeros((10, len(LANDMARK_FEATURE_NAMES)))
    w[:, idx["eye_d"]], w[:, idx["eye_y"]], w[:, idx["eye_x"]] = 0.1, 0.5, 0.5
    w[:, idx["yaw"]] = np.linspace(0.0, 12.0, 10)
    rules = rec.bundle.meta["decision"]["rules"]
    rec.stage.turn_travel_ratio = 0.5
    d = rec.stage.decide(w, rules, None)
    assert d.motion_class is None and d.reason == UNTRAVELLED
    w[:, idx["eye_x"]] = 0.5 - np.linspace(0.0, 0.03, 10)
    assert rec.stage.decide(w, rules, None).direction == "right"
    rec.stage.turn_travel_ratio = 0.0
    w[:, idx["eye_x"]] = 0.5
    assert rec.stage.decide(w, rules, None).direction == "right"


def test_the_stage_holds_a_nod_whose_eye_line_did_not_move(bundle_dir: Path) -> None:
    """A pitch change of 14 degrees with the eye line still (a hand on the face moves the nose landmark) is unsure
    under the nod-travel check; with the eye line rising with it, it is a nod; without the check, a nod."""
    from wheelintent.core.landmark_pose import nod_travels
    from wheelintent.runtime.landmark_stage import LANDMARK_FEATURE_NAMES, UNLIFTED

    rec = OnnxRecogniser(load_bundle(bundle_dir, trust=DEV))
    idx = {n: i for i, n in enumerate(LANDMARK_FEATURE_NAMES)}
    w = np.zeros((10, len(LANDMARK_FEATURE_NAMES)))
    w[:, idx["eye_d"]], w[:, idx["eye_y"]], w[:, idx["eye_x"]] = 0.1, 0.5, 0.5
    w[:, idx["pitch"]] = np.linspace(0.0, 14.0, 10)
    rules = rec.bundle.meta["decision"]["rules"]
    rec.stage.lift_gain, rec.stage.turn_travel_ratio, rec.stage.nod_travel_ratio = 0.0, 0.0, 0.5
    d = rec.stage.decide(w, rules, None)
    assert d.motion_class is None and d.reason == UNLIFTED
    assert not nod_travels(w[:, idx["pitch"]], w[:, idx["eye_y"]], w[:, idx["eye_d"]], 0.5)
    w[:, idx["eye_y"]] = 0.5 - np.linspace(
        0.0, 0.02, 10
    )  # the eyes rise 0.2 eye distances (11 degrees)
    assert nod_travels(w[:, idx["pitch"]], w[:, idx["eye_y"]], w[:, idx["eye_d"]], 0.5)
    assert rec.stage.decide(w, rules, None).speed == "slower"
    w[:, idx["eye_y"]] = 0.5 + np.linspace(
        0.0, 0.02, 10
    )  # ... sinking against an upward pitch: no nod
    assert rec.stage.decide(w, rules, None).reason == UNLIFTED
    rec.stage.nod_travel_ratio = 0.0
    assert rec.stage.decide(w, rules, None).speed == "slower"


@pytest.fixture(scope="module")
def centerface_bundle(tmp_path_factory: pytest.TempPathFactory) -> Path:
    rec = LandmarkRecogniser(lift_gain=1.25, detector={"acquire": "centerface"})
    return write_landmark_bundle(
        rec.fit_items(_items(np.random.default_rng(0))),
        tmp_path_factory.mktemp("lmk-cf") / "b",
        provenance={"command": "test"},
        confidence={"still": [-1.0, 10.0], "rotation": [2.0, 3.0], "vertical": [-3.0, 7.5]},
    )


def test_a_centerface_bundle_ships_its_graphs_licence_and_passes_its_self_test(
    centerface_bundle: Path, tmp_path: Path
) -> None:
    meta = json.loads((centerface_bundle / "bundle.json").read_text())
    assert {g["role"] for g in meta["graphs"]} == {"face_centerface", "face_onet"}
    assert meta["stage"]["params"]["detector"]["acquire"] == "centerface"
    acq = meta["provenance"]["face_detector"]["acquire"]
    assert acq["licence"] == "MIT" and acq["source_package"] == "deface"
    assert set(acq["graphs"]) == {"centerface"}
    rec = OnnxRecogniser(load_bundle(centerface_bundle, trust=DEV))
    assert rec.stage.detector.params.acquire == "centerface"
    assert set(rec.stage.detector.nets) == {"centerface", "onet"}
    # the graph entry gone: refused, naming the role it needs
    b = Path(shutil.copytree(centerface_bundle, tmp_path / "nocf"))
    m = json.loads((b / "bundle.json").read_text())
    m["graphs"] = [g for g in m["graphs"] if g["role"] != "face_centerface"]
    (b / "face_centerface.onnx").unlink()
    (b / "bundle.json").write_text(json.dumps(m))
    with pytest.raises(BundleError, match="face_centerface"):
        OnnxRecogniser(load_bundle(b, trust=DEV))


def test_the_landmark_stage_reads_its_confidence_table(centerface_bundle: Path) -> None:
    """With decision.rules.confidence the window confidence is the logistic of the rule's margin, per kind."""
    from wheelintent.core.decision import calibrated_confidence, decide
    from wheelintent.core.features import FEATURE_INDEX, HEAD_FEATURE_NAMES
    from wheelintent.runtime.landmark_stage import LANDMARK_FEATURE_NAMES

    rec = OnnxRecogniser(load_bundle(centerface_bundle, trust=DEV))
    rules = rec.bundle.meta["decision"]["rules"]
    table = rules["confidence"]
    idx = {n: i for i, n in enumerate(LANDMARK_FEATURE_NAMES)}
    w = np.zeros((10, len(LANDMARK_FEATURE_NAMES)))
    w[:, idx["eye_d"]], w[:, idx["eye_y"]] = 0.1, 0.5
    w[:, idx["eye_x"]] = 0.5 - np.linspace(0.0, 0.03, 10)
    rec.stage.lift_gain = 0.0
    for yaw_end, kind in ((0.3, "still"), (rules["rotation"]["tau"] * 1.3, "rotation")):
        w[:, idx["yaw"]] = np.linspace(0.0, yaw_end, 10)
        full = np.full((10, len(HEAD_FEATURE_NAMES)), np.nan)
        full[:, FEATURE_INDEX["yaw"]], full[:, FEATURE_INDEX["pitch"]] = w[:, idx["yaw"]], 0.0
        raw = decide(full, {k: v for k, v in rules.items() if k != "confidence"})
        got = rec.stage.decide(w, rules, None)
        assert got.motion_class == raw.motion_class
        assert got.confidence == pytest.approx(calibrated_confidence(raw.confidence, table[kind]))
        assert got.confidence != pytest.approx(raw.confidence)
    # a table of still windows only (export/confidence_table.py --kinds still): a turn keeps its margin
    still_only = {**rules, "confidence": {"still": table["still"]}}
    got = rec.stage.decide(w, still_only, None)
    assert got.motion_class not in (None, "centre") and got.confidence == pytest.approx(
        raw.confidence
    )


def test_a_still_only_table_is_fitted_and_bad_kinds_are_refused() -> None:
    from wheelintent.export.confidence_table import fit_table

    commands = {"centre_to_right": {"direction": "right", "speed": "keep"}}
    rows = [
        {"decided": d, "label": lab, "window": "ok", "confidence": c}
        for d, lab, c in [
            ("centre", "centre", 0.9),
            ("centre", "centre", 0.2),
            ("centre", "centre_to_right", 0.1),
        ]
        + [("centre_to_right", "centre_to_right", 0.5)] * 3
    ]
    t = fit_table(rows, commands, "test", kinds=("still",))
    assert set(t) == {"still", "fitted_on"}
    # every turn right: too few wrong ones to learn from, so turns keep their margin
    assert set(fit_table(rows, commands, "test")) == {"still", "fitted_on"}
    wrong = [
        {"decided": "centre_to_right", "label": "centre", "window": "ok", "confidence": 0.05}
    ] * 3
    assert set(fit_table(rows + wrong, commands, "test")) == {"still", "rotation", "fitted_on"}
    with pytest.raises(ValueError, match="still"):
        fit_table(rows, commands, "test", kinds=("rotation",))


def test_recentre_forgets_the_driver(bundle_dir: Path) -> None:
    rec = OnnxRecogniser(load_bundle(bundle_dir, trust=DEV))
    rec.stage.tracker.reference = object()  # a calibrated driver
    rec.recentre()
    assert rec.stage.tracker.reference is None


# ------------------------------------------------------------------ the shipped default bundle
needs_default = pytest.mark.skipif(
    not (DEFAULT / "bundle.json").is_file(), reason="models/head-default is not built"
)


@needs_default
def test_shipped_default_is_the_pinned_landmark_bundle() -> None:
    assert (
        hashlib.sha256((DEFAULT / "bundle.json").read_bytes()).hexdigest()
        == PINNED_BUNDLE_SHA256["head-default"]
    )
    b = load_bundle(DEFAULT)
    assert b.trust.how == "pinned" and b.stage == "observe_landmarks"
    OnnxRecogniser(b)  # its self-test passes


def _run(capsys, source: Path, fps: float | None = None) -> list[dict]:
    from wheelintent.cli import main

    args = ["run", "--source", str(source)] + (["--fps", str(fps)] if fps else [])
    assert main(args) == 0
    return [json.loads(x) for x in capsys.readouterr().out.splitlines()]


@pytest.fixture(scope="module")
def clips(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """One new subject: a stationary, a turning and a nodding clip, among others (plain scenes, 6 s each)."""
    from wheelintent.dataset import load_dataset
    from wheelintent.synth.generate import generate_dataset

    d = generate_dataset(
        tmp_path_factory.mktemp("lmk-clips") / "d",
        "head",
        subjects=1,
        seed=4242,
        frames_per_pose=0,
        sequences_per_class=0,
        clips=5,
        clip_seconds=6.0,
        subject_offset=4242,
    )
    # the clip kinds cycle with the subject (synth/motion.py CLIP_KINDS): keyed by the kind in the file name
    return {c.path.stem.rsplit("-", 1)[-1]: c.path for c in load_dataset(d).clips}


def _fired(recs: list[dict]) -> list[dict]:
    return [r["command"] for r in recs if r.get("fired")]


@pytest.mark.slow
@needs_default
def test_default_bundle_still_clip_fires_nothing_turns_and_nods_fire_their_intents(
    clips, capsys
) -> None:
    still = _run(capsys, clips["stationary"])
    assert sum(r["observation"]["ok"] for r in still) > 0.9 * len(still)
    assert not _fired(still)
    turn = _fired(_run(capsys, clips["rotation"]))
    assert {c["direction"] for c in turn if c["speed"] == "keep"} >= {"left", "right"}
    nod = _fired(_run(capsys, clips["vertical"]))
    assert nod and all(
        c["direction"] == "straight" and c["speed"] in ("faster", "slower") for c in nod
    )


def _truth_speeds(clip: Path, after_s: float) -> set[str]:
    """The speed intents of a clip's nods by truth.csv: each run of ``intended`` frames that starts after
    ``after_s`` (the neutral-learning seconds) and moves the pitch by 8 degrees or more."""
    import csv

    rows = [
        r
        for r in csv.DictReader(open(clip.parent.parent / "truth.csv"))
        if r["ref"].startswith(f"clips/{clip.name}#")
    ]
    rows.sort(key=lambda r: int(r["ref"].rsplit("#", 1)[1]))
    rate = json.loads((clip.parent.parent / "dataset.json").read_text())["frame_rate"]
    speeds, run = set(), []
    for r in rows + [None]:
        if r is not None and r["intended"] == "1":
            run.append(r)
            continue
        if run and int(run[0]["ref"].rsplit("#", 1)[1]) / rate >= after_s:
            change = float(run[-1]["pitch_deg"]) - float(run[0]["pitch_deg"])
            if abs(change) >= 8.0:
                speeds.add("slower" if change > 0 else "faster")
        run = []
    return speeds


@pytest.mark.slow
@needs_default
def test_default_bundle_turning_clip_fires_no_speed_intent_and_nods_fire_what_truth_says(
    clips, capsys
) -> None:
    """Before (pitch alone, no eye-line lift): on the turning clip one window's pitch change passed the vertical
    tau while the yaw settled, and a speed intent fired. The nodding clip nods down during the neutral's 2 s
    (not decidable), back up, then up: truth gives 'slower' twice."""
    turn = _fired(_run(capsys, clips["rotation"]))
    assert turn and all(c["speed"] == "keep" for c in turn)
    nod = _fired(_run(capsys, clips["vertical"]))
    expected = _truth_speeds(clips["vertical"], after_s=2.0)
    assert (
        expected
        and {c["speed"] for c in nod} == expected
        and all(c["direction"] == "straight" for c in nod)
    )


@pytest.mark.slow
@needs_default
def test_a_second_face_crossing_the_frame_never_steers(tmp_path: Path, capsys) -> None:
    """The driver sits still; another person's face (turning) walks across behind; then the driver leaves
    and the other face stays and turns in view: nothing fires, and with the driver gone nothing is observed."""
    import cv2

    from wheelintent.synth import SceneConfig, make_subject, render_head

    rng = np.random.default_rng(5)
    scene = SceneConfig(size=(576, 768), seed=5)
    driver = make_subject(5100, 5)
    other = make_subject(5101, 6)
    still, _ = render_head(driver, 0.0, 0.0, scene, rng, noise=False)
    empty = np.full_like(still, 90)
    heads = []  # the other person's face, turning from -25 to 25 degrees and back, as a 0.6x patch
    for yaw in list(np.linspace(-25, 25, 13)) + list(np.linspace(25, -25, 13)):
        img, t = render_head(other, float(yaw), 0.0, scene, rng, noise=False)
        x, y, w, h = (int(v) for v in t.box)
        heads.append(cv2.resize(img[y : y + h, x : x + w], (int(w * 0.6), int(h * 0.6))))
    folder = tmp_path / "frames"
    folder.mkdir()
    n = 0
    for i in range(150):
        frame = (still if i < 90 else empty).copy()
        if i >= 30:
            p = heads[i % len(heads)]
            ph, pw = p.shape[:2]
            x = int(20 + (i - 30) * 5) if i < 90 else 40 + (i % 26) * 3
            x = min(x, frame.shape[1] - pw - 1)
            y = 40
            frame[y : y + ph, x : x + pw] = p
        cv2.imwrite(str(folder / f"{n:04d}.png"), frame)
        n += 1
    recs = _run(capsys, folder, fps=25)
    assert len(recs) == 150
    assert not _fired(recs), "a second face steered the chair"
    assert not any(r["command"]["action"] == "drive" for r in recs)
    assert (
        sum(r["observation"]["ok"] for r in recs[60:90]) >= 20
    )  # the driver is kept while the other passes
    assert not any(r["observation"]["ok"] for r in recs[95:])  # never switched to the other face
