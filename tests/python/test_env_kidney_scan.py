"""The gymnasium env ``us/KidneyScan-v0`` over the real simulator."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import us_py  # noqa: E402  (required: make py-bindings builds it)
from us_train.envs import ENV_ID, KidneyScanEnv  # noqa: E402


@pytest.mark.parametrize("layout", ["hwc", "chw"])
def test_env_passes_the_gymnasium_checker(layout):
    env = gym.make(ENV_ID, image_layout=layout, max_steps=5)
    check_env(env.unwrapped, skip_render_check=False)
    obs, _ = env.reset(seed=0)
    assert obs["image"].shape == ((224, 224, 1) if layout == "hwc" else (1, 224, 224))
    env.close()


def test_registration_carries_the_envs_own_step_limit():
    # Wrappers and trainers read spec.max_episode_steps: it is the sim's episode limit at its
    # control rate, the same number the env truncates at.
    import tomllib

    sim = us_py.Env()
    own = round(tomllib.loads(sim.config_toml)["sim"]["max_episode_s"] * sim.control_rate_hz)
    assert gym.spec(ENV_ID).max_episode_steps == own == KidneyScanEnv().max_steps
    env = gym.make(ENV_ID)
    assert env.spec.max_episode_steps == own
    env.close()


def test_reset_follows_gymnasium_seeding_and_options():
    env = KidneyScanEnv(max_steps=5)
    o1, i1 = env.reset(seed=11)
    o2, i2 = env.reset(seed=11)
    assert i1["phantom_seed"] == i2["phantom_seed"] and 0 <= i1["phantom_seed"] < 1000
    np.testing.assert_array_equal(o1["image"], o2["image"])
    _, i3 = env.reset(seed=11, options={"phantom_seed": 1234, "start_seed": 5})
    assert (i3["phantom_seed"], i3["start_seed"]) == (1234, 5)
    _, i4 = env.reset(seed=12)
    assert (i4["phantom_seed"], i4["start_seed"]) != (i1["phantom_seed"], i1["start_seed"])


def test_step_clips_actions_and_rewards_progress():
    env = KidneyScanEnv(max_steps=6)
    env.reset(seed=3)
    obs, r, term, trunc, info = env.step(np.full(7, 1.0, np.float32))  # far out of bounds
    assert env.observation_space.contains(obs)
    assert np.all(np.abs(info["executed_action"]) <= env.action_high + 1e-9)
    assert isinstance(r, float) and not term
    # Following the sonographer earns more reward than moving away from where it points.
    env.reset(seed=4)
    toward = sum(env.step(env.sim.sonographer_action())[1] for _ in range(4))
    env.reset(seed=4)
    away = sum(env.step(-env.sim.sonographer_action())[1] for _ in range(4))
    assert toward > away
    env.reset(seed=5)
    for _ in range(6):
        *_, term, trunc, _ = env.step(np.zeros(7, np.float32))
        if term or trunc:
            break
    assert term or trunc


def test_vector_env_steps_sub_envs_in_lockstep():
    vec = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="sync", max_steps=3)
    obs, _ = vec.reset(seed=[1, 2])
    assert obs["image"].shape == (2, 224, 224, 1) and obs["wrench"].shape == (2, 6)
    obs, rew, term, trunc, _ = vec.step(np.zeros((2, 7), np.float32))
    assert rew.shape == (2,) and term.shape == (2,) and trunc.shape == (2,)
    vec.close()


def test_snapshot_restore_continues_bit_identically():
    env = us_py.Env()
    env.reset(7, 7)
    a = np.array([5e-4, -3e-4, 0, 0, 0, 0, 0], np.float64)
    snap = env.snapshot()
    o1, _ = env.step(a)
    env.restore(snap)
    o2, _ = env.step(a)
    np.testing.assert_array_equal(o1["image"], o2["image"])
    np.testing.assert_array_equal(o1["wrench"], o2["wrench"])


def test_batched_vec_env_matches_single_envs_and_autoresets_together():
    from us_train.envs import KidneyScanVecEnv

    vec = KidneyScanVecEnv(2, max_steps=3)
    obs, info = vec.reset(options={"phantom_seeds": [3, 1001], "start_seeds": [8, 9]})
    assert vec.observation_space.contains(obs)
    single = KidneyScanEnv(max_steps=3)
    s_obs, _ = single.reset(options={"phantom_seed": 1001, "start_seed": 9})
    np.testing.assert_array_equal(obs["image"][1], s_obs["image"])
    a = np.tile(np.array([4e-4, 0, 0, 0, 0, 0, 0], np.float32), (2, 1))
    for _ in range(3):
        obs, rew, term, trunc, info = vec.step(a)
        s_obs, s_rew, *_ = single.step(a[1])
        np.testing.assert_array_equal(obs["image"][1], s_obs["image"])
    assert np.all(trunc | term)  # the shared step limit ends every scan
    obs, rew, term, trunc, info = vec.step(a)  # next-step autoreset of the whole batch
    assert not term.any() and not trunc.any() and np.all(rew == 0)


def test_action_bounds_come_from_the_controller_config():
    # One source of the limits: the sim config's controller, not a second constant.
    default = KidneyScanEnv(max_steps=2)
    np.testing.assert_allclose(default.action_high[:3], 0.01)
    np.testing.assert_allclose(default.action_high[3:], 2 * np.sin(0.1 / 4), rtol=1e-6)
    tight = "[controller]\nmax_translation_m = 0.002\nmax_rotation_rad = 0.02\n"
    env = KidneyScanEnv(config_toml=tight, max_steps=2)
    np.testing.assert_allclose(env.action_high[:3], 0.002)
    np.testing.assert_allclose(env.action_high[3:], 2 * np.sin(0.02 / 4), rtol=1e-6)
    assert env.action_space.high[0] == pytest.approx(0.002)
    env.reset(seed=0)
    *_, info = env.step(np.full(7, 1.0, np.float32))
    assert np.all(np.abs(info["executed_action"]) <= env.action_high + 1e-9)
    from us_train.envs.vector import KidneyScanVecEnv

    vec = KidneyScanVecEnv(2, config_toml=tight, max_steps=2)
    np.testing.assert_array_equal(vec.action_high, env.action_high)
    assert vec.single_action_space.high[0] == pytest.approx(0.002)
