#!/usr/bin/env bash
# Issue #13, 2026-12-17: searching demonstrations sampled at the 2 Hz control rate
# (bench/experiments/sim_search_2hz.toml: each demonstrated action spans the 0.5 s period it
# is executed over, so the policy moves at the hand's speed, 5x the 10 Hz actions'), 1,000 of
# them (17,171 samples, as many as 300 at 10 Hz), memory lag 2 (1 s), since-start distance;
# DAgger's teacher in the same 2 Hz simulator. On the demo's 200 held-out scans:
#   the demo's memory + DAgger (10 Hz demonstrations)   72.0 % [65.4-77.8]
#   2 Hz demonstrations, behaviour cloning alone          50.5 % [43.6-57.4]  passed it 66, short 16
#                                                         (the 10 Hz memory alone: 28.0 %)
#   the same + DAgger, 3 x 64 scans                       5.0 % [2.7-9.0]   passed it 159, median 115 mm
#                                                         policy/teacher direction cosine 0.56, 0.25, -0.07
#   its rounds 1 / 2 (100 scans; round 1 on all 200)     61.5 % [54.6-68.0] / 34 %   round 1 vs the demo's
#                                                         policy: McNemar 37 / 58, p = 0.040
#   beta held at 0.5 after round 1 (rounds 2, 3 as one-round runs from it, their labels kept)
#                                                         57.5 % [50.6-64.1] / 63.0 % [56.1-69.4]
#                                                         round 3 vs the demo's policy: 34 / 52, p = 0.066
# Run from the repository root after `make demo` (it reads runs/demo/default); ~45 min on 2 cores.
set -euo pipefail
D=runs/demo/default; E=${OUT:-runs/exp}/demos_2hz; TR=.venv/bin/us-train
X=bench/experiments/sim_search_2hz.toml
mkdir -p "$E"
[ -f "$E/search-2hz-n1000.mcap" ] || target/debug/us-runtime record --demos 1000 --seed 0 --config $X --out "$E/search-2hz-n1000.mcap"
echo "{\"model\": {\"history_lag\": 2, \"history_motion\": \"direction\", \"history_since_start\": \"distance\"},
 \"epochs\": 8, \"batch_size\": 64, \"lr\": 0.001, \"val_fraction\": 0.2, \"seed\": 0, \"augment\": true,
 \"device\": \"cpu\", \"data\": [\"$E/search-2hz-n1000.mcap\"], \"out\": \"$E/bc\", \"plots\": false}" > "$E/bc.json"
[ -f "$E/bc/results.json" ] || $TR bc --config "$E/bc.json"
echo "{\"teacher\": \"searching\", \"rounds\": 3, \"scans_per_round\": 64, \"beta\": 0.5, \"epochs_per_round\": 2,
 \"lr\": 0.0003, \"seed\": 0, \"device\": \"cpu\", \"policy_checkpoint\": \"$E/bc/best\",
 \"demos\": [\"$E/search-2hz-n1000.mcap\"], \"sim_config\": \"$X\", \"out\": \"$E/dagger\"}" > "$E/dagger.json"
[ -f "$E/dagger/results.json" ] || $TR dagger --config "$E/dagger.json"
echo "{\"scans\": 200, \"phantom_seed_start\": 1000, \"start_seed\": 20210, \"max_steps\": 60, \"num_envs\": 16,
 \"video_scans\": 0, \"device\": \"cpu\", \"quality_checkpoint\": \"$D/quality/best\", \"sim_config\": \"configs/demo/sim.toml\",
 \"policies\": {\"memory+dagger\": \"$D/dagger/final\", \"2hz+dagger\": \"$E/dagger/final\", \"2hz_bc\": \"$E/bc/best\"},
 \"out\": \"$E/eval\"}" > "$E/eval.json"
$TR eval --config "$E/eval.json"
# beta held at 0.5: rounds 2 and 3 as one-round DAgger runs from round 1, the labels so far kept.
prev=$E/dagger/rounds/01; data="\"$E/search-2hz-n1000.mcap\", \"$E/dagger/round00\""
for r in 2 3; do
  echo "{\"teacher\": \"searching\", \"rounds\": 1, \"scans_per_round\": 64, \"beta\": 0.5, \"epochs_per_round\": 2,
   \"lr\": 0.0003, \"seed\": $((r - 1)), \"device\": \"cpu\", \"policy_checkpoint\": \"$prev\", \"demos\": [$data],
   \"sim_config\": \"$X\", \"out\": \"$E/hold$r\"}" > "$E/hold$r.json"
  [ -f "$E/hold$r/results.json" ] || $TR dagger --config "$E/hold$r.json"
  prev=$E/hold$r/final; data="$data, \"$E/hold$r/round00\""
done
echo "{\"scans\": 200, \"phantom_seed_start\": 1000, \"start_seed\": 20210, \"max_steps\": 60, \"num_envs\": 16,
 \"video_scans\": 0, \"device\": \"cpu\", \"quality_checkpoint\": \"$D/quality/best\", \"sim_config\": \"configs/demo/sim.toml\",
 \"policies\": {\"round1\": \"$E/dagger/rounds/01\", \"hold2\": \"$E/hold2/final\", \"hold3\": \"$E/hold3/final\"},
 \"out\": \"$E/eval_hold\"}" > "$E/eval_hold.json"
$TR eval --config "$E/eval_hold.json"
