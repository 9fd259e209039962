"""``us/KidneyScan-v0``: the kidney standard-plane search as a gymnasium environment.

Wraps ``us_py.Env`` (the Rust simulator: phantom, contact, B-mode image, force-limited
controller). One ``step`` executes one action over one control period (default 2 Hz).

Observation (Dict):
    image        Box uint8 (224, 224, 1) ("hwc", default) or (1, 224, 224) ("chw")
    orientation  Box float32 (4,) in [-1, 1]: [w, x, y, z] probe in base, w >= 0
    wrench       Box float32 (6,): [fx, fy, fz, tx, ty, tz] on the probe in ft_sensor, N, N m;
                 bounded at +-200 N and +-20 N m (ten times the controller's 20 N hard limit,
                 at a 0.1 m lever), values beyond are clipped
Position is hidden from the policy, as in the reference method.

Action: Box float32 (7,) [dpx, dpy, dpz, dow, dox, doy, doz], the per-sample pose change of
the reference method. Bounds, from the env's own config (``action_high``): |dp| <=
``controller.max_translation_m`` per axis (0.01 m by default) and |dO| <= 2 sin(theta / 4) per
component for theta = ``controller.max_rotation_rad`` (a rotation by theta moves a unit
quaternion by that chord; 0.05 for the default 0.1 rad). Actions outside the bounds are
clipped here; the controller clamps further and counts it.

Reward (``reward=``):
    "ground_truth" (default): progress towards the standard plane,
        r = e(s) - e(s') + 0.1 * acceptable(s'),  e = distance_m / 0.01 + angle_rad / 0.1,
        i.e. one unit per centimetre or per 0.1 rad of error removed, plus a small bonus
        for every step spent in an acceptable state.
    "quality": the reference method's r(s, a) = q(s') - q(s) from a trained state-quality
        checkpoint (``quality_checkpoint=``).
Termination: the state has been acceptable for ``hold_steps`` consecutive steps.
Truncation: ``max_steps`` steps, or the simulator's own episode limit (info "done").
Seeding: ``reset(seed=...)`` seeds ``self.np_random``, which draws the phantom seed (training
range [0, 1000) unless ``options={"phantom_seed": ...}``) and the start-pose seed (unless
``options={"start_seed": ...}``).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from us_train import common

#: Observation bounds of the wrench: forces (N), torques (N m).
WRENCH_HIGH = np.array([200.0] * 3 + [20.0] * 3, dtype=np.float32)
#: Normalisers of the ground-truth error: 1 cm of distance, 0.1 rad of angle.
DISTANCE_SCALE_M = 0.01
ANGLE_SCALE_RAD = 0.1
#: Reward per step spent in an acceptable state (ground-truth reward).
ACCEPT_BONUS = 0.1
#: Phantom seeds >= this are reserved for evaluation (the simulator's boundary).
EVAL_SEED_START = common.EVALUATION_SEED_START
#: The env's own step limit by default: the sim's episode limit (``sim.max_episode_s`` = 30 s)
#: at its control rate (``sim.control_rate_hz`` = 2 Hz), configs/sim.toml.
MAX_STEPS = 60


def pose_error(gt: dict[str, Any]) -> np.ndarray | float:
    """The ground-truth reward's error e of ``ground_truth()`` (one env: a float; a batch: an
    array): one unit per ``DISTANCE_SCALE_M`` of distance and per ``ANGLE_SCALE_RAD`` of angle."""
    e = (
        np.asarray(gt["distance_m"], np.float64) / DISTANCE_SCALE_M
        + np.asarray(gt["angle_rad"], np.float64) / ANGLE_SCALE_RAD
    )
    return float(e) if e.ndim == 0 else e


def action_high(config_toml: str) -> np.ndarray:
    """Per-component action bounds (7,) of a simulator config (TOML text, as
    ``us_py.Env.config_toml``): 3 x translation (m), 4 x quaternion change (see the module)."""
    controller = common.tomllib.loads(config_toml)["controller"]
    dp = float(controller["max_translation_m"])
    d_o = 2.0 * np.sin(float(controller["max_rotation_rad"]) / 4.0)
    return np.array([dp] * 3 + [d_o] * 4, dtype=np.float32)


class KidneyScanEnv(gym.Env):
    """Gymnasium env over ``us_py.Env``; see the module docs for spaces, reward and ends."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(
        self,
        config_toml: str | None = None,
        config_path: str | None = None,
        *,
        image_layout: str = "hwc",
        reward: str = "ground_truth",
        quality_checkpoint: str | None = None,
        max_steps: int = MAX_STEPS,
        hold_steps: int = 4,
        phantom_seeds: tuple[int, int] = (0, EVAL_SEED_START),
        render_mode: str | None = None,
    ):
        import us_py

        if image_layout not in ("hwc", "chw"):
            raise ValueError(f"image_layout = {image_layout!r}: expected 'hwc' or 'chw'")
        if reward not in ("ground_truth", "quality"):
            raise ValueError(f"reward = {reward!r}: expected 'ground_truth' or 'quality'")
        if reward == "quality" and not quality_checkpoint:
            raise ValueError("reward = 'quality' needs quality_checkpoint (a us-train checkpoint)")
        if max_steps < 1 or hold_steps < 1:
            raise ValueError(f"max_steps {max_steps} and hold_steps {hold_steps} must be >= 1")
        if not 0 <= phantom_seeds[0] < phantom_seeds[1]:
            raise ValueError(f"phantom_seeds = {phantom_seeds}: expected 0 <= lo < hi")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode = {render_mode!r}: expected None or 'rgb_array'")
        self.sim = us_py.Env(config_toml=config_toml, config_path=config_path)
        self.image_layout = image_layout
        self.reward_kind = reward
        self.max_steps = max_steps
        self.hold_steps = hold_steps
        self.phantom_seeds = phantom_seeds
        self.render_mode = render_mode
        self._quality = None
        if quality_checkpoint:
            from us_train.common import load_model

            self._quality = load_model(quality_checkpoint)
        shape = (224, 224, 1) if image_layout == "hwc" else (1, 224, 224)
        self.observation_space = spaces.Dict(
            {
                "image": spaces.Box(0, 255, shape, np.uint8),
                "orientation": spaces.Box(-1.0, 1.0, (4,), np.float32),
                "wrench": spaces.Box(-WRENCH_HIGH, WRENCH_HIGH, dtype=np.float32),
            }
        )
        #: The action bounds of this env's controller (``action_high``).
        self.action_high = action_high(self.sim.config_toml)
        self.action_space = spaces.Box(-self.action_high, self.action_high, dtype=np.float32)
        self._raw: dict[str, Any] | None = None
        self._steps = 0
        self._held = 0
        self._error = 0.0
        self._q = 0.0

    def _observe(self, raw: dict[str, Any]) -> dict[str, np.ndarray]:
        img = np.asarray(raw["image"], dtype=np.uint8)
        img = img[:, :, None] if self.image_layout == "hwc" else img[None]
        return {
            "image": np.ascontiguousarray(img),
            "orientation": np.clip(np.asarray(raw["orientation"], np.float32), -1.0, 1.0),
            "wrench": np.clip(np.asarray(raw["wrench"], np.float32), -WRENCH_HIGH, WRENCH_HIGH),
        }

    def _quality_of(self, raw: dict[str, Any]) -> float:
        from us_train.rollout import quality_of

        return float(quality_of(self._quality, raw))

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Starts a scan; see the module docs for how seeds are drawn."""
        super().reset(seed=seed)
        options = options or {}
        lo, hi = self.phantom_seeds
        phantom = int(options.get("phantom_seed", self.np_random.integers(lo, hi)))
        start = int(options.get("start_seed", self.np_random.integers(0, 2**31 - 1)))
        self._raw = self.sim.reset(phantom, start)
        self._steps = 0
        self._held = 0
        gt = self.sim.ground_truth()
        self._error = pose_error(gt)
        info = {"phantom_seed": phantom, "start_seed": start, **gt}
        if self._quality is not None:
            self._q = self._quality_of(self._raw)
            info["quality"] = self._q
        return self._observe(self._raw), info

    def step(self, action):
        """Executes one action over one control period."""
        if self._raw is None:
            raise RuntimeError("KidneyScanEnv.step called before reset")
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (7,) or not np.isfinite(a).all():
            raise ValueError(f"action: expected 7 finite numbers, got {np.asarray(action)!r}")
        a = np.clip(a, -self.action_high, self.action_high)
        self._raw, info = self.sim.step(a)
        self._steps += 1
        acceptable = bool(info["acceptable"])
        self._held = self._held + 1 if acceptable else 0
        err = pose_error(info)
        info = dict(info)
        if self._quality is not None:
            q = self._quality_of(self._raw)
            info["quality"] = q
        if self.reward_kind == "quality":
            reward = q - self._q
        else:
            reward = self._error - err + ACCEPT_BONUS * acceptable
        self._error = err
        if self._quality is not None:
            self._q = q
        terminated = self._held >= self.hold_steps
        truncated = not terminated and (self._steps >= self.max_steps or bool(info["done"]))
        return self._observe(self._raw), float(reward), terminated, truncated, info

    def render(self):
        """The current B-mode frame as RGB (224, 224, 3) uint8."""
        if self._raw is None:
            return None
        return np.repeat(np.asarray(self._raw["image"], np.uint8)[:, :, None], 3, axis=2)

    def close(self):
        """Releases the simulator."""
        self._raw = None


def make_vec_env(num_envs: int, **kwargs) -> gym.vector.SyncVectorEnv:
    """``num_envs`` KidneyScanEnv in a gymnasium SyncVectorEnv (autoreset per sub-env)."""
    if num_envs < 1:
        raise ValueError(f"num_envs = {num_envs}: expected >= 1")
    return gym.vector.SyncVectorEnv([lambda: KidneyScanEnv(**kwargs) for _ in range(num_envs)])
