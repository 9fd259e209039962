# Sourced by the DAgger experiment scripts (not run on its own).
# `dagger_variant OUT NAME [--set KEY=VALUE ...]`: the demo's DAgger stage (its config) with the
# given overrides for each DAgger seed of $SEEDS into OUT/dagger_s<seed>, every kept policy on
# the demo's 200 held-out scans (its own eval config) as "NAME s<seed>" in OUT/eval, then per
# seed its kept round, its pair against the demo's behaviour cloning, for seed 0 (the demo's
# own DAgger seed) its pair against the demo's policy, and, where the script defines a
# function `extra_pairs`, `extra_pairs SEED` (which may call `pair_if_present`). Needs $D (the
# demo run) and $SEEDS; runs that finished are not run again.

# `pair_if_present EVAL NAME SEED` (inside `extra_pairs`): EVAL's policy NAME against this
# variant's policy of SEED on the same scans, where EVAL exists.
pair_if_present() {
  if [ -f "$1" ]; then
    .venv/bin/python bench/experiments/pair_evals.py "$1" "$2" "$e/eval/eval.json" "$name s$3"
  fi
}

dagger_variant() {
  local e=$1 name=$2 policies="" seed
  shift 2
  mkdir -p "$e"
  for seed in $SEEDS; do
    [ -f "$e/dagger_s$seed/results.json" ] || .venv/bin/us-train dagger \
      --config "$D/configs/dagger.json" "$@" --set "out='$e/dagger_s$seed'" --set seed="$seed" \
      > "$e/dagger_s$seed.log" 2>&1
    policies="$policies${policies:+, }\"$name s$seed\" = \"$e/dagger_s$seed/final\""
  done
  [ -f "$e/eval/eval.json" ] || .venv/bin/us-train eval --config "$D/configs/eval_breathing_off.json" \
    --set "policies={$policies}" --set "out='$e/eval'" --set video_scans=0 > "$e/eval.log" 2>&1
  for seed in $SEEDS; do
    echo "seed $seed: kept round $(.venv/bin/python -c 'import json, sys; print(json.load(open(sys.argv[1]))["selected_round"])' "$e/dagger_s$seed/results.json")"
    .venv/bin/python bench/experiments/pair_evals.py "$D/eval_breathing_off/eval.json" pre-trained \
      "$e/eval/eval.json" "$name s$seed"
    if [ "$seed" = 0 ]; then pair_if_present "$D/eval_breathing_off/eval.json" memory+dagger 0; fi
    if declare -F extra_pairs > /dev/null; then extra_pairs "$seed"; fi
  done
}
