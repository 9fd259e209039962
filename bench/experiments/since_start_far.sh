#!/usr/bin/env bash
# Issue #13, starts beyond the training range: the demo's recipe (memory behaviour cloning, then
# DAgger with the Huber loss and the rounds' mean) with the since-start input
# (DengConfig.history_since_start = MODE, default "distance"): of the demo's far-start failures
# half never saw the kidney and swept the wrong way for 100 mm and more, where a frame pair 2 s
# apart cannot tell how far a sweep over an empty image has gone. From the demo run D's
# searching demonstrations and its configs (paths overridden, so D may be a copy of a run); the
# kept policy on the demo's 200 held-out scans and its 100 far starts, paired against the
# demo's memory + DAgger policy on both. Results: see the README.
set -euo pipefail
D=${DEMO_RUN:-runs/demo/default}; MODE=${MODE:-distance}; E=${OUT:-runs/exp15/since_start_$MODE}
TR=.venv/bin/us-train; P=bench/experiments/pair_evals.py; NAME="since-start $MODE"
SEARCH=$D/logs/demos-seed0-n300-search.mcap
mkdir -p "$E"
[ -f "$E/memory_bc/results.json" ] || $TR bc --config "$D/configs/memory_bc.json" \
  --set "model.history_since_start='$MODE'" --set "data=['$SEARCH']" --set "out='$E/memory_bc'" \
  --set "view_scorer_checkpoint='$D/quality/best'" > "$E/memory_bc.log" 2>&1
[ -f "$E/dagger/results.json" ] || $TR dagger --config "$D/configs/dagger.json" \
  --set "policy_checkpoint='$E/memory_bc/best'" --set "demos=['$SEARCH']" \
  --set "out='$E/dagger'" --set background_validation=true > "$E/dagger.log" 2>&1
for ev in eval_breathing_off eval_far; do
  [ -f "$E/$ev/eval.json" ] || $TR eval --config "$D/configs/$ev.json" \
    --set "policies={\"$NAME\" = \"$E/dagger/final\"}" --set "out='$E/$ev'" --set video_scans=0 \
    --set "quality_checkpoint='$D/quality/best'" > "$E/$ev.log" 2>&1
  .venv/bin/python $P "$D/$ev/eval.json" memory+dagger "$E/$ev/eval.json" "$NAME"
done
echo "kept round: $(.venv/bin/python -c 'import json, sys; print(json.load(open(sys.argv[1]))["selected_round"])' "$E/dagger/results.json")"
