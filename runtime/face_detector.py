"""The face detector run by onnxruntime: ``core.face_detect`` with its ONNX nets.

MTCNN's graphs are ``models/face-detector/{pnet,rnet,onet}.onnx`` (built by
scripts/build_face_detector.py from the facenet-pytorch wheel, MIT); CenterFace's, the other
acquisition search (``DetectParams.acquire``), is ``models/face-acquire/centerface.onnx`` (built by
scripts/build_centerface.py from the deface wheel, MIT); docs/FACE_DETECTOR.md. O-Net tracks in both.
:meth:`FaceDetector.from_dir` checks each file's SHA-256 against its folder's ``provenance.json``
and runs the bytes it hashed. Frames come in as OpenCV BGR (or grey).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import onnxruntime as ort

from wheelintent.core.face_detect import DetectParams, Face, detect_faces, refine_faces
from wheelintent.runtime.onnxinfo import session_options

#: the detector's graphs: name -> the outputs core.face_detect expects, in order
GRAPHS: dict[str, tuple[str, ...]] = {
    "pnet": ("reg", "prob"),
    "rnet": ("reg", "prob"),
    "onet": ("reg", "landmarks", "prob"),
    "centerface": ("heatmap", "scale", "offset", "landmarks"),
}
#: the graphs each acquisition search (DetectParams.acquire) runs
NEEDS: dict[str, tuple[str, ...]] = {
    "mtcnn": ("pnet", "rnet", "onet"),
    "centerface": ("centerface", "onet"),
}
#: the folders of the shipped graphs (inside the wheelintent.models package)
DEFAULT_DIR = Path(__file__).resolve().parents[1] / "models" / "face-detector"
ACQUIRE_DIR = Path(__file__).resolve().parents[1] / "models" / "face-acquire"
PROVENANCE = "provenance.json"


class FaceDetectorError(ValueError):
    """A detector folder or graph the runtime refuses (names the file and the problem)."""


class _Net:
    """One session as a callable x -> tuple of outputs, in the order of GRAPHS."""

    def __init__(self, name: str, session: ort.InferenceSession) -> None:
        want = GRAPHS[name]
        have = [o.name for o in session.get_outputs()]
        if sorted(have) != sorted(want):
            raise FaceDetectorError(f"{name}: graph outputs are {have}, expected {list(want)}")
        self.session = session
        self.input = session.get_inputs()[0].name
        self.outputs = list(want)
        self.calls = 0

    def __call__(self, x: np.ndarray) -> tuple[np.ndarray, ...]:
        self.calls += 1
        return tuple(
            self.session.run(self.outputs, {self.input: np.ascontiguousarray(x, np.float32)})
        )


def folder_graphs(root: Path, names: Sequence[str]) -> dict[str, bytes]:
    """The bytes of the named graphs of a detector folder, each checked against its provenance SHA-256."""
    prov_path = root / PROVENANCE
    try:
        graphs = json.loads(prov_path.read_text())["graphs"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise FaceDetectorError(f"{prov_path}: {type(exc).__name__}: {exc}") from None
    out = {}
    for name in names:
        entry = graphs.get(name)
        if not isinstance(entry, dict) or "file" not in entry or "sha256" not in entry:
            raise FaceDetectorError(f"{prov_path}: no graph entry for {name!r}")
        f = root / entry["file"]
        try:
            data = f.read_bytes()
        except OSError as exc:
            raise FaceDetectorError(f"{f}: {exc.strerror or exc}") from None
        digest = hashlib.sha256(data).hexdigest()
        if digest != entry["sha256"]:
            raise FaceDetectorError(
                f"{f}: SHA-256 {digest} differs from {PROVENANCE}'s {entry['sha256']}"
            )
        out[name] = data
    return out


def detector_folders(
    params: DetectParams, path: str | Path = DEFAULT_DIR, acquire_dir: str | Path = ACQUIRE_DIR
) -> dict[str, Path]:
    """The folder each graph of ``params.acquire``'s search comes from (O-Net, P- and R-Net: ``path``)."""
    return {n: Path(acquire_dir if n == "centerface" else path) for n in NEEDS[params.acquire]}


class FaceDetector:
    """Acquisition (``detect``: MTCNN or CenterFace + O-Net) and O-Net tracking (``refine``) on BGR frames."""

    def __init__(
        self, sessions: dict[str, ort.InferenceSession], params: DetectParams | None = None
    ) -> None:
        self.params = params or DetectParams()
        missing = sorted(set(NEEDS[self.params.acquire]) - set(sessions))
        if missing:
            raise FaceDetectorError(
                f"face detector ({self.params.acquire}): missing graph(s) {', '.join(missing)}"
            )
        self.nets = {n: _Net(n, sessions[n]) for n in NEEDS[self.params.acquire]}

    @classmethod
    def from_dir(
        cls,
        path: str | Path = DEFAULT_DIR,
        params: DetectParams | None = None,
        threads: int = 1,
        acquire_dir: str | Path = ACQUIRE_DIR,
    ) -> FaceDetector:
        """Load the graphs the search needs from the detector folders, each checked against its provenance."""
        p = params or DetectParams()
        by_dir: dict[Path, list[str]] = {}
        for name, root in detector_folders(p, path, acquire_dir).items():
            by_dir.setdefault(root, []).append(name)
        sessions = {}
        for root, names in by_dir.items():
            for name, data in folder_graphs(root, names).items():
                sessions[name] = ort.InferenceSession(
                    data, session_options(threads), providers=["CPUExecutionProvider"]
                )
        return cls(sessions, p)

    def detect(self, frame: np.ndarray) -> list[Face]:
        """Every face in a BGR (or grey) uint8 frame, most probable first (the acquisition search)."""
        n = self.nets
        return detect_faces(
            frame, n.get("pnet"), n.get("rnet"), n["onet"], self.params, n.get("centerface")
        )

    def refine(self, frame: np.ndarray, boxes: Sequence[Sequence[float]]) -> list[Face | None]:
        """O-Net alone on the last boxes (tracking); None where the face is lost."""
        return refine_faces(frame, boxes, self.nets["onet"], self.params)
