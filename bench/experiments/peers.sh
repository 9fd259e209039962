#!/usr/bin/env bash
# Issue #17 item 2: peers on the demo's benchmark, trained on the demo's 300 demonstrations and
# evaluated on its 200 held-out scans (phantoms 1000-1199, breathing off) beside the
# reference's behaviour cloning and post-optimization:
#   - ACT (lerobot 0.4.4) from scratch (no pretrained backbone can be downloaded), through our
#     LeRobot export at 64 x 64 (our network average-pools the 224 x 224 frame to 56 x 56
#     before its convolutions); a CPU-sized ACT (dim 256, 4 encoder layers, chunk 10,
#     replanned every control step), STEPS optimizer steps of batch 16 (a checkpoint every 100:
#     the run can be stopped at a wall-clock budget and its last checkpoint evaluated);
#   - Diffusion Policy (peers_diffusion.sh, run at the end) and every row's inference time;
#   - textbook DAgger with the ground-truth sonographer as expert, our network, as many expert
#     queries as the demo's post-optimization (3 rounds x 6 scans x 60 steps = 1,080).
# Results: see the README's peer table. Needs `make demo` and `make lerobot`.
set -euo pipefail
D=${DEMO_RUN:-runs/demo/default}; E=${OUT:-runs/peers}; STEPS=${STEPS:-1500}
LR=.venv-lerobot/bin; export HF_HUB_OFFLINE=1 HF_DATASETS_OFFLINE=1
mkdir -p "$E"
[ -d "$E/lerobot-n300-64" ] || $LR/us-train export-dataset "$D/logs/demos-seed0-n300.mcap" --out "$E/lerobot-n300-64" --image-size 64
if [ ! -f "$E/act/checkpoints/last/pretrained_model/model.safetensors" ]; then
  /usr/bin/time -v -o "$E/act_time.txt" $LR/lerobot-train --dataset.repo_id=us/kidney-scan --dataset.root="$E/lerobot-n300-64" \
    --policy.type=act --policy.device=cpu --policy.push_to_hub=false --policy.pretrained_backbone_weights=null \
    --policy.dim_model=256 --policy.dim_feedforward=1024 --policy.n_heads=8 --policy.chunk_size=10 \
    --policy.n_action_steps=1 --policy.optimizer_lr=1e-4 --policy.optimizer_lr_backbone=1e-4 \
    --steps="$STEPS" --batch_size=16 --num_workers=1 --log_freq=25 --save_freq=100 --eval_freq=0 \
    --wandb.enable=false --seed=0 --output_dir="$E/act" > "$E/act_train.log" 2>&1 ||
    [ -f "$E/act/checkpoints/last/pretrained_model/model.safetensors" ]  # stopped at a budget
fi
echo "{\"teacher\": \"sonographer\", \"rounds\": 3, \"scans_per_round\": 6, \"beta\": 0.5, \"epochs_per_round\": 2,
 \"lr\": 0.0003, \"seed\": 0, \"device\": \"cpu\", \"policy_checkpoint\": \"$D/bc/best\",
 \"demos\": [\"$D/logs/demos-seed0-n300.mcap\"], \"sim_config\": \"configs/demo/sim.toml\", \"out\": \"$E/dagger_matched\"}" > "$E/dagger_matched.json"
[ -f "$E/dagger_matched/results.json" ] || /usr/bin/time -v -o "$E/dagger_matched_time.txt" .venv/bin/us-train dagger --config "$E/dagger_matched.json"
echo "{\"scans\": 200, \"phantom_seed_start\": 1000, \"start_seed\": 20210, \"max_steps\": 60, \"num_envs\": 16,
 \"video_scans\": 0, \"device\": \"cpu\", \"quality_checkpoint\": \"$D/quality/best\", \"sim_config\": \"configs/demo/sim.toml\",
 \"policies\": {\"pre-trained\": \"$D/bc/best\", \"optimized\": \"$D/post_opt/final\",
 \"dagger (1,080 queries)\": \"$E/dagger_matched/final\", \"act\": \"$E/act/checkpoints/last/pretrained_model\"},
 \"out\": \"$E/eval\"}" > "$E/eval.json"
[ -f "$E/eval/eval.json" ] || $LR/us-train eval --config "$E/eval.json"
.venv/bin/python bench/experiments/peers_table.py "$E/eval/eval.json" "$D/timings.json" "$E/act_time.txt" docs/figures/peers.json
# The Diffusion Policy row (its own evaluation of the same scans, added to the table), then
# every row's inference time per control step.
DEMO_RUN=$D OUT=$E bench/experiments/peers_diffusion.sh
$LR/python bench/experiments/peer_inference.py docs/figures/peers.json \
  "act=$E/act/checkpoints/last/pretrained_model" \
  "diffusion=$E/diffusion/checkpoints/last/pretrained_model" tract=bench/results.json
