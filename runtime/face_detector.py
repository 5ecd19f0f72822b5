"""The MTCNN face detector run by onnxruntime: ``core.face_detect`` with the three ONNX nets.

The graphs are ``models/face-detector/{pnet,rnet,onet}.onnx`` (built by
scripts/build_face_detector.py from the facenet-pytorch wheel, MIT; docs/FACE_DETECTOR.md).
:meth:`FaceDetector.from_dir` checks each file's SHA-256 against that folder's
``provenance.json`` and runs the bytes it hashed. Frames come in as OpenCV BGR (or grey).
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
}
#: the folder of the shipped graphs (inside the wheelintent.models package)
DEFAULT_DIR = Path(__file__).resolve().parents[1] / "models" / "face-detector"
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


class FaceDetector:
    """MTCNN acquisition (``detect``) and O-Net tracking (``refine``) on BGR frames."""

    def __init__(
        self, sessions: dict[str, ort.InferenceSession], params: DetectParams | None = None
    ) -> None:
        missing = sorted(set(GRAPHS) - set(sessions))
        if missing:
            raise FaceDetectorError(f"face detector: missing graph(s) {', '.join(missing)}")
        self.nets = {n: _Net(n, sessions[n]) for n in GRAPHS}
        self.params = params or DetectParams()

    @classmethod
    def from_dir(
        cls, path: str | Path = DEFAULT_DIR, params: DetectParams | None = None, threads: int = 1
    ) -> FaceDetector:
        """Load the three graphs of a detector folder, each checked against its provenance SHA-256."""
        root = Path(path)
        prov_path = root / PROVENANCE
        try:
            prov = json.loads(prov_path.read_text())
            graphs = prov["graphs"]
        except (OSError, ValueError, KeyError) as exc:
            raise FaceDetectorError(f"{prov_path}: {type(exc).__name__}: {exc}") from None
        sessions = {}
        for name in GRAPHS:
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
            sessions[name] = ort.InferenceSession(
                data, session_options(threads), providers=["CPUExecutionProvider"]
            )
        return cls(sessions, params)

    def detect(self, frame: np.ndarray) -> list[Face]:
        """Every face in a BGR (or grey) uint8 frame, most probable first (the full pyramid)."""
        return detect_faces(
            frame, self.nets["pnet"], self.nets["rnet"], self.nets["onet"], self.params
        )

    def refine(self, frame: np.ndarray, boxes: Sequence[Sequence[float]]) -> list[Face | None]:
        """O-Net alone on the last boxes (tracking); None where the face is lost."""
        return refine_faces(frame, boxes, self.nets["onet"], self.params)
