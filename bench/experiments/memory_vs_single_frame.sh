#!/usr/bin/env bash
# Memory (history_lag 3, searching demonstrations) vs the reference's single frame, on the
# same 200 held-out scans (issue #13, 2026-12-17: 20.5 % vs 51.5 %, McNemar 22 vs 84, p = 1e-9).
# Run from the repository root after `make setup`; about 40 minutes on 2 cores.
set -euo pipefail
E=${OUT:-runs/exp}
X=bench/experiments
RT=target/debug/us-runtime
TR=.venv/bin/us-train
mkdir -p "$E/logs"
[ -f "$E/logs/std-n300.mcap" ] || $RT record --demos 300 --seed 0 --config $X/sim_breath_held.toml --out "$E/logs/std-n300.mcap"
[ -f "$E/logs/search-n300.mcap" ] || $RT record --demos 300 --seed 0 --config $X/sim_search.toml --out "$E/logs/search-n300.mcap"
bc() {  # bc OUT DATA MODEL_JSON
  echo "{\"data\": [\"$2\"], \"out\": \"$1\", \"model\": $3, \"epochs\": 8, \"batch_size\": 64, \"lr\": 1e-3, \"seed\": 0, \"device\": \"cpu\"}" > "$1.json"
  [ -f "$1/results.json" ] || $TR bc --config "$1.json"
}
bc "$E/base_bc" "$E/logs/std-n300.mcap" '"compact"'
bc "$E/mem_search_bc" "$E/logs/search-n300.mcap" '{"history_lag": 3}'
[ -f "$E/base_q/results.json" ] || $TR quality --data "$E/logs/std-n300.mcap" --bc-checkpoint "$E/base_bc/best" --out "$E/base_q"
$TR eval --policy "base=$E/base_bc/best" --policy "mem_search=$E/mem_search_bc/best" \
  --quality "$E/base_q/best" --scans 200 --sim-config $X/sim_breath_held.toml --out "$E/eval_memory"
