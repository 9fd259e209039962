"""``KidneyScanVecEnv``: a batch of kidney scans stepped together by ``us_py.VecEnv``.

``us_py.VecEnv`` steps its simulators on Rust threads (rayon), so a batch costs about one
scan's time per core instead of a Python loop over envs. It resets all simulators at once,
so the sub-envs run synchronous episodes: a sub-env whose scan has terminated (acceptable
state held for ``hold_steps``) is frozen — its further actions are replaced by zeros, its
reward is 0 and ``info["active"]`` is False — until every sub-env has terminated or the
shared step limit ``max_steps`` truncates them all; the next ``step`` then resets the whole
batch (gymnasium's next-step autoreset, applied to all sub-envs together).
Spaces, bounds and the ground-truth reward are those of :class:`KidneyScanEnv`.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector.utils import batch_space

from us_train.envs.kidney_scan import (
    ACCEPT_BONUS,
    EVAL_SEED_START,
    WRENCH_HIGH,
    action_high,
    pose_error,
)


def sized_vec_env(cache: dict[int, Any], n: int, **config: Any) -> Any:
    """A ``us_py.VecEnv`` of ``n`` envs from ``cache`` (one per size, built on first use with
    ``config``: its ``config_toml`` / ``config_path``), so that the last, shorter batch of a
    list of scans runs on envs of its own size instead of padding."""
    if n not in cache:
        import us_py

        cache[n] = us_py.VecEnv(n, **config)
    return cache[n]


class KidneyScanVecEnv(gym.vector.VectorEnv):
    """Batched ``us/KidneyScan-v0`` over ``us_py.VecEnv`` with synchronous episodes."""

    metadata = {"autoreset_mode": gym.vector.AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int,
        config_toml: str | None = None,
        config_path: str | None = None,
        *,
        max_steps: int = 60,
        hold_steps: int = 4,
        phantom_seeds: tuple[int, int] = (0, EVAL_SEED_START),
    ):
        import us_py

        if num_envs < 1:
            raise ValueError(f"num_envs = {num_envs}: expected >= 1")
        if max_steps < 1 or hold_steps < 1:
            raise ValueError(f"max_steps {max_steps} and hold_steps {hold_steps} must be >= 1")
        self.sim = us_py.VecEnv(num_envs, config_toml=config_toml, config_path=config_path)
        self.num_envs = num_envs
        self.max_steps = max_steps
        self.hold_steps = hold_steps
        self.phantom_seeds = phantom_seeds
        self.single_observation_space = gym.spaces.Dict(
            {
                "image": gym.spaces.Box(0, 255, (224, 224, 1), np.uint8),
                "orientation": gym.spaces.Box(-1.0, 1.0, (4,), np.float32),
                "wrench": gym.spaces.Box(-WRENCH_HIGH, WRENCH_HIGH, dtype=np.float32),
            }
        )
        #: The action bounds of the envs' controller (``action_high``).
        self.action_high = action_high(self.sim.config_toml)
        self.single_action_space = gym.spaces.Box(
            -self.action_high, self.action_high, dtype=np.float32
        )
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._rng = np.random.default_rng()
        self._needs_reset = True
        self._active = np.ones(num_envs, bool)
        self._held = np.zeros(num_envs, int)
        self._error = np.full(num_envs, np.nan)
        self._steps = 0

    def _observe(self, raw: dict[str, Any]) -> dict[str, np.ndarray]:
        return {
            "image": np.ascontiguousarray(np.asarray(raw["image"], np.uint8)[..., None]),
            "orientation": np.clip(np.asarray(raw["orientation"], np.float32), -1.0, 1.0),
            "wrench": np.clip(np.asarray(raw["wrench"], np.float32), -WRENCH_HIGH, WRENCH_HIGH),
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Resets every sub-env; ``options`` may give ``phantom_seeds`` / ``start_seeds`` lists."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        options = options or {}
        lo, hi = self.phantom_seeds
        phantoms = np.asarray(
            options.get("phantom_seeds", self._rng.integers(lo, hi, self.num_envs)), np.int64
        )
        starts = np.asarray(
            options.get("start_seeds", self._rng.integers(0, 2**31 - 1, self.num_envs)), np.int64
        )
        if phantoms.shape != (self.num_envs,) or starts.shape != (self.num_envs,):
            raise ValueError(f"phantom_seeds and start_seeds need {self.num_envs} entries each")
        raw = self.sim.reset([int(v) for v in phantoms], [int(v) for v in starts])
        self._needs_reset = False
        self._active[:] = True
        self._held[:] = 0
        self._steps = 0
        gt = self.sim.ground_truth()
        self._error = pose_error(gt)
        return self._observe(raw), {"phantom_seed": phantoms, "start_seed": starts}

    def step(self, actions):
        """Steps every sub-env one control period (frozen ones with a zero action)."""
        if self._needs_reset:
            obs, info = self.reset()
            zeros = np.zeros(self.num_envs)
            no = np.zeros(self.num_envs, bool)
            return obs, zeros, no, no.copy(), info
        a = np.asarray(actions, np.float64).reshape(self.num_envs, 7)
        if not np.isfinite(a).all():
            raise ValueError("actions: expected finite numbers, got NaN or infinity")
        a = np.clip(a, -self.action_high, self.action_high)
        a[~self._active] = 0.0
        raw, info = self.sim.step(a)
        self._steps += 1
        acceptable = np.asarray(info["acceptable"], bool)
        err = pose_error(info)
        reward = np.where(self._active, self._error - err + ACCEPT_BONUS * acceptable, 0.0)
        self._error = err
        self._held = np.where(acceptable & self._active, self._held + 1, 0)
        terminated = self._active & (self._held >= self.hold_steps)
        self._active &= ~terminated
        out_of_time = self._steps >= self.max_steps or bool(np.all(info["done"]))
        truncated = self._active & out_of_time
        if out_of_time or not self._active.any():
            self._needs_reset = True
        info = dict(info)
        info["active"] = self._active.copy()
        return self._observe(raw), reward.astype(np.float64), terminated, truncated, info
