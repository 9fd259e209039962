"""us_train: learn robotic ultrasound scanning from demonstrations (Deng et al. 2021)."""

import os

__version__ = "0.1.0"

# Idle OpenMP workers sleep instead of spinning. On shared CPUs (a build or a simulator
# beside training) spinning workers made CPU training ~10x slower (measured: tiny model
# 80 -> 816 samples/s on 2 busy cores). Only a default: an explicit setting wins, and it only
# takes effect when us_train is imported before torch starts its thread pool.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
