#!/usr/bin/env bash
# Rebuild the shipped default head bundle, models/head-default, from synthetic subjects only.
#   bash scripts/build_default_bundle.sh      (needs the training extras: bash scripts/setup.sh --dev)
# Training: 10 subjects at 576x768 (the thesis's frame size) + 14 at 288x384 (so that nothing
# depends on one resolution). Evaluation: 4 other subjects at 576x768, never seen in training
# (subject offsets 0-9, 20-33 and 200-203); their figures go into the bundle's provenance.
# The rendered sets are reused when they exist (delete $WORK to render them again): about
# 9 + 3 + 4 minutes of rendering, then about 10 minutes of training on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/.."
WI=.venv/bin/wheelintent
WORK=${WORK:-out/default-bundle}
OUT=${OUT:-models/head-default}
mkdir -p "$WORK"
[ -f "$WORK/train/dataset.json" ] || $WI synth --indicator head --subjects 10 --seed 101 --subject-offset 0 \
  --frames-per-pose 12 --sequences-per-class 8 --clips 2 --clip-seconds 8 --out "$WORK/train"
[ -f "$WORK/train-small/dataset.json" ] || $WI synth --indicator head --subjects 14 --seed 103 --subject-offset 20 \
  --frames-per-pose 10 --sequences-per-class 6 --clips 1 --clip-seconds 8 --size 288x384 --out "$WORK/train-small"
[ -f "$WORK/test/dataset.json" ] || $WI synth --indicator head --subjects 4 --seed 202 --subject-offset 200 \
  --frames-per-pose 12 --sequences-per-class 8 --clips 3 --clip-seconds 8 --out "$WORK/test"
for d in train train-small test; do $WI data check "$WORK/$d" > /dev/null; done
$WI train --indicator head --data "$WORK/train" --data "$WORK/train-small" --out "$WORK/state"
$WI evaluate --bundle "$WORK/state" --data "$WORK/test" --report "$WORK/report"
rm -rf "$OUT"
$WI export --state "$WORK/state" --data "$WORK/train" --data "$WORK/train-small" \
  --evaluation "$WORK/report/report.json" --confirm 3 --min-confidence 0.6 --out "$OUT"
echo "wrote $OUT (evaluation report: $WORK/report/report.md)"
