#!/usr/bin/env bash
# Issue #13: how much of a recipe's held-out success is the run? The demo's DAgger stage (3 x 64
# scans, the searching teacher) from the demo's memory behaviour cloning, repeated with other
# DAgger seeds (SEEDS) at execution scales 1 and K (execution_scale.sh), the runs side by side
# (THREADS torch threads each); all on the demo's 200 held-out scans. Run after the demo's
# dagger stage and execution_scale.sh (its rescaled behaviour cloning and its seed-0 run).
set -euo pipefail
D=${DEMO_RUN:-runs/demo/default}; X=${OUT:-runs/exp11}; E=$X/dagger_seeds; K=${K:-2}
SEEDS=${SEEDS:-1}; THREADS=${THREADS:-1}; TR=.venv/bin/us-train; PY=.venv/bin/python
mkdir -p "$E"
pids=()
for s in $SEEDS; do
  for k in 1 "$K"; do
    start="$D/memory_bc/best"; [ "$k" = 1 ] || start="$X/execution_scale/memory_bc_k$K"
    $PY - "$D/configs/dagger.json" "$start" "$E/k${k}_s$s" "$s" "$THREADS" <<'PY'
import json, sys
c = json.load(open(sys.argv[1]))
c.update(policy_checkpoint=sys.argv[2], out=sys.argv[3], seed=int(sys.argv[4]), num_threads=int(sys.argv[5]))
json.dump(c, open(sys.argv[3] + ".json", "w"), indent=2)
PY
    if [ ! -f "$E/k${k}_s$s/results.json" ]; then
      $TR dagger --config "$E/k${k}_s$s.json" > "$E/k${k}_s$s.log" 2>&1 &
      pids+=($!)
    fi
  done
done
for p in "${pids[@]}"; do wait "$p"; done
pol=""
for s in $SEEDS; do pol="$pol \"x1 seed $s\": \"$E/k1_s$s/final\", \"x$K seed $s\": \"$E/k${K}_s$s/final\","; done
V=$E/eval_s${SEEDS// /_}$([ "$K" = 2 ] || echo "_k$K")  # one evaluation per seed set and K
echo "{\"scans\": 200, \"phantom_seed_start\": 1000, \"start_seed\": 20210, \"max_steps\": 60, \"num_envs\": 16,
 \"video_scans\": 0, \"device\": \"cpu\", \"quality_checkpoint\": \"$D/quality/best\", \"sim_config\": \"configs/demo/sim.toml\",
 \"policies\": {${pol%,}}, \"out\": \"$V\"}" > "$V.json"
[ -f "$V/eval.json" ] || $TR eval --config "$V.json" > "$V.log" 2>&1
for s in $SEEDS; do
  $PY bench/experiments/pair_evals.py "$V/eval.json" "x1 seed $s" "$V/eval.json" "x$K seed $s"
done
