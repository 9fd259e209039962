#!/usr/bin/env bash
# Issue #13, far starts: the demo's DAgger stage (from the demo run D's memory behaviour
# cloning, its config otherwise) with pushes in its rollouts (DaggerConfig.push_*: DART's noise
# injection, us_train/train/pushes.py): a share of each round's scans is moved off its course
# for a few steps, so that the teacher labels the way back from further than the policy's own
# mistakes go. The kept policy on the demo's 200 held-out scans and its 100 far starts, each
# paired against D's memory + DAgger policy. OUT (runs/exp21/pushes), NAME (pushed),
# DAGGER_SEED (D's), ROUNDS (D's); the pushes PUSH_SHARE, PUSH_M, PUSH_RAD, PUSH_STEPS, PUSH_LATEST
# (memory_recipe.sh's push_flags; each unset: D's).
set -euo pipefail
D=${DEMO_RUN:-runs/demo/default}; E=${OUT:-runs/exp21/pushes}; NAME=${NAME:-pushed}
. bench/experiments/memory_recipe.sh
push_flags
mkdir -p "$E"
[ -f "$E/dagger/results.json" ] || .venv/bin/us-train dagger --config "$D/configs/dagger.json" \
  --set "policy_checkpoint='$D/memory_bc/best'" --set "out='$E/dagger'" \
  ${DAGGER_SEED:+--set "seed=$DAGGER_SEED"} ${ROUNDS:+--set "rounds=$ROUNDS"} "${PUSH_FLAGS[@]}" \
  > "$E/dagger.log" 2>&1
judge_dagger "$E" "$NAME"
