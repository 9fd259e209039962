#!/usr/bin/env bash
# Issue #16 at the skill issue's rigour: the demo run D's policies on 200 held-out breathing
# scans (phantoms 1000-1199, the demo's start seed) instead of the demo's 50, the breath-hold
# protocol through the policies' 2 Hz loop and both protocols in the hand's own 10 Hz loop
# (free breathing at 2 Hz is out of every policy's reach: see the report). The demo's own eval
# configs with scans = 200. PATIENTS=1: each phantom draws its breath from 5-15 mm and 3-5 s
# (bench/experiments/sim_*_patients.toml) instead of the demo's one 10 mm / 4 s breath, and the
# hand's free-breathing success is split by its patient's peak breathing speed.
# EVALS: which of the three (default all). Results: see docs/EXPERIMENTS.md.
set -euo pipefail
D=${DEMO_RUN:-runs/demo/default}; X=bench/experiments; TR=.venv/bin/us-train
PATIENTS=${PATIENTS:-0}
E=${OUT:-runs/exp16/$([ "$PATIENTS" = 1 ] && echo breathing_patients || echo breathing200)}
EVALS=${EVALS:-"eval_breath_hold eval_hand_breath_hold eval_hand_breathing"}
mkdir -p "$E"
run() {  # run EVAL: the demo's config of EVAL at 200 scans (its patients' sim with PATIENTS=1)
  local sim=()
  if [ "$PATIENTS" = 1 ]; then sim=(--set "sim_config='$X/sim${1#eval}_patients.toml'"); fi
  [ -f "$E/$1/eval.json" ] || $TR eval --config "$D/configs/$1.json" --set scans=200 \
    --set "reuse=[]" --set video_scans=0 "${sim[@]}" --set "out='$E/$1'" > "$E/$1.log" 2>&1
}
for ev in $EVALS; do run "$ev" & done
wait
for ev in $EVALS; do
  grep -E "success|McNemar" "$E/$ev.log" | grep -v "it/s\|scan/s\|s/scan" || true
done
[ "$PATIENTS" = 1 ] || exit 0
# Success of the hand's free-breathing scans against its patient's peak breathing speed
# (2 pi amplitude / period; the hand tracks at up to us_sim::sonographer::TRACKING_SPEED_FACTOR
# times its 8 mm/s).
.venv/bin/python - "$E/eval_hand_breathing/eval.json" "$X/sim_hand_breathing_patients.toml" <<'PY'
import json, sys
import numpy as np
import us_py
eps = json.load(open(sys.argv[1]))["policies"]["searching"]["episodes"]
sim = us_py.VecEnv(len(eps), config_path=sys.argv[2])
sim.reset([e["phantom_seed"] for e in eps], [e["start_seed"] for e in eps])
gt = sim.ground_truth()
peak = 2e3 * np.pi * np.asarray(gt["breathing_amplitude_m"]) / np.asarray(gt["breathing_period_s"])
ok = np.asarray([e["success"] for e in eps])
for lo, hi in ((0, 10), (10, 16), (16, 20), (20, 25), (25, 40)):
    m = (peak >= lo) & (peak < hi)
    print(f"hand, free breathing, peak {lo}-{hi} mm/s: {ok[m].sum()} / {m.sum()}")
PY
