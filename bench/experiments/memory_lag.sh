#!/usr/bin/env bash
# Issue #13: how far back the memory looks. The demo's policy compares the frame now with the
# one 4 actions ago (DengConfig.history_lag = 4); at K = 2 that is ~2 s, and the remaining
# failures "drift off": the policy passes the plane at full speed, and once both frames are
# empty it cannot tell "passed it" (go back) from "still searching" (go on). A longer lag keeps
# the kidney in the older frame for longer. The demo's memory + DAgger recipe (its searching
# demonstrations and its [memory_bc] / [dagger] configs, DAgger's validation selection
# included) with only the lag changed (LAG, default 8; SEED repeats), then every policy on
# the demo's 200 held-out scans, paired with the demo's own DAgger policies: the one it keeps
# (from the demo's eval stage) and its round 3 (the plain 3-round recipe). Start it once the
# demo's memory_bc stage has begun; its evaluation waits for the demo's eval. Results: see the
# docs/EXPERIMENTS.md (not run yet: written 2026-12-22, left for a later session).
set -euo pipefail
D=${DEMO_RUN:-runs/demo/default}; LAG=${LAG:-8}; SEED=${SEED:-0}
E=${OUT:-runs/exp12}/lag$LAG$([ "$SEED" = 0 ] || echo "_s$SEED"); TR=.venv/bin/us-train
mkdir -p "$E"
[ -f "$E/bc/results.json" ] || $TR bc --config "$D/configs/memory_bc.json" --set "out='$E/bc'" \
  --set model.history_lag=$LAG --set seed=$SEED --set plots=false > "$E/bc.log" 2>&1
[ -f "$E/dagger/results.json" ] || $TR dagger --config "$D/configs/dagger.json" \
  --set "out='$E/dagger'" --set "policy_checkpoint='$E/bc/best'" --set seed=$SEED > "$E/dagger.log" 2>&1
cat > "$E/eval.json" <<JSON
{"scans": 200, "phantom_seed_start": 1000, "start_seed": 20210, "max_steps": 60, "num_envs": 16,
 "video_scans": 0, "device": "cpu", "quality_checkpoint": "$D/quality/best",
 "sim_config": "configs/demo/sim.toml", "out": "$E/eval",
 "policies": {"lag 4 round 3": "$D/dagger/rounds/03", "lag $LAG selected": "$E/dagger/final",
              "lag $LAG round 3": "$E/dagger/rounds/03"}}
JSON
until [ -f "$D/dagger/results.json" ]; do sleep 30; done
[ -f "$E/eval/eval.json" ] || $TR eval --config "$E/eval.json" > "$E/eval.log" 2>&1
until [ -f "$D/eval_breathing_off/eval.json" ]; do sleep 30; done
P=bench/experiments/pair_evals.py; V=$E/eval/eval.json; B=$D/eval_breathing_off/eval.json
.venv/bin/python $P "$V" "lag 4 round 3" "$B" memory+dagger
.venv/bin/python $P "$V" "lag $LAG round 3" "$V" "lag $LAG selected"
.venv/bin/python $P "$B" memory+dagger "$V" "lag $LAG selected"
.venv/bin/python $P "$V" "lag 4 round 3" "$V" "lag $LAG round 3"
