#!/usr/bin/env bash
# Issue #13: the best-view memory together with the since-start distance
# (DengConfig.history_best_view + history_since_start = "distance"). In the demo's run the
# memory + DAgger policy's failures were mostly "passed it" (23 of 51: it had the plane, max
# q 1.00, min distance 2.5 mm, and left it) and "drifted off" (26: never near it, min distance
# 26 mm); the since-start distance once cut "drifted off" 36 -> 6 but let the policy pass the
# plane (11 -> 46), and the best view is the way back. As best_view.sh otherwise (same demo
# stages, same DAgger, same 200 held-out scans, paired against the demo's recipe of the same
# DAgger seed). Results: see the README.
set -euo pipefail
D=${DEMO_RUN:-runs/demo/default}; E=${OUT:-runs/exp13/best_view_since_start}; TR=.venv/bin/us-train
P=bench/experiments/pair_evals.py; SEEDS=${SEEDS:-0}
mkdir -p "$E"
[ -f "$E/memory_bc/results.json" ] || $TR bc --config "$D/configs/memory_bc.json" \
  --set model.history_best_view=true --set 'model.history_since_start="distance"' \
  --set "view_scorer_checkpoint='$D/quality/best'" --set "out='$E/memory_bc'" > "$E/memory_bc.log" 2>&1
POLICIES=""
for SEED in $SEEDS; do
  [ -f "$E/dagger_s$SEED/results.json" ] || $TR dagger --config "$D/configs/dagger.json" \
    --set "policy_checkpoint='$E/memory_bc/best'" --set "out='$E/dagger_s$SEED'" --set seed=$SEED \
    > "$E/dagger_s$SEED.log" 2>&1
  POLICIES="$POLICIES${POLICIES:+, }\"best view + distance s$SEED\": \"$E/dagger_s$SEED/final\""
done
cat > "$E/eval.json" <<JSON
{"scans": 200, "phantom_seed_start": 1000, "start_seed": 20210, "max_steps": 60, "num_envs": 16,
 "video_scans": 0, "device": "cpu", "quality_checkpoint": "$D/quality/best",
 "sim_config": "configs/demo/sim.toml", "out": "$E/eval", "policies": {$POLICIES}}
JSON
[ -f "$E/eval/eval.json" ] || $TR eval --config "$E/eval.json" > "$E/eval.log" 2>&1
B=$D/eval_breathing_off/eval.json
for SEED in $SEEDS; do
  echo "seed $SEED: kept round $(.venv/bin/python -c "import json; print(json.load(open('$E/dagger_s$SEED/results.json'))['selected_round'])")"
  .venv/bin/python $P "$B" pre-trained "$E/eval/eval.json" "best view + distance s$SEED"
  if [ "$SEED" = 0 ]; then .venv/bin/python $P "$B" memory+dagger "$E/eval/eval.json" "best view + distance s0"; fi
  if [ -f "runs/exp12/dagger_s$SEED/eval/eval.json" ]; then
    .venv/bin/python $P "runs/exp12/dagger_s$SEED/eval/eval.json" kept "$E/eval/eval.json" "best view + distance s$SEED"
  fi
done
