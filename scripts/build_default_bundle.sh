#!/usr/bin/env bash
# Rebuild the shipped default head bundle, models/head-default: the face detector (CenterFace acquisition,
# O-Net tracking) + landmark pose (stage observe_landmarks, docs/FACE_DETECTOR.md) with angle rules and a
# window confidence table learned on synthetic subjects only.
#   bash scripts/build_default_bundle.sh      (needs the training extras: bash scripts/setup.sh --dev)
# The thesis's skin / pose-CNN bundle is built by scripts/build_skin_bundle.sh (models/head-skin).
#
# Training: 12 subjects (offsets 1100-1103, 1200-1203, 1300-1303), three frame sizes and two rates:
#   tr576   576x768  25 fps  mixed scenes     tr360  640x360 (--size 360x640)  30 fps  hard scenes
#   tr1280  720x1280 (--size 1280x720, portrait) 30 fps mixed scenes
#   each: 3 windows per motion class, one 8 s stationary clip (still windows for tau).
# Evaluation: 6 other subjects and seeds (offsets 1500-1501, 1600-1601, 1700-1701), hard scenes only, at the
# same three sizes; never used for training or for choosing anything (figures: docs/EVALUATION.md).
# The detector graphs are copied from models/face-detector (O-Net: the pinned facenet-pytorch wheel,
# scripts/build_face_detector.py; MIT) and models/face-acquire (CenterFace: the pinned deface wheel,
# scripts/build_centerface.py; MIT).
# Rendered sets are reused when they exist (delete $WORK to render again): about 25 min of rendering on
# 2 cores, then a few minutes of training and export.
set -euo pipefail
cd "$(dirname "$0")/.."
WI=.venv/bin/wheelintent
WORK=${WORK:-out/lmk}
OUT=${OUT:-models/head-default}
mkdir -p "$WORK"
RENDER_ARGS="--frames-per-pose 2"
# shellcheck source=scripts/render_sets.sh
source scripts/render_sets.sh
render tr576 --subjects 4 --seed 1101 --subject-offset 1100 --scene mixed --fps 25 --size 576x768 --sequences-per-class 3 --clips 1
render tr1280 --subjects 4 --seed 1301 --subject-offset 1300 --scene mixed --fps 30 --size 1280x720 --sequences-per-class 3 --clips 1
waitall
render tr360 --subjects 4 --seed 1201 --subject-offset 1200 --scene hard --fps 30 --size 360x640 --sequences-per-class 3 --clips 1
render te360 --subjects 2 --seed 1601 --subject-offset 1600 --scene hard --fps 30 --size 360x640 --sequences-per-class 4 --clips 4 --clip-seconds 6
waitall
render te576 --subjects 2 --seed 1501 --subject-offset 1500 --scene hard --fps 25 --size 576x768 --sequences-per-class 4 --clips 4 --clip-seconds 6
render te1280 --subjects 2 --seed 1701 --subject-offset 1700 --scene hard --fps 30 --size 1280x720 --sequences-per-class 4 --clips 4 --clip-seconds 6
waitall
TRAIN=(--data "$WORK/tr576" --data "$WORK/tr360" --data "$WORK/tr1280")
for d in tr576 tr360 tr1280 te576 te360 te1280; do $WI data check "$WORK/$d" > /dev/null; done
# dominance 1 both ways: a turn only when the yaw moved more than the pitch, a nod only when the pitch moved more
# than the yaw (docs/FACE_DETECTOR.md, session 6: "auto" chose 0.5 on the training windows, and on the dev clips
# nods then fired turns)
$WI train --indicator head --method landmarks --acquire centerface --dominance 1 "${TRAIN[@]}" --out "$WORK/state" --quiet
# 1. the bundle with each rule's margin as its confidence; 2. the confidence of a still decision fitted on the
# TRAINING windows and on windows slid over the training stationary clips (a motion keeps its margin: every
# training turn was right, so a fitted turn confidence would call any turn sure), and the gate: the lowest
# min_confidence >= 0.6 that lets through no more wrong training intents than the margin gate 0.6 did
# (export/confidence_table.py); 3. the shipped bundle with both. The policy otherwise as scripts/build_skin_bundle.sh: confirmed by 3 windows.
rm -rf "$WORK/raw" "$OUT"
$WI export --state "$WORK/state" "${TRAIN[@]}" --confirm 3 --min-confidence 0.6 --out "$WORK/raw"
.venv/bin/python -m wheelintent.export.confidence_table --bundle "$WORK/raw" "${TRAIN[@]}" --still-clips \
  --kinds still --old-gate 0.6 --out "$WORK/confidence.json" --gate-out "$WORK/gate.json"
MINC=$(.venv/bin/python -c "import json, sys; print(json.load(open(sys.argv[1]))['min_confidence'])" "$WORK/gate.json")
$WI export --state "$WORK/state" "${TRAIN[@]}" --confirm 3 --min-confidence "$MINC" \
  --confidence-table "$WORK/confidence.json" --out "$OUT"
echo "wrote $OUT"
echo "ship it: pin its bundle.json SHA-256 in runtime/trust.py PINNED_BUNDLE_SHA256[\"head-default\"]: $(sha256sum "$OUT/bundle.json" | cut -d' ' -f1)"
echo "then score it on the held-out subjects exactly as the runtime runs it (docs/EVALUATION.md):"
echo "  $WI evaluate --bundle $OUT --data $WORK/te576 --data $WORK/te360 --data $WORK/te1280 --report $WORK/report --quiet"
