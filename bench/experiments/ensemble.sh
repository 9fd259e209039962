#!/usr/bin/env bash
# Issue #13: do policies trained by different recipes scan better together (the mean of their
# actions, each member with its own memory: us_train.rollout.EnsembleRunner)? Members: the
# demo's memory + DAgger (72.0 %), the same recipe with the auxiliary offset head
# (offset_head.sh) and with the since-start distance (since_start.sh); on the demo's 200
# held-out scans, paired against the demo's policy. Results: see docs/EXPERIMENTS.md.
# Run after `make demo`, offset_head.sh and since_start.sh (OUT as theirs).
set -euo pipefail
D=runs/demo/default; X=${OUT:-runs/exp}; E=$X/ensemble
mkdir -p "$E/two" "$E/three"
echo "{\"members\": [\"$D/dagger/final\", \"$X/offset_head_w1.0/dagger/final\"]}" > "$E/two/ensemble.json"
echo "{\"members\": [\"$D/dagger/final\", \"$X/offset_head_w1.0/dagger/final\", \"$X/since_start_distance/dagger/final\"]}" > "$E/three/ensemble.json"
echo "{\"scans\": 200, \"phantom_seed_start\": 1000, \"start_seed\": 20210, \"max_steps\": 60, \"num_envs\": 16,
 \"video_scans\": 0, \"device\": \"cpu\", \"quality_checkpoint\": \"$D/quality/best\", \"sim_config\": \"configs/demo/sim.toml\",
 \"policies\": {\"ensemble of 2\": \"$E/two\", \"ensemble of 3\": \"$E/three\"}, \"out\": \"$E/eval\"}" > "$E/eval.json"
[ -f "$E/eval/eval.json" ] || .venv/bin/us-train eval --config "$E/eval.json"
for n in "ensemble of 2" "ensemble of 3"; do
  .venv/bin/python bench/experiments/pair_evals.py "$D/eval_breathing_off/eval.json" memory+dagger "$E/eval/eval.json" "$n"
done
