"""The runtime imports and runs a bundle with torch, scikit-learn, skl2onnx and onnx made unimportable."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

pytest.importorskip("onnx")

from wheelintent.export.bundle_writer import write_head_bundle  # noqa: E402
from wheelintent.export.handmade import handmade_head_state  # noqa: E402

RUNTIME_MODULES = [
    "annotate",
    "bundle",
    "capture",
    "cli",
    "jsoncheck",
    "loop",
    "neutral",
    "onnxinfo",
    "recogniser",
    "safety",
    "sinks",
    "window",
]

SCRIPT = textwrap.dedent("""
    import importlib, importlib.abc, json, sys
    BANNED = ("torch", "sklearn", "skl2onnx", "onnx", "onnxscript")

    class Poison(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in BANNED:
                raise ImportError(f"{name} is banned in the runtime")
            return None

    for name in list(sys.modules):
        if name.split(".")[0] in BANNED:
            del sys.modules[name]
    sys.meta_path.insert(0, Poison())

    import numpy as np, cv2
    for m in MODULES:
        importlib.import_module("wheelintent.runtime." + m)
    from wheelintent.runtime.bundle import load_bundle
    from wheelintent.runtime.capture import Frame
    from wheelintent.runtime.loop import Runtime
    from wheelintent.runtime.recogniser import OnnxRecogniser
    from wheelintent.runtime.sinks import LinkSink, LoggingLink

    from wheelintent.runtime.trust import Trust
    rec = OnnxRecogniser(load_bundle(sys.argv[1], trust=Trust(allow_unsigned=True)))
    img = np.full((240, 320, 3), 50, np.uint8)
    cv2.ellipse(img, (160, 110), (40, 55), 0, 0, 360, (120, 150, 200), -1)
    link = LoggingLink()
    rt = Runtime(rec, [LinkSink(link, 25.0)], source_rate=25.0)
    recs = [rt.process(Frame(i, i / 25.0, img)) for i in range(15)]
    loaded = sorted({n.split(".")[0] for n in sys.modules} & set(BANNED))
    print(json.dumps({"frames": len(recs), "observed": sum(r["observation"]["ok"] for r in recs),
                      "banned_loaded": loaded, "link": len(link.sent)}))
""")


def test_runtime_runs_without_heavy_packages(tmp_path: Path) -> None:
    bundle = write_head_bundle(
        handmade_head_state(crop_size=24),
        tmp_path / "b",
        provenance={"training_data": []},
        policy={"neutral_seconds": 0.0},
    )
    script = "MODULES = " + json.dumps(RUNTIME_MODULES) + "\n" + SCRIPT
    proc = subprocess.run(
        [sys.executable, "-c", script, str(bundle)], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["frames"] == 15 and out["observed"] == 15 and out["banned_loaded"] == []
    assert out["link"] >= 15  # a heartbeat per frame at least


def test_poison_really_blocks(tmp_path: Path) -> None:
    script = SCRIPT.split("import numpy")[0] + "import sklearn\n"
    proc = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode != 0 and "banned" in proc.stderr
