#!/usr/bin/env bash
# Issue #13: the since-start distance (DengConfig.history_since_start = "distance") made the
# memory policy's wrong-way sweeps turn back, but they ran out of the 30 s scan (stopped short
# 29 of 200, since_start.sh). With each action executed as K samples' worth
# (execution_scale.sh) the same sweeps take 1/K of the time. The demo's memory recipe (its
# searching demonstrations, lag 4, direction, DAgger 3 x 64 scans) with both; on the demo's 200
# held-out scans, paired against the demo's memory + DAgger; SEED (default 0) repeats the
# run. Run after the demo's record stage (and execution_scale.sh for the pairing). Results: see docs/EXPERIMENTS.md.
set -euo pipefail
D=${DEMO_RUN:-runs/demo/default}; K=${K:-2}; E=${OUT:-runs/exp11}/since_start_k$K${SEED:+_s$SEED}
TR=.venv/bin/us-train; THREADS=${THREADS:-0}; SEED=${SEED:-0}
mkdir -p "$E"
echo "{\"model\": {\"history_lag\": 4, \"history_motion\": \"direction\", \"history_since_start\": \"distance\",
 \"execution_scale\": $K}, \"epochs\": 8, \"batch_size\": 64, \"lr\": 0.001, \"val_fraction\": 0.2, \"seed\": $SEED,
 \"augment\": true, \"device\": \"cpu\", \"num_threads\": $THREADS, \"data\": [\"$D/logs/demos-seed0-n300-search.mcap\"],
 \"out\": \"$E/bc\", \"plots\": false}" > "$E/bc.json"
[ -f "$E/bc/results.json" ] || $TR bc --config "$E/bc.json" > "$E/bc.log" 2>&1
echo "{\"teacher\": \"searching\", \"rounds\": 3, \"scans_per_round\": 64, \"beta\": 0.5, \"epochs_per_round\": 2,
 \"lr\": 0.0003, \"seed\": $SEED, \"device\": \"cpu\", \"num_threads\": $THREADS, \"policy_checkpoint\": \"$E/bc/best\",
 \"demos\": [\"$D/logs/demos-seed0-n300-search.mcap\"], \"sim_config\": \"configs/demo/sim.toml\", \"out\": \"$E/dagger\"}" > "$E/dagger.json"
[ -f "$E/dagger/results.json" ] || /usr/bin/time -v -o "$E/dagger_time.txt" $TR dagger --config "$E/dagger.json" > "$E/dagger.log" 2>&1
echo "{\"scans\": 200, \"phantom_seed_start\": 1000, \"start_seed\": 20210, \"max_steps\": 60, \"num_envs\": 16,
 \"video_scans\": 0, \"device\": \"cpu\", \"quality_checkpoint\": \"$D/quality/best\", \"sim_config\": \"configs/demo/sim.toml\",
 \"policies\": {\"since start at x$K\": \"$E/dagger/final\"}, \"out\": \"$E/eval\"}" > "$E/eval.json"
[ -f "$E/eval/eval.json" ] || $TR eval --config "$E/eval.json" > "$E/eval.log" 2>&1
# Paired against the demo's policy as execution_scale.sh evaluated it (same scans).
B=${OUT:-runs/exp11}/execution_scale/eval_k$K/eval.json
.venv/bin/python bench/experiments/pair_evals.py "$B" memory+dagger "$E/eval/eval.json" "since start at x$K"
