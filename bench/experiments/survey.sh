#!/usr/bin/env bash
# Issue #13, starts beyond the training range: the searching sonographer that has not seen the
# kidney surveys in legs of growing reach (us_sim::sonographer::SURVEY_LEG_M) instead of
# turning back after SEARCH_MAX_M. New searching demonstrations (the demo's 300 phantoms and
# seed) with that hand, then the demo's recipe (memory behaviour cloning, DAgger with the
# survey as its teacher) with the since-start input MODE ("off", "distance", "translation"),
# the kept policy on the demo's 200 held-out scans and its 100 far starts, paired against the
# demo run D's memory + DAgger policy on both (D's policy was trained before the survey).
# The survey was reverted (it did not help): run this with the sonographer of commit fc4e4e0
# (`git checkout fc4e4e0 -- crates/us_sim && make build py-bindings`). Results: see docs/EXPERIMENTS.md.
set -euo pipefail
# BEST_VIEW=1 adds the best-view memory (DengConfig.history_best_view, scored by D's quality
# network) to the since-start input MODE.
D=${DEMO_RUN:-runs/demo/default}; MODE=${MODE:-distance}; BV=false; SUFFIX=""
if [ "${BEST_VIEW:-0}" = 1 ]; then BV=true; SUFFIX=_best_view; fi
E=${OUT:-runs/exp16/survey_$MODE$SUFFIX}
SEARCH=${SEARCH_DEMOS:-runs/exp16/demos-seed0-n300-survey.mcap}
mkdir -p "$E"
[ -f "$SEARCH" ] || target/debug/us-runtime record --demos 300 --seed 0 \
  --config configs/demo/sim_search.toml --out "$SEARCH" > "$E/record.log" 2>&1
. bench/experiments/memory_recipe.sh
memory_recipe "$E" "survey $MODE" "$SEARCH" \
  --set "model.history_since_start='$MODE'" --set "model.history_best_view=$BV"
