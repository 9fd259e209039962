#!/usr/bin/env bash
# Issue #13: does an auxiliary head that predicts where the plane lies (DengConfig.
# offset_loss_weight; privileged information at training time only, the exported graph is
# unchanged) make the demo's memory + DAgger recipe find the plane more often? Same
# demonstrations, same DAgger, same 200 held-out scans, paired against the demo's own policy.
# Results: see docs/EXPERIMENTS.md. Run from the repository root after `make demo`
# (it reads runs/demo/default); about 40 minutes on 2 cores.
set -euo pipefail
D=runs/demo/default; TR=.venv/bin/us-train
W=${WEIGHT:-1.0}
E=${OUT:-runs/exp}/offset_head_w$W
mkdir -p "$E"
echo "{\"model\": {\"history_lag\": 4, \"history_motion\": \"direction\", \"offset_loss_weight\": $W},
 \"epochs\": 8, \"batch_size\": 64, \"lr\": 0.001, \"val_fraction\": 0.2, \"seed\": 0, \"augment\": true,
 \"device\": \"cpu\", \"data\": [\"$D/logs/demos-seed0-n300-search.mcap\"], \"out\": \"$E/bc\", \"plots\": false}" > "$E/bc.json"
[ -f "$E/bc/results.json" ] || $TR bc --config "$E/bc.json"
echo "{\"teacher\": \"searching\", \"rounds\": 3, \"scans_per_round\": 64, \"beta\": 0.5, \"epochs_per_round\": 2,
 \"lr\": 0.0003, \"seed\": 0, \"device\": \"cpu\", \"policy_checkpoint\": \"$E/bc/best\",
 \"demos\": [\"$D/logs/demos-seed0-n300-search.mcap\"], \"sim_config\": \"configs/demo/sim.toml\", \"out\": \"$E/dagger\"}" > "$E/dagger.json"
[ -f "$E/dagger/results.json" ] || $TR dagger --config "$E/dagger.json"
echo "{\"scans\": 200, \"phantom_seed_start\": 1000, \"start_seed\": 20210, \"max_steps\": 60, \"num_envs\": 16,
 \"video_scans\": 0, \"device\": \"cpu\", \"quality_checkpoint\": \"$D/quality/best\", \"sim_config\": \"configs/demo/sim.toml\",
 \"policies\": {\"memory+dagger (demo)\": \"$D/dagger/final\", \"offset+dagger\": \"$E/dagger/final\",
 \"offset bc\": \"$E/bc/best\"}, \"out\": \"$E/eval\"}" > "$E/eval.json"
[ -f "$E/eval/eval.json" ] || $TR eval --config "$E/eval.json"
