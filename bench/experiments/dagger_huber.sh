#!/usr/bin/env bash
# Issue #13: the demo's DAgger (dO weighted 0.2) with a Huber retraining loss
# (DaggerConfig.action_loss_huber_delta = DELTA normalised units, default 1): the teacher's
# labels on the policy's own states reach far outside the demonstrations' range
# (label_moments.py: by round 5 half of them beyond 5 sigma), and the late rounds fall back;
# beyond DELTA a label's pull stays bounded. From the demo's memory behaviour cloning, for each
# DAgger seed of SEEDS (default 0), the kept policy on the demo's 200 held-out scans (its own
# eval config), paired against the demo's policy (seed 0, the same recipe with the MSE) and
# against runs given as BASELINE_S<seed>=EVAL.json:NAME. Results: see docs/EXPERIMENTS.md.
set -euo pipefail
D=${DEMO_RUN:-runs/demo/default}; DELTA=${DELTA:-1.0}; E=${OUT:-runs/exp14/dagger_huber_$DELTA}
SEEDS=${SEEDS:-0}
extra_pairs() {
  local base=BASELINE_S$1
  if [ -n "${!base:-}" ]; then pair_if_present "${!base%%:*}" "${!base#*:}" "$1"; fi
}
. bench/experiments/dagger_variant.sh
dagger_variant "$E" huber --set "action_loss_huber_delta=$DELTA"
