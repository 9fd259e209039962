# Sourced by the memory-policy experiment scripts (not run on its own).
# `memory_recipe OUT NAME DEMOS [--set KEY=VALUE ...]`: the demo's memory recipe from the demo
# run $D's configs (memory behaviour cloning on the searching demonstrations DEMOS with the
# given overrides, then its DAgger), the kept policy as NAME on the demo's 200 held-out scans
# and its 100 far starts, each paired against $D's memory + DAgger policy, and the kept round.
# Runs that finished are not run again. VIEW_SCORER: the best-view memory's scorer checkpoint
# (default $D's quality network); DAGGER_SIM: DAgger's simulator TOML (default $D's);
# DAGGER_SEED: DAgger's seed (default $D's); PUSH_SHARE, PUSH_M, PUSH_RAD, PUSH_STEPS,
# PUSH_LATEST: DAgger's pushes (see push_flags).
memory_recipe() {
  local e=$1 name=$2 demos=$3 tr=.venv/bin/us-train
  shift 3
  mkdir -p "$e"
  push_flags
  [ -f "$e/memory_bc/results.json" ] || $tr bc --config "$D/configs/memory_bc.json" "$@" \
    --set "data=['$demos']" --set "out='$e/memory_bc'" \
    --set "view_scorer_checkpoint='${VIEW_SCORER:-$D/quality/best}'" > "$e/memory_bc.log" 2>&1
  [ -f "$e/dagger/results.json" ] || $tr dagger --config "$D/configs/dagger.json" \
    --set "policy_checkpoint='$e/memory_bc/best'" --set "demos=['$demos']" \
    --set "out='$e/dagger'" --set background_validation=true \
    ${DAGGER_SIM:+--set "sim_config='$DAGGER_SIM'"} ${DAGGER_SEED:+--set "seed=$DAGGER_SEED"} \
    "${PUSH_FLAGS[@]}" > "$e/dagger.log" 2>&1
  judge_dagger "$e" "$name"
}

# `push_flags`: DAgger's pushes (DaggerConfig.push_*) as `--set` flags in the array PUSH_FLAGS,
# from PUSH_SHARE (push_share), PUSH_M (push_translation_m), PUSH_RAD (push_tilt_rad),
# PUSH_STEPS (push_steps) and PUSH_LATEST (push_latest_start); each unset: the config's own.
push_flags() {
  local pair var
  PUSH_FLAGS=()
  for pair in PUSH_SHARE:push_share PUSH_M:push_translation_m PUSH_RAD:push_tilt_rad \
    PUSH_STEPS:push_steps PUSH_LATEST:push_latest_start; do
    var=${pair%%:*}
    [ -z "${!var:-}" ] || PUSH_FLAGS+=(--set "${pair#*:}=${!var}")
  done
}

# `judge_dagger OUT NAME`: OUT/dagger's kept policy as NAME on $D's 200 held-out scans and its
# 100 far starts (evaluations that finished are not run again), each paired against $D's
# memory + DAgger policy, and the kept round.
judge_dagger() {
  local e=$1 name=$2 ev
  for ev in eval_breathing_off eval_far; do
    [ -f "$e/$ev/eval.json" ] || .venv/bin/us-train eval --config "$D/configs/$ev.json" \
      --set "policies={\"$name\" = \"$e/dagger/final\"}" --set "out='$e/$ev'" --set video_scans=0 \
      --set "quality_checkpoint='$D/quality/best'" > "$e/$ev.log" 2>&1
    .venv/bin/python bench/experiments/pair_evals.py "$D/$ev/eval.json" memory+dagger \
      "$e/$ev/eval.json" "$name"
  done
  echo "kept round: $(.venv/bin/python -c 'import json, sys; print(json.load(open(sys.argv[1]))["selected_round"])' "$e/dagger/results.json")"
}

# `breathing_evals OUT POLICY NAME SCANS`: POLICY as NAME on $D's first SCANS breathing scans,
# free breathing (OUT/breathing_on) and breath-hold (OUT/breath_hold), both in the hand's 10 Hz
# loop (300 steps), side by side; evaluations that finished are not run again.
breathing_evals() {
  local e=$1 policy=$2 name=$3 scans=$4 ev pid pids=()
  for ev in breathing_on breath_hold; do
    [ -f "$e/$ev/eval.json" ] && continue
    .venv/bin/us-train eval --config "$D/configs/eval_$ev.json" --set "scans=$scans" \
      --set "policies={\"$name\" = \"$policy\"}" --set max_steps=300 --set 'reuse=[]' \
      --set "sim_config='configs/demo/sim_hand_${ev/_on/}.toml'" --set video_scans=0 \
      --set "out='$e/$ev'" > "$e/$ev.log" 2>&1 &
    pids+=($!)
  done
  for pid in "${pids[@]}"; do wait "$pid"; done
}
