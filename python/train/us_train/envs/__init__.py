"""Gymnasium environments; importing this module registers ``us/KidneyScan-v0``."""

import gymnasium as gym

from us_train.envs.kidney_scan import MAX_STEPS, KidneyScanEnv, make_vec_env
from us_train.envs.vector import KidneyScanVecEnv

ENV_ID = "us/KidneyScan-v0"

if ENV_ID not in gym.registry:
    # The env's own limit, so TimeLimit-aware wrappers and trainers see it (spec.max_episode_steps).
    gym.register(
        id=ENV_ID,
        entry_point="us_train.envs.kidney_scan:KidneyScanEnv",
        max_episode_steps=MAX_STEPS,
    )

__all__ = ["ENV_ID", "MAX_STEPS", "KidneyScanEnv", "KidneyScanVecEnv", "make_vec_env"]
