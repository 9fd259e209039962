#!/usr/bin/env bash
# Issue #13, far starts: the demo's DAgger stage (from the demo run D's memory behaviour
# cloning, its config otherwise) with pushes in its rollouts (DaggerConfig.push_*: DART's noise
# injection, us_train/train/pushes.py): a share of each round's scans is moved off its course
# for a few steps, so that the teacher labels the way back from further than the policy's own
# mistakes go. The kept policy on the demo's 200 held-out scans and its 100 far starts, each
# paired against D's memory + DAgger policy. OUT (runs/exp21/pushes), SHARE (0.5), PUSH_M
# (0.02), PUSH_RAD (0.105), PUSH_STEPS (5), LATEST (30), DAGGER_SEED (D's).
set -euo pipefail
D=${DEMO_RUN:-runs/demo/default}; E=${OUT:-runs/exp21/pushes}; NAME=${NAME:-pushed}
mkdir -p "$E"
[ -f "$E/dagger/results.json" ] || .venv/bin/us-train dagger --config "$D/configs/dagger.json" \
  --set "policy_checkpoint='$D/memory_bc/best'" --set "out='$E/dagger'" \
  --set "push_share=${SHARE:-0.5}" --set "push_translation_m=${PUSH_M:-0.02}" \
  --set "push_tilt_rad=${PUSH_RAD:-0.105}" --set "push_steps=${PUSH_STEPS:-5}" \
  --set "push_latest_start=${LATEST:-30}" ${DAGGER_SEED:+--set "seed=$DAGGER_SEED"} \
  > "$E/dagger.log" 2>&1
. bench/experiments/memory_recipe.sh
judge_dagger "$E" "$NAME"
