#!/usr/bin/env bash
# Issue #13, the demo's time: DAgger's retraining (two epochs a round over the demonstrations
# and every label so far, ~720 of its ~1,100 s) at one epoch a round (epochs_per_round = 1),
# the demo's recipe otherwise (dO weighted 0.2, Huber δ = 1, the rounds' mean a candidate).
# For each DAgger seed of SEEDS (default 0), the kept policy on the demo's 200 held-out scans,
# paired against behaviour cloning and, for seed 0, against the demo's policy (the same seed
# at two epochs a round). Results: see docs/EXPERIMENTS.md.
set -euo pipefail
D=${DEMO_RUN:-runs/demo/default}; E=${OUT:-runs/exp15/dagger_one_epoch}; SEEDS=${SEEDS:-0}
. bench/experiments/dagger_variant.sh
dagger_variant "$E" "one epoch" --set epochs_per_round=1
