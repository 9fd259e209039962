"""Gymnasium environments; importing this module registers ``us/KidneyScan-v0``."""

import gymnasium as gym

from us_train.envs.kidney_scan import KidneyScanEnv, make_vec_env
from us_train.envs.vector import KidneyScanVecEnv

ENV_ID = "us/KidneyScan-v0"

if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="us_train.envs.kidney_scan:KidneyScanEnv")

__all__ = ["ENV_ID", "KidneyScanEnv", "KidneyScanVecEnv", "make_vec_env"]
