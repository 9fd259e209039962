#!/usr/bin/env bash
# Issue #13, starts beyond the training range (3-5 cm): a searching hand that sweeps further
# before it turns back. The demo's policy fails 22 of the 31 far starts with the plane on the
# probe's +y side in one way: it sweeps +y 10-15 mm, sees nothing, turns back and never turns
# again. That is what its teacher does: with nothing in view it turns after
# us_sim::sonographer::SEARCH_MAX_M (15 mm), which on every training start (1-3 cm, the section
# showing from ~20 mm) means "the plane is the other way". Here the searching hand sweeps up to
# 35 mm (sonographer.search_sweep_m, configs/demo/sim_search_sweep.toml and sim_sweep.toml),
# finding a plane up to ~55 mm on the sweep's side, and the memory reads how far the scan has
# gone since its start (DengConfig.history_since_start = MODE: "distance", "translation" or
# "across"), so that the turn is something it can see; CLIP (m, default 0: none) clamps that
# input (DengConfig.history_since_start_clip_m), so that a far start's approach, further from
# its start than any demonstration's, reads as one at the edge of the training range;
# DAGGER_SEED, NAME (the run's folder). New searching demonstrations (the demo's 300 phantoms
# and seed), then the demo's memory recipe with DAgger taught by the same hand, on the demo's
# 200 held-out scans and 100 far starts, paired against the demo run D's memory + DAgger policy.
set -euo pipefail
D=${DEMO_RUN:-runs/demo/default}; MODE=${MODE:-distance}; CLIP=${CLIP:-0}
E=${OUT:-runs/exp18/long_sweep}; NAME=${NAME:-$MODE}
DEMOS=$E/demos-seed0-n300-sweep.mcap
mkdir -p "$E"
[ -f "$DEMOS" ] || target/debug/us-runtime record --demos 300 --seed 0 \
  --config configs/demo/sim_search_sweep.toml --out "$DEMOS" > "$E/record.log" 2>&1
. bench/experiments/memory_recipe.sh
DAGGER_SIM=configs/demo/sim_sweep.toml memory_recipe "$E/$NAME" "long sweep, since-start $NAME" \
  "$DEMOS" --set "model.history_since_start='$MODE'" --set "model.history_since_start_clip_m=$CLIP"
