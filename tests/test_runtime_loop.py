"""The loop end to end on drawn frames: JSON lines, stop on no face / unreadable frames, recentre, stalls."""

from __future__ import annotations

import io
import json
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

pytest.importorskip("onnx")

from testkit import BrokenSink, head_frame  # noqa: E402

from wheelintent.export.bundle_writer import write_head_bundle  # noqa: E402
from wheelintent.export.handmade import handmade_head_state  # noqa: E402
from wheelintent.runtime.bundle import load_bundle  # noqa: E402
from wheelintent.runtime.capture import Frame, LatestFrameGrabber  # noqa: E402
from wheelintent.runtime.loop import Runtime, run  # noqa: E402
from wheelintent.runtime.recogniser import OnnxRecogniser  # noqa: E402
from wheelintent.runtime.sinks import JsonLinesSink, LinkSink, LoggingLink  # noqa: E402
from wheelintent.runtime.trust import Trust  # noqa: E402

#: bundles this module writes itself are unsigned: load them under the development flag
DEV = Trust(allow_unsigned=True)


BLANK = np.full((240, 320, 3), (70, 80, 60), np.uint8)


@pytest.fixture(scope="module")
def bundle_dir(tmp_path_factory) -> Path:
    return write_head_bundle(
        handmade_head_state(crop_size=24),
        tmp_path_factory.mktemp("b") / "b",
        provenance={"training_data": []},
        policy={"neutral_seconds": 0.4},
    )


def runtime(bundle_dir: Path, **kw) -> tuple[Runtime, io.StringIO, LoggingLink]:
    out = io.StringIO()
    link = LoggingLink()
    rt = Runtime(
        OnnxRecogniser(load_bundle(bundle_dir, trust=DEV)),
        [JsonLinesSink(out), LinkSink(link, 25.0)],
        source_rate=25.0,
        **kw,
    )
    return rt, out, link


def test_records_calibrate_then_decide_and_are_json(bundle_dir: Path) -> None:
    rt, out, _ = runtime(bundle_dir)
    recs = [rt.process(Frame(i, i / 25.0, head_frame())) for i in range(30)]
    lines = [json.loads(x) for x in out.getvalue().splitlines()]
    assert len(lines) == 30 and lines[-1] == recs[-1]
    assert all(r["command"]["action"] == "stop" and r["reason"] == "calibrating" for r in recs[:10])
    assert recs[-1]["neutral"] == "ready" and recs[-1]["raw"] is not None
    for key in ("raw", "command", "reason", "timing", "fired", "window", "observation"):
        assert key in recs[-1]
    assert set(recs[-1]["timing"]) == {"observe_ms", "features_ms", "decide_ms", "frame_ms"}
    assert not any(r["fired"] for r in recs)  # a still head fires nothing


@pytest.mark.parametrize("bad", ["no_face", "unreadable"])
def test_lost_face_or_unreadable_frame_stops_never_the_last_guess(
    bundle_dir: Path, bad: str
) -> None:
    rt, _, link = runtime(bundle_dir)
    for i in range(25):
        rt.process(Frame(i, i / 25.0, head_frame()))
    img = BLANK if bad == "no_face" else None
    rec = rt.process(Frame(25, 1.0, img, "unreadable: test"))
    assert rec["command"]["action"] == "stop" and rec["raw"] is None
    assert rec["reason"] in ("no_skin", "lost", "unreadable: test")
    assert ("stop", rec["reason"]) in link.sent
    # the next 9 windows still hold the bad frame: all stop
    recs = [rt.process(Frame(26 + i, 1.04 + i / 25.0, head_frame())) for i in range(9)]
    assert all(r["command"]["action"] == "stop" for r in recs)
    assert rt.process(Frame(35, 1.4, head_frame()))["command"]["action"] != "stop"


def test_recentre_relearns_the_neutral_pose(bundle_dir: Path) -> None:
    rt, _, _ = runtime(bundle_dir)
    for i in range(20):
        rt.process(Frame(i, i / 25.0, head_frame()))
    first = rt.neutral.value.copy()
    rt.recentre()
    recs = [rt.process(Frame(20 + i, (20 + i) / 25.0, head_frame(turn=12))) for i in range(12)]
    assert recs[0]["reason"] == "calibrating"
    assert rt.neutral.ready and rt.neutral.sessions == 2
    assert not np.allclose(first[:3], rt.neutral.value[:3])


def test_a_stalled_camera_stops_the_chair_within_the_timeout(bundle_dir: Path) -> None:
    rt, out, link = runtime(bundle_dir)
    gate = threading.Event()
    state = {"n": 0}

    def grab():
        state["n"] += 1
        if state["n"] > 15:
            gate.wait(5.0)  # the camera stops delivering
            return False, None
        time.sleep(0.01)
        state["t_last"] = time.monotonic()
        return True, head_frame()

    src = LatestFrameGrabber(grab, name="fake", frame_rate=25.0)
    t0 = time.monotonic()
    done = threading.Thread(target=lambda: run(rt, src, max_frames=200))
    done.start()
    while not any(s[0] == "stop" and s[1] == "frame_timeout" for s in link.sent):
        assert time.monotonic() - t0 < 5.0, "no stop after the camera stalled"
        time.sleep(0.01)
    t_stop = time.monotonic()
    gate.set()
    src.close()
    done.join(5.0)
    # the stop comes frame_timeout_s (0.5) after the last frame, plus scheduling slack
    assert 0.4 <= t_stop - state["t_last"] < 0.5 + 0.5
    assert any(json.loads(x).get("event") == "stop" for x in out.getvalue().splitlines())


def test_file_sources_are_processed_every_frame_once_by_the_cli(
    bundle_dir: Path, tmp_path: Path
) -> None:
    from wheelintent.cli import main

    folder = tmp_path / "frames"
    folder.mkdir()
    for i in range(30):
        cv2.imwrite(str(folder / f"{i:03d}.png"), head_frame())
    out = tmp_path / "out.jsonl"
    video = tmp_path / "ann.mp4"
    assert (
        main(
            [
                "run",
                "--bundle",
                str(bundle_dir),
                "--source",
                str(folder),
                "--out",
                str(out),
                "--annotate",
                str(video),
                "--confirm",
                "3",
                "--allow-unsigned",
            ]
        )
        == 0
    )
    recs = [json.loads(x) for x in out.read_text().splitlines()]
    assert [r["frame"] for r in recs] == list(range(30))
    assert not any(r["fired"] for r in recs)
    cap = cv2.VideoCapture(str(video))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 30


def test_cli_refuses_a_tampered_bundle(bundle_dir: Path, tmp_path: Path, capsys) -> None:
    import shutil

    from wheelintent.cli import main

    b = tmp_path / "b"
    shutil.copytree(bundle_dir, b)
    (b / "head_features.onnx").write_bytes(b"garbage")
    assert main(["run", "--bundle", str(b), "--source", str(tmp_path), "--allow-unsigned"]) == 1
    err = capsys.readouterr().err
    assert "bundle refused" in err and "head_features.onnx" in err and "SHA-256" in err


def test_a_frame_that_breaks_the_pipeline_stops_instead_of_crashing(bundle_dir: Path) -> None:
    rt, _, _ = runtime(bundle_dir)
    for i in range(25):
        rt.process(Frame(i, i / 25.0, head_frame()))
    rec = rt.process(Frame(25, 1.0, np.zeros((0, 0, 3), np.uint8)))  # an empty image
    assert rec["command"]["action"] == "stop" and rec["reason"] == "frame_size_unsupported"


def test_json_sink_writes_null_for_nan() -> None:
    out = io.StringIO()
    JsonLinesSink(out).window({"x": float("nan"), "y": [1.0, float("inf")]}, None)  # type: ignore[arg-type]
    assert json.loads(out.getvalue()) == {"x": None, "y": [1.0, None]}


def test_a_30fps_video_is_resampled_to_the_bundles_rate(bundle_dir: Path, tmp_path: Path) -> None:
    from wheelintent.cli import main

    path = tmp_path / "v30.avi"
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (320, 240))
    for _ in range(36):
        vw.write(head_frame())
    vw.release()
    out = tmp_path / "o.jsonl"
    assert (
        main(
            [
                "run",
                "--bundle",
                str(bundle_dir),
                "--source",
                str(path),
                "--out",
                str(out),
                "--allow-unsigned",
            ]
        )
        == 0
    )
    recs = [json.loads(x) for x in out.read_text().splitlines()]
    assert len(recs) == 36 and all(r["window"]["resampled"] for r in recs)
    # 10 frames at 25 fps span 0.36 s = 10.8 frames at 30 fps: the first full window ends at frame 11
    assert [r["window"]["reason"] for r in recs[:11]] == ["filling"] * 11 and recs[11]["window"][
        "valid"
    ]


def test_recentre_stops_even_with_a_hold_policy_and_a_failing_sink_does_not_block_the_link(
    bundle_dir: Path,
) -> None:
    from dataclasses import replace

    from wheelintent.runtime.safety import Policy

    link = LoggingLink()
    rec = OnnxRecogniser(load_bundle(bundle_dir, trust=DEV))
    policy = replace(Policy.from_dict(rec.bundle.policy), on_no_observation="hold")
    rt = Runtime(rec, [BrokenSink(), LinkSink(link, 25.0)], policy=policy, source_rate=25.0)
    for i in range(20):
        rt.process(Frame(i, i / 25.0, head_frame()))
    rt.recentre()
    r = rt.process(Frame(20, 0.8, head_frame()))
    assert r["command"]["action"] == "stop" and r["reason"] == "calibrating"
    assert ("stop", "calibrating") in link.sent and rt.summary.sink_errors == 21
    rt.stall("frame_timeout")
    assert link.sent[-1] == ("stop", "frame_timeout")


def test_a_head_carried_across_the_view_fires_nothing(bundle_dir: Path) -> None:
    """A body that leans or leaves carries the head sideways (here 10 px a frame, an 85 px face: across the
    320 px view in 1.3 s, as the synthetic 'leaves' clips do), turning it as it goes: the windows over
    which the box travelled more than policy.max_box_drift are undecided (hold), and nothing fires."""
    rt, _, link = runtime(bundle_dir)
    for i in range(20):
        rt.process(Frame(i, i / 25.0, head_frame()))
    recs = [
        rt.process(Frame(20 + i, (20 + i) / 25.0, head_frame(dx=-10 * i, turn=-i // 2)))
        for i in range(12)
    ]
    moving = [r for r in recs if r["window"]["valid"] and r["window"]["drift"] > 0.3]
    assert len(moving) >= 6, [r["window"] for r in recs]
    assert all(
        r["reason"] == "head_translating" and r["command"]["action"] == "hold" for r in moving
    )
    assert not any(r["fired"] for r in recs)
    # once the head rests at its new place for a window, its windows are read again
    rest = [
        rt.process(Frame(32 + i, (32 + i) / 25.0, head_frame(dx=-110, turn=-5))) for i in range(12)
    ]
    assert (
        rest[-1]["window"]["valid"]
        and rest[-1]["window"]["drift"] < 0.05
        and rest[-1]["reason"] != "head_translating"
    )
