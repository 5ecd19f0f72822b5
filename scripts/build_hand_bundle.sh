#!/usr/bin/env bash
# Rebuild the shipped hand bundle, models/hand-default (stage observe_hand, docs/HAND_METHODS.md "Runtime"):
# the methods chosen by measurement on held-out synthetic subjects (rotation: the angle rule on the hand
# height; vertical: the ellipse mask with the robust tendency), the user's skin colour from a calibration box
# at start-up, adapted while tracking.
#   bash scripts/build_hand_bundle.sh      (needs the training extras: bash scripts/setup.sh --dev)
#
# Training: 6 synthetic subjects (synth-hand-s000..s005, seed 11), 288x384 at 25 fps: 20 frames per pose,
#   8 windows per motion class, one 8 s clip each (the stationary ones give still windows).
# Evaluation: 3 other subjects (s100..s102, seed 23), never used for training or for choosing anything.
# Rendered sets are reused when they exist (delete $WORK to render again): about 4 min of rendering on
# 2 cores, then about 5 min of training and a few seconds of export.
set -euo pipefail
cd "$(dirname "$0")/.."
WI=.venv/bin/wheelintent
WORK=${WORK:-out/hand}
OUT=${OUT:-models/hand-default}
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
mkdir -p "$WORK"
[ -f "$WORK/train/dataset.json" ] || $WI synth --indicator hand --subjects 6 --seed 11 --subject-offset 0 \
  --frames-per-pose 20 --sequences-per-class 8 --clips 1 --clip-seconds 8 --size 288x384 --out "$WORK/train"
[ -f "$WORK/test/dataset.json" ] || $WI synth --indicator hand --subjects 3 --seed 23 --subject-offset 100 \
  --frames-per-pose 20 --sequences-per-class 8 --clips 2 --clip-seconds 8 --size 288x384 --out "$WORK/test"
for d in train test; do $WI data check "$WORK/$d" > /dev/null; done
[ -f "$WORK/state/state.json" ] || $WI train --indicator hand --data "$WORK/train" --out "$WORK/state" --quiet
# the window confidence (docs/HAND_METHODS.md "Confidence"): the bundle with each rule's own margin, scored on
# the TRAINING windows through the runtime and on windows slid over the training stationary clips (a still
# hand's false turns are the wrong rotations the fit needs; a kind with too few wrong ones keeps its margin),
# gives the logistic share-right table per kind of decision. The gate stays 0.9, the hand's gate since session 4:
# on these training windows (gate.json) 0.9 lets through 5 wrong intents against 9 at 0.8, the lowest gate
# confidence_table.py's rule would take (no more wrong than the margin gate 0.6), with as many right ones (329)
# as that margin gate; a still hand on the hard held-out set fired 2 tilts at 0.8 (docs/HAND_METHODS.md).
# MIN_CONFIDENCE=X overrides it. An intent is confirmed by 3 windows.
rm -rf "$WORK/raw"
$WI export --state "$WORK/state" --data "$WORK/train" --rotation-rule height --vertical-rule ellipse_robust \
  --confirm 3 --out "$WORK/raw" > /dev/null
.venv/bin/python -m wheelintent.export.confidence_table --bundle "$WORK/raw" --data "$WORK/train" --still-clips \
  --old-gate 0.6 --out "$WORK/confidence.json" --gate-out "$WORK/gate.json"
GATE=$(.venv/bin/python -c "import json, sys; print(json.load(open(sys.argv[1]))['min_confidence'])" "$WORK/gate.json")
rm -rf "$OUT"
$WI export --state "$WORK/state" --data "$WORK/train" --rotation-rule height --vertical-rule ellipse_robust \
  --confirm 3 --min-confidence "${MIN_CONFIDENCE:-0.9}" --confidence-table "$WORK/confidence.json" --out "$OUT"
echo "gate: min_confidence ${MIN_CONFIDENCE:-0.9} (confidence_table.py's rule alone: $GATE)"
echo "wrote $OUT"
echo "ship it: pin its bundle.json SHA-256 in runtime/trust.py PINNED_BUNDLE_SHA256[\"hand-default\"]: $(sha256sum "$OUT/bundle.json" | cut -d' ' -f1)"
echo "then score it on the held-out subjects exactly as the runtime runs it (docs/EVALUATION.md):"
echo "  $WI evaluate --bundle $OUT --data $WORK/test --report $WORK/report --quiet"
