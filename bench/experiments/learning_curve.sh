#!/usr/bin/env bash
# Issue #13 item 6: held-out success of the reference's behaviour cloning (single frame,
# compact model, 8 epochs) against the number of demonstrations, on the same 200 held-out
# scans as every other row (phantoms 1000-1199, breathing off). The recordings share their
# first episodes (episode k's seeds depend only on k), so each size adds demonstrations to
# the smaller ones. Writes $OUT/learning_curve.json and .png. Run after `make setup`.
set -euo pipefail
E=${OUT:-runs/exp/learning_curve}
X=bench/experiments
RT=target/debug/us-runtime
TR=.venv/bin/us-train
SIZES=${SIZES:-"100 300 1000"}
mkdir -p "$E"
for n in $SIZES; do
  log="$E/std-n$n.mcap"
  [ -f "$log" ] || $RT record --demos "$n" --seed 0 --config $X/sim_breath_held.toml --out "$log"
  echo "{\"data\": [\"$log\"], \"out\": \"$E/bc-n$n\", \"model\": \"compact\", \"epochs\": 8, \"batch_size\": 64, \"lr\": 1e-3, \"seed\": 0, \"device\": \"cpu\"}" > "$E/bc-n$n.json"
  [ -f "$E/bc-n$n/results.json" ] || $TR bc --config "$E/bc-n$n.json"
  [ -f "$E/eval-n$n/eval.json" ] || $TR eval --policy "bc-n$n=$E/bc-n$n/best" --quality runs/exp/base/q/best \
    --scans 200 --sim-config $X/sim_breath_held.toml --out "$E/eval-n$n"
done
.venv/bin/python $X/learning_curve.py "$E" $SIZES
