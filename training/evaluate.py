"""Held-out-subject evaluation of recognition Methods: pose and intent accuracy, confusions, report.

``wheelintent evaluate --bundle STATE_DIR --data DIR --report OUT_DIR`` loads the trained methods,
checks that no evaluation subject was a training subject, scores every method on every task the
data has labels for (single frames of frames.csv = level ``pose``; 10-frame windows of
sequences.csv = level ``intent``) and runs the frame-skipping experiment of section 5.4; then
writes report.json, report.md and the figures (training/report.py). An exported bundle (a
directory with bundle.json) is scored instead as the runtime runs it (training/bundle_eval.py),
long clips included (training/runtime_clips.py, the one clip evaluator).

A method that cannot decide returns None: it is counted as wrong, in a ``none`` column of the
confusion matrix, never guessed for.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from wheelintent.core.features import HEAD_FEATURE_NAMES
from wheelintent.dataset import (
    Dataset,
    DatasetError,
    FrameRecord,
    SequenceRecord,
    load_datasets,
)
from wheelintent.dataset.format import LABELS
from wheelintent.errors import CliError
from wheelintent.progress import open_bar
from wheelintent.training import (
    bundle_eval,
    curve_classifier,
    frame_skip,
    hand_methods,
    head_methods,
)
from wheelintent.training import report as report_mod
from wheelintent.training.hand_recogniser import STATE_FORMAT as HAND_FORMAT
from wheelintent.training.hand_recogniser import HandTrainingError
from wheelintent.training.head_recogniser import HeadTrainingError
from wheelintent.training.jia_hu import JiaHuRotation, JiaHuVertical
from wheelintent.training.methods import TASK_FAMILY, TASK_INDICATOR, TASK_POSES, Method, PoseSample
from wheelintent.training.scoring import (  # noqa: F401 - re-exported: the evaluators' one scoring home
    MOTION_INTENT,
    NONE,
    TASK_INTENTS,
    EvaluationError,
    read_frame_record,
    read_sequence_record,
    require_classes,
    require_held_out,
    score,
)

TASKS = tuple(TASK_POSES)
FAMILY_TASK = {
    family: task for task, family in TASK_FAMILY.items() if TASK_INDICATOR[task] == "head"
}


@runtime_checkable
class CurveMethod(Protocol):
    """Optional extension of :class:`Method`: the intention curves behind ``predict_intent``.

    Methods built on per-frame features (the symmetry-curve and eigenspace methods) expose the
    10 x F curve of each window and decide from curves, so that the frame-skipping experiment
    (section 5.4) can thin and refill the curve itself, and figures can show the curves.
    """

    name: str
    task: str
    feature_names: tuple[str, ...]

    def intent_curves(self, windows: Sequence[Sequence[np.ndarray]]) -> list[np.ndarray | None]:
        """The (10, F) float curve of each window, None where a frame could not be measured."""
        ...

    def predict_curves(self, curves: Sequence[np.ndarray | None]) -> list[str | None]:
        """Motion class of each curve (None in, None out)."""
        ...


@runtime_checkable
class FeatureMethod(Protocol):
    """Optional extension of :class:`Method`: single-frame pose from per-frame feature vectors.

    Methods that share one feature extractor (``curve_source``) are measured once per frame.
    """

    name: str
    task: str

    def pose_features(self, images: Sequence[np.ndarray]) -> list[np.ndarray | None]:
        """The per-frame feature vector of each image (None where no face is found)."""
        ...

    def predict_pose_features(self, features: Sequence[np.ndarray | None]) -> list[str | None]:
        """Single-frame pose of each feature vector (None in, None out)."""
        ...


class HeadCurveAdapter:
    """A ``training.head_methods.HeadMethod`` seen as a Curve- and FeatureMethod.

    Curves and frame features come from the method's shared HeadRecogniser (its
    ``window_features`` / ``frame_features``), decisions from the method's own rules, so
    every head method is measured once per frame and thresholded by its own rule.
    """

    def __init__(self, method: Any) -> None:
        self.method = method
        self.name: str = method.name
        self.task: str = method.task
        self.curve_source = method.recogniser_
        self.feature_names = tuple(HEAD_FEATURE_NAMES)

    def fit(self, poses: Sequence[Any], windows: Sequence[Any]) -> HeadCurveAdapter:
        self.method.fit(poses, windows)
        self.curve_source = self.method.recogniser_
        return self

    def predict_pose(self, images: Sequence[np.ndarray]) -> list[str | None]:
        return self.method.predict_pose(images)

    def predict_intent(self, windows: Sequence[Sequence[np.ndarray]]) -> list[str | None]:
        return self.method.predict_intent(windows)

    def intent_curves(self, windows: Sequence[Sequence[np.ndarray]]) -> list[np.ndarray | None]:
        return [self.curve_source.window_features(w) for w in windows]

    def predict_curves(self, curves: Sequence[np.ndarray | None]) -> list[str | None]:
        if self.method.intent_rule not in self.curve_source.intent_methods():
            return [None] * len(curves)
        return [
            None if c is None else self.method.intent_from_features(np.asarray(c)) for c in curves
        ]

    def pose_features(self, images: Sequence[np.ndarray]) -> list[np.ndarray | None]:
        return [self.curve_source.frame_features(im)[0] for im in images]

    def predict_pose_features(self, features: Sequence[np.ndarray | None]) -> list[str | None]:
        if self.method.pose_rule not in self.curve_source.pose_methods():
            return [None] * len(features)
        return [self.method.pose_from_features(f) for f in features]


# ---------------------------------------------------------------------------------------------
# data


@dataclass
class EvalData:
    """What an evaluation reads: labelled frames and windows per task, clips, and their source."""

    datasets: list[Dataset]
    frames: dict[str, list[FrameRecord]] = field(default_factory=dict)
    windows: dict[str, list[SequenceRecord]] = field(default_factory=dict)

    @property
    def subjects(self) -> list[str]:
        return sorted({s for d in self.datasets for s in d.subjects})

    @property
    def clips(self) -> list[tuple[Dataset, Any]]:
        return [(d, c) for d in self.datasets for c in d.clips]


def load_eval_data(dirs: Sequence[str | Path], indicator: str | None = None) -> EvalData:
    """Load the evaluation datasets and sort their labelled rows into tasks (each task reads its own
    indicator, TASK_INDICATOR; with ``indicator`` only that indicator's tasks get rows)."""
    try:
        datasets = load_datasets(dirs)
    except DatasetError as exc:
        raise EvaluationError(str(exc)) from exc
    data = EvalData(datasets)
    for task in TASKS:
        poses = TASK_POSES[task]
        family = TASK_FAMILY[task]
        ind = TASK_INDICATOR[task]
        if indicator is not None and ind != indicator:
            data.frames[task], data.windows[task] = [], []
            continue
        data.frames[task] = [
            f for ds in datasets for f in ds.frames if f.indicator == ind and f.pose in poses
        ]
        data.windows[task] = [
            s for ds in datasets for s in ds.sequences if s.indicator == ind and s.family == family
        ]
        # a task is labelled only if the data has its own classes, not just the shared centre
        if {f.pose for f in data.frames[task]} <= {"centre"}:
            data.frames[task] = []
        if {s.label for s in data.windows[task]} <= {"centre"}:
            data.windows[task] = []
    return data


def batches(items: Sequence[Any], size: int) -> Iterator[Sequence[Any]]:
    """Consecutive slices of at most ``size`` items (so that images never all sit in memory)."""
    for i in range(0, len(items), size):
        yield items[i : i + size]


def _check_predictions(method: Method, got: Sequence[Any], want: int, what: str) -> list[Any]:
    got = list(got)
    if len(got) != want:
        raise EvaluationError(
            f"method {method.name}: {what} returned {len(got)} answers for {want} items"
        )
    return got


def _in_batches(
    method: Any,
    records: Sequence[Any],
    read: Callable[[Any], Any],
    call: Callable[[list], Sequence],
    what: str,
    label: str,
    batch: int,
    progress: bool,
) -> list:
    """Read ``records`` in batches, pass each batch to ``call`` and check its answers (one per
    item)."""
    out: list = []
    bar = open_bar(len(records), f"{method.name} {label}", progress)
    for chunk in batches(records, batch):
        items = [read(r) for r in chunk]
        out.extend(_check_predictions(method, call(items), len(items), what))
        if bar is not None:
            bar.update(len(chunk))
    if bar is not None:
        bar.close()
    return out


def predict_poses(
    method: Method, records: Sequence[FrameRecord], batch: int = 32, progress: bool = False
) -> list[str | None]:
    """Run ``method.predict_pose`` over frames.csv rows in batches."""
    return _in_batches(
        method,
        records,
        read_frame_record,
        method.predict_pose,
        "predict_pose",
        "pose",
        batch,
        progress,
    )


def window_curves(
    method: CurveMethod, records: Sequence[SequenceRecord], batch: int = 8, progress: bool = False
) -> list[np.ndarray | None]:
    """The intention curve of each window, through the method's own feature extraction."""
    return _in_batches(
        method,
        records,
        read_sequence_record,
        method.intent_curves,
        "intent_curves",
        "curves",
        batch,
        progress,
    )


def predict_windows(
    method: Method,
    records: Sequence[SequenceRecord],
    batch: int = 8,
    progress: bool = False,
    transform: Callable[[list[np.ndarray]], list[np.ndarray]] | None = None,
) -> list[str | None]:
    """Run ``method.predict_intent`` over sequences.csv rows in batches (optionally transformed)."""
    read = (
        read_sequence_record
        if transform is None
        else (lambda r: transform(read_sequence_record(r)))
    )
    return _in_batches(
        method, records, read, method.predict_intent, "predict_intent", "intent", batch, progress
    )


# ---------------------------------------------------------------------------------------------
# the evaluation


@dataclass
class CurveCache:
    """Intention curves per (feature source, task), computed once and shared between methods."""

    store: dict[tuple[int, str], list[np.ndarray | None]] = field(default_factory=dict)
    poses: dict[tuple[int, str], list[np.ndarray | None]] = field(default_factory=dict)

    def get_pose(
        self, method: FeatureMethod, task: str, records: Sequence[FrameRecord], progress: bool
    ) -> list[np.ndarray | None]:
        key = (id(getattr(method, "curve_source", method)), task)
        if key not in self.poses:
            out: list[np.ndarray | None] = []
            bar = open_bar(len(records), f"{method.name} frame features", progress)
            for chunk in batches(records, 32):
                images = [read_frame_record(r) for r in chunk]
                out.extend(
                    _check_predictions(
                        method, method.pose_features(images), len(images), "pose_features"
                    )
                )
                if bar is not None:
                    bar.update(len(chunk))
            if bar is not None:
                bar.close()
            self.poses[key] = out
        return self.poses[key]

    def get(
        self, method: CurveMethod, task: str, records: Sequence[SequenceRecord], progress: bool
    ) -> list[np.ndarray | None]:
        source = getattr(method, "curve_source", method)
        key = (id(source), task)
        if key not in self.store:
            self.store[key] = window_curves(method, records, progress=progress)
        return self.store[key]


def _check_methods(methods: Sequence[Method]) -> None:
    """Refuse objects that are not Methods, unknown tasks and duplicate report names."""
    for m in methods:
        if not isinstance(m, Method):
            raise EvaluationError(f"{m!r} does not implement training.methods.Method")
        if m.task not in TASKS:
            raise EvaluationError(f"method {m.name}: task {m.task!r} is not one of {TASKS}")
    names = [m.name for m in methods]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise EvaluationError(
            f"two methods share the name(s) {', '.join(dup)}: report names must be unique"
        )


def _score_pose(
    m: Method, task: str, frames: Sequence[FrameRecord], cache: CurveCache, progress: bool
) -> dict[str, Any]:
    """Single-frame pose of one method (level ``pose``), through its shared frame features when it
    has them."""
    if isinstance(m, FeatureMethod):
        feats = cache.get_pose(m, task, frames, progress)
        pred = _check_predictions(
            m, m.predict_pose_features(feats), len(feats), "predict_pose_features"
        )
    else:
        pred = predict_poses(m, frames, progress=progress)
    return score(m.name, task, "pose", [f.pose for f in frames], pred, TASK_POSES[task])


def _skip_rows(
    m: Method,
    task: str,
    windows: Sequence[SequenceRecord],
    entry: dict[str, Any],
    curves: list[np.ndarray | None] | None,
    skips: Sequence[int],
    seed: int,
    progress: bool,
) -> list[dict[str, Any]]:
    """The frame-skipping experiment (5.4) of one method: thin and refill the curve, else blend
    frames."""
    truth = [s.label for s in windows]
    labels = LABELS[TASK_FAMILY[task]]
    rows = []
    for n in skips:
        if n == 1:
            acc, iacc, mode = entry["accuracy"], entry["intent_accuracy"], "none"
        elif curves is not None:
            sp = m.predict_curves(frame_skip.skip_curves(curves, n, seed=seed))  # type: ignore[attr-defined]
            s = score(m.name, task, "intent", truth, sp, labels)
            acc, iacc, mode = s["accuracy"], s["intent_accuracy"], "curve"
        else:
            rng = np.random.default_rng(seed)
            sp = predict_windows(
                m,
                windows,
                progress=progress,
                transform=lambda w, n=n, rng=rng: frame_skip.skip_frames(w, n, rng),
            )
            s = score(m.name, task, "intent", truth, sp, labels)
            acc, iacc, mode = s["accuracy"], s["intent_accuracy"], "frame_blend"
        rows.append(
            {
                "method": m.name,
                "task": task,
                "n": n,
                "kept_frames": frame_skip.kept_count(n),
                "accuracy": acc,
                "intent_accuracy": iacc,
                "refill": mode,
            }
        )
    return rows


def evaluate(
    methods: Sequence[Method],
    data: EvalData,
    skips: Sequence[int] = (1, 2, 3, 4, 5),
    seed: int = 0,
    curves_per_class: int = 5,
    progress: bool = False,
) -> dict[str, Any]:
    """Score every method on every labelled task of ``data``; return the report dictionary.

    Long clips (clips.csv) are not scored here: a clip is scored as the chair would run it, by
    the runtime's own loop on an exported bundle (training/runtime_clips.py, ``wheelintent
    evaluate --bundle BUNDLE_DIR``).
    """
    _check_methods(methods)
    results: list[dict[str, Any]] = []
    skip_rows: list[dict[str, Any]] = []
    figures: dict[str, Any] = {}
    cache = CurveCache()
    tasks_seen = []
    for task in TASKS:
        frames, windows = data.frames[task], data.windows[task]
        task_methods = [m for m in methods if m.task == task]
        if not (frames or windows) or not task_methods:
            continue
        tasks_seen.append(task)
        if frames:
            require_classes((f.pose for f in frames), f"{task} single frames (frames.csv)")
        if windows:
            require_classes((s.label for s in windows), f"{task} windows (sequences.csv)")
        truth = [s.label for s in windows]
        for m in task_methods:
            levels = getattr(m, "levels", ("pose", "intent"))
            if frames and "pose" in levels:
                results.append(_score_pose(m, task, frames, cache, progress))
            if not windows or "intent" not in levels:
                continue
            curves = None
            if isinstance(m, CurveMethod):
                curves = cache.get(m, task, windows, progress)
                pred = _check_predictions(
                    m, m.predict_curves(curves), len(curves), "predict_curves"
                )
                figures.setdefault(
                    task,
                    {
                        "feature_names": list(m.feature_names),
                        "curves": _pick_curves(curves, truth, curves_per_class),
                    },
                )
            else:
                pred = predict_windows(m, windows, progress=progress)
            entry = score(m.name, task, "intent", truth, pred, LABELS[TASK_FAMILY[task]])
            results.append(entry)
            skip_rows += _skip_rows(m, task, windows, entry, curves, skips, seed, progress)
    if not results:
        raise EvaluationError(
            "nothing to evaluate: the data has no labelled frames or windows "
            f"for the methods given ({', '.join(sorted({m.task for m in methods}))})"
        )
    return {
        "format": "wheelintent.report/1",
        "subjects": data.subjects,
        "datasets": [str(d.root) for d in data.datasets],
        "tasks": tasks_seen,
        "results": results,
        "frame_skipping": skip_rows,
        "seed": seed,
        "_figures": figures,
    }


def _pick_curves(
    curves: Sequence[np.ndarray | None], truth: Sequence[str], k: int
) -> dict[str, list]:
    """The first ``k`` measurable curves of each class (figures 3-10 / 3-13)."""
    out: dict[str, list] = {}
    for c, t in zip(curves, truth, strict=True):
        if c is not None and np.all(np.isfinite(c)) and len(out.setdefault(t, [])) < k:
            out[t].append(np.asarray(c, dtype=float).tolist())
    return out


# ---------------------------------------------------------------------------------------------
# loading trained methods


def read_state_meta(bundle: Path) -> dict[str, Any]:
    """state.json (training state) or bundle.json (exported bundle) of a bundle/state directory."""
    for name in ("state.json", "bundle.json"):
        p = bundle / name
        if p.is_file():
            try:
                meta = json.loads(p.read_text(encoding="utf-8"))
            except ValueError as exc:
                raise EvaluationError(f"{p}: not valid JSON: {exc}") from exc
            if not isinstance(meta, dict):
                raise EvaluationError(f"{p}: top level is not an object")
            return meta
    raise EvaluationError(f"{bundle}: holds neither state.json nor bundle.json")


def training_subjects(meta: dict[str, Any]) -> list[str] | None:
    """The training subjects a state/bundle records (None when it records none)."""
    for key in ("training_subjects", "train_subjects", "subjects"):
        v = meta.get(key)
        if isinstance(v, list) and all(isinstance(s, str) for s in v):
            return list(v)
    training = meta.get("training")
    if isinstance(training, dict):
        return training_subjects(training)
    return None


def training_counts(meta: dict[str, Any]) -> dict[str, dict[str, dict[str, int]]]:
    """Per task and level, the training items per class the state records (the tables' "Training
    set")."""
    frames = ((meta.get("summary") or {}).get("pose_frames")) or {}
    out: dict[str, dict[str, dict[str, int]]] = {}
    for task, poses in TASK_POSES.items():
        got = {p: int(frames[p]) for p in poses if isinstance(frames.get(p), int)}
        if got:
            out[task] = {"pose": got}
    return out


def load_methods(
    bundle: str | Path, names: Sequence[str] | None = None
) -> tuple[list[Method], dict[str, Any]]:
    """Build every trained Method from a state directory (training/head_methods.py)."""
    bundle = Path(bundle)
    if not bundle.is_dir():
        raise EvaluationError(f"{bundle}: not a directory")
    meta = read_state_meta(bundle)
    if not (bundle / "state.json").is_file():
        raise EvaluationError(
            f"{bundle}: an exported bundle without state.json; evaluate the state "
            "directory `wheelintent train` wrote (the bundle's source)"
        )

    if meta.get("format") == HAND_FORMAT:
        try:
            hand: list[Method] = hand_methods.load_methods(bundle)
        except (HandTrainingError, curve_classifier.CurveClassifierError, KeyError, OSError) as exc:
            raise EvaluationError(f"{bundle}: cannot load the trained hand methods: {exc}") from exc
        return _select(hand, names), meta
    try:
        methods: list[Method] = [HeadCurveAdapter(m) for m in head_methods.load_methods(bundle)]
        methods.extend(curve_classifier.load_learned_methods(bundle, methods))
    except (HeadTrainingError, curve_classifier.CurveClassifierError, KeyError) as exc:
        raise EvaluationError(f"{bundle}: cannot load the trained methods: {exc}") from exc
    return _select(methods, names), meta


def _select(methods: list[Method], names: Sequence[str] | None) -> list[Method]:
    if names:
        known = {m.name for m in methods}
        unknown = [n for n in names if n not in known]
        if unknown:
            raise EvaluationError(
                f"unknown method(s) {', '.join(unknown)}; the bundle has {', '.join(sorted(known))}"
            )
        methods = [m for m in methods if m.name in names]
    return methods


class Renamed:
    """A Method under another report name (Jia and Hu's rotation and vertical share one name)."""

    def __init__(self, method: Any, name: str) -> None:
        self.method = method
        self.name = name
        self.task: str = method.task

    def fit(self, poses: Sequence[Any], windows: Sequence[Any]) -> Renamed:
        self.method.fit(poses, windows)
        return self

    def predict_pose(self, images: Sequence[np.ndarray]) -> list[str | None]:
        return self.method.predict_pose(images)

    def predict_intent(self, windows: Sequence[Sequence[np.ndarray]]) -> list[str | None]:
        return self.method.predict_intent(windows)


def fit_comparison_methods(
    train_dirs: Sequence[str | Path], eval_subjects: Sequence[str]
) -> list[Method]:
    """Jia and Hu (3.5), original and modified; the vertical ones fit nose templates on
    train_dirs."""
    out: list[Method] = [
        Renamed(JiaHuRotation(modified=m).fit([], []), f"{JiaHuRotation(modified=m).name}_rotation")
        for m in (False, True)
    ]
    if not train_dirs:
        print(
            "note: --comparison without --train-data: Jia and Hu's vertical method (nose templates "
            "from a training subject) is left out",
            file=sys.stderr,
        )
        return out
    try:
        datasets = load_datasets(train_dirs)
    except DatasetError as exc:
        raise EvaluationError(str(exc)) from exc
    require_held_out(sorted({s for ds in datasets for s in ds.subjects}), eval_subjects)
    poses = [
        PoseSample(read_frame_record(f), f.subject, f.pose)
        for ds in datasets
        for f in ds.frames
        if f.indicator == "head" and f.pose in TASK_POSES["head_vertical"]
    ]
    for modified in (False, True):
        try:
            jh = JiaHuVertical(modified=modified).fit(poses, [])
            out.append(Renamed(jh, f"{jh.name}_vertical"))
        except ValueError as exc:
            raise EvaluationError(f"Jia and Hu vertical: {exc}") from exc
    return out


# ---------------------------------------------------------------------------------------------
# command line


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``wheelintent evaluate``."""
    p = sub.add_parser(
        "evaluate",
        help=(
            "score an exported bundle as the runtime runs "
            "it (or trained methods of a state directory)"
        ),
        description=(
            "With an exported bundle (a directory with "
            "bundle.json, e.g. models/head-default): score it "
            "exactly as `wheelintent run` runs it (the "
            "runtime's loader, ONNX graphs, neutral pose, "
            "safety gate and policy) on labelled data: "
            "intent accuracy per family of the windows of "
            "sequences.csv (3 intents; undecided counts as "
            "wrong), the pose and yaw/pitch of the images "
            "of frames.csv, and, on the clips of clips.csv, "
            "the share of frames with a face, intents per "
            "minute, wrong-family intents and the recall of true motions (truth.csv). With a state "
            "directory of `wheelintent train`: every "
            "trained method on single frames and windows, in "
            "the layout of the thesis's tables 5-2..5-5, "
            "with the frame-skipping experiment of 5.4. "
            "Writes OUT_DIR/report.json and report.md. Refuses subjects that are also training "
            "subjects (when the bundle or state records them)."
        ),
    )
    p.add_argument(
        "--bundle",
        required=True,
        metavar="BUNDLE_OR_STATE_DIR",
        help=(
            "an exported bundle (bundle.json + ONNX graphs) "
            "or a state directory of `wheelintent train`"
        ),
    )
    p.add_argument(
        "--data",
        required=True,
        action="append",
        metavar="DIR",
        help="evaluation dataset (repeat for several); docs/DATASET.md",
    )
    p.add_argument("--report", required=True, metavar="OUT_DIR", help="where to write the report")
    b = p.add_argument_group("exported bundles")
    b.add_argument(
        "--neutral",
        choices=["subject", "bundle"],
        default="subject",
        help="the neutral pose windows are judged against: 'subject' (default) learns it from the "
        "subject's centre frames as the runtime learns "
        "it at start; 'bundle' uses the training centre",
    )
    b.add_argument(
        "--pose-threshold",
        type=float,
        default=8.0,
        metavar="DEG",
        help=(
            "single frames: degrees from the subject's "
            "neutral within which a pose is centre (default 8)"
        ),
    )
    b.add_argument(
        "--late",
        type=float,
        default=0.8,
        metavar="S",
        help="clips: seconds after a true motion's end an intent still counts for it (default 0.8)",
    )
    b.add_argument(
        "--threads", type=int, default=1, help="onnxruntime intra-op threads (default 1)"
    )
    s = p.add_argument_group("state directories")
    s.add_argument("--methods", nargs="+", metavar="NAME", help="evaluate only these methods")
    s.add_argument(
        "--skip",
        type=int,
        nargs="+",
        default=[1, 2, 3, 4, 5],
        choices=range(1, 6),
        metavar="N",
        help="frame-skipping steps to run, 1..5 (default: all)",
    )
    s.add_argument(
        "--train-data",
        action="append",
        metavar="DIR",
        help="training data for the methods the state does not hold: the learned curve "
        "classifier (when the state has no learned_*.json) and, with --comparison, "
        "Jia and Hu; its subjects count as training subjects in the held-out check",
    )
    s.add_argument(
        "--comparison",
        action="store_true",
        help="also evaluate Jia and Hu's method (3.5), original and modified (slow: Haar "
        "cascades on every frame); the vertical one needs --train-data",
    )
    s.add_argument("--seed", type=int, default=0, help="seed of the random refill of section 5.4")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_cmd_evaluate)


def _cmd_evaluate(args: argparse.Namespace) -> int:
    root = Path(args.bundle)
    try:
        if not root.is_dir():
            raise EvaluationError(f"{root}: not a directory")
        if (root / "bundle.json").is_file() and not (root / "state.json").is_file():
            return _cmd_evaluate_bundle(args)
        if not (root / "state.json").is_file():
            raise EvaluationError(
                f"{root}: holds no bundle.json (an exported bundle, e.g. models/head-default) "
                "and no state.json (a state directory of `wheelintent train`)"
            )
        return _cmd_evaluate_state(args)
    except (EvaluationError, DatasetError) as exc:
        raise CliError(str(exc)) from exc


def _cmd_evaluate_bundle(args: argparse.Namespace) -> int:
    given = [
        flag
        for flag, v in (
            ("--methods", args.methods),
            ("--train-data", args.train_data),
            ("--comparison", args.comparison),
        )
        if v
    ]
    if given:
        raise EvaluationError(
            f"{', '.join(given)}: only for a state directory; {args.bundle} is an exported bundle"
        )
    bundle, recogniser = bundle_eval.open_bundle(args.bundle, threads=args.threads)
    datasets = load_datasets(args.data)
    train_subj = training_subjects(bundle.meta) or training_subjects(
        bundle.meta.get("provenance") or {}
    )
    if train_subj is None:
        print(
            f"warning: {args.bundle} records no training subjects: cannot check that the "
            "evaluation subjects are held out",
            file=sys.stderr,
        )
    require_held_out(train_subj, sorted({s for d in datasets for s in d.subjects}))
    rep = bundle_eval.evaluate_bundle(
        bundle,
        recogniser,
        datasets,
        neutral=args.neutral,
        pose_threshold=args.pose_threshold,
        late_s=args.late,
        progress=not args.quiet,
    )
    rep["training_subjects"] = train_subj
    out = bundle_eval.write_report(rep, args.report)
    print("\n".join(bundle_eval.summary_lines(rep)))
    print(f"report written to {out}")
    return 0


def _cmd_evaluate_state(args: argparse.Namespace) -> int:
    data = load_eval_data(args.data)
    methods, meta = load_methods(args.bundle, None)
    train_subj = training_subjects(meta)
    if train_subj is None:
        print(
            f"warning: {args.bundle} records no training subjects: cannot check that the "
            "evaluation subjects are held out",
            file=sys.stderr,
        )
    require_held_out(train_subj, data.subjects)
    if args.train_data:
        have = {m.name for m in methods}
        extra = [
            m
            for m in curve_classifier.fit_learned_methods(
                methods, args.train_data, eval_subjects=data.subjects
            )
            if m.name not in have
        ]
        methods = methods + extra
    if args.comparison:
        methods = methods + fit_comparison_methods(args.train_data or [], data.subjects)
    if args.methods:
        known = {m.name for m in methods}
        unknown = [n for n in args.methods if n not in known]
        if unknown:
            raise EvaluationError(
                f"unknown method(s) {', '.join(unknown)}; available: {', '.join(sorted(known))}"
            )
        methods = [m for m in methods if m.name in args.methods]
    hand_state = meta.get("indicator") == "hand"
    if data.clips and not hand_state:
        print(
            f"note: {len(data.clips)} clip(s) of clips.csv "
            "are not scored for a state directory: clips are "
            "scored by the runtime's own loop on the exported "
            "bundle (`wheelintent evaluate --bundle BUNDLE_DIR`)",
            file=sys.stderr,
        )
    rep = evaluate(
        methods, data, skips=sorted(set(args.skip)), seed=args.seed, progress=not args.quiet
    )
    rep["default_rules"] = (meta.get("rules") or {}).get("default") or None
    rep["training_counts"] = training_counts(meta)
    rep["bundle"] = str(args.bundle)
    rep["training_subjects"] = train_subj
    if hand_state:
        # no runtime hand stage yet: still windows slid over the stationary hand clips, through each
        # method's rule
        rep["stationary"] = hand_methods.stationary_report(
            methods, [(d, c) for d, c in data.clips if c.indicator == "hand"]
        )
    out = report_mod.write_report(rep, args.report)
    print(report_mod.summary_text(rep))
    print(f"report written to {out}")
    return 0
