#!/usr/bin/env bash
# Issue #13, 2026-12-17: the reference's single frame against memory and DAgger, all on the
# same 200 held-out scans (phantoms 1000-1199, breathing off). Measured:
#   base (single frame, 300 demos)                     51.5 % [44.6-58.3]
#   base + DAgger, ground-truth teacher                55.5 % [48.6-62.2]  McNemar 31 / 39, p = 0.40
#   memory (lag 4), searching demos                    21.5 % [16.4-27.7]
#   memory, motion direction only                      28.0 % [22.2-34.6]
#   memory (direction) + DAgger, ground-truth teacher  38.5 % [32.0-45.4]
#   memory (direction) + DAgger, searching teacher     63.5 % [56.6-69.9]  McNemar vs base 37 / 61, p = 0.020
# Run from the repository root after `make setup`; about 90 minutes on 2 cores.
set -euo pipefail
E=${OUT:-runs/exp}
X=bench/experiments
RT=target/debug/us-runtime
TR=.venv/bin/us-train
mkdir -p "$E/logs"
[ -f "$E/logs/std-n300.mcap" ] || $RT record --demos 300 --seed 0 --config $X/sim_breath_held.toml --out "$E/logs/std-n300.mcap"
[ -f "$E/logs/search1-n300.mcap" ] || $RT record --demos 300 --seed 0 --config $X/sim_search.toml --out "$E/logs/search1-n300.mcap"
bc() {  # bc OUT DATA MODEL_JSON
  echo "{\"data\": [\"$2\"], \"out\": \"$1\", \"model\": $3, \"epochs\": 8, \"batch_size\": 64, \"lr\": 1e-3, \"seed\": 0, \"device\": \"cpu\"}" > "$1.json"
  [ -f "$1/results.json" ] || $TR bc --config "$1.json"
}
dagger() {  # dagger OUT POLICY DEMOS TEACHER
  echo "{\"policy_checkpoint\": \"$2\", \"demos\": [\"$3\"], \"out\": \"$1\", \"sim_config\": \"$X/sim_breath_held.toml\", \"teacher\": \"$4\", \"rounds\": 3, \"scans_per_round\": 64, \"beta\": 0.5, \"epochs_per_round\": 2, \"lr\": 3e-4, \"device\": \"cpu\"}" > "$1.json"
  [ -f "$1/results.json" ] || $TR dagger --config "$1.json"
}
bc "$E/base/bc" "$E/logs/std-n300.mcap" '"compact"'
bc "$E/mem_search1/bc" "$E/logs/search1-n300.mcap" '{"history_lag": 4}'
bc "$E/mem_dir/bc" "$E/logs/search1-n300.mcap" '{"history_lag": 4, "history_motion": "direction"}'
[ -f "$E/base/q/results.json" ] || $TR quality --data "$E/logs/std-n300.mcap" --bc-checkpoint "$E/base/bc/best" --out "$E/base/q"
dagger "$E/dagger_base" "$E/base/bc/best" "$E/logs/std-n300.mcap" sonographer
dagger "$E/dagger_memdir_son" "$E/mem_dir/bc/best" "$E/logs/search1-n300.mcap" sonographer
dagger "$E/dagger_memdir_search" "$E/mem_dir/bc/best" "$E/logs/search1-n300.mcap" searching
$TR eval --policy "base=$E/base/bc/best" --policy "dagger_base=$E/dagger_base/final" \
  --policy "mem_search1=$E/mem_search1/bc/best" --policy "mem_dir=$E/mem_dir/bc/best" \
  --policy "dagger_memdir_son=$E/dagger_memdir_son/final" \
  --policy "dagger_memdir_search=$E/dagger_memdir_search/final" --policy sonographer= \
  --quality "$E/base/q/best" --scans 200 --sim-config $X/sim_breath_held.toml --out "$E/eval_all"
