#!/bin/bash
# The committed picking run (docs/experiments/picking/), as run: both scenes on the 30 held-out
# built-in objects of docs/evaluation/issue13's store, 5 orientations, 3 training seeds per model.
set -ex
A=${ACBINS:-.venv/bin/acbins}
R=docs/evaluation/issue13/runs
S=${STORE:-/work/cache-24/s.zarr}   # rebuilt by docs/evaluation/issue13/data.sh (synth, render, label)
OUT=${OUT:-/work/cache-24/run}
for scene in table shelf; do
  /usr/bin/time -v $A pick $S --scene $scene \
    --gonet $R/gonet_fb_s0/last.pt --gonet $R/gonet_fb_s1/last.pt --gonet $R/gonet_fb_s2/last.pt \
    --graspnet $R/graspnet_s0/last.pt --graspnet $R/graspnet_s1/last.pt --graspnet $R/graspnet_s2/last.pt \
    --evaluator $R/evaluator/last.pt --objects test --orientations 5 --samples 200 --top 10 --seed 0 \
    --workers 2 --cache-dir /work/cache-24/coacd --out $OUT/$scene 2> $OUT/$scene.time
done
