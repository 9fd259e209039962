#!/usr/bin/env bash
# Issue #13: the best-view memory (DengConfig.history_best_view: the quality network's score of
# every frame, the best since reset and where it was seen) on the demo's recipe. From the
# demo's searching demonstrations and quality network: the demo's memory behaviour cloning with
# the best view, then the demo's DAgger (5 rounds, the round best on validation kept) for each
# DAgger seed of SEEDS (default "0 1"), all kept policies on the demo's 200 held-out scans (its
# own eval config), each paired against behaviour cloning and the demo's recipe of the same
# DAgger seed (seed 0: the demo's own run; seed 1: runs/exp12/dagger_s1 of
# dagger_selection_seeds.sh). SINCE_START=distance adds the since-start distance
# (history_since_start; the run of docs/EXPERIMENTS.md: SINCE_START=distance SEEDS=0
# OUT=runs/exp13/best_view_since_start). In the demo's run the memory + DAgger policy's failures
# were mostly "passed it" (23 of 51: it had the plane and left it) and "drifted off" (26: never
# near it); the since-start distance once cut "drifted off" 36 -> 6 but let the policy pass the
# plane (11 -> 46), and the best view is the way back. Results: see docs/EXPERIMENTS.md.
set -euo pipefail
D=${DEMO_RUN:-runs/demo/default}; E=${OUT:-runs/exp13/best_view}; TR=.venv/bin/us-train
SEEDS=${SEEDS:-0 1}; SINCE_START=${SINCE_START:-off}
NAME="best view"; [ "$SINCE_START" = off ] || NAME="best view + $SINCE_START"
mkdir -p "$E"
[ -f "$E/memory_bc/results.json" ] || $TR bc --config "$D/configs/memory_bc.json" \
  --set model.history_best_view=true --set "model.history_since_start=\"$SINCE_START\"" \
  --set "view_scorer_checkpoint='$D/quality/best'" --set "out='$E/memory_bc'" > "$E/memory_bc.log" 2>&1
extra_pairs() { pair_if_present "runs/exp12/dagger_s$1/eval/eval.json" kept "$1"; }
. bench/experiments/dagger_variant.sh
dagger_variant "$E" "$NAME" --set "policy_checkpoint='$E/memory_bc/best'"
