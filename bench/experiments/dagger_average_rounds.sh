#!/usr/bin/env bash
# Issue #13: DAgger's rounds averaged (average_rounds.py: the mean of the rounds' weights)
# against the round kept on validation, per DAgger seed. For each seed of SEEDS (default
# "0 1 2"): the demo's DAgger stage from the demo's memory behaviour cloning with that seed
# (seed 0: the demo's own run), the means of the rounds in SETS (default "1-5 2-5"), each on
# the validation scans, then the kept round and the means on the demo's 200 held-out scans
# (its own eval config), paired against the kept round. Seeds run side by side (THREADS torch
# threads each). Results: see docs/EXPERIMENTS.md.
set -euo pipefail
D=${DEMO_RUN:-runs/demo/default}; E=${OUT:-runs/exp14/dagger_average_rounds}
TR=.venv/bin/us-train; PY=.venv/bin/python; P=bench/experiments/pair_evals.py
SEEDS=${SEEDS:-0 1 2}; SETS=${SETS:-1-5 2-5}; THREADS=${THREADS:-1}
mkdir -p "$E"
run_of() { if [ "$1" = 0 ]; then echo "$D/dagger"; else echo "$E/dagger_s$1"; fi; }
pids=()
for SEED in $SEEDS; do
  R=$(run_of "$SEED")
  [ -f "$R/results.json" ] || { $TR dagger --config "$D/configs/dagger.json" --set "out='$R'" \
    --set seed=$SEED --set num_threads=$THREADS > "$R.log" 2>&1 & pids+=($!); }
done
for p in "${pids[@]}"; do wait "$p"; done
for SEED in $SEEDS; do
  R=$(run_of "$SEED"); A=$E/avg_s$SEED
  [ -f "$A.log" ] || $PY bench/experiments/average_rounds.py "$R" "$A" $SETS > "$A.log" 2>&1
  cat "$A.log"
  POL="\"kept s$SEED\" = \"$R/final\""
  for S in $SETS; do POL="$POL, \"mean $S s$SEED\" = \"$A/avg_$S\""; done
  V=$E/eval_s$SEED
  [ -f "$V/eval.json" ] || $TR eval --config "$D/configs/eval_breathing_off.json" \
    --set "policies={$POL}" --set "out='$V'" --set video_scans=0 > "$V.log" 2>&1
  for S in $SETS; do $PY $P "$V/eval.json" "kept s$SEED" "$V/eval.json" "mean $S s$SEED"; done
done
