#!/usr/bin/env bash
# Issue #13: the demo's DAgger with dO down-weighted 5x in its retraining loss, as
# post-optimization does (action_loss_weights = [1,1,1,0.2,0.2,0.2,0.2]). In the demo's run the
# teacher's labels on the policy's own states carried orientation corrections far outside the
# demonstrations' range: the normalised second moment of dox / doy grew 1.2 / 1.4 (round 1)
# -> 7.1 / 7.4 -> 16 / 18 -> 32 / 36 (round 5) against 1.0 in the demonstrations, and the
# retraining loss rose with it (0.44 -> 1.52). From the demo's memory behaviour cloning, for
# each DAgger seed of SEEDS (default "0 1"), the kept policy on the demo's 200 held-out scans
# (its own eval config), paired against the demo's recipe of the same seed (seed 0: the demo's run; seed 1:
# runs/exp12/dagger_s1). Results: see docs/EXPERIMENTS.md.
set -euo pipefail
D=${DEMO_RUN:-runs/demo/default}; E=${OUT:-runs/exp13/dagger_rotation_weights}
SEEDS=${SEEDS:-0 1}
extra_pairs() { pair_if_present "runs/exp12/dagger_s$1/eval/eval.json" kept "$1"; }
. bench/experiments/dagger_variant.sh
dagger_variant "$E" "dO 0.2" --set "action_loss_weights=[1.0, 1.0, 1.0, 0.2, 0.2, 0.2, 0.2]"
