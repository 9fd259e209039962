#!/usr/bin/env bash
# Issue #13, 2026-12-17 (3): two rows on the same 200 held-out scans as memory_and_dagger.sh.
#   oracle: the reference's single-frame network (compact, 300 standard demonstrations, 8
#     epochs) with the ground-truth standard position in the probe frame as an extra input
#     (DengConfig.oracle): how much of the gap to the sonographer is perception.
#   aggregate: standard DAgger's last step, a policy trained from scratch (8 epochs) on the
#     demonstrations plus every state DAgger labelled (the memory policy's 3 rounds with the
#     revised searching teacher), instead of fine-tuning round by round.
# Needs runs/exp (memory_and_dagger.sh) and runs/exp3 (the revised teacher's DAgger run).
# Measured 2026-12-17: oracle 100 % [98.1-100] (median 0.6 mm, overshoot 0 %; McNemar against
# the single frame 0 / 97); aggregate 22.0 % [16.8-28.2] (McNemar against the fine-tuned DAgger
# rounds 100 / 16: worse).
set -euo pipefail
E=${OUT:-runs/exp4}
X=bench/experiments
TR=.venv/bin/us-train
mkdir -p "$E"
echo '{"data": ["runs/exp/logs/std-n300.mcap"], "out": "'"$E"'/oracle", "model": {"oracle": true}, "epochs": 8, "batch_size": 64, "lr": 1e-3, "seed": 0, "device": "cpu"}' > "$E/oracle.json"
[ -f "$E/oracle/results.json" ] || $TR bc --config "$E/oracle.json"
[ -f "$E/eval_oracle/eval.json" ] || $TR eval --policy "oracle=$E/oracle/best" \
  --quality runs/exp/base/q/best --scans 200 --sim-config $X/sim_breath_held.toml --out "$E/eval_oracle"
D=runs/exp3/dagger
echo '{"data": ["runs/exp3/logs/search2-n300.mcap", "'"$D"'/round00", "'"$D"'/round01", "'"$D"'/round02"], "out": "'"$E"'/aggregate", "model": {"history_lag": 4, "history_motion": "direction"}, "epochs": 8, "batch_size": 64, "lr": 1e-3, "seed": 0, "device": "cpu"}' > "$E/aggregate.json"
[ -f "$E/aggregate/results.json" ] || $TR bc --config "$E/aggregate.json"
for name in oracle aggregate; do
  [ -f "$E/eval_$name/eval.json" ] || $TR eval --policy "$name=$E/$name/best" \
    --quality runs/exp/base/q/best --scans 200 --sim-config $X/sim_breath_held.toml --out "$E/eval_$name"
done
