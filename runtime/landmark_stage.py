"""The landmark head stage: MTCNN face + 5 landmarks, the driver kept, yaw/pitch from the landmarks.

Beyond the thesis (docs/FACE_DETECTOR.md). The same interface as
``runtime.recogniser.HeadStage`` (``names``, ``order``, ``crop_shape``, ``reset``, ``observe``,
``decide``), with one difference the recogniser must know: this stage computes the whole
per-frame feature vector itself (``computes_features = True``): ``observe`` returns it in the
place of the crop, and no ``frame_features`` graph runs after it.

Per frame: ``core.driver.DriverTracker`` (acquisition by the full MTCNN pyramid on loss and
every ``redetect_every`` frames, O-Net alone on the last box otherwise; the calibrated
driver only, never another face), then ``core.landmark_pose`` on the driver's landmarks.
Features (:data:`LANDMARK_FEATURE_NAMES`): yaw, pitch, roll in degrees; the face's size and
centre as fractions of the frame's width / height; O-Net's face probability; the eye line's
height, its midpoint's x and the eye distance, all as fractions of the frame's height (for the
nod's lift, ``core.landmark_pose.lifted_pitch``, with ``stage.params.lift_gain``, 0 = pitch
alone; and the turn's sideways travel, ``core.landmark_pose.turn_travels``, with
``stage.params.turn_travel_ratio``, 0 = no check: a turn whose eyes did not travel is unsure;
``stage.params.nod_travel_ratio`` likewise for a nod whose eye line did not rise or sink with it;
``turn_travel_max`` / ``nod_travel_max``, 0 = no check: a motion whose eyes travelled more than this
per degree is the body carrying the head across the view, ``head_translating``; ``bearing_focal``, 0 = off:
the yaw taken about the camera's axis, not the ray to the face, ``core.landmark_pose.landmark_pose``).

Per window: ``core.decision.decide`` with the bundle's angle rules (kind ``"angle"`` on yaw
and pitch) and the user's neutral vector, exactly as for the pose-net bundles: the window is
laid into the head feature layout (``core.features.HEAD_FEATURE_NAMES``), the columns this
stage does not compute NaN (no angle rule reads them).

The bundle carries (integration note in docs/FACE_DETECTOR.md): the graphs of its acquisition
search (``stage.params.detector.acquire``): ``face_pnet``, ``face_rnet``, ``face_onet``
(models/face-detector) for "mtcnn", ``face_centerface`` (models/face-acquire) and ``face_onet`` for
"centerface"; ``stage.name =
"observe_landmarks"``, ``stage.params = {"detector": DetectParams, "driver": DriverParams,
"pose_method": "ratio" | "eyes" | "pnp", "lift_gain": >= 0, "turn_travel_ratio": >= 0,
"nod_travel_ratio": >= 0, "turn_travel_max": >= 0, "nod_travel_max": >= 0, "bearing_focal": >= 0}``,
``features.names = LANDMARK_FEATURE_NAMES``.

Self-test (runtime/selftest.py): the bundle's samples are small BGR frames
(:data:`SELFTEST_SHAPE`, uint8) of one rendered face each; :meth:`LandmarkStage.selftest_features`
runs the full acquisition search and one O-Net pass on each, as an acquisition frame does,
then the pose, so a swapped detector graph or pose method fails the self-test windows.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from wheelintent.core.decision import Decision
from wheelintent.core.driver import DriverParams, DriverTracker, TrackOutcome
from wheelintent.core.face_detect import DetectParams
from wheelintent.core.features import FEATURE_INDEX, HEAD_FEATURE_NAMES
from wheelintent.core.landmark_decision import (  # noqa: F401 - the reasons, re-exported
    UNLIFTED,
    UNTRAVELLED,
    TravelBounds,
    TravelCurves,
    decide_travelled,
)
from wheelintent.core.landmark_pose import (
    METHODS,
    eye_line,
    landmark_pose,
    lifted_pitch,
)
from wheelintent.runtime.bundle import BUNDLE_JSON, BundleError
from wheelintent.runtime.face_detector import NEEDS, FaceDetector

#: what the stage computes per frame, in this order
LANDMARK_FEATURE_NAMES: tuple[str, ...] = (
    "yaw",
    "pitch",
    "roll",
    "face_size",
    "face_x",
    "face_y",
    "face_score",
    "eye_x",
    "eye_y",
    "eye_d",
)
_YAW, _PITCH, _EYE_X, _EYE_Y, _EYE_D = (
    LANDMARK_FEATURE_NAMES.index(n) for n in ("yaw", "pitch", "eye_x", "eye_y", "eye_d")
)
#: the bundle graph role of each detector net
GRAPH_ROLES: dict[str, str] = {
    "pnet": "face_pnet",
    "rnet": "face_rnet",
    "onet": "face_onet",
    "centerface": "face_centerface",
}
STAGE_NAME = "observe_landmarks"
#: one self-test sample: a small BGR frame around one face (the face about 0.55 of its side)
SELFTEST_SHAPE = (72, 72, 3)
SELFTEST_FACE_FRAC = 0.55
#: the decision rule kinds this stage can feed (its features hold no symmetry curve or eigenspace distance)
RULE_KINDS = ("angle",)


class LandmarkStage:
    """MTCNN + driver tracking + landmark pose, for ``runtime.recogniser`` (module docstring)."""

    names = LANDMARK_FEATURE_NAMES
    order = ("rotation", "vertical")
    computes_features = True

    def __init__(self, bundle: Any) -> None:
        stage = bundle.meta["stage"]
        params = stage.get("params") or {}
        unknown = sorted(
            set(params)
            - {
                "detector",
                "driver",
                "pose_method",
                "lift_gain",
                "turn_travel_ratio",
                "nod_travel_ratio",
                "turn_travel_max",
                "nod_travel_max",
                "bearing_focal",
            }
        )
        if unknown:
            raise BundleError(
                BUNDLE_JSON,
                f"stage.params: unknown parameter(s) {', '.join(unknown)} "
                "(a newer bundle than this runtime)",
            )
        try:
            detect = DetectParams.from_dict(params.get("detector") or {})
            driver = DriverParams.from_dict(params.get("driver") or {})
        except (TypeError, ValueError) as exc:
            raise BundleError(BUNDLE_JSON, f"stage.params: {exc}") from None
        sessions = {}
        for net in NEEDS[detect.acquire]:
            role = GRAPH_ROLES[net]
            spec = bundle.graph_for_role(role)
            if spec is None:
                raise BundleError(
                    BUNDLE_JSON,
                    f"stage {STAGE_NAME!r} (acquire {detect.acquire!r}) needs a graph with role {role!r}",
                )
            sessions[net] = bundle.sessions[spec.name]
        method = params.get("pose_method", "ratio")
        if method not in METHODS:
            raise BundleError(
                BUNDLE_JSON,
                f"stage.params.pose_method {method!r} is not one of {', '.join(METHODS)}",
            )
        for fam in ("rotation", "vertical"):
            rule = (bundle.meta["decision"]["rules"] or {}).get(fam)
            if isinstance(rule, dict) and rule.get("kind") not in RULE_KINDS:
                raise BundleError(
                    BUNDLE_JSON,
                    f"decision.rules.{fam}: kind {rule.get('kind')!r}: stage "
                    f"{STAGE_NAME!r} gives yaw and pitch only (kinds {', '.join(RULE_KINDS)})",
                )
        gains = {}
        for key, top in (
            ("lift_gain", 5.0),
            ("turn_travel_ratio", 5.0),
            ("nod_travel_ratio", 5.0),
            ("turn_travel_max", 50.0),
            ("nod_travel_max", 50.0),
            ("bearing_focal", 5.0),
        ):
            v = params.get(key, 0.0)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.0 <= v <= top:
                raise BundleError(
                    BUNDLE_JSON, f"stage.params.{key} {v!r} must be a number in 0..{top:g}"
                )
            gains[key] = float(v)
        self._setup(
            FaceDetector(sessions, detect),
            driver,
            method,
            gains["lift_gain"],
            gains["turn_travel_ratio"],
            gains["nod_travel_ratio"],
            gains["turn_travel_max"],
            gains["nod_travel_max"],
            gains["bearing_focal"],
        )

    @classmethod
    def from_parts(
        cls,
        detector: FaceDetector,
        driver: DriverParams | None = None,
        pose_method: str = "ratio",
        lift_gain: float = 0.0,
        turn_travel_ratio: float = 0.0,
        nod_travel_ratio: float = 0.0,
        turn_travel_max: float = 0.0,
        nod_travel_max: float = 0.0,
        bearing_focal: float = 0.0,
    ) -> LandmarkStage:
        """A stage from a loaded detector (tests, benchmarks), without a bundle."""
        if pose_method not in METHODS:
            raise ValueError(f"pose_method {pose_method!r} is not one of {', '.join(METHODS)}")
        self = cls.__new__(cls)
        self._setup(
            detector,
            driver or DriverParams(),
            pose_method,
            float(lift_gain),
            float(turn_travel_ratio),
            float(nod_travel_ratio),
            float(turn_travel_max),
            float(nod_travel_max),
            float(bearing_focal),
        )
        return self

    def _setup(
        self,
        detector: FaceDetector,
        driver: DriverParams,
        method: str,
        lift_gain: float,
        turn_travel_ratio: float = 0.0,
        nod_travel_ratio: float = 0.0,
        turn_travel_max: float = 0.0,
        nod_travel_max: float = 0.0,
        bearing_focal: float = 0.0,
    ) -> None:
        self.detector = detector
        self.pose_method = method
        self.lift_gain = lift_gain
        self.turn_travel_ratio = turn_travel_ratio
        self.nod_travel_ratio = nod_travel_ratio
        self.turn_travel_max = turn_travel_max
        self.nod_travel_max = nod_travel_max
        self.bearing_focal = bearing_focal
        self.tracker = DriverTracker(detector.detect, detector.refine, driver)
        #: the last frame's tracking outcome (acquired or tracked, other faces seen)
        self.last: TrackOutcome | None = None

    @property
    def crop_shape(self) -> tuple[int, ...]:
        """What ``observe`` returns in the crop's place: the feature vector."""
        return (len(self.names),)

    def reset(self) -> None:
        """Forget the track (stall, unreadable frame); the calibrated driver is kept."""
        self.tracker.reset()
        self.last = None

    def forget_driver(self) -> None:
        """Forget the driver too: call on recentre, when the neutral pose is learned again."""
        self.tracker.forget_driver()
        self.last = None

    def observe(
        self, image: np.ndarray
    ) -> tuple[bool, str, tuple[int, int, int, int] | None, np.ndarray | None]:
        """(ok, reason, box (x, y, w, h), feature vector) of one BGR or grey frame."""
        if image is None or image.size == 0:
            raise ValueError("observe_landmarks: empty frame")
        if image.dtype != np.uint8:
            raise ValueError(f"observe_landmarks: frame must be uint8, got {image.dtype}")
        out = self.tracker.step(image)
        self.last = out
        box = out.face.xywh() if out.face is not None else None
        if not out.ok:
            return False, out.status, box, None
        feats = self.features_of(out.face, image.shape)
        if feats is None:
            return False, "bad_landmarks", box, None
        return True, "ok", box, feats

    selftest_shape = SELFTEST_SHAPE

    def features_of(
        self, face: Any, shape: tuple[int, ...], bearing: bool = True
    ) -> np.ndarray | None:
        """The feature vector of one detected face in a frame of this shape (None if its pose is degenerate);
        ``bearing=False``: the yaw about the ray to the face (a frame cut out of a larger one has lost the camera's
        geometry)."""
        focal = self.bearing_focal if bearing else 0.0
        yaw, pitch, roll = landmark_pose(face.landmarks, shape, self.pose_method, focal)
        if not (np.isfinite(yaw) and np.isfinite(pitch)):
            return None
        H, W = shape[:2]
        cx, cy = face.centre
        ex, ey, ed = eye_line(face.landmarks)
        return np.array(
            [yaw, pitch, roll, face.size / W, cx / W, cy / H, face.score, ex / H, ey / H, ed / H],
            np.float32,
        )

    def selftest_features(self, sample: np.ndarray) -> np.ndarray:
        """Features of one self-test frame by a fresh acquisition (full detector, then O-Net on the box).

        The track is untouched.
        """
        img = np.ascontiguousarray(sample, dtype=np.uint8)
        faces = self.detector.detect(img)
        if not faces:
            raise ValueError("the face detector finds no face in it")
        (face,) = self.detector.refine(img, [faces[0].box])
        # a self-test frame is a small cut-out of a rendered frame: its own centre is not the camera's axis
        feats = self.features_of(face if face is not None else faces[0], img.shape, bearing=False)
        if feats is None:
            raise ValueError("degenerate landmarks")
        return feats

    def decide(
        self, window: np.ndarray, rules: dict[str, Any], neutral: np.ndarray | None
    ) -> Decision:
        """``core.landmark_decision.decide_travelled`` on the window laid into the head feature layout (yaw, pitch
        with the eye line's lift; rest NaN): the angle rules, then the travel checks; with ``rules["confidence"]``
        (export/confidence_table.py) the confidence is the training share right at the rule's margin."""
        w = np.array(window, np.float64)
        if w.ndim != 2 or w.shape[1] != len(self.names):
            raise ValueError(
                f"{STAGE_NAME}: window must be (N, {len(self.names)}), got shape {w.shape}"
            )
        w[:, _PITCH] = lifted_pitch(w[:, _PITCH], w[:, _EYE_Y], w[:, _EYE_D], self.lift_gain)
        full = np.full((w.shape[0], len(HEAD_FEATURE_NAMES)), np.nan)
        full_neutral = None if neutral is None else np.full(len(HEAD_FEATURE_NAMES), np.nan)
        for i, name in enumerate(self.names):
            if name in FEATURE_INDEX:
                full[:, FEATURE_INDEX[name]] = w[:, i]
                if full_neutral is not None:
                    full_neutral[FEATURE_INDEX[name]] = float(np.asarray(neutral)[i])
        curves = TravelCurves(w[:, _YAW], w[:, _PITCH], w[:, _EYE_X], w[:, _EYE_Y], w[:, _EYE_D])
        return decide_travelled(
            full,
            rules,
            full_neutral,
            curves,
            TravelBounds(
                self.turn_travel_ratio,
                self.nod_travel_ratio,
                self.turn_travel_max,
                self.nod_travel_max,
            ),
            rules.get("confidence"),
        )
