"""``wheelintent train`` (and, when present, ``wheelintent evaluate`` from training/evaluate.py)."""

from __future__ import annotations

import argparse
import importlib
import json
import sys


def register(sub: argparse._SubParsersAction) -> None:
    """Add the training subcommands; each further module adds its own with one line here."""
    _register_train(sub)
    _register_optional(sub, "wheelintent.training.evaluate")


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
        help="train every head method on labelled data and write a state directory",
        description=(
            "Train every head method of the thesis's chapter 3 (skin models, eigenface "
            "localisation, COG / intercept / PCA single-frame and 10-frame rules, the robust "
            "variants) on every subject of the given datasets, and write STATE_DIR/state.json "
            "plus .npy arrays (no pickles). `wheelintent export` turns it into a bundle."
        ),
    )
    p.add_argument("--indicator", required=True, choices=["head"], help="what to train (only 'head' so far)")
    p.add_argument("--data", required=True, action="append", metavar="DIR",
                   help="training dataset in the docs/DATASET.md format (repeat for several); all its subjects are training subjects")
    p.add_argument("--out", required=True, metavar="STATE_DIR", help="directory to write state.json and the arrays to")
    p.add_argument("--crop-size", type=int, default=64, help="face crop side in pixels (default 64)")
    p.add_argument("--k", type=int, default=None, help="symmetry half-width k (default: the thesis's 9 scaled to the crop)")
    p.add_argument("--skin", default="auto", choices=["auto", "default", "ycrcb_rule", "hsv_hist", "adaboost"],
                   help="skin model: auto picks the best on held-out labelled pixels (needs masks in frames.csv)")
    p.add_argument("--localise", default="auto", choices=["auto", "skin", "none"],
                   help="'none' uses the whole image as the crop (data already cropped, e.g. grey CMU faces); auto: none for grey data")
    p.add_argument("--seed", type=int, default=0, help="seed of every subsampling (default 0)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_train)


def _train(args: argparse.Namespace) -> int:
    from wheelintent.cli import CliError
    from wheelintent.dataset import DatasetError, ImageReadError, load_dataset
    from wheelintent.training.head_recogniser import HeadRecogniser, HeadTrainingError

    datasets = []
    for d in args.data:
        try:
            datasets.append(load_dataset(d))
        except DatasetError as exc:
            raise CliError(f"{d}: {exc}") from exc
    rec = HeadRecogniser(crop_size=args.crop_size, k=args.k, skin=args.skin, localise=args.localise,
                         seed=args.seed, progress=not args.quiet)
    try:
        rec.fit(datasets)
    except (HeadTrainingError, ImageReadError) as exc:
        raise CliError(str(exc)) from exc
    out = rec.save(args.out)
    s = rec.summary_
    print(f"trained head recogniser on {len(s['training_subjects'])} subject(s): "
          f"{sum(s['pose_frames'].values())} pose frames, {s['windows']['rotation']} rotation and "
          f"{s['windows']['vertical']} vertical windows -> {out}/state.json")
    print(f"skin model: {rec.skin_.kind}; face threshold: {rec.head_params_.face_threshold}; "
          f"default rules: {json.dumps(rec.rules_['default'])}")
    if s.get("skin"):
        for name in ("ycrcb_rule", "hsv_hist", "adaboost"):
            if name in s["skin"]:
                m = s["skin"][name]
                print(f"  skin {name}: held-out balanced accuracy {m['balanced_accuracy']:.3f} (TPR {m['tpr']:.3f}, TNR {m['tnr']:.3f})", file=sys.stderr)
    return 0
