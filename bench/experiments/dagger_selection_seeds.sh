#!/usr/bin/env bash
# Issue #13: the demo's DAgger (5 rounds, the round best on 100 validation scans kept) over
# more DAgger seeds (SEEDS, default "1 2"; the demo's own run is seed 0), from the demo's memory
# behaviour cloning: on the demo's 200 held-out scans, the kept policy against the plain
# 3-round recipe (round 3) and the last round (round 5) of the same run. Run after the demo's
# dagger stage. Results: see docs/EXPERIMENTS.md.
set -euo pipefail
D=${DEMO_RUN:-runs/demo/default}; TR=.venv/bin/us-train; P=bench/experiments/pair_evals.py
for SEED in ${SEEDS:-1 2}; do
  E=${OUT:-runs/exp12}/dagger_s$SEED; mkdir -p "$E"
  [ -f "$E/dagger/results.json" ] || $TR dagger --config "$D/configs/dagger.json" \
    --set "out='$E/dagger'" --set seed=$SEED > "$E/dagger.log" 2>&1
  cat > "$E/eval.json" <<JSON
{"scans": 200, "phantom_seed_start": 1000, "start_seed": 20210, "max_steps": 60, "num_envs": 16,
 "video_scans": 0, "device": "cpu", "quality_checkpoint": "$D/quality/best",
 "sim_config": "configs/demo/sim.toml", "out": "$E/eval",
 "policies": {"kept": "$E/dagger/final", "round 3": "$E/dagger/rounds/03",
              "round 5": "$E/dagger/rounds/05"}}
JSON
  [ -f "$E/eval/eval.json" ] || $TR eval --config "$E/eval.json" > "$E/eval.log" 2>&1
  V=$E/eval/eval.json
  echo "seed $SEED: kept round $(.venv/bin/python -c "import json; print(json.load(open('$E/dagger/results.json'))['selected_round'])")"
  .venv/bin/python $P "$V" "round 3" "$V" kept
  .venv/bin/python $P "$V" "round 5" "$V" kept
done
