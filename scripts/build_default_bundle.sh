#!/usr/bin/env bash
# Rebuild the shipped default head bundle, models/head-default, from synthetic subjects only.
# Training subjects and evaluation subjects are disjoint (subject offsets 0.. and 200..); the
# evaluation figures of the held-out subjects go into the bundle's provenance.
#   bash scripts/build_default_bundle.sh            (needs the training extras: scripts/setup.sh --dev)
set -euo pipefail
cd "$(dirname "$0")/.."
WI=.venv/bin/wheelintent
WORK=${WORK:-out/default-bundle}
OUT=${OUT:-models/head-default}
TRAIN_SUBJECTS=${TRAIN_SUBJECTS:-10}
TEST_SUBJECTS=${TEST_SUBJECTS:-4}
mkdir -p "$WORK"
# The rendered sets are reused when they exist already (delete $WORK to render them again).
[ -f "$WORK/train/dataset.json" ] || $WI synth --indicator head --subjects "$TRAIN_SUBJECTS" --seed 101 \
  --subject-offset 0 --frames-per-pose 12 --sequences-per-class 8 --clips 2 --clip-seconds 8 --out "$WORK/train"
[ -f "$WORK/test/dataset.json" ] || $WI synth --indicator head --subjects "$TEST_SUBJECTS" --seed 202 \
  --subject-offset 200 --frames-per-pose 12 --sequences-per-class 8 --clips 3 --clip-seconds 8 --out "$WORK/test"
$WI data check "$WORK/train" > /dev/null
$WI data check "$WORK/test" > /dev/null
$WI train --indicator head --data "$WORK/train" --out "$WORK/state"
$WI evaluate --bundle "$WORK/state" --data "$WORK/test" --report "$WORK/report"
rm -rf "$OUT"
$WI export --state "$WORK/state" --data "$WORK/train" --evaluation "$WORK/report/report.json" --out "$OUT"
echo "wrote $OUT (evaluation report: $WORK/report/report.md)"
