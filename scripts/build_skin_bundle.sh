#!/usr/bin/env bash
# Rebuild the thesis's skin / pose-CNN head bundle, models/head-skin (the shipped default until issue 9;
# now the selectable, evaluated thesis path: `wheelintent run --bundle models/head-skin`), from synthetic
# subjects only.
#   bash scripts/build_skin_bundle.sh      (needs the training extras: bash scripts/setup.sh --dev)
# Training (164 subjects, offsets 0-9, 20-33, 400-439, 500-539, 600-659):
#   train        10 subjects at 576x768 (the thesis's frame size), every kind of sample
#   train-small  14 subjects at 288x384 (so that nothing depends on one resolution)
#   pose-*      140 more subjects with few samples each (40 at 576x768, 100 at 288x384): the pose
#                CNN generalises with the number of different faces, not of frames per face
# Evaluation: 4 other subjects at 576x768 (offsets 200-203), never seen in training; their figures
# go into the bundle's provenance.
# The rendered sets are reused when they exist (delete $WORK to render them again): about 25 min
# of rendering on 2 cores, then about 15 min of training (the pose CNN and its 2 fold nets, 2
# threads), 1 min of evaluation and export, 20 s of evaluate-clips.
set -euo pipefail
cd "$(dirname "$0")/.."
WI=.venv/bin/wheelintent
WORK=${WORK:-out/skin-bundle}
OUT=${OUT:-models/head-skin}
mkdir -p "$WORK"
# shellcheck source=scripts/render_sets.sh
source scripts/render_sets.sh
render train --subjects 10 --seed 101 --subject-offset 0 --frames-per-pose 12 --sequences-per-class 8 --clips 2 --clip-seconds 8
render train-small --subjects 14 --seed 103 --subject-offset 20 --frames-per-pose 10 --sequences-per-class 6 --clips 1 \
  --clip-seconds 8 --size 288x384
waitall
render test --subjects 4 --seed 202 --subject-offset 200 --frames-per-pose 12 --sequences-per-class 8 --clips 3 --clip-seconds 8
render pose-576 --subjects 40 --seed 404 --subject-offset 400 --frames-per-pose 12 --sequences-per-class 2 --clips 0
waitall
render pose-288a --subjects 40 --seed 505 --subject-offset 500 --frames-per-pose 12 --sequences-per-class 2 --clips 0 --size 288x384
render pose-288b --subjects 60 --seed 606 --subject-offset 600 --frames-per-pose 12 --sequences-per-class 2 --clips 0 --size 288x384
waitall
TRAIN=(--data "$WORK/train" --data "$WORK/train-small" --data "$WORK/pose-576" --data "$WORK/pose-288a" --data "$WORK/pose-288b")
for d in train train-small pose-576 pose-288a pose-288b test; do $WI data check "$WORK/$d" > /dev/null; done
$WI train --indicator head "${TRAIN[@]}" --pose-channels 16,32,64,64 --pose-hidden 64 --pose-max-crops 60000 --threads 2 --out "$WORK/state"
$WI evaluate --bundle "$WORK/state" --data "$WORK/test" --report "$WORK/report"
rm -rf "$OUT"
$WI export --state "$WORK/state" "${TRAIN[@]}" --evaluation "$WORK/report/report.json" --confirm 3 --min-confidence 0.6 --out "$OUT"
# the bundle as on the chair over the test set's long clips (fired and false intents, recall)
# (the fresh bundle is not signed nor pinned yet: evaluation drives no chair)
$WI evaluate-clips --bundle "$OUT" --data "$WORK/test" --report "$WORK/clips-report" --quiet --allow-unsigned
echo "wrote $OUT (evaluation reports: $WORK/report/report.md, $WORK/clips-report/clips_report.md)"
echo "ship it: pin its bundle.json SHA-256 in runtime/trust.py PINNED_BUNDLE_SHA256[\"head-skin\"]: $(sha256sum "$OUT/bundle.json" | cut -d' ' -f1)"
