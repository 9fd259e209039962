#!/usr/bin/env bash
# Issue #13 / #16: the K = 1 and K = 2 DAgger runs of dagger_seeds.sh and execution_scale.sh
# (seeds 0-2) on the demo's two other held-out conditions: starts beyond the training range
# (3-5 cm, 5-10 deg, 100 scans; the demo's [eval_far]) and the breath-hold protocol (50 scans,
# configs/demo/sim_breath_hold.toml; the demo's [eval_breathing]), paired per seed.
set -euo pipefail
D=${DEMO_RUN:-runs/demo/default}; X=${OUT:-runs/exp11}; E=$X/far_and_hold; S=$X/dagger_seeds
mkdir -p "$E"
pol="\"x1 seed 0\": \"$D/dagger/final\", \"x2 seed 0\": \"$X/execution_scale/dagger_k2/final\""
for s in 1 2; do pol="$pol, \"x1 seed $s\": \"$S/k1_s$s/final\", \"x2 seed $s\": \"$S/k2_s$s/final\""; done
common="\"phantom_seed_start\": 1000, \"start_seed\": 20210, \"max_steps\": 60, \"num_envs\": 16,
 \"video_scans\": 0, \"device\": \"cpu\", \"quality_checkpoint\": \"$D/quality/best\", \"policies\": {$pol}"
echo "{$common, \"scans\": 100, \"start_distance_m\": [0.03, 0.05], \"start_tilt_deg\": [5.0, 10.0],
 \"sim_config\": \"configs/demo/sim.toml\", \"out\": \"$E/far\"}" > "$E/far.json"
echo "{$common, \"scans\": 50, \"sim_config\": \"configs/demo/sim_breath_hold.toml\", \"out\": \"$E/hold\"}" > "$E/hold.json"
for c in far hold; do
  [ -f "$E/$c/eval.json" ] || .venv/bin/us-train eval --config "$E/$c.json" > "$E/$c.log" 2>&1
  for s in 0 1 2; do
    .venv/bin/python bench/experiments/pair_evals.py "$E/$c/eval.json" "x1 seed $s" "$E/$c/eval.json" "x2 seed $s"
  done
done
