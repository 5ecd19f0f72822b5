"""The head recogniser of thesis chapter 3, fitted from labelled data (sklearn-style).

``HeadRecogniser(**params).fit(datasets)`` (or ``fit_samples(poses, windows)``) learns:

- ``skin_``: the skin model (3.2.1/3.2.2) chosen on held-out labelled pixels (frames.csv
  masks) among the fixed Chai & Ngan rule, the HSV histogram and the AdaBoost discs;
  without masks the fixed rule,
- ``head_params_``: localisation parameters with the learned eigenface threshold,
- ``feature_model_``: symmetry k, the face eigenspace (M' = 15) and the three per-pose
  eigenspaces (M' = 10),
- ``pose_net_``: (beyond the thesis) the small CNN of training.pose_net regressing yaw and
  pitch from the crop, trained on the frames whose angles the data gives (frames.csv
  yaw_deg / pitch_deg; the window frames through the synthetic truth.csv); its numpy
  weights are ``feature_model_.pose`` (the per-frame features ``yaw``, ``pitch``),
- ``rules_``: every single-frame and window rule of core.decision, JSON-able (with the
  angle rules ``yaw_angle`` / ``pitch_angle`` on the estimated angles; the defaults),
- ``summary_``: counts, training subjects and skin accuracies.

``save(dir)`` writes ``state.json`` and ``.npy`` arrays (no pickles); ``load(dir)``
reads them back. Every method name the wrappers of head_methods.py use is a key of
``rules_["rotation_pose"]``, ``rules_["rotation_intent"]``, ``rules_["vertical_pose"]``
or ``rules_["vertical_intent"]``.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from wheelintent.core.curves import intention_curve, tendency
from wheelintent.core.decision import (
    Decision,
    angle_change,
    classify_angle_pose,
    classify_rotation_intent,
    classify_rotation_pose,
    classify_vertical_intent,
    classify_vertical_pose,
    decide,
    rotation_intent_of_window,
    vertical_intent_of_window,
    vertical_scores,
)
from wheelintent.core.eigenspace import Eigenspace, reconstruction_distance
from wheelintent.core.face import HeadObservation, HeadParams, TrackState, cut_crop, observe_head
from wheelintent.core.features import (
    FEATURE_INDEX,
    HEAD_FEATURE_NAMES,
    THESIS_FEATURE_NAMES,
    VERTICAL_POSES,
    HeadFeatureModel,
    head_frame_features,
)
from wheelintent.core.intents import ROTATION_GROUPS
from wheelintent.core.pose import PoseNetWeights
from wheelintent.core.skin import SkinModel, default_skin_model
from wheelintent.dataset import Dataset, load_dataset, read_image, read_window
from wheelintent.dataset.truth import TruthError, read_truth_angles
from wheelintent.progress import track
from wheelintent.training.eigen_fit import face_threshold, fit_eigenspace, held_out_distances
from wheelintent.training.methods import PoseSample, WindowSample, constructor_params
from wheelintent.training.pose_net import PoseNet
from wheelintent.training.skin_fit import (
    box_pixels,
    evaluate_skin,
    fit_adaboost,
    fit_hsv_hist,
    sample_pixels,
)

STATE_FORMAT = "wheelintent.head_state/1"
ROTATION_FEATURES = ("cog", "intercept")
ROTATION_POSES = ("centre", "left", "right")
#: pose at the start and end of each motion class
_ENDS = {
    "centre": ("centre", "centre"),
    "centre_to_right": ("centre", "right"),
    "centre_to_left": ("centre", "left"),
    "right_to_centre": ("right", "centre"),
    "left_to_centre": ("left", "centre"),
    "centre_to_up": ("centre", "up"),
    "centre_to_down": ("centre", "down"),
    "up_to_centre": ("up", "centre"),
    "down_to_centre": ("down", "centre"),
}


class HeadTrainingError(ValueError):
    """Training data the head recogniser cannot learn from (the message says why)."""


def _is_grey(img: np.ndarray) -> bool:
    if img.ndim == 2:
        return True
    small = img[::7, ::7]
    return bool(
        np.array_equal(small[..., 0], small[..., 1])
        and np.array_equal(small[..., 1], small[..., 2])
    )


class _LazyRows(Sequence):
    """Dataset rows turned into samples on access by ``make`` (so a large dataset is never all in memory)."""

    def __init__(self, records: list, make: Callable[[Any], Any]) -> None:
        self.records = records
        self.make = make

    def __len__(self) -> int:
        return len(self.records)

    def __getitem__(self, i):  # type: ignore[override]
        return self.make(self.records[i])


def _pose_sample(r: Any) -> PoseSample:
    """A frames.csv row as a PoseSample."""
    return PoseSample(read_image(r.path), r.subject, r.pose)


def _window_sample(r: Any) -> WindowSample:
    """A sequences.csv row as a WindowSample."""
    return WindowSample(read_window(r.frames), r.subject, r.family, r.label)


def _as_datasets(data: Dataset | str | Path | Sequence[Dataset | str | Path]) -> list[Dataset]:
    items = [data] if isinstance(data, (Dataset, str, Path)) else list(data)
    return [d if isinstance(d, Dataset) else load_dataset(d) for d in items]


def _background_crops(
    image: np.ndarray, box: tuple[int, int, int, int] | None, size: int, illumination: str = "none"
) -> list[np.ndarray]:
    """Crops the size of the face box from the four corners of the frame that miss the face
    (negatives)."""
    if box is None:
        return []
    H, W = image.shape[:2]
    x, y, w, h = box
    out = []
    for cx, cy in ((0, 0), (W - w, 0), (0, H - h), (W - w, H - h)):
        if cx + w <= x or cx >= x + w or cy + h <= y or cy >= y + h:
            c = cut_crop(image, (cx, cy, w, h), size, illumination)
            if c is not None:
                out.append(c)
    return out


def _still_threshold(values: Sequence[float], quantile: float, z: float, margin: float) -> float:
    """A dead band from still windows: max(quantile, mean + z std) of the values, times a margin.

    The mean + z std term keeps the band from shrinking to the sample maximum when there
    are few still windows; the quantile covers heavy tails.
    """
    v = np.asarray(values, dtype=np.float64)
    sd = float(v.std(ddof=1)) if len(v) > 1 else abs(float(v[0]))
    return float(max(float(np.quantile(v, quantile)), float(v.mean()) + z * sd, 0.0) * margin)


def _stats(values: Sequence[float]) -> tuple[float, float]:
    v = np.asarray(values, dtype=np.float64)
    return float(v.mean()), float(max(v.std(ddof=1) if len(v) > 1 else 0.0, 1e-6))


@dataclasses.dataclass
class _PoseCrops:
    """What pass 1 of ``fit_samples`` found: face crops per pose, their subjects, background,
    angles."""

    by_pose: dict[str, list[np.ndarray]] = dataclasses.field(default_factory=dict)
    subjects_by_pose: dict[str, list[str]] = dataclasses.field(default_factory=dict)
    background: list[np.ndarray] = dataclasses.field(
        default_factory=list
    )  # negatives for the face-threshold report
    n_lost: int = 0
    subjects: set[str] = dataclasses.field(default_factory=set)
    angle_crops: list[np.ndarray] = dataclasses.field(
        default_factory=list
    )  # crops with known angles (pose net training)
    angle_truth: list[tuple[float, float]] = dataclasses.field(default_factory=list)
    angle_subjects: list[str] = dataclasses.field(default_factory=list)


@dataclasses.dataclass
class _WindowFeatures:
    """What pass 2 of ``fit_samples`` measured: the usable windows' (10, F) features, labels,
    crops."""

    features: list[np.ndarray] = dataclasses.field(default_factory=list)
    labels: list[tuple[str, str]] = dataclasses.field(
        default_factory=list
    )  # (family, motion class)
    crops: list[list[np.ndarray]] = dataclasses.field(default_factory=list)
    window_subjects: list[str] = dataclasses.field(default_factory=list)  # of the usable windows
    subjects: list[str] = dataclasses.field(default_factory=list)  # of every window
    keep_crops: bool = False


def _check_fit_inputs(
    poses: Sequence[PoseSample],
    windows: Sequence[WindowSample],
    pose_angles: Sequence[Any] | None,
    window_angles: Sequence[Any] | None,
) -> None:
    """Refuse angle lists that do not match their samples, and empty training data."""
    if pose_angles is not None and len(pose_angles) != len(poses):
        raise HeadTrainingError(
            f"pose_angles has {len(pose_angles)} entries for {len(poses)} pose frames"
        )
    if window_angles is not None and len(window_angles) != len(windows):
        raise HeadTrainingError(
            f"window_angles has {len(window_angles)} entries for {len(windows)} windows"
        )
    if len(poses) == 0 and len(windows) == 0:
        raise HeadTrainingError("no training frames and no training windows")


class HeadRecogniser:
    """Every head method of chapter 3: localisation, per-frame features, frame and window rules."""

    def __init__(
        self,
        crop_size: int = 64,
        seg_width: int = 192,
        k: int | None = None,
        k_frac: float = 0.25,
        skin: str = "auto",
        localise: str = "auto",
        illumination: str = "auto",
        box_smoothing: float = 0.5,
        n_face_components: int = 15,
        n_vertical_components: int = 10,
        vertical_distance: str = "residual",
        verify_face: bool = True,
        face_quantile: float = 0.995,
        face_margin: float = 1.0,
        deadband_quantile: float = 0.98,
        deadband_margin: float = 1.1,
        deadband_z: float = 3.0,
        vertical_quantile: float = 0.98,
        vertical_margin: float = 1.1,
        pose_lambda_quantile: float = 0.995,
        pose_lambda_margin: float = 1.5,
        max_eigen_images: int = 600,
        max_skin_images: int = 120,
        pose_net: bool = True,
        pose_epochs: int = 15,
        pose_channels: tuple[int, ...] = (8, 16, 32, 32),
        pose_hidden: int = 32,
        pose_max_crops: int = 6000,
        pose_threads: int = 1,
        pose_folds: int = 2,
        angle_quantile: float = 0.95,
        angle_margin: float = 1.2,
        angle_z: float = 0.0,
        angle_tau_floor: float = 3.0,
        angle_dominance: float = 0.7,
        default_rules: str = "angle",
        seed: int = 0,
        progress: bool = False,
    ) -> None:
        self.crop_size = crop_size
        self.seg_width = seg_width
        self.k = k
        self.k_frac = k_frac
        self.skin = skin
        self.localise = localise
        self.illumination = illumination
        self.box_smoothing = box_smoothing
        self.n_face_components = n_face_components
        self.n_vertical_components = n_vertical_components
        self.vertical_distance = vertical_distance
        self.verify_face = verify_face
        self.face_quantile = face_quantile
        self.face_margin = face_margin
        self.deadband_quantile = deadband_quantile
        self.deadband_margin = deadband_margin
        self.deadband_z = deadband_z
        self.vertical_quantile = vertical_quantile
        self.vertical_margin = vertical_margin
        self.pose_lambda_quantile = pose_lambda_quantile
        self.pose_lambda_margin = pose_lambda_margin
        self.max_eigen_images = max_eigen_images
        self.max_skin_images = max_skin_images
        self.pose_net = pose_net
        self.pose_epochs = pose_epochs
        self.pose_channels = tuple(pose_channels)
        self.pose_hidden = pose_hidden
        self.pose_max_crops = pose_max_crops
        self.pose_threads = pose_threads
        self.pose_folds = pose_folds
        self.angle_quantile = angle_quantile
        self.angle_margin = angle_margin
        self.angle_z = angle_z
        self.angle_tau_floor = angle_tau_floor
        self.angle_dominance = angle_dominance
        self.default_rules = default_rules
        self.seed = seed
        self.progress = progress

    # ------------------------------------------------------------------ parameters
    def get_params(self) -> dict[str, Any]:
        """The constructor parameters (sklearn style)."""
        return constructor_params(self)

    # ------------------------------------------------------------------ fitting
    def fit(self, data: Dataset | str | Path | Sequence[Dataset | str | Path]) -> HeadRecogniser:
        """Fit on every head row of one or more datasets (all their subjects are training
        subjects)."""
        datasets = _as_datasets(data)
        frames = [r for ds in datasets for r in ds.frames if r.indicator == "head"]
        seqs = [r for ds in datasets for r in ds.sequences if r.indicator == "head"]
        if not frames and not seqs:
            raise HeadTrainingError(
                "the data holds no head frames (frames.csv) and no head windows (sequences.csv)"
            )
        skin_pixels = None
        labelled = [r for r in frames if r.mask is not None] or [
            r for r in frames if r.crop is not None
        ]
        if labelled and self.skin != "default":
            skin_pixels = self._read_skin_pixels(labelled)
        truth: dict[tuple[str, int | None], tuple[float, float]] = {}
        for ds in datasets:
            try:
                truth.update(read_truth_angles(ds.root))
            except TruthError as exc:
                raise HeadTrainingError(str(exc)) from None
        pose_angles = [
            (r.yaw_deg, r.pitch_deg)
            if r.yaw_deg is not None and r.pitch_deg is not None
            else truth.get((str(Path(r.path).resolve()), None))
            for r in frames
        ]
        window_angles = []
        for r in seqs:
            got = [truth.get((str(Path(f.path).resolve()), f.index)) for f in r.frames]
            window_angles.append(
                None if any(g is None for g in got) else np.asarray(got, np.float32)
            )
        return self.fit_samples(
            _LazyRows(frames, _pose_sample),
            _LazyRows(seqs, _window_sample),
            skin_pixels=skin_pixels,
            pose_angles=pose_angles,
            window_angles=window_angles,
        )

    def _read_skin_pixels(self, records: list) -> dict[str, list]:

        rng = np.random.default_rng(self.seed)
        pick = sorted(
            rng.choice(len(records), size=min(self.max_skin_images, len(records)), replace=False)
        )
        out: dict[str, list] = {}
        for i in track(pick, len(pick), "skin pixels", self.progress):
            r = records[int(i)]
            img = read_image(r.path)
            if r.mask is None:  # weak labels from the head box of the crop column
                s, b = box_pixels(img, r.crop, seed=int(i))
                out.setdefault(r.subject, []).append((s, b))
                continue
            mask = read_image(r.mask, grey=True)
            if mask.shape != img.shape[:2]:
                raise HeadTrainingError(
                    f"{r.mask}: mask is {mask.shape[1]}x{mask.shape[0]}, "
                    f"its image {r.path} is {img.shape[1]}x{img.shape[0]}"
                )
            s, b = sample_pixels([img], [mask], seed=int(i))
            out.setdefault(r.subject, []).append((s, b))
        return out

    def _fit_skin(self, skin_pixels: dict[str, list] | None) -> None:

        self.skin_report_: dict[str, Any] = {}
        default = default_skin_model()
        if self.skin == "default" or not skin_pixels:
            if self.skin in ("hsv_hist", "adaboost"):
                raise HeadTrainingError(
                    f"skin = {self.skin!r} needs frames.csv "
                    "rows with a skin mask; the data has none"
                )
            self.skin_ = default
            self.skin_models_ = {"ycrcb_rule": default}
            return
        subjects = sorted(skin_pixels)
        # hold out every other subject's pixels to choose the model; refit on all afterwards
        held = set(subjects[1::2]) if len(subjects) > 1 else set()

        def stack(subs: Iterable[str]) -> tuple[np.ndarray, np.ndarray]:
            pairs = [p for s in subs for p in skin_pixels[s]]
            if not pairs:
                return np.zeros((0, 3), np.uint8), np.zeros((0, 3), np.uint8)
            return np.concatenate([p[0] for p in pairs]), np.concatenate([p[1] for p in pairs])

        tr_s, tr_b = stack([s for s in subjects if s not in held] if held else subjects)
        te_s, te_b = stack(held) if held else (tr_s, tr_b)
        candidates = {
            "ycrcb_rule": default,
            "hsv_hist": fit_hsv_hist(tr_s, tr_b),
            "adaboost": fit_adaboost(tr_s, tr_b, seed=self.seed),
        }
        for name, model in candidates.items():
            self.skin_report_[name] = evaluate_skin(model, te_s, te_b)
        self.skin_report_["held_out_subjects"] = sorted(held)
        all_s, all_b = stack(subjects)
        self.skin_models_ = {
            "ycrcb_rule": default,
            "hsv_hist": fit_hsv_hist(all_s, all_b),
            "adaboost": fit_adaboost(all_s, all_b, seed=self.seed),
        }
        if self.skin == "auto":
            best = max(candidates, key=lambda n: self.skin_report_[n]["balanced_accuracy"])
        elif self.skin in self.skin_models_:
            best = self.skin
        else:
            raise HeadTrainingError(
                f"skin = {self.skin!r} is not one of auto, default, ycrcb_rule, hsv_hist, adaboost"
            )
        self.skin_report_["chosen"] = best
        self.skin_ = self.skin_models_[best]

    def _observe_window(self, frames: Sequence[np.ndarray], verify: bool) -> list[HeadObservation]:
        track = TrackState()
        obs = []
        dist = self._face_distance if verify else None
        for f in frames:
            o, track = observe_head(f, self.head_params_, track, dist, self.skin_)
            obs.append(o)
        return obs

    def _face_distance(self, crop: np.ndarray) -> float:
        return reconstruction_distance(crop, self.feature_model_.face)  # type: ignore[arg-type]

    def fit_samples(
        self,
        poses: Sequence[PoseSample],
        windows: Sequence[WindowSample],
        skin_pixels: dict[str, list] | None = None,
        pose_angles: Sequence[tuple[float, float] | None] | None = None,
        window_angles: Sequence[np.ndarray | None] | None = None,
    ) -> HeadRecogniser:
        """Fit from labelled still frames and 10-frame windows (images in memory or read lazily).

        ``pose_angles[i]`` = (yaw_deg, pitch_deg) of ``poses[i]`` and ``window_angles[j]`` = the
        (N, 2) angles of ``windows[j]``'s frames (None where unknown) train the pose net;
        without any, no pose net (yaw and pitch are NaN and the angle rules are not trained).
        """
        _check_fit_inputs(poses, windows, pose_angles, window_angles)
        self._fit_skin(skin_pixels)
        self._choose_localisation(poses[0].image if len(poses) else windows[0].frames[0])
        crops = self._localise_poses(poses, windows, pose_angles)
        vertical = self._fit_eigenspaces(crops, has_windows=bool(len(windows)))
        wins = self._measure_windows(windows, window_angles, crops)
        oof_pose = self._fit_pose_features(crops, wins)
        pose_feats = {
            p: np.stack([head_frame_features(c, self.feature_model_) for c in cs])
            for p, cs in crops.by_pose.items()
        }
        for (
            p,
            ang,
        ) in (
            oof_pose.items()
        ):  # the angle rules learn from held-out-subject estimates (see _fold_pose_nets)
            pose_feats[p][:, len(THESIS_FEATURE_NAMES) :] = ang
        rules = self._fit_pose_rules(pose_feats, crops, vertical)
        if len(windows) and not wins.features:
            raise HeadTrainingError(
                f"no usable windows: in each of the {len(windows)} "
                "windows the face was lost in at least one frame"
            )
        rot, ver = self._fit_intent_rules(rules, pose_feats, wins, vertical)
        self.rules_ = rules
        self.summary_ = {
            "training_subjects": sorted(crops.subjects | set(wins.subjects)),
            "pose_frames": {p: len(cs) for p, cs in crops.by_pose.items()},
            "pose_frames_lost": crops.n_lost,
            "windows": {
                "rotation": len(rot),
                "vertical": len(ver),
                "unusable": self._n_bad_windows,
            },
            "skin": getattr(self, "skin_report_", {}),
            "face": self.face_report_,
            "pose_net": getattr(self, "pose_report_", None),
        }
        return self

    def _choose_localisation(self, first: np.ndarray) -> None:
        """Localisation (skin, or none for grey whole-face images), illumination, k: the first head
        params."""
        localise = self.localise
        if localise == "auto":
            localise = "none" if _is_grey(first) else "skin"
        illumination = self.illumination
        if illumination == "auto":  # shading normalisation for skin-localised colour faces only
            illumination = "none" if localise == "none" else "log_highpass"
        self.illumination_ = illumination
        k = self.k if self.k is not None else max(1, int(round(self.k_frac * self.crop_size)))
        self.head_params_ = HeadParams(
            crop_size=self.crop_size,
            seg_width=self.seg_width,
            localise=localise,
            illumination=illumination,
            box_smoothing=self.box_smoothing,
        )
        self.feature_model_ = HeadFeatureModel(self.crop_size, k)

    def _localise_poses(
        self,
        poses: Sequence[PoseSample],
        windows: Sequence[WindowSample],
        pose_angles: Sequence[tuple[float, float] | None] | None,
    ) -> _PoseCrops:
        """Pass 1: the face crop of each pose frame (else of each window's ends), without
        verification."""
        out = _PoseCrops()
        illumination = self.head_params_.illumination
        for i_pose, ps in enumerate(track(poses, len(poses), "pose frames", self.progress)):
            out.subjects.add(ps.subject)
            o, _ = observe_head(ps.image, self.head_params_, None, None, self.skin_)
            if o.ok:
                out.by_pose.setdefault(ps.pose, []).append(o.crop)
                ang = pose_angles[i_pose] if pose_angles is not None else None
                if ang is not None:
                    out.angle_crops.append(o.crop)
                    out.angle_truth.append((float(ang[0]), float(ang[1])))
                    out.angle_subjects.append(ps.subject)
                out.subjects_by_pose.setdefault(ps.pose, []).append(ps.subject)
                if len(out.background) < 200:
                    out.background.extend(
                        _background_crops(ps.image, o.box, self.crop_size, illumination)
                    )
            else:
                out.n_lost += 1
        if not out.by_pose and len(windows):
            for ws in track(windows, len(windows), "window ends", self.progress):
                start, end = _ENDS[ws.label]
                obs = self._observe_window(ws.frames, verify=False)
                for o, pose in ((obs[0], start), (obs[-1], end)):
                    if o.ok:
                        out.by_pose.setdefault(pose, []).append(o.crop)
                        out.subjects_by_pose.setdefault(pose, []).append(ws.subject)
                        if len(out.background) < 200:
                            out.background.extend(
                                _background_crops(ws.frames[0], o.box, self.crop_size, illumination)
                            )
        if not out.by_pose:
            raise HeadTrainingError(
                "no usable frames: the face was found in none of "
                f"the {len(poses)} frames / {len(windows)} windows"
            )
        labels_seen = set(out.by_pose)
        if not len(windows) and len(labels_seen) < 2:
            raise HeadTrainingError(
                f"the training frames hold one pose only ({', '.join(sorted(labels_seen))}): "
                "a head task needs at least two poses (or windows of two motion classes)"
            )
        return out

    def _fit_eigenspaces(self, crops: _PoseCrops, has_windows: bool) -> tuple[Eigenspace, ...]:
        """The face and per-pose eigenspaces, and the eigenface threshold that verifies a face; the
        vertical spaces."""
        pose_crops = crops.by_pose
        all_crops = np.stack([c for cs in pose_crops.values() for c in cs])
        face_space = fit_eigenspace(
            all_crops, self.n_face_components, self.max_eigen_images, self.seed
        )
        vertical: tuple[Eigenspace, ...] = ()
        if all(p in pose_crops and len(pose_crops[p]) >= 2 for p in VERTICAL_POSES):
            vertical = tuple(
                fit_eigenspace(
                    np.stack(pose_crops[p]),
                    self.n_vertical_components,
                    self.max_eigen_images,
                    self.seed,
                )
                for p in VERTICAL_POSES
            )
        k = self.feature_model_.k
        self.feature_model_ = HeadFeatureModel(
            self.crop_size, k, face_space, vertical, self.vertical_distance
        )
        localise, illumination = self.head_params_.localise, self.head_params_.illumination
        threshold = None
        self.face_report_: dict[str, Any] = {}
        subs = [s for p in pose_crops for s in crops.subjects_by_pose.get(p, [])]
        if self.verify_face and localise == "skin" and len(set(subs)) < 2:
            # one subject: only in-sample distances, biased low -> no threshold that would hold for
            # new users
            self.face_report_ = {
                "threshold": None,
                "why": (
                    "one training subject: no held-out faces to learn the eigenface threshold from"
                ),
            }
        elif self.verify_face and localise == "skin":
            held = held_out_distances(
                all_crops, subs, self.n_face_components, self.max_eigen_images, self.seed
            )
            threshold = face_threshold(
                all_crops, quantile=self.face_quantile, margin=self.face_margin, distances=held
            )
            neg = np.array([reconstruction_distance(c, face_space) for c in crops.background])
            self.face_report_ = {
                "held_out_face_distance_q50_q99": [
                    float(np.quantile(held, 0.5)),
                    float(np.quantile(held, 0.99)),
                ],
                "threshold": threshold,
                "background_crops": len(neg),
                "background_rejected": float(np.mean(neg >= threshold)) if len(neg) else None,
            }
        self.head_params_ = HeadParams(
            crop_size=self.crop_size,
            seg_width=self.seg_width,
            localise=localise,
            face_threshold=threshold,
            illumination=illumination,
            box_smoothing=self.box_smoothing,
        )
        return vertical

    def _measure_windows(
        self,
        windows: Sequence[WindowSample],
        window_angles: Sequence[np.ndarray | None] | None,
        crops: _PoseCrops,
    ) -> _WindowFeatures:
        """Pass 2: each window's per-frame features, tracked and verified (crops kept for the pose
        net)."""
        out = _WindowFeatures()
        out.keep_crops = self.pose_net and (
            bool(crops.angle_crops)
            or (window_angles is not None and any(a is not None for a in window_angles))
        )
        n_bad_windows = 0
        for i_win, ws in enumerate(track(windows, len(windows), "windows", self.progress)):
            out.subjects.append(ws.subject)
            frame_crops = self._window_crops(ws.frames)
            w = np.stack(
                [
                    head_frame_features(c, self.feature_model_)
                    if c is not None
                    else np.full(len(HEAD_FEATURE_NAMES), np.nan, np.float32)
                    for c in frame_crops
                ]
            )
            if np.isnan(w[:, :3]).any():
                n_bad_windows += 1
                continue
            ang = window_angles[i_win] if window_angles is not None else None
            if out.keep_crops and ang is not None:
                crops.angle_crops.extend(frame_crops)
                crops.angle_truth.extend((float(a[0]), float(a[1])) for a in np.asarray(ang))
                crops.angle_subjects.extend([ws.subject] * len(frame_crops))
            out.features.append(w)
            out.labels.append((ws.family, ws.label))
            out.crops.append(frame_crops if out.keep_crops else [])
            out.window_subjects.append(ws.subject)
        self._n_bad_windows = n_bad_windows
        return out

    def _fit_pose_features(self, crops: _PoseCrops, wins: _WindowFeatures) -> dict[str, np.ndarray]:
        """Beyond the thesis: the pose net on every crop with known angles -> the windows' yaw,
        pitch features.

        Returns the held-out-subject (yaw, pitch) estimates of each pose's crops, for the angle
        rules.
        """
        oof_pose: dict[str, np.ndarray] = {}
        if wins.keep_crops and len(crops.angle_crops) >= 8:
            all_angle_crops = np.stack(crops.angle_crops)
            all_angles = np.asarray(crops.angle_truth, np.float32)
            self._fit_pose_net(all_angle_crops, all_angles)
            nets = self._fold_pose_nets(
                all_angle_crops, all_angles, np.asarray(crops.angle_subjects)
            )
            pose_all = [
                (p, s_, c)
                for p, cs in crops.by_pose.items()
                for s_, c in zip(crops.subjects_by_pose.get(p, []), cs, strict=False)
            ]
            for w, frame_crops, sub in zip(
                wins.features, wins.crops, wins.window_subjects, strict=True
            ):
                w[:, len(THESIS_FEATURE_NAMES) :] = nets.get(sub, self.pose_net_).predict_torch(
                    np.stack(frame_crops)
                )
            if len(pose_all) == sum(len(cs) for cs in crops.by_pose.values()):
                for p in crops.by_pose:
                    rows = [(s_, c) for q, s_, c in pose_all if q == p]
                    oof_pose[p] = np.stack(
                        [nets.get(s_, self.pose_net_).predict_torch(c[None])[0] for s_, c in rows]
                    )
        elif hasattr(self, "pose_net_"):
            del self.pose_net_
        return oof_pose

    def _fit_pose_rules(
        self, pose_feats: dict[str, np.ndarray], crops: _PoseCrops, vertical: tuple[Eigenspace, ...]
    ) -> dict[str, Any]:
        """The single-frame rules: rotation (3-21..3-24) per feature, and lambda of eq 3-35."""
        rules: dict[str, Any] = {
            "rotation_pose": {},
            "rotation_intent": {},
            "vertical_pose": {},
            "vertical_intent": {},
        }
        rot_poses = [p for p in ROTATION_POSES if p in pose_feats]
        if len(rot_poses) >= 2:
            for feat in ROTATION_FEATURES:
                j = FEATURE_INDEX[feat]
                stats = [_stats(pose_feats[p][:, j]) for p in rot_poses]
                for kind in ("mean", "gauss"):
                    rules["rotation_pose"][f"{feat}_{kind}"] = {
                        "feature": feat,
                        "kind": kind,
                        "classes": rot_poses,
                        "mu": [s[0] for s in stats],
                        "sigma": [s[1] for s in stats],
                    }
        if vertical:
            # lambda of eq 3-35 from held-out subjects' distances to their own pose (in-sample ones
            # are biased low)
            pose_crops = crops.by_pose
            if self.vertical_distance == "residual":
                own = np.concatenate(
                    [
                        held_out_distances(
                            np.stack(pose_crops[p]),
                            crops.subjects_by_pose.get(p, ["?"] * len(pose_crops[p])),
                            self.n_vertical_components,
                            self.max_eigen_images,
                            self.seed,
                        )
                        for p in VERTICAL_POSES
                    ]
                )
            else:
                own = np.concatenate(
                    [pose_feats[p][:, FEATURE_INDEX[f"d_{p}"]] for p in VERTICAL_POSES]
                )
            rules["vertical_pose"]["pca"] = {
                "lambda": float(
                    np.quantile(own, self.pose_lambda_quantile) * self.pose_lambda_margin
                )
            }
        return rules

    def _fit_intent_rules(
        self,
        rules: dict[str, Any],
        pose_feats: dict[str, np.ndarray],
        wins: _WindowFeatures,
        vertical: tuple[Eigenspace, ...],
    ) -> tuple[list, list]:
        """The window rules of each family, the angle rules, and the default rule per family; the
        windows used."""
        centre_level = {
            feat: float(np.mean(pose_feats["centre"][:, FEATURE_INDEX[feat]]))
            if "centre" in pose_feats
            else 0.0
            for feat in ROTATION_FEATURES
        }
        rot = [
            (w, lab)
            for w, (fam, lab) in zip(wins.features, wins.labels, strict=True)
            if fam == "rotation"
        ]
        if rot:
            self._fit_rotation_intent(rules, rot, centre_level)
        ver = [
            (w, lab)
            for w, (fam, lab) in zip(wins.features, wins.labels, strict=True)
            if fam == "vertical"
        ]
        if ver and vertical:
            self._fit_vertical_intent(rules, ver)
        if self.feature_model_.pose is not None:
            self._fit_angle_rules(rules, pose_feats, rot, ver)
        if not any(rules.values()):
            raise HeadTrainingError(
                "nothing could be trained: the data needs at "
                "least two poses or two motion classes of a family"
            )
        thesis_default = self._choose_defaults(rules, rot, ver)
        rules["default_thesis"] = thesis_default
        if self.default_rules == "angle":
            rules["default"] = {
                "rotation": "yaw_angle"
                if "yaw_angle" in rules["rotation_intent"]
                else thesis_default["rotation"],
                "vertical": "pitch_angle"
                if "pitch_angle" in rules["vertical_intent"]
                else thesis_default["vertical"],
            }
        elif self.default_rules == "thesis":
            rules["default"] = thesis_default
        else:
            raise HeadTrainingError(
                f"default_rules = {self.default_rules!r} is not 'angle' or 'thesis'"
            )
        return rot, ver

    def _window_crops(self, frames: Sequence[np.ndarray]) -> list[np.ndarray | None]:
        """The crops of a window's frames, tracked frame to frame with the eigenface check (None =
        lost)."""
        track: TrackState | None = None
        out: list[np.ndarray | None] = []
        for f in frames:
            o, track = self.observe(f, track)
            out.append(o.crop if o.ok else None)
        return out

    def _fit_pose_net(self, crops: np.ndarray, angles: np.ndarray) -> None:
        """Train training.pose_net.PoseNet on at most pose_max_crops crops (seeded subsample)."""

        rng = np.random.default_rng(self.seed)
        if len(crops) > self.pose_max_crops:
            pick = np.sort(rng.choice(len(crops), size=self.pose_max_crops, replace=False))
            crops, angles = crops[pick], angles[pick]
        net = PoseNet(
            channels=self.pose_channels,
            hidden=self.pose_hidden,
            epochs=self.pose_epochs,
            seed=self.seed,
            num_threads=self.pose_threads,
            progress=self.progress,
        )
        net.fit(crops, angles)
        self.pose_net_ = net
        self.feature_model_ = dataclasses.replace(self.feature_model_, pose=net.weights_)
        fitted = net.predict_torch(crops)
        self.pose_report_ = {
            "crops": int(len(crops)),
            "params": net.weights_.n_params,
            "epochs": self.pose_epochs,
            "final_loss": net.loss_curve_[-1] if net.loss_curve_ else None,
            "in_sample_mae_deg": np.abs(fitted - angles).mean(axis=0).tolist(),
        }

    def _fold_pose_nets(
        self, crops: np.ndarray, angles: np.ndarray, subjects: np.ndarray
    ) -> dict[str, Any]:
        """Subject -> a pose net trained without that subject (``pose_folds`` folds of the
        subjects), or {}.

        The angle rules' still threshold, neutral level and pose threshold are learned from these
        out-of-fold estimates: on its own training subjects the net is far steadier than on a new
        user (in-sample MAE about 1.5 degrees against 3-5 held out), so a threshold learned
        in-sample would let a new user's still head fire.
        """

        subs = sorted(set(subjects.tolist()))
        if self.pose_folds < 2 or len(subs) < 2:
            return {}
        k = min(self.pose_folds, len(subs))
        out: dict[str, Any] = {}
        rng = np.random.default_rng(self.seed + 1)
        for f in range(k):
            held = set(subs[f::k])
            idx = np.flatnonzero(~np.isin(subjects, sorted(held)))
            if len(idx) > self.pose_max_crops:
                idx = np.sort(rng.choice(idx, size=self.pose_max_crops, replace=False))
            net = PoseNet(
                channels=self.pose_channels,
                hidden=self.pose_hidden,
                epochs=self.pose_epochs,
                seed=self.seed + 1 + f,
                num_threads=self.pose_threads,
                progress=self.progress,
            ).fit(crops[idx], angles[idx])
            for s_ in held:
                out[s_] = net
        oof = np.stack(
            [
                np.abs(out[s_].predict_torch(crops[subjects == s_]) - angles[subjects == s_]).mean(
                    axis=0
                )
                for s_ in subs
            ]
        )
        self.pose_report_["out_of_fold_mae_deg"] = oof.mean(axis=0).tolist()
        self.pose_report_["folds"] = k
        return out

    def _fit_angle_rules(
        self, rules: dict, pose_feats: dict[str, np.ndarray], rot: list, ver: list
    ) -> None:
        """The angle rules of core.decision (kind "angle") on the estimated yaw / pitch.

        Neutral level: the mean estimated angle of the centre pose frames (else of the centre
        windows). tau: _still_threshold of |change| over the still windows (the centre
        windows of both families), at ``angle_quantile`` (0.95; with ``angle_z`` = 0 no
        mean + z sd term: a few training windows whose box jumped would set it) x
        ``angle_margin``, never below ``angle_tau_floor`` degrees. Pose
        threshold: the one in 2..20 degrees with the best balanced accuracy on the pose frames.
        Rotation also gets the cross-talk guard (``angle_dominance``; core.decision).
        """
        for fam, feat, name, sides, items, others in (
            ("rotation", "yaw", "yaw_angle", ("right", "left"), rot, ver),
            ("vertical", "pitch", "pitch_angle", ("up", "down"), ver, rot),
        ):
            j = FEATURE_INDEX[feat]
            if "centre" in pose_feats:
                centre = float(np.mean(pose_feats["centre"][:, j]))
            else:
                cw = [w[:, j].mean() for w, lab in items if lab == "centre"]
                centre = float(np.mean(cw)) if cw else 0.0
            still = [abs(angle_change(w[:, j])) for w, lab in [*items, *others] if lab == "centre"]
            tau = (
                _still_threshold(still, self.angle_quantile, self.angle_z, self.angle_margin)
                if still
                else 0.0
            )
            rule = {
                "kind": "angle",
                "family": fam,
                "feature": feat,
                "tendency": "robust",
                "tau": max(tau, self.angle_tau_floor),
                "tau_learned": tau,
                "tau_floor": self.angle_tau_floor,
                "centre_level": centre,
                "n_end": 3,
            }
            if fam == "rotation" and self.angle_dominance > 0:
                rule.update(other_feature="pitch", dominance=self.angle_dominance)
            if items:
                rules[f"{fam}_intent"][name] = rule
            poses = [p for p in ("centre", *sides) if p in pose_feats]
            if len(poses) >= 2:
                best, best_acc = 8.0, -1.0
                for thr in np.arange(2.0, 20.01, 0.5):
                    r = {**rule, "pose_threshold": float(thr)}
                    acc = np.mean(
                        [
                            np.mean(
                                [
                                    classify_angle_pose(float(v), r)[0] == p
                                    for v in pose_feats[p][:, j]
                                ]
                            )
                            for p in poses
                        ]
                    )
                    if acc > best_acc + 1e-9:
                        best, best_acc = float(thr), float(acc)
                rules[f"{fam}_pose"][name] = {
                    "kind": "angle",
                    "family": fam,
                    "feature": feat,
                    "centre_level": centre,
                    "pose_threshold": best,
                }

    def _fit_rotation_intent(self, rules: dict, rot: list, centre_level: dict[str, float]) -> None:
        labels = {lab for _, lab in rot}
        groups = [g for g, members in ROTATION_GROUPS.items() if labels & set(members)]
        if len(groups) < 2:
            raise HeadTrainingError(
                "the usable rotation windows hold one intent only "
                f"({', '.join(sorted(labels))}): need at least two "
                f"classes ({self._n_bad_windows} windows "
                "were unusable: the face was lost in a frame)"
            )
        for feat in ROTATION_FEATURES:
            curves = [(intention_curve(w, feat), lab) for w, lab in rot]
            for tend in ("printed", "robust"):
                deltas = {
                    g: [tendency(v, tend) for v, lab in curves if lab in ROTATION_GROUPS[g]]
                    for g in groups
                }
                stats = [_stats(deltas[g]) for g in groups]
                suffix = "" if tend == "printed" else "_robust"
                for kind in ("mean", "gauss"):
                    rules["rotation_intent"][f"{feat}_{kind}{suffix}"] = {
                        "feature": feat,
                        "kind": kind,
                        "tendency": tend,
                        "groups": groups,
                        "mu": [s[0] for s in stats],
                        "sigma": [s[1] for s in stats],
                        "centre_level": centre_level[feat],
                        "n_end": 3,
                    }
            # beyond the thesis: a dead band learned on the centre windows, robust tendency
            still = [abs(tendency(v, "robust")) for v, lab in curves if lab == "centre"]
            right = [tendency(v, "robust") for v, lab in curves if lab in ROTATION_GROUPS["right"]]
            left = [tendency(v, "robust") for v, lab in curves if lab in ROTATION_GROUPS["left"]]
            if right:
                sign = 1.0 if np.median(right) > 0 else -1.0
            else:
                sign = -1.0 if np.median(left) > 0 else 1.0
            if still:
                tau = _still_threshold(
                    still, self.deadband_quantile, self.deadband_z, self.deadband_margin
                )
            else:  # no still windows: half the smallest typical motion
                moving = np.abs(np.concatenate([right, left]))
                tau = float(0.5 * np.quantile(moving, 0.05))
            rules["rotation_intent"][f"{feat}_deadband"] = {
                "feature": feat,
                "kind": "deadband",
                "tendency": "robust",
                "deadband": tau,
                "right_sign": sign,
                "centre_level": centre_level[feat],
                "n_end": 3,
            }

    def _fit_vertical_intent(self, rules: dict, ver: list) -> None:
        labels = sorted({lab for _, lab in ver})
        if len(labels) < 2:
            raise HeadTrainingError(
                "the usable vertical windows hold one class "
                f"only ({labels[0]}): need at least two classes "
                f"({self._n_bad_windows} windows were unusable: the face was lost in a frame)"
            )
        dcols = [FEATURE_INDEX[f"d_{p}"] for p in VERTICAL_POSES]
        for tend in ("printed", "robust"):
            deltas = np.array([[tendency(w[:, c], tend) for c in dcols] for w, _ in ver])
            labs = np.array([lab for _, lab in ver])
            scores = np.array([vertical_scores(d).max() for d in deltas])
            still = scores[labs == "centre"]
            if len(still):
                lam = _still_threshold(
                    still, self.vertical_quantile, self.deadband_z, self.vertical_margin
                )
            else:
                lam = float(0.5 * np.quantile(scores, 0.05))
            suffix = "" if tend == "printed" else "_robust"
            rules["vertical_intent"][f"pca{suffix}"] = {
                "kind": "towards",
                "tendency": tend,
                "lambda": lam,
            }
            mu = [deltas[labs == lab].mean(axis=0).tolist() for lab in labels]
            scale = deltas.std(axis=0).tolist()
            rules["vertical_intent"][f"pca_mean{suffix}"] = {
                "kind": "mean",
                "tendency": tend,
                "classes": labels,
                "mu": mu,
                "scale": scale,
            }

    def _choose_defaults(self, rules: dict, rot: list, ver: list) -> dict[str, str | None]:
        """Default rule per family: among the rules whose threshold is learned on still windows (the
        rotation dead bands, the vertical "towards" rules), the best on the training windows,
        preferring those that keep >= 99% of the still training windows still."""
        out: dict[str, str | None] = {"rotation": None, "vertical": None}
        for fam, items, table, fn in (
            (
                "rotation",
                rot,
                rules["rotation_intent"],
                lambda w, r: classify_rotation_intent(intention_curve(w, r["feature"]), r)[0],
            ),
            (
                "vertical",
                ver,
                rules["vertical_intent"],
                lambda w, r: classify_vertical_intent(w[:, 3:6], r)[0],
            ),
        ):
            best, best_key = None, None
            for name, rule in table.items():
                if rule.get("kind") not in ("deadband", "towards"):
                    continue
                pred = [fn(w, rule) for w, _ in items]
                acc = float(np.mean([p == lab for p, (_, lab) in zip(pred, items, strict=True)]))
                still = [
                    p == "centre"
                    for p, (_, lab) in zip(pred, items, strict=True)
                    if lab == "centre"
                ]
                still_ok = float(np.mean(still)) if still else 1.0
                key = (still_ok >= 0.99, acc)
                if best_key is None or key > best_key:
                    best, best_key = name, key
            out[fam] = best
        return out

    # ------------------------------------------------------------------ applying
    def _check_fitted(self, localisation_only: bool = False) -> None:
        if not hasattr(self, "feature_model_") or not (
            localisation_only or hasattr(self, "rules_")
        ):
            raise RuntimeError("HeadRecogniser is not fitted: call fit() or load() first")

    def observe(
        self, image: np.ndarray, track: TrackState | None = None
    ) -> tuple[HeadObservation, TrackState]:
        """Localise (track) the face in one frame with the learned skin model and eigenface
        check."""
        self._check_fitted(localisation_only=True)
        dist = self._face_distance if self.head_params_.face_threshold is not None else None
        return observe_head(image, self.head_params_, track, dist, self.skin_)

    def frame_features(
        self, image: np.ndarray, track: TrackState | None = None
    ) -> tuple[np.ndarray | None, TrackState]:
        """Per-frame HEAD_FEATURE_NAMES of one frame, or None when no face is found."""
        o, track = self.observe(image, track)
        if not o.ok:
            return None, track
        return head_frame_features(o.crop, self.feature_model_), track

    def window_features(self, frames: Sequence[np.ndarray]) -> np.ndarray:
        """(N, F) per-frame features of a window, tracked frame to frame; NaN rows where the face is
        lost."""
        track: TrackState | None = None
        rows = []
        for f in frames:
            v, track = self.frame_features(f, track)
            rows.append(
                v if v is not None else np.full(len(HEAD_FEATURE_NAMES), np.nan, np.float32)
            )
        return np.stack(rows)

    def pose_from_features(self, feats: np.ndarray | None, method: str) -> str | None:
        """Single-frame pose of one feature vector by the named method (cog_mean, ..., pca)."""
        if feats is None:
            return None
        for table in ("rotation_pose", "vertical_pose"):
            rule = self.rules_[table].get(method)
            if rule is not None and rule.get("kind") == "angle":
                return classify_angle_pose(float(feats[FEATURE_INDEX[rule["feature"]]]), rule)[0]
        if method in self.rules_["rotation_pose"]:
            rule = self.rules_["rotation_pose"][method]
            return classify_rotation_pose(float(feats[FEATURE_INDEX[rule["feature"]]]), rule)[0]
        if method in self.rules_["vertical_pose"]:
            return classify_vertical_pose(feats[3:6], self.rules_["vertical_pose"][method])[0]
        raise KeyError(f"no single-frame rule {method!r}; known: {', '.join(self.pose_methods())}")

    def intent_from_features(self, window: np.ndarray, method: str) -> str | None:
        """Motion class of an (N, F) feature window by the named window rule."""
        if method in self.rules_["rotation_intent"]:
            return rotation_intent_of_window(window, self.rules_["rotation_intent"][method])[0]
        if method in self.rules_["vertical_intent"]:
            return vertical_intent_of_window(window, self.rules_["vertical_intent"][method])[0]
        raise KeyError(f"no window rule {method!r}; known: {', '.join(self.intent_methods())}")

    def pose_methods(self) -> list[str]:
        self._check_fitted()
        return [*self.rules_["rotation_pose"], *self.rules_["vertical_pose"]]

    def intent_methods(self) -> list[str]:
        self._check_fitted()
        return [*self.rules_["rotation_intent"], *self.rules_["vertical_intent"]]

    def predict_pose(self, images: Sequence[np.ndarray], method: str) -> list[str | None]:
        """Single-frame pose of each whole frame (None where no face is found)."""
        self._check_fitted()
        return [self.pose_from_features(self.frame_features(img)[0], method) for img in images]

    def predict_intent(
        self, windows: Sequence[Sequence[np.ndarray]], method: str
    ) -> list[str | None]:
        """Motion class of each window of whole frames (None where the face is lost)."""
        self._check_fitted()
        return [self.intent_from_features(self.window_features(w), method) for w in windows]

    def decision_rules(
        self, rotation: str | None = None, vertical: str | None = None
    ) -> dict[str, Any]:
        """The ``rules`` argument of core.decision.decide: the named (or default) rotation and
        vertical rules."""
        self._check_fitted()
        r = rotation or self.rules_["default"]["rotation"]
        v = vertical or self.rules_["default"]["vertical"]
        if r is None:
            raise RuntimeError("no rotation window rule was trained")
        return {
            "rotation": self.rules_["rotation_intent"][r],
            "vertical": self.rules_["vertical_intent"][v] if v else None,
        }

    def decide(self, frames: Sequence[np.ndarray], neutral: np.ndarray | None = None) -> Decision:
        """The decision of 3.1 on a window of whole frames with the default rules."""
        return decide(self.window_features(frames), self.decision_rules(), neutral)

    # ------------------------------------------------------------------ persistence
    def save(self, out_dir: str | Path) -> Path:
        """Write state.json and the eigenspace arrays (.npy) to out_dir; no pickles."""
        self._check_fitted()
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        arrays: dict[str, str] = {}

        def put(name: str, arr: np.ndarray) -> str:
            fname = f"{name}.npy"
            np.save(out / fname, np.ascontiguousarray(arr, dtype=np.float32), allow_pickle=False)
            arrays[name] = fname
            return fname

        fm = self.feature_model_
        if fm.face is not None:
            put("face_mean", fm.face.mean)
            put("face_basis", fm.face.basis)
        for pose, space in zip(VERTICAL_POSES, fm.vertical, strict=False):
            put(f"vertical_{pose}_mean", space.mean)
            put(f"vertical_{pose}_basis", space.basis)
        if fm.pose is not None:
            for name, arr in fm.pose.arrays().items():
                put(f"pose_{name}", arr)
        state = {
            "format": STATE_FORMAT,
            "indicator": "head",
            "params": self.get_params(),
            "head_params": self.head_params_.to_dict(),
            "feature_names": list(HEAD_FEATURE_NAMES),
            "vertical_poses": list(VERTICAL_POSES),
            "crop_size": fm.crop_size,
            "k": fm.k,
            "vertical_distance": fm.vertical_distance,
            "pose_net": None
            if fm.pose is None
            else {
                "input_pool": fm.pose.input_pool,
                "crop_size": fm.pose.crop_size,
                "outputs": ["yaw_deg", "pitch_deg"],
                "params": fm.pose.n_params,
            },
            "crop_normalisation": (
                "grey, INTER_AREA resize to crop_size^2, zero mean, unit variance"
            ),
            "skin": self.skin_.to_dict(),
            "skin_models": {n: m.to_dict() for n, m in self.skin_models_.items()},
            "rules": self.rules_,
            "arrays": arrays,
            "training_subjects": self.summary_["training_subjects"],
            "summary": self.summary_,
        }
        (out / "state.json").write_text(
            json.dumps(state, indent=1, default=float), encoding="utf-8"
        )
        return out

    @classmethod
    def load(cls, state_dir: str | Path) -> HeadRecogniser:
        """Read a state directory written by :meth:`save`."""
        d = Path(state_dir)
        path = d / "state.json"
        if not path.is_file():
            raise HeadTrainingError(f"{path}: no such file (not a head state directory)")
        try:
            state = json.loads(path.read_text(encoding="utf-8"))
        except ValueError as exc:
            raise HeadTrainingError(f"{path}: not valid JSON ({exc})") from exc
        if state.get("format") != STATE_FORMAT:
            raise HeadTrainingError(
                f"{path}: format is {state.get('format')!r}, expected {STATE_FORMAT!r}"
            )
        params = {k: v for k, v in state.get("params", {}).items() if k in cls().get_params()}
        rec = cls(**params)

        def get(name: str) -> np.ndarray:
            fname = state["arrays"].get(name)
            if fname is None or not (d / fname).is_file():
                raise HeadTrainingError(f"{d}: array {name!r} is missing")
            return np.load(d / fname, allow_pickle=False)

        face = (
            Eigenspace(get("face_mean"), get("face_basis"))
            if "face_mean" in state["arrays"]
            else None
        )
        vertical = (
            tuple(
                Eigenspace(get(f"vertical_{p}_mean"), get(f"vertical_{p}_basis"))
                for p in VERTICAL_POSES
            )
            if f"vertical_{VERTICAL_POSES[0]}_mean" in state["arrays"]
            else ()
        )
        pose = None
        if state.get("pose_net"):
            parr = {n[len("pose_") :]: get(n) for n in state["arrays"] if n.startswith("pose_")}
            try:
                pose = PoseNetWeights.from_arrays(
                    int(state["pose_net"]["crop_size"]),
                    parr,
                    int(state["pose_net"].get("input_pool", 1)),
                )
            except (KeyError, ValueError) as exc:
                raise HeadTrainingError(f"{path}: pose_net: {exc}") from None
        rec.feature_model_ = HeadFeatureModel(
            int(state["crop_size"]),
            int(state["k"]),
            face,
            vertical,
            str(state.get("vertical_distance", "in_space")),
            pose,
        )
        rec.head_params_ = HeadParams.from_dict(state["head_params"])
        rec.skin_ = SkinModel.from_dict(state["skin"])
        rec.skin_models_ = {
            n: SkinModel.from_dict(m) for n, m in state.get("skin_models", {}).items()
        }
        rec.rules_ = state["rules"]
        rec.summary_ = state.get(
            "summary", {"training_subjects": state.get("training_subjects", [])}
        )
        return rec


def iter_windows(dataset: Dataset, family: str | None = None) -> Iterator[WindowSample]:
    """The head windows of a dataset (optionally one family), read one at a time."""
    for r in dataset.sequences:
        if r.indicator == "head" and (family is None or r.family == family):
            yield WindowSample(read_window(r.frames), r.subject, r.family, r.label)
