"""``wheelintent train`` (and ``wheelintent evaluate`` from training/evaluate.py, ``evaluate-clips`` from
training/runtime_clips.py)."""

from __future__ import annotations

import argparse
import importlib
import json
import math
import sys

from wheelintent.errors import CliError


def register(sub: argparse._SubParsersAction) -> None:
    """Add the training subcommands; each further module adds its own with one line here."""
    _register_train(sub)
    _register_optional(sub, "wheelintent.training.evaluate")
    _register_optional(sub, "wheelintent.training.runtime_clips")


def _register_optional(sub: argparse._SubParsersAction, module: str) -> None:
    try:
        mod = importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name and module.startswith(exc.name):
            return
        raise
    mod.register(sub)


def _register_train(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "train",
        help="train every head (or hand) method on labelled data and write a state directory",
        description=(
            "Train every head method of the thesis's chapter 3 (skin models, eigenface "
            "localisation, COG / intercept / PCA single-frame and 10-frame rules, the robust "
            "variants) on every subject of the given datasets, and write STATE_DIR/state.json "
            "plus .npy arrays (no pickles). `wheelintent export` turns it into a bundle. With "
            "--indicator hand: every hand method of chapter 4 (hand localisation and the arm cut, "
            "the vertical symmetry curve with the MLP, SVM and k-means, finger templates, the ellipse "
            "mask, HOG, the learned curve classifiers; docs/HAND_METHODS.md)."
        ),
    )
    p.add_argument("--indicator", required=True, choices=["head", "hand"], help="what to train")
    p.add_argument(
        "--data",
        required=True,
        action="append",
        metavar="DIR",
        help="training dataset in the docs/DATASET.md format (repeat for several); "
        "all its subjects are training subjects",
    )
    p.add_argument(
        "--out",
        required=True,
        metavar="STATE_DIR",
        help="directory to write state.json and the arrays to",
    )
    p.add_argument(
        "--method",
        default="skin",
        choices=["skin", "landmarks"],
        help="'skin': the thesis's methods (skin / eigenface localisation, pose CNN; default); "
        "'landmarks': the MTCNN face detector + landmark pose with learned angle rules "
        "(training/landmark_recogniser.py; the shipped default bundle)",
    )
    p.add_argument(
        "--acquire",
        default="centerface",
        choices=["centerface", "mtcnn"],
        help="--method landmarks: the face search on acquisition frames, 'centerface' (CenterFace boxes scored "
        "by O-Net; default) or 'mtcnn' (the full cascade); O-Net tracks in both (docs/FACE_DETECTOR.md)",
    )
    p.add_argument(
        "--dominance",
        default="auto",
        help="--method landmarks: the cross-talk dominance of both angle rules (a turn only when the yaw moved at "
        "least this many times the pitch, a nod likewise), or 'auto' (default: chosen by training accuracy)",
    )
    p.add_argument(
        "--crop-size", type=int, default=64, help="face crop side in pixels (default 64)"
    )
    p.add_argument(
        "--k",
        type=int,
        default=None,
        help="symmetry half-width k (default: the thesis's 9 scaled to the crop)",
    )
    p.add_argument(
        "--skin",
        default="auto",
        choices=["auto", "default", "ycrcb_rule", "hsv_hist", "adaboost"],
        help="skin model: auto picks the best on held-out labelled pixels (needs masks in frames.csv)",
    )
    p.add_argument(
        "--localise",
        default="auto",
        choices=["auto", "skin", "none"],
        help="'none' uses the whole image as the crop (data already cropped, e.g. grey CMU faces); "
        "auto: none for grey data",
    )
    p.add_argument(
        "--no-pose-net",
        action="store_true",
        help="do not train the learned yaw/pitch CNN (beyond the thesis; trained by default when the data "
        "gives angles: frames.csv yaw_deg/pitch_deg, synthetic truth.csv)",
    )
    p.add_argument(
        "--pose-epochs", type=int, default=15, help="training epochs of the pose CNN (default 15)"
    )
    p.add_argument(
        "--pose-channels",
        default="8,16,32,32",
        help="channels of the pose CNN's convolution blocks, comma separated (default 8,16,32,32; the default "
        "bundle, trained on 164 subjects, uses 16,32,64,64: a wider net pays off with many subjects)",
    )
    p.add_argument(
        "--pose-hidden",
        type=int,
        default=32,
        help="width of the pose CNN's hidden layer (default 32)",
    )
    p.add_argument(
        "--pose-max-crops",
        type=int,
        default=6000,
        help="at most this many crops (a seeded subsample) train each pose CNN (default 6000)",
    )
    p.add_argument(
        "--threads", type=int, default=1, help="torch threads for the pose CNN (default 1)"
    )
    p.add_argument(
        "--default-rules",
        default="angle",
        choices=["angle", "thesis"],
        help="decision rules the state (and so the bundle) uses by default: 'angle' = the angle rules on "
        "the learned yaw/pitch (default; the thesis's choice if there is no pose net), 'thesis' = the "
        "best still-safe thesis rule",
    )
    h = p.add_argument_group("hand (--indicator hand)")
    h.add_argument(
        "--hand-length",
        type=float,
        default=None,
        metavar="FRAC",
        help="typical hand length Hp (eq 4-5) as a fraction of the frame width (default: from the "
        "data's truth.csv, else 0.6)",
    )
    h.add_argument(
        "--symmetry-image",
        choices=["mask", "grey"],
        default="mask",
        help="image of the vertical symmetry curve (4.3.1): the detected hand's binary region (default) "
        "or the grey crop",
    )
    h.add_argument(
        "--mlp-epochs",
        type=int,
        default=1500,
        help="training epochs of the MLP 2-10-3 (default 1500)",
    )
    h.add_argument(
        "--no-learned", action="store_true", help="do not train the learned curve classifiers"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of every subsampling (default 0)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_train)


def _train(args: argparse.Namespace) -> int:
    from wheelintent.dataset import DatasetError, ImageReadError, load_datasets
    from wheelintent.training.head_recogniser import HeadRecogniser, HeadTrainingError

    try:
        datasets = load_datasets(args.data)
    except DatasetError as exc:
        raise CliError(str(exc)) from exc
    if args.indicator == "hand":
        return _train_hand(args, datasets)
    if args.method == "landmarks":
        return _train_landmarks(args, datasets)
    try:
        channels = tuple(int(c) for c in args.pose_channels.split(","))
    except ValueError:
        raise CliError(
            f"--pose-channels {args.pose_channels!r}: expected comma-separated integers, e.g. 16,32,64,64"
        ) from None
    if (
        not channels
        or min(channels) < 1
        or args.pose_hidden < 1
        or args.pose_max_crops < 8
        or args.threads < 1
    ):
        raise CliError(
            "--pose-channels, --pose-hidden and --threads must be positive and --pose-max-crops at least 8"
        )
    rec = HeadRecogniser(
        crop_size=args.crop_size,
        k=args.k,
        skin=args.skin,
        localise=args.localise,
        pose_net=not args.no_pose_net,
        pose_epochs=args.pose_epochs,
        pose_channels=channels,
        pose_hidden=args.pose_hidden,
        pose_max_crops=args.pose_max_crops,
        pose_threads=args.threads,
        default_rules=args.default_rules,
        seed=args.seed,
        progress=not args.quiet,
    )
    try:
        rec.fit(datasets)
    except (HeadTrainingError, ImageReadError) as exc:
        raise CliError(str(exc)) from exc
    out = rec.save(args.out)
    s = rec.summary_
    print(
        f"trained head recogniser on {len(s['training_subjects'])} subject(s): "
        f"{sum(s['pose_frames'].values())} pose frames, {s['windows']['rotation']} rotation and "
        f"{s['windows']['vertical']} vertical windows -> {out}/state.json"
    )
    print(
        f"skin model: {rec.skin_.kind}; face threshold: {rec.head_params_.face_threshold}; "
        f"default rules: {json.dumps(rec.rules_['default'])}"
    )
    if s.get("pose_net"):
        pn = s["pose_net"]
        print(
            f"pose net: {pn['params']} parameters on {pn['crops']} crops, in-sample yaw/pitch MAE "
            f"{pn['in_sample_mae_deg'][0]:.2f} / {pn['in_sample_mae_deg'][1]:.2f} deg"
        )
    if s.get("skin"):
        for name in ("ycrcb_rule", "hsv_hist", "adaboost"):
            if name in s["skin"]:
                m = s["skin"][name]
                print(
                    f"  skin {name}: held-out balanced accuracy {m['balanced_accuracy']:.3f} "
                    f"(TPR {m['tpr']:.3f}, TNR {m['tnr']:.3f})",
                    file=sys.stderr,
                )
    return 0


def _train_hand(args: argparse.Namespace, datasets: list) -> int:
    from wheelintent.dataset import ImageReadError
    from wheelintent.training.curve_classifier import CurveClassifierError
    from wheelintent.training.hand_recogniser import HandRecogniser, HandTrainingError

    if args.hand_length is not None and not 0.02 <= args.hand_length <= 1.0:
        raise CliError(
            f"--hand-length {args.hand_length}: must be a fraction of the frame width in [0.02, 1]"
        )
    if args.mlp_epochs < 1:
        raise CliError("--mlp-epochs must be positive")
    rec = HandRecogniser(
        hand_length_frac=args.hand_length,
        mlp_epochs=args.mlp_epochs,
        symmetry_image=args.symmetry_image,
        learned=not args.no_learned,
        seed=args.seed,
        progress=not args.quiet,
    )
    try:
        rec.fit(datasets)
    except (HandTrainingError, CurveClassifierError, ImageReadError) as exc:
        raise CliError(str(exc)) from exc
    out = rec.save(args.out)
    s = rec.summary_
    print(
        f"trained hand recogniser on {len(s['training_subjects'])} subject(s): {sum(s['pose_frames'].values())} "
        f"pose frames ({s['frames_found']} with a hand found), {s['windows']['rotation']} rotation and "
        f"{s['windows']['vertical']} vertical windows ({s['windows_measured']['rotation']} / "
        f"{s['windows_measured']['vertical']} measured), {s['still_windows']} still windows -> {out}/state.json"
    )
    print(
        f"hand length Hp = {s['hand_length_frac']:.3f} of the frame width; "
        f"finger templates from {s['template_subject']}"
    )
    return 0


def dominance_arg(text: str) -> float | str:
    """``--dominance``: "auto", or a number >= 0 (a CliError naming the value otherwise)."""
    if text == "auto":
        return text
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not value >= 0:
        raise CliError(f"--dominance {text!r}: a number >= 0 or 'auto'")
    return value


def _train_landmarks(args: argparse.Namespace, datasets: list) -> int:
    """``--method landmarks``: learn the angle rules of the landmark stage on the training subjects."""
    from wheelintent.dataset import ImageReadError
    from wheelintent.training.landmark_recogniser import LandmarkRecogniser, LandmarkTrainingError

    rec = LandmarkRecogniser(
        detector={"acquire": args.acquire},
        dominance=dominance_arg(args.dominance),
        progress=not args.quiet,
    )
    try:
        rec.fit(datasets)
    except (LandmarkTrainingError, ImageReadError) as exc:
        raise CliError(str(exc)) from exc
    out = rec.save(args.out)
    s = rec.summary_
    print(
        f"trained landmark recogniser on {len(s['training_subjects'])} subject(s): {s['windows']} windows "
        f"({s['windows_with_face']} with a face in every frame) -> {out}/state.json"
    )
    print(
        f"chosen: {json.dumps(s['chosen'])}; tau rotation {rec.rules_['rotation']['tau']:.2f}, "
        f"vertical {rec.rules_['vertical']['tau']:.2f} deg"
    )
    for m, v in s["methods"].items():
        print(
            f"  pose {m}: training 3-intent accuracy {v['best']['acc3_mean']:.3f}; still windows by jaw motion "
            f"{json.dumps(v['still_by_jaw'])}",
            file=sys.stderr,
        )
    return 0
