#!/usr/bin/env bash
# Issue #13: the policy learns one demonstration sample's hand step (10 Hz) and the loop
# executes it over one control period (2 Hz), so it moves at a fifth of the hand's speed: a
# wrong-way sweep cannot come back within the 30 s. DengConfig.execution_scale = K runs each
# action as K samples' worth (dP and dO's angle times K). Rows, on the demo's 200 held-out
# scans (phantoms 1000-1199, start seed 20210, breathing off), paired against the demo's
# memory + DAgger: (a) the demo's policy executed at K without retraining; (b) DAgger from the
# demo's memory behaviour cloning with K from the start (its teacher executed at K too, its
# labels one sample's). Run after the demo's dagger stage (`python -m us_train.demo --to
# dagger`). Results: see docs/EXPERIMENTS.md.
set -euo pipefail
D=${DEMO_RUN:-runs/demo/default}; E=${OUT:-runs/exp11}/execution_scale; K=${K:-2}
PY=.venv/bin/python
mkdir -p "$E"
rescale() {  # checkpoint SRC -> DST, the same weights executed at scale K
  mkdir -p "$2" && cp "$1/model.safetensors" "$2/"
  $PY -c 'import json, sys; m = json.load(open(sys.argv[1])); m["model"]["execution_scale"] = float(sys.argv[3]); json.dump(m, open(sys.argv[2], "w"), indent=2)' \
    "$1/config.json" "$2/config.json" "$K"
}
rescale "$D/memory_bc/best" "$E/memory_bc_k$K"
$PY - "$D/configs/dagger.json" "$E" "$K" <<'PY'
import json, sys
c = json.load(open(sys.argv[1]))
c.update(policy_checkpoint=f"{sys.argv[2]}/memory_bc_k{sys.argv[3]}", out=f"{sys.argv[2]}/dagger_k{sys.argv[3]}")
json.dump(c, open(f"{sys.argv[2]}/dagger_k{sys.argv[3]}.json", "w"), indent=2)
PY
[ -f "$E/dagger_k$K/results.json" ] || /usr/bin/time -v -o "$E/dagger_k${K}_time.txt" \
  .venv/bin/us-train dagger --config "$E/dagger_k$K.json" > "$E/dagger_k$K.log" 2>&1
rescale "$D/dagger/final" "$E/demo_policy_k$K"  # the demo's own DAgger must have finished
echo "{\"scans\": 200, \"phantom_seed_start\": 1000, \"start_seed\": 20210, \"max_steps\": 60, \"num_envs\": 16,
 \"video_scans\": 0, \"device\": \"cpu\", \"quality_checkpoint\": \"$D/quality/best\", \"sim_config\": \"configs/demo/sim.toml\",
 \"policies\": {\"memory+dagger\": \"$D/dagger/final\", \"memory+dagger at x$K\": \"$E/demo_policy_k$K\",
 \"dagger at x$K\": \"$E/dagger_k$K/final\"}, \"out\": \"$E/eval_k$K\"}" > "$E/eval_k$K.json"
[ -f "$E/eval_k$K/eval.json" ] || .venv/bin/us-train eval --config "$E/eval_k$K.json" > "$E/eval_k$K.log" 2>&1
for n in "memory+dagger at x$K" "dagger at x$K"; do
  $PY bench/experiments/pair_evals.py "$E/eval_k$K/eval.json" memory+dagger "$E/eval_k$K/eval.json" "$n"
done
