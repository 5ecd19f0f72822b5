"""Issue 11 item 1: a bundle states the frame sizes and the smallest face it measures; nothing smaller drives."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

pytest.importorskip("onnx")

from testkit import video_frames  # noqa: E402

from wheelintent.export.bundle_writer import HeadState, write_head_bundle  # noqa: E402
from wheelintent.export.handmade import handmade_head_state  # noqa: E402
from wheelintent.runtime.bundle import load_bundle  # noqa: E402
from wheelintent.runtime.capture import Frame  # noqa: E402
from wheelintent.runtime.loop import Runtime  # noqa: E402
from wheelintent.runtime.recogniser import OnnxRecogniser, frame_size_problem  # noqa: E402
from wheelintent.runtime.sinks import LinkSink, LoggingLink  # noqa: E402
from wheelintent.runtime.trust import Trust  # noqa: E402

DEV = Trust(allow_unsigned=True)
DEFAULT = Path(__file__).resolve().parents[1] / "models" / "head-default"


def head_frame(h: int = 240, w: int = 320) -> np.ndarray:
    img = np.full((h, w, 3), (70, 80, 60), np.uint8)
    cx, cy = w // 2, h * 110 // 240
    cv2.ellipse(img, (cx, cy), (w // 8, h * 55 // 240), 0, 0, 360, (110, 140, 195), -1)
    cv2.circle(img, (cx - 15, cy - 15), 5, (40, 40, 40), -1)
    cv2.circle(img, (cx + 15, cy - 15), 5, (40, 40, 40), -1)
    return img


def _bundle(tmp_path: Path, **kw) -> Path:
    st = handmade_head_state(crop_size=24)
    fields = {k: getattr(st, k) for k in HeadState.__dataclass_fields__}
    fields.update(kw)
    return write_head_bundle(
        HeadState(**fields), tmp_path / "b", provenance={}, policy={"neutral_seconds": 0.0}
    )


def test_exporter_writes_the_frame_range_and_smallest_face_from_the_training_size(
    tmp_path: Path,
) -> None:
    b = _bundle(tmp_path, image_size=(480, 640), frame_size=None)
    frames = json.loads((b / "bundle.json").read_text())["frames"]
    assert frames["min_face_px"] == 24  # the crop size
    assert frames["frame_size"] == {"min": [240, 320], "max": [960, 1280]}
    bundle = load_bundle(b, trust=DEV)
    assert bundle.min_face_px == 24 and bundle.frame_size_range == ((240, 320), (960, 1280))
    assert frame_size_problem(bundle, (480, 640, 3)) is None
    msg = frame_size_problem(bundle, (120, 160, 3))
    assert msg and "160x120" in msg and "320x240" in msg and "1280x960" in msg


def test_a_face_under_min_face_px_is_not_observed_and_the_chair_stops(tmp_path: Path) -> None:
    from wheelintent.export.bundle_writer import ExportError

    with pytest.raises(ExportError, match="min_face_px 120 is larger than the smallest frame"):
        _bundle(tmp_path / "0", min_face_px=120)  # the hand-made state's frames start at 96x128
    rec = OnnxRecogniser(
        load_bundle(
            _bundle(tmp_path, min_face_px=120, frame_size=((200, 300), (1152, 1536))), trust=DEV
        )
    )
    link = LoggingLink()
    rt = Runtime(rec, [LinkSink(link, 25.0)], source_rate=25.0)
    recs = [rt.process(Frame(i, i / 25.0, head_frame())) for i in range(20)]
    assert all(
        r["observation"]["reason"] == "face_too_small" and r["observation"]["box"] for r in recs
    )
    assert all(r["command"]["action"] == "stop" for r in recs)
    # the same frames with a bundle that measures faces of this size are observed
    rec2 = OnnxRecogniser(load_bundle(_bundle(tmp_path / "2", min_face_px=24), trust=DEV))
    assert rec2.frame(head_frame()).ok


def test_a_frame_outside_the_range_is_refused_per_frame(tmp_path: Path) -> None:
    rec = OnnxRecogniser(
        load_bundle(
            _bundle(tmp_path, image_size=(240, 320), frame_size=((200, 300), (300, 400))), trust=DEV
        )
    )
    assert rec.frame(head_frame()).ok
    for h, w in ((120, 160), (480, 640), (240, 500)):
        r = rec.frame(cv2.resize(head_frame(), (w, h)))
        assert not r.ok and r.reason == "frame_size_unsupported"
    assert rec.frame(head_frame()[:, :, 0]).reason == "frame_size_unsupported"  # not a colour image


import wheelintent.synth as synth  # noqa: E402


@pytest.fixture(scope="module")
def still_clip(tmp_path_factory) -> list[np.ndarray]:
    """The still-head clip of issue 11 (a synthetic subject no bundle saw, 8 s at 576x768)."""
    root = tmp_path_factory.mktemp("still")
    data = synth.generate_dataset(
        root / "d",
        "head",
        subjects=1,
        seed=9,
        subject_offset=90,
        clips=1,
        clip_seconds=8.0,
        frames_per_pose=0,
        sequences_per_class=0,
        size=(576, 768),
    )
    return video_frames(next((data / "clips").glob("*.mp4")))


@pytest.mark.slow
@pytest.mark.skipif(
    not (DEFAULT / "bundle.json").is_file(), reason="models/head-default is not built"
)
@pytest.mark.parametrize("size", [(768, 576), (192, 144), (64, 48), (32, 24), (16, 12)])
def test_still_head_resized_fires_no_drive(still_clip, tmp_path: Path, capsys, size) -> None:
    """Before: 192x144 and 32x24 each fired a drive (of 200 frames); now they are refused and stop."""
    from wheelintent.cli import main

    folder = tmp_path / "f"
    folder.mkdir()
    for i, f in enumerate(still_clip):
        cv2.imwrite(str(folder / f"{i:04d}.png"), cv2.resize(f, size, interpolation=cv2.INTER_AREA))
    assert main(["run", "--source", str(folder), "--fps", "25"]) == 0
    cap = capsys.readouterr()
    recs = [json.loads(x) for x in cap.out.splitlines()]
    assert len(recs) == len(still_clip)
    assert not any(r["command"]["action"] == "drive" for r in recs)
    if size == (768, 576):
        assert (
            sum(r["observation"]["ok"] for r in recs) > 150
        )  # full size: observed, and still nothing fires
    else:
        assert all(r["observation"]["reason"] == "frame_size_unsupported" for r in recs)
        assert all(r["command"]["action"] == "stop" for r in recs)
        assert f"frames are {size[0]}x{size[1]}" in cap.err
