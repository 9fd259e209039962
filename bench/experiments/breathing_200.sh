#!/usr/bin/env bash
# Issue #16 at the skill issue's rigour: the demo run D's policies on 200 held-out breathing
# scans (phantoms 1000-1199, the demo's start seed) instead of the demo's 50, the breath-hold
# protocol through the policies' 2 Hz loop and both protocols in the hand's own 10 Hz loop
# (free breathing at 2 Hz is out of every policy's reach: see the report). The demo's own eval
# configs with scans = 200. Results: see the README.
set -euo pipefail
D=${DEMO_RUN:-runs/demo/default}; E=${OUT:-runs/exp16/breathing200}; TR=.venv/bin/us-train
mkdir -p "$E"
for ev in eval_breath_hold eval_hand_breath_hold eval_hand_breathing; do
  [ -f "$E/$ev/eval.json" ] || $TR eval --config "$D/configs/$ev.json" --set scans=200 \
    --set "reuse=[]" --set video_scans=0 --set "out='$E/$ev'" > "$E/$ev.log" 2>&1 &
done
wait
for ev in eval_breath_hold eval_hand_breath_hold eval_hand_breathing; do
  grep -E "success|McNemar" "$E/$ev.log" | grep -v "it/s\|scan/s\|s/scan" || true
done
