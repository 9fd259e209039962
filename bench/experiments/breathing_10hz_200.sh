#!/usr/bin/env bash
# Issue #16 at the skill issue's rigour: a policy trained for the 10 Hz loop on breathing patients
# (bench/experiments/breathing_10hz.sh) on 200 held-out breathing scans (phantoms 1000-1199, the
# demo's start seed) instead of the demo's 50, both protocols in the 10 Hz loop (300 steps), paired
# on the same scans against runs/exp16/breathing200 (bench/experiments/breathing_200.sh): free
# breathing against the searching hand's own 10 Hz loop, breath-hold against the demo's memory +
# DAgger policy in its 2 Hz loop. POLICY (checkpoint), NAME, OUT.
set -euo pipefail
D=${DEMO_RUN:-runs/demo/default}; B=${BASELINE:-runs/exp16/breathing200}
: "${POLICY:?the checkpoint to evaluate}"; NAME=${NAME:-memory+dagger 10 Hz}
E=${OUT:?the folder the evaluations go to}
mkdir -p "$E"
. bench/experiments/memory_recipe.sh
breathing_evals "$E" "$POLICY" "$NAME" 200
# The baselines' pairs where that run exists (breathing_200.sh makes it).
pair() { [ ! -f "$1" ] || .venv/bin/python bench/experiments/pair_evals.py "$@"; }
pair "$B/eval_hand_breathing/eval.json" searching "$E/breathing_on/eval.json" "$NAME"
pair "$B/eval_breath_hold/eval.json" memory+dagger "$E/breath_hold/eval.json" "$NAME"
