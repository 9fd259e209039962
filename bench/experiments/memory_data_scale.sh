#!/usr/bin/env bash
# Issue #13 item 6 for the demo's best policy: the memory + DAgger recipe of `make demo`
# (searching demonstrations at 10 Hz, lag 4, direction; DAgger 3 x 64 scans with the searching
# teacher) trained on more demonstrations, on the demo's 200 held-out scans, paired against
# the demo's own policy (300 demonstrations). Results: see docs/EXPERIMENTS.md.
# Run from the repository root after `make demo` (it reads runs/demo/default); about an hour
# per 1,000 demonstrations on 2 cores.
set -euo pipefail
D=runs/demo/default; TR=.venv/bin/us-train
SIZES=${SIZES:-"1000"}
for n in $SIZES; do
  E=${OUT:-runs/exp}/memory_n$n
  mkdir -p "$E"
  log="$E/demos-search-n$n.mcap"
  [ -f "$log" ] || target/debug/us-runtime record --demos "$n" --seed 0 --config configs/demo/sim_search.toml --out "$log"
  echo "{\"model\": {\"history_lag\": 4, \"history_motion\": \"direction\"},
   \"epochs\": 8, \"batch_size\": 64, \"lr\": 0.001, \"val_fraction\": 0.2, \"seed\": 0, \"augment\": true,
   \"device\": \"cpu\", \"data\": [\"$log\"], \"out\": \"$E/bc\", \"plots\": false}" > "$E/bc.json"
  [ -f "$E/bc/results.json" ] || $TR bc --config "$E/bc.json"
  echo "{\"teacher\": \"searching\", \"rounds\": 3, \"scans_per_round\": 64, \"beta\": 0.5, \"epochs_per_round\": 2,
   \"lr\": 0.0003, \"seed\": 0, \"device\": \"cpu\", \"policy_checkpoint\": \"$E/bc/best\",
   \"demos\": [\"$log\"], \"sim_config\": \"configs/demo/sim.toml\", \"out\": \"$E/dagger\"}" > "$E/dagger.json"
  [ -f "$E/dagger/results.json" ] || $TR dagger --config "$E/dagger.json"
  echo "{\"scans\": 200, \"phantom_seed_start\": 1000, \"start_seed\": 20210, \"max_steps\": 60, \"num_envs\": 16,
   \"video_scans\": 0, \"device\": \"cpu\", \"quality_checkpoint\": \"$D/quality/best\", \"sim_config\": \"configs/demo/sim.toml\",
   \"policies\": {\"memory+dagger n300 (demo)\": \"$D/dagger/final\", \"memory+dagger n$n\": \"$E/dagger/final\",
   \"memory bc n$n\": \"$E/bc/best\"}, \"out\": \"$E/eval\"}" > "$E/eval.json"
  [ -f "$E/eval/eval.json" ] || $TR eval --config "$E/eval.json"
done
