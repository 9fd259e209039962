#!/usr/bin/env bash
# Issue #13, starts beyond the training range: the demo's recipe (memory behaviour cloning, then
# DAgger with the Huber loss and the rounds' mean) with the since-start input
# (DengConfig.history_since_start = MODE, default "distance"): of the demo's far-start failures
# half never saw the kidney and swept the wrong way for 100 mm and more, where a frame pair 2 s
# apart cannot tell how far a sweep over an empty image has gone. From the demo run D's
# searching demonstrations and its configs (paths overridden, so D may be a copy of a run); the
# kept policy on the demo's 200 held-out scans and its 100 far starts, paired against the
# demo's memory + DAgger policy on both. Results: see docs/EXPERIMENTS.md.
set -euo pipefail
D=${DEMO_RUN:-runs/demo/default}; MODE=${MODE:-distance}; E=${OUT:-runs/exp15/since_start_$MODE}
. bench/experiments/memory_recipe.sh
memory_recipe "$E" "since-start $MODE" "$D/logs/demos-seed0-n300-search.mcap" \
  --set "model.history_since_start='$MODE'"
