#!/usr/bin/env bash
# Issue #13: the two policies executed at scale K (execution_scale.sh's DAgger and
# execution_scale_since_start.sh's) as one ensemble (the mean of their actions, each member
# with its own memory: us_train.rollout.EnsembleRunner), on the demo's 200 held-out scans,
# paired against each member. Run after both scripts.
set -euo pipefail
D=${DEMO_RUN:-runs/demo/default}; X=${OUT:-runs/exp11}; K=${K:-2}; E=$X/ensemble_k$K
mkdir -p "$E/members"
echo "{\"members\": [\"$X/execution_scale/dagger_k$K/final\", \"$X/since_start_k$K/dagger/final\"]}" > "$E/members/ensemble.json"
echo "{\"scans\": 200, \"phantom_seed_start\": 1000, \"start_seed\": 20210, \"max_steps\": 60, \"num_envs\": 16,
 \"video_scans\": 0, \"device\": \"cpu\", \"quality_checkpoint\": \"$D/quality/best\", \"sim_config\": \"configs/demo/sim.toml\",
 \"policies\": {\"ensemble at x$K\": \"$E/members\"}, \"out\": \"$E/eval\"}" > "$E/eval.json"
[ -f "$E/eval/eval.json" ] || .venv/bin/us-train eval --config "$E/eval.json" > "$E/eval.log" 2>&1
P=.venv/bin/python; S=bench/experiments/pair_evals.py
$P $S "$X/execution_scale/eval_k$K/eval.json" memory+dagger "$E/eval/eval.json" "ensemble at x$K"
$P $S "$X/execution_scale/eval_k$K/eval.json" "dagger at x$K" "$E/eval/eval.json" "ensemble at x$K"
$P $S "$X/since_start_k$K/eval/eval.json" "since start at x$K" "$E/eval/eval.json" "ensemble at x$K"
