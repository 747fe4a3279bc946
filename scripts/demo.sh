#!/usr/bin/env bash
# `make demo`: every stage that exists, end to end on built-in objects, then what it wrote.
set -euo pipefail
OUT=${1:-demo-out}
ACBINS=.venv/bin/acbins
rm -rf "$OUT"
mkdir -p "$OUT"
start=$(date +%s)

echo "== synth: 20 built-in objects with oracle-labelled grasps"
$ACBINS synth "$OUT/source" --objects 20 --seed 0

echo "== check-labels: the oracle against the real Acronym mug (FleX labels)"
if [ -d ../shared/fixtures/acronym/grasps ]; then
  $ACBINS check-labels ../shared/fixtures/acronym --json > "$OUT/check-labels-acronym.json" || true
  $ACBINS check-labels ../shared/fixtures/acronym
else
  echo "(skipped: ../shared/fixtures/acronym is absent)"
fi

echo
echo "== demo finished in $(( $(date +%s) - start )) s; it wrote:"
find "$OUT" -maxdepth 2 | sort | sed 's/^/  /' | head -60
