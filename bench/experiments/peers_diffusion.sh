#!/usr/bin/env bash
# Issue #17 item 2, the Diffusion Policy row: LeRobot's Diffusion Policy (lerobot 0.4.4) from
# scratch (no pretrained backbone can be downloaded here) on the demo's 300 demonstrations
# through our LeRobot export at 64 x 64, CPU-sized: a U-Net of [64, 128, 256] (the default's
# [512, 1024, 2048] ran at ~9 s per step here), 2 observation steps, a horizon of 16 samples,
# 8 executed per plan, 56 x 56 random crops, DDIM with 10 inference steps; STEPS optimizer
# steps of batch 16 (~0.67 s each on this 2-core CPU, so the default's 4,000 are about the
# wall time ACT got). Then evaluated on the demo's 200 held-out scans beside the demo run D's
# behaviour-cloned policy (the same scans; McNemar against it), and the row goes into
# docs/figures/peers.json. Needs `make demo` and `make lerobot`.
set -euo pipefail
D=${DEMO_RUN:-runs/demo/default}; E=${OUT:-runs/peers}; STEPS=${STEPS:-4000}
LR=.venv-lerobot/bin; export HF_HUB_OFFLINE=1 HF_DATASETS_OFFLINE=1
mkdir -p "$E"
[ -d "$E/lerobot-n300-64" ] || $LR/us-train export-dataset "$D/logs/demos-seed0-n300.mcap" --out "$E/lerobot-n300-64" --image-size 64
CKPT=$E/diffusion/checkpoints/last/pretrained_model
if [ ! -f "$CKPT/model.safetensors" ]; then
  /usr/bin/time -v -o "$E/diffusion_time.txt" $LR/lerobot-train --dataset.repo_id=us/kidney-scan --dataset.root="$E/lerobot-n300-64" \
    --policy.type=diffusion --policy.device=cpu --policy.push_to_hub=false --policy.pretrained_backbone_weights=null \
    --policy.down_dims=[64,128,256] --policy.horizon=16 --policy.n_action_steps=8 --policy.n_obs_steps=2 \
    --policy.crop_shape=[56,56] --policy.noise_scheduler_type=DDIM --policy.num_inference_steps=10 \
    --policy.scheduler_warmup_steps=100 \
    --steps="$STEPS" --batch_size=16 --num_workers=1 --log_freq=50 --save_freq=500 --eval_freq=0 \
    --wandb.enable=false --seed=0 --output_dir="$E/diffusion" > "$E/diffusion_train.log" 2>&1 ||
    [ -f "$CKPT/model.safetensors" ]  # stopped at a budget: its last checkpoint is evaluated
fi
echo "{\"scans\": 200, \"phantom_seed_start\": 1000, \"start_seed\": 20210, \"max_steps\": 60, \"num_envs\": 16,
 \"video_scans\": 0, \"device\": \"cpu\", \"quality_checkpoint\": \"$D/quality/best\", \"sim_config\": \"configs/demo/sim.toml\",
 \"policies\": {\"pre-trained\": \"$D/bc/best\", \"diffusion\": \"$CKPT\"}, \"out\": \"$E/eval_diffusion\"}" > "$E/eval_diffusion.json"
[ -f "$E/eval_diffusion/eval.json" ] || $LR/us-train eval --config "$E/eval_diffusion.json"
.venv/bin/python bench/experiments/peers_table.py --add "$E/eval_diffusion/eval.json" diffusion \
  "$E/diffusion_time.txt" docs/figures/peers.json
