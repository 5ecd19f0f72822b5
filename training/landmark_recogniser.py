"""Train the landmark head recogniser: MTCNN + driver tracking + landmark pose, angle rules learned.

Beyond the thesis (docs/FACE_DETECTOR.md, issue 9). The per-frame stage is the runtime's own
``runtime.landmark_stage.LandmarkStage`` with the shipped MTCNN graphs (models/face-detector);
nothing about it is learned. What is learned, on the *training subjects only*, is what turns
its yaw / pitch curves into intents (``core.decision`` kind ``"angle"``):

- ``lift_gain_``: the gain of the eye line's rise added to the pitch curve
  (``core.landmark_pose.lifted_pitch``: a nod pivots about the neck, so the eyes rise and sink with
  it), from ``LIFT_GRID`` by training accuracy (ties: the smaller gain);
- ``turn_travel_ratio_``: a turn pivots about the neck, so the eyes travel sideways with it
  (``core.landmark_pose.turn_travels``); ``TRAVEL_MARGIN`` x the smallest travel / yaw-change ratio
  over the training turns. A yaw change whose eyes travel less (a hand over the face moving the nose
  and mouth landmarks) is unsure: the runtime holds;
- ``nod_travel_ratio_``: the same for nods (``core.landmark_pose.nod_travels``): the eye line rises
  and sinks with a nod; ``TRAVEL_MARGIN`` x the smallest eye-line travel / pitch-change ratio over the
  training nods (the lifted pitch the rule decides on, for each candidate lift gain). A hand on the
  face that moves the nose landmark moves the pitch but not the eyes;
- ``turn_travel_max_`` / ``nod_travel_max_`` (``travel_max=True``): ``TRAVEL_MAX_MARGIN`` x the largest
  of those ratios over the training turns / nods. Eyes that travel more per degree were carried by the
  body (leaning, leaving the view), not by the head's pivot: the runtime holds (``head_translating``);
- ``pose_method_``: ``"ratio"`` (pitch from the nose between the eye and mouth lines) or
  ``"eyes"`` (pitch from the nose below the eyes: the mouth, which moves when the user talks,
  unused), whichever gives the better training accuracy (3 intents, both families, still
  windows of the stationary clips counted as centre). The measurement that decides (still-window
  pitch change with and without jaw motion, per method) is in ``summary_["methods"]``.
- per family ``tau``: the ``tau_quantile`` of |angle change| over every still training window
  (the centre windows of both families and windows of the stationary clips, resampled to the
  nominal rate as the runtime does) x ``tau_margin``, never below ``tau_floor`` degrees; with
  ``tau_quantile="auto"`` the quantile (0.9 .. 1.0) with the best training accuracy among those
  that keep every still training window centre;
- ``centre_level``: the median angle of those still windows (the runtime uses the user's neutral);
- the windows are scored as the runtime's gate takes them: a decision under ``min_confidence``
  (the exported policy's; scripts/build_default_bundle.sh exports 0.6) is undecided;
- ``n_end`` (2..4) and the cross-talk ``dominance`` of both rules (yaw vs pitch and pitch vs yaw; a
  grid): the values with the
  best training accuracy (5 classes for n_end, 3 intents for dominance; ties -> the larger
  dominance, the safer).

Windows are judged relative to each subject's neutral (the median of its still windows' first
frames), as the evaluator and the runtime do. ``fit`` learns attributes ending in ``_``;
``save`` / ``load`` write and read one JSON file (no pickles); ``export/landmark_bundle.py``
turns the state into a bundle.
"""

from __future__ import annotations

import csv
import json
import sys
from collections.abc import Iterable, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from wheelintent.core.decision import angle_change
from wheelintent.core.driver import DriverParams
from wheelintent.core.face_detect import DetectParams
from wheelintent.core.features import FEATURE_INDEX, HEAD_FEATURE_NAMES
from wheelintent.core.intents import intent_of
from wheelintent.core.landmark_decision import TravelBounds, TravelCurves, decide_travelled
from wheelintent.core.landmark_pose import (
    eye_line,
    landmark_pose,
    lifted_pitch,
)
from wheelintent.dataset import Dataset, load_dataset, read_window

STATE_FORMAT = "wheelintent.landmark_state/1"
STATE_FILE = "state.json"
#: pose methods the estimator chooses between ("pnp" is kept out: docs/FACE_DETECTOR.md)
CANDIDATE_METHODS = ("ratio", "eyes")
DOMINANCE_GRID = (0.0, 0.5, 0.7, 1.0, 1.5)
#: still-band quantiles tried when ``tau_quantile`` is "auto"
QUANTILE_GRID = (0.9, 0.95, 0.99, 1.0)
N_END_GRID = (2, 3, 4)
#: gains of the eye line's lift added to the pitch curve (``core.landmark_pose.lifted_pitch``), when "auto"
LIFT_GRID = (0.0, 0.5, 0.75, 1.0, 1.25)
#: the turn-travel check's ratio is this share of the smallest eyes-travel / yaw-change ratio of the training turns
TRAVEL_MARGIN = 0.8
#: the travel checks' maxima are this multiple of the largest eyes-travel / angle-change ratio of the training motions
TRAVEL_MAX_MARGIN = 1.25
#: the yaw about the camera's axis (core.landmark_pose.landmark_pose): a generic focal length of 0.8 x the longer
#: image side (a horizontal field of view of 64 degrees on the longer side: webcams and phones span about 55-75)
BEARING_FOCAL = 0.8


class LandmarkTrainingError(ValueError):
    """Training data the estimator cannot learn from (names the problem)."""


def _progress(it: Iterable, total: int, desc: str, enabled: bool) -> Iterable:
    if not enabled:
        return it
    from tqdm import tqdm

    return tqdm(it, total=total, desc=desc, file=sys.stderr)


def read_scene_tags(root: str | Path) -> dict[str, dict[str, str]]:
    """scenes.csv ``ref`` -> its row (synthetic sets; empty if there is none)."""
    path = Path(root) / "scenes.csv"
    if not path.is_file():
        return {}
    with path.open(newline="", encoding="utf-8") as fh:
        return {row["ref"]: row for row in csv.DictReader(fh)}


def resample_indices(
    n_frames: int, source_rate: float, rate: float, window: int, stride_s: float
) -> list[list[int]]:
    """Frame indices of the windows of a clip resampled to ``rate`` (nearest frame), one every ``stride_s`` seconds."""
    out = []
    t0 = 0.0
    span = (window - 1) / rate
    while True:
        ts = t0 + np.arange(window) / rate
        idx = [int(round(t * source_rate)) for t in ts]
        if idx[-1] >= n_frames:
            break
        out.append(idx)
        t0 += stride_s
        if span <= 0:
            break
    return out


class LandmarkRecogniser:
    """Angle rules for the landmark stage, learned on training subjects (module docstring)."""

    def __init__(
        self,
        pose_method: str = "auto",
        tau_quantile: float | str = "auto",
        tau_margin: float = 1.2,
        tau_floor: float = 3.0,
        dominance: float | str = "auto",
        n_end: int | str = "auto",
        frame_rate: float = 25.0,
        window: int = 10,
        clip_stride_s: float = 0.2,
        detector: dict[str, Any] | None = None,
        driver: dict[str, Any] | None = None,
        min_face_px: int = 20,
        lift_gain: float | str = "auto",
        min_confidence: float = 0.6,
        turn_travel: float | str = "auto",
        nod_travel: float | str = "auto",
        travel_max: bool = True,
        bearing_focal: float = BEARING_FOCAL,
        progress: bool = False,
    ) -> None:
        self.pose_method = pose_method
        self.travel_max = travel_max
        self.bearing_focal = bearing_focal
        self.turn_travel = turn_travel
        self.nod_travel = nod_travel
        self.min_confidence = min_confidence
        self.lift_gain = lift_gain
        self.tau_quantile = tau_quantile
        self.tau_margin = tau_margin
        self.tau_floor = tau_floor
        self.dominance = dominance
        self.n_end = n_end
        self.frame_rate = frame_rate
        self.window = window
        self.clip_stride_s = clip_stride_s
        self.detector = detector
        self.driver = driver
        self.min_face_px = min_face_px
        self.progress = progress

    def get_params(self) -> dict[str, Any]:
        return {
            k: getattr(self, k)
            for k in (
                "pose_method",
                "tau_quantile",
                "tau_margin",
                "tau_floor",
                "dominance",
                "n_end",
                "frame_rate",
                "window",
                "clip_stride_s",
                "detector",
                "driver",
                "min_face_px",
                "lift_gain",
                "min_confidence",
                "turn_travel",
                "nod_travel",
                "travel_max",
                "bearing_focal",
            )
        }

    # ------------------------------------------------------------------ measuring
    def _stage(self):
        from wheelintent.runtime.face_detector import FaceDetector
        from wheelintent.runtime.landmark_stage import LandmarkStage

        det = FaceDetector.from_dir(params=DetectParams.from_dict(self.detector or {}))
        return LandmarkStage.from_parts(det, DriverParams.from_dict(self.driver or {}), "ratio")

    def _observe(self, stage: Any, image: np.ndarray) -> np.ndarray | None:
        """The driver's (5, 2) landmarks in one frame, or None (not observed, or under the smallest face)."""
        ok, _, box, _ = stage.observe(image)
        if not ok or box is None or min(box[2], box[3]) < self.min_face_px:
            return None
        return np.asarray(stage.last.face.landmarks, np.float64)

    def measure(self, datasets: Sequence[Dataset]) -> list[dict[str, Any]]:
        """Every training window's landmarks per frame: sequences (a fresh stage each) and stationary clips' windows."""
        import cv2

        stage = self._stage()
        items: list[dict[str, Any]] = []
        for ds in datasets:
            tags = read_scene_tags(ds.root)
            seqs = [s for s in ds.sequences if s.indicator == "head"]
            for seq in _progress(seqs, len(seqs), f"windows {ds.root.name}", self.progress):
                stage.forget_driver()
                imgs = read_window(seq.frames)
                lms = [self._observe(stage, im) for im in imgs]
                items.append(
                    {
                        "subject": seq.subject,
                        "family": seq.family,
                        "label": seq.label,
                        "shape": imgs[0].shape,
                        "landmarks": lms,
                        "jaw": tags.get(seq.sequence_id, {}).get("jaw", ""),
                        "source": "sequence",
                    }
                )
            clips = [c for c in ds.clips if c.indicator == "head" and c.content == "stationary"]
            for clip in _progress(clips, len(clips), f"clips {ds.root.name}", self.progress):
                cap = cv2.VideoCapture(str(clip.path))
                rate = cap.get(cv2.CAP_PROP_FPS) or self.frame_rate
                stage.forget_driver()
                lms, shape = [], None
                while True:
                    ok, im = cap.read()
                    if not ok:
                        break
                    shape = im.shape
                    lms.append(self._observe(stage, im))
                cap.release()
                rel = (
                    clip.path.relative_to(ds.root).as_posix()
                    if clip.path.is_relative_to(ds.root)
                    else str(clip.path)
                )
                jaw = tags.get(rel, {}).get("jaw", "")
                for idx in resample_indices(
                    len(lms), rate, self.frame_rate, self.window, self.clip_stride_s
                ):
                    items.append(
                        {
                            "subject": clip.subject,
                            "family": "still",
                            "label": "centre",
                            "shape": shape,
                            "landmarks": [lms[i] for i in idx],
                            "jaw": jaw,
                            "source": "clip",
                        }
                    )
        return items

    # ------------------------------------------------------------------ learning
    def _angles(
        self, items: Sequence[dict[str, Any]], method: str, lift_gain: float = 0.0
    ) -> list[np.ndarray | None]:
        """(N, 6) yaw, pitch (with the eye line's lift), the eyes' x and their distance (pixels), the pose's own
        pitch (before the lift) and the eyes' y of each window by
        ``method``, as the runtime's stage decides on them; None where a frame has no face (the runtime would
        not decide)."""
        out = []
        for it in items:
            if any(lm is None for lm in it["landmarks"]):
                out.append(None)
                continue
            focal = float(self.bearing_focal)
            a = np.array(
                [landmark_pose(lm, it["shape"], method, focal)[:2] for lm in it["landmarks"]]
            )
            eyes = np.array([eye_line(lm) for lm in it["landmarks"]])
            own = a[:, 1].copy()
            a[:, 1] = lifted_pitch(own, eyes[:, 1], eyes[:, 2], lift_gain)
            a = np.column_stack([a, eyes[:, 0], eyes[:, 2], own, eyes[:, 1]])
            out.append(a if np.all(np.isfinite(a)) else None)
        return out

    def _rules(
        self,
        items: Sequence[dict[str, Any]],
        angles: Sequence[np.ndarray | None],
        dominance: float,
        n_end: int,
        quantile: float | dict[str, float],
    ) -> dict[str, Any]:
        """Angle rules from the still windows (tau, centre level) with this dominance and n_end."""
        still = [
            a
            for it, a in zip(items, angles, strict=True)
            if a is not None and it["label"] == "centre"
        ]
        if len(still) < 5:
            raise LandmarkTrainingError(
                f"only {len(still)} still training windows with a face in every frame: "
                "need at least 5 to learn the still band tau"
            )
        rules: dict[str, Any] = {}
        for fam, feat, col in (("rotation", "yaw", 0), ("vertical", "pitch", 1)):
            ch = np.abs([angle_change(a[:, col]) for a in still])
            q = quantile[fam] if isinstance(quantile, dict) else quantile
            tau = float(np.quantile(ch, q) * self.tau_margin)
            rule = {
                "kind": "angle",
                "family": fam,
                "feature": feat,
                "tendency": "robust",
                "tau": max(tau, float(self.tau_floor)),
                "tau_learned": tau,
                "tau_floor": float(self.tau_floor),
                "centre_level": float(np.median([a[:, col].mean() for a in still])),
                "n_end": int(n_end),
            }
            # the cross-talk guard both ways: a nod seen as a slight turn, a turn seen as a slight nod
            rule.update(
                other_feature="pitch" if fam == "rotation" else "yaw", dominance=float(dominance)
            )
            rules[fam] = rule
        rules["chosen"] = {"rotation": "yaw_angle", "vertical": "pitch_angle"}
        return rules

    def _travel_checks(
        self,
        items: Sequence[dict[str, Any]],
        angles: Sequence[np.ndarray | None],
        family: str,
    ) -> tuple[float, float]:
        """(minimum, maximum) eye travel per degree of the ``family``'s travel check (module docstring) on
        ``angles``: ``TRAVEL_MARGIN`` x the smallest ratio over its training motions and ``TRAVEL_MAX_MARGIN`` x
        the largest; 0 without training motions. A fixed ``turn_travel`` / ``nod_travel`` replaces the minimum,
        ``travel_max=False`` sets the maximum to 0 (no check)."""
        from wheelintent.core.landmark_pose import travel_ratio

        angle_col, eye_col = (0, 2) if family == "rotation" else (1, 5)
        ratios = []
        for it, a in zip(items, angles, strict=True):
            if a is None or it["family"] != family or it["label"] == "centre":
                continue
            r = travel_ratio(a[:, angle_col], a[:, eye_col], a[:, 3])
            if np.isfinite(r):
                ratios.append(r)
        fixed = self.turn_travel if family == "rotation" else self.nod_travel
        if fixed != "auto":
            lo = float(fixed)
        else:
            lo = float(np.clip(TRAVEL_MARGIN * min(ratios), 0.0, 1.0)) if ratios else 0.0
        hi = 0.0
        if self.travel_max and ratios:
            hi = float(np.clip(TRAVEL_MAX_MARGIN * max(ratios), 0.0, 50.0))
        return lo, hi

    def _per_family_quantiles(
        self,
        items: Sequence[dict[str, Any]],
        angles: Sequence[np.ndarray | None],
        neutrals: dict[str, np.ndarray],
        top: dict[str, Any],
        quants: Sequence[float],
    ) -> dict[str, Any]:
        """The chosen setting with each family's still-band quantile chosen on its own (one family's nods need a
        wide band, the other's turns need not), keeping every still window centre; ties -> the larger quantile."""
        q = {"rotation": top["quantile"], "vertical": top["quantile"]}
        best = dict(top, quantile=dict(q))
        for fam in ("rotation", "vertical"):
            for cand in quants:
                trial = dict(best["quantile"], **{fam: cand})
                sc = self._score(
                    items,
                    angles,
                    self._rules(items, angles, top["dominance"], top["n_end"], trial),
                    neutrals,
                )
                if sc.get("acc3_still", 1.0) < 1.0:
                    continue
                key = (round(sc["acc3_mean"], 9), cand)
                if key > (round(best["acc3_mean"], 9), best["quantile"][fam]):
                    best = dict(best, **sc, quantile=trial)
        return best

    @staticmethod
    def _neutrals(
        items: Sequence[dict[str, Any]], angles: Sequence[np.ndarray | None]
    ) -> dict[str, np.ndarray]:
        """Per subject: the median (yaw, pitch) of its still windows' frames (the user's neutral)."""
        per: dict[str, list[np.ndarray]] = {}
        for it, a in zip(items, angles, strict=True):
            if a is not None and it["label"] == "centre":
                per.setdefault(it["subject"], []).append(a)
        return {s: np.median(np.concatenate(v)[:, :2], axis=0) for s, v in per.items()}

    def _score(
        self,
        items: Sequence[dict[str, Any]],
        angles: Sequence[np.ndarray | None],
        rules: dict[str, Any],
        neutrals: dict[str, np.ndarray],
    ) -> dict[str, float]:
        """Training accuracy (3 intents and 5 classes per family; undecided = wrong) over the windows with the face
        in every frame (on the others the runtime holds, whatever the rules)."""
        hits: dict[str, list[int]] = {"rotation": [], "vertical": [], "still": []}
        hits5: list[int] = []
        for it, a in zip(items, angles, strict=True):
            key = it["family"]
            if (
                a is None
            ):  # a frame without the face: the runtime holds whatever the rule; no rule can change it
                continue
            w = np.full((len(a), len(HEAD_FEATURE_NAMES)), np.nan)
            w[:, FEATURE_INDEX["yaw"]], w[:, FEATURE_INDEX["pitch"]] = a[:, 0], a[:, 1]
            neu = None
            if it["subject"] in neutrals:
                neu = np.full(len(HEAD_FEATURE_NAMES), np.nan)
                neu[FEATURE_INDEX["yaw"]], neu[FEATURE_INDEX["pitch"]] = neutrals[it["subject"]]
            curves = TravelCurves(a[:, 0], a[:, 1], a[:, 2], a[:, 5], a[:, 3])
            bounds = TravelBounds(
                getattr(self, "_travel", 0.0),
                getattr(self, "_nod_travel", 0.0),
                getattr(self, "_travel_max", 0.0),
                getattr(self, "_nod_travel_max", 0.0),
            )
            d = decide_travelled(w, rules, neu, curves, bounds)
            # a decision under the runtime's min_confidence is held by its safety gate: undecided
            got = (
                intent_of(d.motion_class)
                if d.motion_class and d.confidence >= self.min_confidence
                else None
            )
            want = intent_of(it["label"])
            # a still window is right when it moves nothing (centre, or held by the gate)
            hits[key].append(int(got == want or (key == "still" and got is None)))
            hits5.append(int(d.motion_class == it["label"]))
        out = {f"acc3_{k}": float(np.mean(v)) for k, v in hits.items() if v}
        fams = list(out.values())
        out["acc3_mean"] = float(np.mean(fams))
        out["acc5"] = float(np.mean(hits5))
        return out

    def fit(self, datasets: Sequence[Dataset | str | Path]) -> LandmarkRecogniser:
        """Measure every training window through the stage, then learn the rules (module docstring)."""
        dss = [d if isinstance(d, Dataset) else load_dataset(d) for d in datasets]
        items = self.measure(dss)
        return self.fit_items(items, dss)

    def fit_items(
        self, items: Sequence[dict[str, Any]], datasets: Sequence[Dataset] = ()
    ) -> LandmarkRecogniser:
        """Learn from measured windows (:meth:`measure`)."""
        if not items:
            raise LandmarkTrainingError(
                "no head windows in the training data (sequences.csv or stationary clips)"
            )
        methods = CANDIDATE_METHODS if self.pose_method == "auto" else (self.pose_method,)
        doms = DOMINANCE_GRID if self.dominance == "auto" else (float(self.dominance),)
        n_ends = N_END_GRID if self.n_end == "auto" else (int(self.n_end),)
        quants = QUANTILE_GRID if self.tau_quantile == "auto" else (float(self.tau_quantile),)
        gains = LIFT_GRID if self.lift_gain == "auto" else (float(self.lift_gain),)
        self._travel, self._travel_max = self._travel_checks(
            items, self._angles(items, "eyes"), "rotation"
        )
        nod_checks: dict[tuple[str, float], tuple[float, float]] = {}
        report: dict[str, Any] = {}
        best: tuple | None = None
        for m, gain in ((m, g) for m in methods for g in gains):
            ang = self._angles(items, m, gain)
            nod_checks[(m, gain)] = self._travel_checks(items, ang, "vertical")
            self._nod_travel, self._nod_travel_max = nod_checks[(m, gain)]
            neutrals = self._neutrals(items, ang)
            talk = {}
            for jaw in ("0", "1"):
                still = [
                    a
                    for it, a in zip(items, ang, strict=True)
                    if a is not None and it["label"] == "centre" and it["jaw"] == jaw
                ]
                if still:
                    talk[f"jaw{jaw}"] = {
                        "windows": len(still),
                        "pitch_change_q95": float(
                            np.quantile(np.abs([angle_change(a[:, 1]) for a in still]), 0.95)
                        ),
                        "yaw_change_q95": float(
                            np.quantile(np.abs([angle_change(a[:, 0]) for a in still]), 0.95)
                        ),
                    }
            grid = []
            for q in quants:
                for n_end in n_ends:
                    for dom in doms:
                        rules = self._rules(items, ang, dom, n_end, q)
                        sc = self._score(items, ang, rules, neutrals)
                        grid.append({"quantile": q, "n_end": n_end, "dominance": dom, **sc})
            # every still training window must stay centre; among those settings the best 3-intent accuracy
            # (ties: the larger quantile and dominance, the safer), then n_end by 5-class accuracy
            safe = [g for g in grid if g.get("acc3_still", 1.0) >= 1.0] or grid
            top_q = max(
                safe, key=lambda g: (round(g["acc3_mean"], 9), g["quantile"], g["dominance"])
            )
            top = max(
                (
                    g
                    for g in safe
                    if g["dominance"] == top_q["dominance"] and g["quantile"] == top_q["quantile"]
                ),
                key=lambda g: (round(g["acc5"], 9), -abs(g["n_end"] - 3)),
            )
            top = self._per_family_quantiles(items, ang, neutrals, top, quants)
            report[f"{m}, lift {gain:g}"] = {
                "pose_method": m,
                "lift_gain": gain,
                "still_by_jaw": talk,
                "best": top,
                "grid": grid,
                "tau": {
                    f: self._rules(items, ang, top["dominance"], top["n_end"], top["quantile"])[f][
                        "tau"
                    ]
                    for f in ("rotation", "vertical")
                },
            }
            key = (round(top["acc3_mean"], 9), m == "eyes", -gain)
            if best is None or key > best[0]:
                best = (key, m, gain, top)
        assert best is not None
        _, method, gain, top = best
        ang = self._angles(items, method, gain)
        self.pose_method_ = method
        self.lift_gain_ = gain
        self.turn_travel_ratio_ = self._travel
        self.turn_travel_max_ = self._travel_max
        self._nod_travel, self._nod_travel_max = nod_checks[(method, gain)]
        self.nod_travel_ratio_, self.nod_travel_max_ = self._nod_travel, self._nod_travel_max
        self.rules_ = self._rules(items, ang, top["dominance"], top["n_end"], top["quantile"])
        self.detector_ = DetectParams.from_dict(self.detector or {}).to_dict()
        self.driver_ = asdict(DriverParams.from_dict(self.driver or {}))
        shapes = sorted({tuple(int(v) for v in it["shape"][:2]) for it in items})
        self.image_sizes_ = [list(s) for s in shapes]
        self.summary_: dict[str, Any] = {
            "training_subjects": sorted({it["subject"] for it in items}),
            "training_data": [str(d.root) for d in datasets],
            "windows": {
                k: sum(1 for it in items if it["family"] == k)
                for k in ("rotation", "vertical", "still")
            },
            "windows_with_face": sum(1 for a in ang if a is not None),
            "image_sizes": self.image_sizes_,
            "methods": report,
            "chosen": {
                "pose_method": method,
                "lift_gain": gain,
                "turn_travel_ratio": self._travel,
                "nod_travel_ratio": self._nod_travel,
                "turn_travel_max": self._travel_max,
                "nod_travel_max": self._nod_travel_max,
                "tau_quantile": top["quantile"],
                "dominance": top["dominance"],
                "n_end": top["n_end"],
                "training_accuracy": {k: v for k, v in top.items() if k.startswith("acc")},
            },
        }
        return self

    # ------------------------------------------------------------------ state
    def stage_params(self) -> dict[str, Any]:
        """bundle.json ``stage.params`` of the fitted recogniser."""
        return {
            "detector": self.detector_,
            "driver": self.driver_,
            "pose_method": self.pose_method_,
            "lift_gain": self.lift_gain_,
            "turn_travel_ratio": self.turn_travel_ratio_,
            "nod_travel_ratio": self.nod_travel_ratio_,
            "turn_travel_max": self.turn_travel_max_,
            "nod_travel_max": self.nod_travel_max_,
            "bearing_focal": float(self.bearing_focal),
        }

    def save(self, out_dir: str | Path) -> Path:
        """Write ``out_dir/state.json`` (plain JSON)."""
        if not hasattr(self, "rules_"):
            raise LandmarkTrainingError("the recogniser is not fitted")
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        state = {
            "format": STATE_FORMAT,
            "method": "landmarks",
            "params": self.get_params(),
            "pose_method": self.pose_method_,
            "lift_gain": self.lift_gain_,
            "turn_travel_ratio": self.turn_travel_ratio_,
            "nod_travel_ratio": self.nod_travel_ratio_,
            "turn_travel_max": self.turn_travel_max_,
            "nod_travel_max": self.nod_travel_max_,
            "rules": self.rules_,
            "detector": self.detector_,
            "driver": self.driver_,
            "image_sizes": self.image_sizes_,
            "summary": self.summary_,
        }
        (out / STATE_FILE).write_text(
            json.dumps(state, indent=2, allow_nan=False) + "\n", encoding="utf-8"
        )
        return out

    @classmethod
    def load(cls, state_dir: str | Path) -> LandmarkRecogniser:
        """A fitted recogniser from ``state_dir/state.json``."""
        path = Path(state_dir) / STATE_FILE
        try:
            state = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise LandmarkTrainingError(f"{path}: {exc}") from None
        if state.get("format") != STATE_FORMAT:
            raise LandmarkTrainingError(
                f"{path}: format {state.get('format')!r} is not {STATE_FORMAT!r}"
            )
        params = {k: v for k, v in state["params"].items() if k != "progress"}
        params.setdefault(
            "bearing_focal", 0.0
        )  # a state from before the bearing: its rules read the ray's yaw
        self = cls(**params)
        self.pose_method_ = state["pose_method"]
        self.lift_gain_ = float(state.get("lift_gain", 0.0))
        self.turn_travel_ratio_ = float(state.get("turn_travel_ratio", 0.0))
        self.nod_travel_ratio_ = float(state.get("nod_travel_ratio", 0.0))
        self.turn_travel_max_ = float(state.get("turn_travel_max", 0.0))
        self.nod_travel_max_ = float(state.get("nod_travel_max", 0.0))
        self.rules_ = state["rules"]
        self.detector_ = state["detector"]
        self.driver_ = state["driver"]
        self.image_sizes_ = state["image_sizes"]
        self.summary_ = state["summary"]
        return self


def is_landmark_state(state_dir: str | Path) -> bool:
    """Whether a state directory holds a landmark recogniser's state."""
    try:
        return (
            json.loads((Path(state_dir) / STATE_FILE).read_text(encoding="utf-8")).get("format")
            == STATE_FORMAT
        )
    except (OSError, ValueError):
        return False
