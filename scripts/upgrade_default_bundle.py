"""Upgrade a wheelintent.bundle/1 bundle (the shipped models/head-default) to bundle/2 without retraining.

    .venv/bin/python scripts/upgrade_default_bundle.py [BUNDLE_DIR]      (default: models/head-default)

The graphs are not touched (their files and SHA-256 stay). bundle.json gets what schema 2 adds:

- ``frames.min_face_px`` = the stage's crop size, ``frames.frame_size`` = half to twice the
  training image size (the exporter's defaults, export/bundle_writer.py);
- ``selftest``: crops of rendered synthetic frames (``wheelintent.synth``, a subject the bundle
  never saw: export/selftest.py) cut by the bundle's OWN stage (its skin model, its ONNX
  eigenface check), with the commands the rendered motions must give. The script then loads
  the result through the runtime, which runs the self-test, and refuses to write a bundle
  that fails it;
- ``provenance.upgraded``: what was done.

It prints the new bundle.json's SHA-256: pin it in runtime/trust.py ``PINNED_BUNDLE_SHA256``.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import sys
import tempfile
from pathlib import Path

from wheelintent.export.bundle_writer import default_frame_size, default_min_face_px
from wheelintent.export.selftest import SELFTEST_WINDOWS, rendered_crops, selftest_block
from wheelintent.runtime.bundle import load_bundle
from wheelintent.runtime.recogniser import HeadStage, OnnxRecogniser
from wheelintent.runtime.schema import SCHEMA_VERSION
from wheelintent.runtime.trust import BUILDER_CHECK

_PLACEHOLDER = {
    "crops": {"dtype": "float16", "shape": [1, 1, 1], "data": "AAA="},
    "windows": [
        {"name": f"w{i}", "frames": [0, 0], "expect": {"direction": "straight", "speed": "keep"}}
        for i in range(3)
    ],
}


def _write(dir_: Path, meta: dict) -> None:
    (dir_ / "bundle.json").write_text(
        json.dumps(meta, indent=2, allow_nan=False) + "\n", encoding="utf-8"
    )


def upgrade(root: Path) -> str:
    """Rewrite ``root/bundle.json`` as bundle/2 (self-test from the bundle's own graphs); return its SHA-256."""
    meta = json.loads((root / "bundle.json").read_text(encoding="utf-8"))
    if meta.get("schema") not in ("wheelintent.bundle/1", SCHEMA_VERSION):
        raise SystemExit(f"{root}: schema {meta.get('schema')!r} is not one this script upgrades")
    crop = int(meta["stage"]["params"]["head"]["crop_size"])
    image_size = tuple(int(v) for v in meta["frames"]["image_size"])
    lo, hi = default_frame_size(image_size)
    meta["schema"] = SCHEMA_VERSION
    meta["frames"]["min_face_px"] = default_min_face_px(crop)
    meta["frames"]["frame_size"] = {"min": list(lo), "max": list(hi)}
    meta.pop("selftest", None)
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name) / "b"
        shutil.copytree(root, tmp)
        (tmp / "bundle.sig").unlink(missing_ok=True)
        _write(tmp, {**meta, "selftest": _PLACEHOLDER})
        stage = HeadStage(
            load_bundle(tmp, trust=BUILDER_CHECK)
        )  # the bundle's own stage, no self-test yet

        def observe(image):
            stage.reset()
            ok, _, _, crop_ = stage.observe(image)
            return crop_ if ok else None

        crops = rendered_crops(observe, image_size)
        block = selftest_block(
            crops,
            SELFTEST_WINDOWS,
            "wheelintent.synth rendered frames, cut by the bundle's own "
            "stage (scripts/upgrade_default_bundle.py)",
            vertical=meta["decision"]["rules"].get("vertical") is not None,
        )
        meta = {k: v for k, v in meta.items() if k != "provenance"} | {
            "selftest": block,
            "provenance": meta["provenance"],
        }
        meta["provenance"]["upgraded"] = (
            "scripts/upgrade_default_bundle.py: wheelintent.bundle/1 -> "
            f"{SCHEMA_VERSION} without retraining (graphs unchanged; frame sizes, "
            "smallest face and self-test added)"
        )
        _write(tmp, meta)
        OnnxRecogniser(
            load_bundle(tmp, trust=BUILDER_CHECK)
        )  # raises BundleError if the self-test fails
    _write(root, meta)
    return hashlib.sha256((root / "bundle.json").read_bytes()).hexdigest()


if __name__ == "__main__":
    target = (
        Path(sys.argv[1])
        if len(sys.argv) > 1
        else Path(__file__).resolve().parents[1] / "models" / "head-default"
    )
    digest = upgrade(target)
    print(f"{target / 'bundle.json'}: {SCHEMA_VERSION}, self-test passed; SHA-256 {digest}")
    print("pin it: runtime/trust.py PINNED_BUNDLE_SHA256")
