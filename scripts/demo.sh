#!/usr/bin/env bash
# `make demo`: every stage that exists, end to end on built-in objects, then what it wrote.
set -euo pipefail
OUT=${1:-demo-out}
OBJECTS=${DEMO_OBJECTS:-20}
ACBINS=.venv/bin/acbins
SAMPLE=../shared/fixtures/acronym
rm -rf "$OUT"
mkdir -p "$OUT"
start=$(date +%s)
step() { echo; echo "== $*"; }

step "synth: $OBJECTS built-in objects, 2000 oracle-labelled grasps each"
$ACBINS synth "$OUT/source" --objects "$OBJECTS" --seed 0

step "check-labels: the oracle, then the physics judge (first 200 grasps), against the real Acronym mug's FleX labels"
if [ -d "$SAMPLE/grasps" ]; then
  $ACBINS check-labels "$SAMPLE"
  # CoACD cuts the mug once (1.5-2.5 min here), then its pieces are cached by the mesh's digest
  $ACBINS check-labels "$SAMPLE" --judge physics --max-grasps 200
else
  echo "(skipped: $SAMPLE is absent)"
fi

step "render: 100 views per object, 1000 grasps, 1024 points, 400 x 400"
$ACBINS render "$OUT/source" --out "$OUT/dataset.zarr" --seed 0

step "label: pitch/yaw bins at the paper's resolutions"
for spec in "8 4" "16 8" "4 2"; do
  set -- $spec
  $ACBINS label "$OUT/dataset.zarr" --ny "$1" --np "$2"
done

step "validate"
$ACBINS validate "$OUT/dataset.zarr"

step "stats (y8p4) with its plot"
$ACBINS stats "$OUT/dataset.zarr" --ny 8 --np 4 --plot "$OUT/stats.png"
$ACBINS stats "$OUT/dataset.zarr" --ny 8 --np 4 --json > "$OUT/stats.json"

step "show: one view of the first object"
$ACBINS show "$OUT/dataset.zarr" --object 0 --view 0 --ny 8 --np 4 --out "$OUT/view-0-0.png" \
  --html "$OUT/object-0.html"

step "curate: hold out whole categories, export the views as WebDataset shards"
$ACBINS split "$OUT/dataset.zarr" --out "$OUT/by-category.zarr" --by category --test 0.2 --seed 0
$ACBINS export "$OUT/dataset.zarr" --format webdataset --out "$OUT/webdataset" --ny 8 --np 4

step "train: each model for about a minute on the CPU (--preset cpu-small, --time-limit)"
for run in "gonet 90" "graspnet 60" "evaluator 60"; do
  set -- $run
  $ACBINS train "$OUT/dataset.zarr" --model "$1" --out "$OUT/runs/$1" --preset cpu-small \
    --epochs 1000 --time-limit "$2" --device cpu
done

step "evaluate: the paper's metrics on the held-out objects (success decided by the oracle)"
$ACBINS evaluate "$OUT/dataset.zarr" --gonet "$OUT/runs/gonet" --graspnet "$OUT/runs/graspnet" \
  --evaluator "$OUT/runs/evaluator" --objects test --views 2 --samples 200 --seed 0 --workers 0 \
  --out "$OUT/report"
# say it before any number: a minute of training on 20 objects shows the pipeline runs, no more
{ printf '> **Demo scale: these numbers are not results.** %s objects, about a minute of training\n' "$OBJECTS"
  printf '> per model, 2 views x 200 samples per held-out object: they show that every stage runs.\n'
  printf '> The committed studies are in docs/evaluation/ and docs/experiments/.\n\n'
  cat "$OUT/report/report.md"; } > "$OUT/report/report.md.tmp"
mv "$OUT/report/report.md.tmp" "$OUT/report/report.md"

echo
echo "== demo finished in $(( $(date +%s) - start )) s; it wrote:"
find "$OUT" -maxdepth 1 -mindepth 1 | sort | while read -r f; do
  printf '  %-40s %s\n' "$f" "$(du -sh "$f" | cut -f1)"
done
