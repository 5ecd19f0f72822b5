"""Build models/face-detector/ (MTCNN P-, R-, O-Net as ONNX) from the facenet-pytorch wheel.

    .venv/bin/python scripts/build_face_detector.py [--wheel PATH] [--out models/face-detector]

Without ``--wheel`` the wheel is fetched with ``pip download --no-deps facenet-pytorch==2.6.0``
(the wheel pins torch<2.3 and numpy<2: it is never installed, only opened as a zip). The
wheel's SHA-256 and each state dict's SHA-256 are pinned below; any mismatch stops the build.
The state dicts are read with ``torch.load(weights_only=True)`` into
``wheelintent.training.mtcnn_nets``, exported with torch.onnx (opset 17), checked against
onnxruntime, and written with a provenance JSON (licence, source, hashes).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import onnxruntime as ort
import torch

from wheelintent.training.mtcnn_nets import NET_INPUT_SIZE, NET_OUTPUTS, export_onnx, load_net

PACKAGE = "facenet-pytorch"
VERSION = "2.6.0"
WHEEL = "facenet_pytorch-2.6.0-py3-none-any.whl"
WHEEL_SHA256 = "ecb82b27beb226d106f2219efe8f829b01b87a8595badd01545679bdb9f19cca"
#: member of the wheel -> SHA-256
STATE_DICTS: dict[str, tuple[str, str]] = {
    "pnet": (
        "facenet_pytorch/data/pnet.pt",
        "a2a71925e0b9996a42f63e47efc1ca19043e69558b5c523b978d611dfae49c8f",
    ),
    "rnet": (
        "facenet_pytorch/data/rnet.pt",
        "bbb937de72efc9ef83b186c49f5f558467a1d7e3453a8ece0d71a886633f6a86",
    ),
    "onet": (
        "facenet_pytorch/data/onet.pt",
        "165bfbe42940416ccfb977545cf0e976d5bf321f67083ae2aaaa5c764280118d",
    ),
}
LICENCE_MEMBER = "facenet_pytorch-2.6.0.dist-info/LICENSE.md"
OPSET = 17
PROVENANCE = "provenance.json"


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def fetch_wheel(dest: Path) -> Path:
    """pip download --no-deps the pinned wheel into dest."""
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "download",
            "--no-deps",
            "-q",
            "-d",
            str(dest),
            f"{PACKAGE}=={VERSION}",
        ],
        check=True,
    )
    return dest / WHEEL


def parity(net: torch.nn.Module, name: str, path: Path) -> float:
    """Largest |torch - onnxruntime| over the outputs on random inputs (two sizes for P-Net)."""
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    rng = np.random.default_rng(0)
    side = NET_INPUT_SIZE[name]
    shapes = (
        [(1, 3, 37, 53), (2, 3, 120, 90)]
        if side is None
        else [(1, 3, side, side), (5, 3, side, side)]
    )
    worst = 0.0
    for shape in shapes:
        x = rng.uniform(-1, 1, shape).astype(np.float32)
        with torch.no_grad():
            ref = [t.numpy() for t in net(torch.from_numpy(x))]
        got = sess.run(list(NET_OUTPUTS[name]), {sess.get_inputs()[0].name: x})
        for r, g in zip(ref, got, strict=True):
            if r.shape != g.shape:
                raise SystemExit(f"{name}: onnxruntime output shape {g.shape} != torch {r.shape}")
            worst = max(worst, float(np.abs(r - g).max()))
    return worst


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--wheel", type=Path, help=f"a downloaded {WHEEL} (default: pip download it)")
    ap.add_argument(
        "--out", type=Path, default=Path(__file__).resolve().parents[1] / "models" / "face-detector"
    )
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        tmpd = Path(tmp)
        wheel = args.wheel or fetch_wheel(tmpd)
        data = wheel.read_bytes()
        if sha256(data) != WHEEL_SHA256:
            raise SystemExit(
                f"{wheel}: SHA-256 {sha256(data)} is not the pinned {WHEEL_SHA256}: refusing"
            )
        args.out.mkdir(parents=True, exist_ok=True)
        files: dict[str, dict] = {}
        with zipfile.ZipFile(wheel) as zf:
            licence = zf.read(LICENCE_MEMBER).decode()
            if "MIT License" not in licence:
                raise SystemExit(f"{LICENCE_MEMBER}: not the MIT licence text")
            for name, (member, want) in STATE_DICTS.items():
                blob = zf.read(member)
                if sha256(blob) != want:
                    raise SystemExit(
                        f"{member}: SHA-256 {sha256(blob)} is not the pinned {want}: refusing"
                    )
                pt = tmpd / f"{name}.pt"
                pt.write_bytes(blob)
                net = load_net(name, pt)
                onnx_path = args.out / f"{name}.onnx"
                export_onnx(net, name, onnx_path, OPSET)
                err = parity(net, name, onnx_path)
                if err > 1e-4:
                    raise SystemExit(f"{name}: onnxruntime differs from torch by {err:.2e}")
                files[name] = {
                    "file": onnx_path.name,
                    "sha256": sha256(onnx_path.read_bytes()),
                    "source_member": member,
                    "source_sha256": want,
                    "input": "image: float32 (N, 3, H, W), RGB, (pixel - 127.5) / 128",
                    "input_size": NET_INPUT_SIZE[name],
                    "outputs": list(NET_OUTPUTS[name]),
                    "max_abs_diff_torch_vs_onnxruntime": float(f"{err:.3g}"),
                }
                print(f"{name}: {onnx_path} ({onnx_path.stat().st_size} bytes), parity {err:.2e}")
    prov = {
        "what": "MTCNN face detector (Zhang et al. 2016, Joint Face Detection and Alignment using "
        "Multi-task Cascaded Convolutional Networks): P-, R-, O-Net, 5 landmarks",
        "licence": "MIT",
        "licence_text": licence,
        "source_package": PACKAGE,
        "source_version": VERSION,
        "source_wheel": WHEEL,
        "source_wheel_sha256": WHEEL_SHA256,
        "built_by": "scripts/build_face_detector.py",
        "torch": torch.__version__,
        "opset": OPSET,
        "graphs": files,
    }
    (args.out / PROVENANCE).write_text(json.dumps(prov, indent=2) + "\n")
    print(f"wrote {args.out / PROVENANCE}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
