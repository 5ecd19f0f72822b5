"""runtime.onnxinfo.release_heap: the loaders give back what building the face detector's sessions freed."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from wheelintent.runtime import face_detector, onnxinfo

#: builds CenterFace's session, then prints its process's RssAnon (MB) before and after release_heap()
PROBE = r"""
import gc
from pathlib import Path
import onnxruntime as ort
from wheelintent.runtime.face_detector import ACQUIRE_DIR, folder_graphs
from wheelintent.runtime.onnxinfo import release_heap, session_options

def anon():
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("RssAnon:"):
            return int(line.split()[1]) / 1024

data = folder_graphs(ACQUIRE_DIR, ["centerface"])["centerface"]
s = ort.InferenceSession(data, session_options(1), providers=["CPUExecutionProvider"])
del data
gc.collect()
before = anon()
print(release_heap(), before, anon())
"""


@pytest.mark.skipif(
    not Path("/proc/self/status").exists() or not sys.platform.startswith("linux"),
    reason="RssAnon is read from Linux's /proc",
)
def test_building_the_centerface_session_leaves_free_heap_that_release_heap_gives_back() -> None:
    out = subprocess.run(
        [sys.executable, "-c", PROBE], capture_output=True, text=True, check=True
    ).stdout.split()
    released, before, after = out[0] == "True", float(out[1]), float(out[2])
    if not released:
        pytest.skip("not glibc: release_heap has nothing to call")
    assert before - after > 5.0  # MB; 12 MB measured with onnxruntime 1.32 (docs/FACE_DETECTOR.md)


def test_the_detector_loader_releases_the_heap_once_its_sessions_are_built(monkeypatch) -> None:
    calls = []
    monkeypatch.setattr(face_detector, "release_heap", lambda: calls.append(1) or True)
    det = face_detector.FaceDetector.from_dir()
    assert calls == [1] and set(det.nets) == {"pnet", "rnet", "onet"}


def test_release_heap_is_safe_to_call_again() -> None:
    assert onnxinfo.release_heap() in (True, False)
    assert onnxinfo.release_heap() in (True, False)
