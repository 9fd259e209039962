#!/usr/bin/env bash
# Issues #13 and #16: the policy commanded at the demonstrations' 10 Hz instead of the
# reference's 2 Hz. The network learns one 10 Hz sample's hand step; at 10 Hz it executes it
# over one sample's time (execution_scale = 1 moves at the hand's speed), its memory's frame 4
# actions ago is the demonstrations' 4 samples ago, and it reacts five times as often; a
# breathing kidney (15.7 mm/s peak) is out of reach of a 2 Hz loop. The demo's memory policy
# (its memory_bc weights: training does not depend on the execution scale, so only the
# checkpoint's execution_scale is set to 1) and the demo's DAgger config at 10 Hz (300 steps =
# the same 30 s scans; SCANS scans per round, default 32, as each has five times the states).
# Evaluated at 10 Hz on the demo's 200 held-out scans (breathing off) and on its breathing
# patients (free breathing and breath-hold, 50 scans each), paired with the demo's 2 Hz
# policy where the scans are the same. Start it once the demo's dagger stage has begun;
# its pairing waits for the demo's eval. DAGGER_SIM=breathing runs DAgger's scans on the
# breathing patient (configs/demo/sim_hand_breathing.toml) instead. Results: see docs/EXPERIMENTS.md.
set -euo pipefail
D=${DEMO_RUN:-runs/demo/default}; SEED=${SEED:-0}; SCANS=${SCANS:-32}; X=bench/experiments
case ${DAGGER_SIM:-off} in
  off) SIM=$X/sim_10hz.toml; TAG="" ;;
  breathing) SIM=configs/demo/sim_hand_breathing.toml; TAG=_breathing ;;
  *) echo "DAGGER_SIM=${DAGGER_SIM}: expected off or breathing" >&2; exit 2 ;;
esac
E=${OUT:-runs/exp12}/rate10$TAG$([ "$SEED" = 0 ] || echo "_s$SEED"); TR=.venv/bin/us-train
mkdir -p "$E"
.venv/bin/python - "$D/memory_bc/best" "$E/bc" <<'PY'
import sys
from us_train import common
src, dst = sys.argv[1:]
model = common.load_model(src)
model.config.execution_scale = 1.0
keep = {k: v for k, v in common.read_meta(src).items()
        if k not in ("model", "stats", "weights_sha256", "num_parameters")}
common.save_model(dst, model, {**keep, "execution_scale_from": src})
PY
[ -f "$E/dagger/results.json" ] || $TR dagger --config "$D/configs/dagger.json" \
  --set "out='$E/dagger'" --set "policy_checkpoint='$E/bc'" --set seed=$SEED \
  --set "sim_config='$SIM'" --set max_steps=300 --set scans_per_round=$SCANS \
  > "$E/dagger.log" 2>&1
run_eval() {  # name sim_config scans
  cat > "$E/eval_$1.json" <<JSON
{"scans": $3, "phantom_seed_start": 1000, "start_seed": 20210, "max_steps": 300, "num_envs": 16,
 "video_scans": 0, "device": "cpu", "quality_checkpoint": "$D/quality/best", "sim_config": "$2",
 "out": "$E/eval_$1", "policies": {"memory+dagger 10 Hz": "$E/dagger/final",
 "memory+dagger 10 Hz round 3": "$E/dagger/rounds/03", "memory 10 Hz (no DAgger)": "$E/bc"}}
JSON
  [ -f "$E/eval_$1/eval.json" ] || $TR eval --config "$E/eval_$1.json" > "$E/eval_$1.log" 2>&1
}
run_eval off "$X/sim_10hz.toml" 200
run_eval breathing configs/demo/sim_hand_breathing.toml 50
run_eval breath_hold configs/demo/sim_hand_breath_hold.toml 50
until [ -f "$D/eval_breath_hold/eval.json" ]; do sleep 30; done
P=$X/pair_evals.py
.venv/bin/python $P "$D/eval_breathing_off/eval.json" memory+dagger "$E/eval_off/eval.json" "memory+dagger 10 Hz"
.venv/bin/python $P "$E/eval_off/eval.json" "memory+dagger 10 Hz round 3" "$E/eval_off/eval.json" "memory+dagger 10 Hz"
.venv/bin/python $P "$D/eval_breath_hold/eval.json" memory+dagger "$E/eval_breath_hold/eval.json" "memory+dagger 10 Hz"
.venv/bin/python $P "$D/eval_breathing_on/eval.json" memory+dagger "$E/eval_breathing/eval.json" "memory+dagger 10 Hz"
