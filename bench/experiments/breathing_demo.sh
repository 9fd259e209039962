#!/usr/bin/env bash
# Issue #16 in `make demo BREATHING=1`: the free-breathing policy of docs/EXPERIMENTS.md ("The
# ensemble's gain: 91 % under free breathing") trained from the demo run D and evaluated on 200
# held-out breathing scans under both protocols, in the policies' own 10 Hz loop; the report
# then shows it in its breathing table (us_train.report, RUN/breathing_10hz). Three members, each the 1 s
# memory recipe of breathing_10hz.sh (100 searching demonstrations on breathing patients,
# memory cloning, 5 DAgger rounds of 64 pushed 10 Hz scans), executed as one ensemble (the
# mean of their actions times GAIN, us_train.rollout.EnsembleRunner; `us-train export` writes it
# as one ONNX graph):
#   memory      the 1 s memory, taught by the searching hand;
#   best_view   the same with the best view of the scan in its memory (BEST_VIEW=1), on the
#               same demonstrations;
#   predictive  the 1 s memory taught by the predictive hand (sonographer.predictive_tracking,
#               bench/experiments/sim_*_predictive.toml), on its own demonstrations.
# About 45 min a member on a 2-core CPU (DAgger ~35 of them; one at a time: a 10 Hz DAgger
# holds 7-11 GB), then ~8 min for the two 200-scan evaluations side by side. Members that
# finished are not run again. D (DEMO_RUN): the demo run (its configs and quality network).
# GAIN (1.15): the mean action's multiplier, chosen on 100 held-out phantoms outside the 200
# evaluated here (1200-1299: 85 / 92 / 86 % at 1.0 / 1.15 / 1.3; the ensemble executes 0.85 of
# its teacher's motion, bench/experiments/breathing_attenuation.py; docs/EXPERIMENTS.md).
set -euo pipefail
D=${DEMO_RUN:-runs/demo/default}; E=$D/breathing_10hz; S=bench/experiments; GAIN=${GAIN:-1.15}
[ -f "$D/configs/dagger.json" ] && [ -f "$D/quality/best/config.json" ] ||
  { echo "$D: no finished demo run (run make demo first)" >&2; exit 1; }
mkdir -p "$E"
recipe=(SINCE_START=translation SINCE_START_CLIP=0.035 HISTORY_MOTION=full HISTORY_LAG=10
  DEMOS_N=100 SCANS_PER_ROUND=64 ROUNDS=5 VALIDATION_SCANS=32 PUSH_SHARE=1.0 PUSH_M=0.03
  PUSH_RAD=0.14 PUSH_STEPS=15 PUSH_LATEST=200 DEMO_RUN="$D")
member() {  # member NAME [VAR=VALUE ...]: one member's recipe into E/NAME, logged there
  local name=$1
  shift
  echo "breathing member $name: $E/$name ($(date +%T))"
  env "${recipe[@]}" OUT="$E/$name" "$@" bash $S/breathing_10hz.sh > "$E/$name.log" 2>&1
}
member memory
member best_view BEST_VIEW=1 DEMOS="$E/memory/demos-seed0-n100-breathing.mcap"
member predictive RECORD_SIM=$S/sim_search_breathing_predictive.toml \
  DAGGER_SIM=$S/sim_hand_breathing_predictive.toml
mkdir -p "$E/ensemble"
printf '{"members": ["%s", "%s", "%s"], "gain": %s}\n' "$E/best_view/dagger/final" \
  "$E/predictive/dagger/final" "$E/memory/dagger/final" "$GAIN" > "$E/ensemble/ensemble.json.tmp"
mv "$E/ensemble/ensemble.json.tmp" "$E/ensemble/ensemble.json"
echo "breathing ensemble: 200 scans, both protocols ($(date +%T))"
POLICY=$E/ensemble NAME="breathing ensemble" OUT=$E/ensemble DEMO_RUN=$D bash $S/breathing_10hz_200.sh \
  > "$E/ensemble.log" 2>&1
echo "breathing ensemble done ($(date +%T)): $E/ensemble/{breathing_on,breath_hold}/eval.json"
