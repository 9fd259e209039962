#!/usr/bin/env bash
# Issue #13, 2026-12-17: does the memory policy scan better when it also knows how far the scan
# has gone (DengConfig.history_since_start)? The demo's memory + DAgger recipe (searching
# demonstrations of `make demo`, lag 4, direction, DAgger 3 x 64 scans with the searching
# teacher), changed only in that input; all on the demo's 200 held-out scans. Measured:
#   memory + DAgger (the demo's policy)          72.0 % [65.4-77.8]  failures: passed 11, drifted 36, short 7
#   + since start, signed ("translation")        59.0 % [52.1-65.6]  passed 46, drifted 6, short 29
#                                                 McNemar vs the demo's policy 30 / 56, p = 0.0067
#   + since start, per-axis distance ("distance") 66.0 % [59.2-72.2]  passed 19, drifted 18, short 29
#                                                 McNemar 33 / 45, p = 0.21
# Run from the repository root after `make demo` (it reads runs/demo/default); ~40 min each on 2 cores.
set -euo pipefail
D=runs/demo/default; TR=.venv/bin/us-train
for mode in translation distance; do
  E=${OUT:-runs/exp}/since_start_$mode
  mkdir -p "$E"
  echo "{\"model\": {\"history_lag\": 4, \"history_motion\": \"direction\", \"history_since_start\": \"$mode\"},
   \"epochs\": 8, \"batch_size\": 64, \"lr\": 0.001, \"val_fraction\": 0.2, \"seed\": 0, \"augment\": true,
   \"device\": \"cpu\", \"data\": [\"$D/logs/demos-seed0-n300-search.mcap\"], \"out\": \"$E/bc\", \"plots\": false}" > "$E/bc.json"
  [ -f "$E/bc/results.json" ] || $TR bc --config "$E/bc.json"
  echo "{\"teacher\": \"searching\", \"rounds\": 3, \"scans_per_round\": 64, \"beta\": 0.5, \"epochs_per_round\": 2,
   \"lr\": 0.0003, \"seed\": 0, \"device\": \"cpu\", \"policy_checkpoint\": \"$E/bc/best\",
   \"demos\": [\"$D/logs/demos-seed0-n300-search.mcap\"], \"sim_config\": \"configs/demo/sim.toml\", \"out\": \"$E/dagger\"}" > "$E/dagger.json"
  [ -f "$E/dagger/results.json" ] || $TR dagger --config "$E/dagger.json"
done
E=${OUT:-runs/exp}
echo "{\"scans\": 200, \"phantom_seed_start\": 1000, \"start_seed\": 20210, \"max_steps\": 60, \"num_envs\": 16,
 \"video_scans\": 0, \"device\": \"cpu\", \"quality_checkpoint\": \"$D/quality/best\", \"sim_config\": \"configs/demo/sim.toml\",
 \"policies\": {\"memory+dagger\": \"$D/dagger/final\", \"translation\": \"$E/since_start_translation/dagger/final\",
 \"distance\": \"$E/since_start_distance/dagger/final\"}, \"out\": \"$E/eval_since_start\"}" > "$E/eval_since_start.json"
$TR eval --config "$E/eval_since_start.json"
