#!/usr/bin/env bash
# Issue #17: LeRobot's Diffusion Policy as a peer on the demo's benchmark, as peers.sh does ACT
# (the same LeRobot export at 64 x 64, the same 200 held-out scans), from scratch: a CPU-sized
# UNet (down_dims 128/256/512), horizon 16, replanned every control step with 10 denoising
# steps, STEPS optimizer steps of batch 16 (a checkpoint every 100, so the run can stop at a
# wall-clock budget). Paired against the reference's behaviour cloning of peers.sh's eval.
set -euo pipefail
E=${OUT:-runs/peers}; STEPS=${STEPS:-1500}
LR=.venv-lerobot/bin; export HF_HUB_OFFLINE=1 HF_DATASETS_OFFLINE=1
if [ ! -f "$E/diffusion/checkpoints/last/pretrained_model/model.safetensors" ]; then
  /usr/bin/time -v -o "$E/diffusion_time.txt" $LR/lerobot-train --dataset.repo_id=us/kidney-scan --dataset.root="$E/lerobot-n300-64" \
    --policy.type=diffusion --policy.device=cpu --policy.push_to_hub=false --policy.pretrained_backbone_weights=null \
    --policy.use_group_norm=true --policy.down_dims=[128,256,512] --policy.crop_shape=[56,56] --policy.horizon=16 \
    --policy.n_action_steps=1 --policy.num_inference_steps=10 \
    --steps="$STEPS" --batch_size=16 --num_workers=1 --log_freq=25 --save_freq=100 --eval_freq=0 \
    --wandb.enable=false --seed=0 --output_dir="$E/diffusion" > "$E/diffusion_train.log" 2>&1 ||
    [ -f "$E/diffusion/checkpoints/last/pretrained_model/model.safetensors" ]  # stopped at a budget
fi
echo "{\"scans\": 200, \"phantom_seed_start\": 1000, \"start_seed\": 20210, \"max_steps\": 60, \"num_envs\": 16,
 \"video_scans\": 0, \"device\": \"cpu\", \"quality_checkpoint\": \"runs/demo/default/quality/best\", \"sim_config\": \"configs/demo/sim.toml\",
 \"policies\": {\"diffusion\": \"$E/diffusion/checkpoints/last/pretrained_model\"}, \"out\": \"$E/eval_diffusion\"}" > "$E/eval_diffusion.json"
[ -f "$E/eval_diffusion/eval.json" ] || $LR/us-train eval --config "$E/eval_diffusion.json"
.venv/bin/python bench/experiments/pair_evals.py "$E/eval/eval.json" pre-trained "$E/eval_diffusion/eval.json" diffusion
