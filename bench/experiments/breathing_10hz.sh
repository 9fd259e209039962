#!/usr/bin/env bash
# Issue #16, free breathing: a memory policy trained for the hand's own 10 Hz loop. The demo's
# memory policy, trained for 2 Hz on still patients, follows a 10 mm / 4 s breath in 0 % of
# scans at 2 Hz and 10 % in a 10 Hz loop (2026-12-24): it finds the plane and loses it. The
# breath moves the kidney along the array (in the image plane), ~16 mm/s at its fastest, and
# the hand follows it at 10 Hz in 200 / 200 scans. Here the policy is shown that: DEMOS_N
# (150) searching demonstrations on breathing patients (configs/demo/sim_search_breathing.toml;
# a hand following the moving plane leaves its hold band within a breath, so each runs the
# whole 30 s, most of it following the plane), the demo's memory recipe at execution scale 1
# (one sample's worth per action, as the hand moves at 10 Hz), then DAgger in the 10 Hz loop
# on breathing patients (configs/demo/sim_hand_breathing.toml, 300 steps = the same 30 s;
# ROUNDS (3) of SCANS_PER_ROUND (24) scans, each five times as long as the demo's, validated
# on VALIDATION_SCANS (32)), judged on the demo's 50 breathing scans (free breathing and
# breath-hold, 10 Hz) and paired against the demo run D's own 2 Hz rows on the same scans.
# HISTORY_LAG (4, the demo's) is the memory's frame pair's distance in actions: 0.4 s at 10 Hz
# (10, 1 s, is the best of these runs, docs/EXPERIMENTS.md "A longer memory in the 10 Hz loop");
# HISTORY_MOTION (direction, the demo's) what the memory reads of the probe's own motion;
# SINCE_START (off) and SINCE_START_CLIP (m, 0) its since-start input and where it is clamped;
# PUSH_SHARE, PUSH_M, PUSH_RAD, PUSH_STEPS, PUSH_LATEST: DAgger's pushes (memory_recipe.sh's
# push_flags; unset: D's, so PUSH_SHARE=0 for none). START_POLICY: DAgger's start instead of
# the cloning (which is then not run), e.g. a 10 Hz policy trained under another force loop;
# DEMOS: the demonstrations' MCAP (default: recorded into OUT); DAGGER_LR: its retraining's
# learning rate (default D's); DAGGER_SEED: its seed (default D's); RECORD_SIM / DAGGER_SIM: the
# simulator TOMLs of the recording and of DAgger's rollouts (defaults above; e.g.
# bench/experiments/sim_*_axial.toml, the force loop before 2026-12-24; sim_*_predictive.toml, the
# predictive tracking hand). BEST_VIEW=1: the cloning's memory also keeps the best view of the scan
# (DengConfig.history_best_view, scored by D's quality network). The evaluations always run the
# demo's own simulators.
set -euo pipefail
D=${DEMO_RUN:-runs/demo/default}; E=${OUT:-runs/exp18/breathing_10hz}
tr=.venv/bin/us-train; name="memory+dagger 10 Hz"
N=${DEMOS_N:-150}; DEMOS_GIVEN=${DEMOS:-}; DEMOS=${DEMOS:-$E/demos-seed0-n$N-breathing.mcap}
START=${START_POLICY:-$E/memory_bc/best}
. bench/experiments/memory_recipe.sh
push_flags
BEST_VIEW_FLAGS=()
[ "${BEST_VIEW:-0}" = 0 ] || BEST_VIEW_FLAGS=(--set model.history_best_view=true
  --set "view_scorer_checkpoint='$D/quality/best'")
mkdir -p "$E"
if [ -n "$DEMOS_GIVEN" ] && [ ! -f "$DEMOS" ]; then
  echo "DEMOS=$DEMOS: no such recording (a dangling link?); unset DEMOS to record into OUT" >&2
  exit 1
fi
[ -f "$DEMOS" ] || target/debug/us-runtime record --demos "$N" --seed 0 \
  --config "${RECORD_SIM:-configs/demo/sim_search_breathing.toml}" --out "$DEMOS" > "$E/record.log" 2>&1
[ -n "${START_POLICY:-}" ] || [ -f "$E/memory_bc/results.json" ] || $tr bc --config "$D/configs/memory_bc.json" \
  --set "data=['$DEMOS']" --set "out='$E/memory_bc'" --set model.execution_scale=1.0 \
  --set "model.history_lag=${HISTORY_LAG:-4}" --set "model.history_motion='${HISTORY_MOTION:-direction}'" \
  --set "model.history_since_start='${SINCE_START:-off}'" \
  --set "model.history_since_start_clip_m=${SINCE_START_CLIP:-0}" "${BEST_VIEW_FLAGS[@]}" \
  > "$E/memory_bc.log" 2>&1
[ -f "$E/dagger/results.json" ] || $tr dagger --config "$D/configs/dagger.json" \
  --set "policy_checkpoint='$START'" --set "demos=['$DEMOS']" --set "out='$E/dagger'" \
  --set "sim_config='${DAGGER_SIM:-configs/demo/sim_hand_breathing.toml}'" --set max_steps=300 \
  --set "scans_per_round=${SCANS_PER_ROUND:-24}" --set "rounds=${ROUNDS:-3}" \
  --set "validation_scans=${VALIDATION_SCANS:-32}" --set background_validation=true \
  ${DAGGER_LR:+--set "lr=$DAGGER_LR"} ${DAGGER_SEED:+--set "seed=$DAGGER_SEED"} \
  "${PUSH_FLAGS[@]}" > "$E/dagger.log" 2>&1
breathing_evals "$E" "$E/dagger/final" "$name" 50
for ev in breathing_on breath_hold; do
  .venv/bin/python bench/experiments/pair_evals.py "$D/eval_$ev/eval.json" memory+dagger \
    "$E/$ev/eval.json" "$name"
done
