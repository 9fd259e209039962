#!/usr/bin/env bash
# Issue #13, starts beyond the training range: a memory that knows whether the kidney was ever
# in view. The survey teacher (sonographer.survey_leg_m = 30 mm: a searching hand that has not
# seen the kidney sweeps +30, -60, +90 mm from its start until it shows) taught a policy whose
# memory could not tell "never seen" from "seen and lost" (survey.sh, reverted 2026-12-24). Here
# the best-view memory (DengConfig.history_best_view) is scored by a network trained on whether
# the kidney is in view (QualityConfig.target = "visible", labels from the simulator's ground
# truth), so its best score of the scan is that memory, and the since-start distance tells how
# far the survey has gone. New searching demonstrations with the survey (the demo's 300
# phantoms and seed), the visibility network on them (the demo's quality recipe), then the
# demo's memory recipe with DAgger taught by the surveying hand, on the demo's 200 held-out
# scans and 100 far starts, paired against the demo run D's memory + DAgger policy.
set -euo pipefail
D=${DEMO_RUN:-runs/demo/default}; E=${OUT:-runs/exp17/visibility_memory}
SEARCH=$E/demos-seed0-n300-survey.mcap
mkdir -p "$E"
[ -f "$SEARCH" ] || target/debug/us-runtime record --demos 300 --seed 0 \
  --config configs/demo/sim_search_survey.toml --out "$SEARCH" > "$E/record.log" 2>&1
[ -f "$E/visibility/results.json" ] || .venv/bin/us-train quality --config "$D/configs/quality.json" \
  --set "data=['$SEARCH']" --set "out='$E/visibility'" --set "target='visible'" \
  --set "sim_config='configs/demo/sim.toml'" > "$E/visibility.log" 2>&1
. bench/experiments/memory_recipe.sh
VIEW_SCORER=$E/visibility/best DAGGER_SIM=configs/demo/sim_survey.toml \
  memory_recipe "$E" "visibility memory" "$SEARCH" \
  --set "model.history_since_start='${MODE:-distance}'" --set "model.history_best_view=true"
