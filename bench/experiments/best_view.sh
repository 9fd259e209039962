#!/usr/bin/env bash
# Issue #13: the best-view memory (DengConfig.history_best_view: the quality network's score of
# every frame, the best since reset and where it was seen) on the demo's recipe. From the
# demo's searching demonstrations and quality network: the demo's memory behaviour cloning with
# the best view, then the demo's DAgger (5 rounds, the round best on validation kept) for each
# DAgger seed of SEEDS (default "0 1"), all kept policies on the demo's 200 held-out scans,
# each paired against behaviour cloning and the demo's recipe of the same DAgger seed (seed 0:
# the demo's own run; seed 1: runs/exp12/dagger_s1 of dagger_selection_seeds.sh). Results: see
# the README.
set -euo pipefail
D=${DEMO_RUN:-runs/demo/default}; E=${OUT:-runs/exp13/best_view}; TR=.venv/bin/us-train
P=bench/experiments/pair_evals.py; SEEDS=${SEEDS:-0 1}
mkdir -p "$E"
[ -f "$E/memory_bc/results.json" ] || $TR bc --config "$D/configs/memory_bc.json" \
  --set model.history_best_view=true --set "view_scorer_checkpoint='$D/quality/best'" \
  --set "out='$E/memory_bc'" > "$E/memory_bc.log" 2>&1
POLICIES=""
for SEED in $SEEDS; do
  [ -f "$E/dagger_s$SEED/results.json" ] || $TR dagger --config "$D/configs/dagger.json" \
    --set "policy_checkpoint='$E/memory_bc/best'" --set "out='$E/dagger_s$SEED'" --set seed=$SEED \
    > "$E/dagger_s$SEED.log" 2>&1
  POLICIES="$POLICIES${POLICIES:+, }\"best view s$SEED\": \"$E/dagger_s$SEED/final\""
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
  .venv/bin/python $P "$B" pre-trained "$E/eval/eval.json" "best view s$SEED"
  if [ "$SEED" = 0 ]; then .venv/bin/python $P "$B" memory+dagger "$E/eval/eval.json" "best view s0"; fi
  if [ -f "runs/exp12/dagger_s$SEED/eval/eval.json" ]; then
    .venv/bin/python $P "runs/exp12/dagger_s$SEED/eval/eval.json" kept "$E/eval/eval.json" "best view s$SEED"
  fi
done
