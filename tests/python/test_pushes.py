"""DAgger's pushes (DART's noise injection): what a push does to the real simulator's probe,
how scans are drawn for it, and that DAgger's rollouts execute it."""

from __future__ import annotations

import numpy as np
import pytest

import us_py
from us_train.train.pushes import Push, Pushes, plan, push_action, pushed_actions


def _rotation(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


@pytest.mark.parametrize("heading, tilt_axis", [(np.pi / 2, 0.0), (0.3, 2.0)])
def test_a_push_moves_the_real_probe_by_its_translation_and_tilt(heading, tilt_axis):
    sim = us_py.VecEnv(1)
    obs = sim.reset([5], [7])
    p0, q0 = np.asarray(obs["position"][0]), np.asarray(obs["orientation"][0])
    push = Push(start=0, steps=4, translation_m=0.008, heading_rad=heading,
                tilt_rad=np.radians(4.0), tilt_axis_rad=tilt_axis)  # fmt: skip
    for _ in range(push.steps):
        obs, _ = sim.step(push_action(push, np.asarray(obs["orientation"][0]))[None])
    for _ in range(2):  # the controller settles on the last target
        obs, _ = sim.step(np.zeros((1, 7)))
    p1, q1 = np.asarray(obs["position"][0]), np.asarray(obs["orientation"][0])
    moved = _rotation(q0).T @ (p1 - p0)  # in the probe frame at the start
    # Across the beam it went the push's way; along the beam the force loop owns the motion.
    np.testing.assert_allclose(moved[:2], 0.008 * np.array([np.cos(heading), np.sin(heading)]),
                               atol=5e-4)  # fmt: skip
    rel = _rotation(q0).T @ _rotation(q1)
    angle = np.degrees(np.arccos(np.clip((np.trace(rel) - 1) / 2, -1, 1)))
    assert angle == pytest.approx(4.0, abs=0.1)
    # A tilt: about an axis across the beam, the one the push names.
    axis = np.array([rel[2, 1] - rel[1, 2], rel[0, 2] - rel[2, 0], rel[1, 0] - rel[0, 1]])
    axis /= np.linalg.norm(axis)
    np.testing.assert_allclose(axis, [np.cos(tilt_axis), np.sin(tilt_axis), 0.0], atol=0.02)


def test_the_plan_pushes_its_share_within_the_sizes_and_draws_nothing_when_off():
    rng = np.random.default_rng(0)
    assert plan(Pushes(), 5, rng) == [None] * 5
    assert rng.random() == np.random.default_rng(0).random()  # nothing was drawn
    cfg = Pushes(share=0.5, translation_m=0.02, tilt_rad=0.1, steps=3, latest_start=10)
    plans = plan(cfg, 2000, np.random.default_rng(1))
    pushed = [p for p in plans if p is not None]
    assert 0.45 < len(pushed) / len(plans) < 0.55
    assert all(0 <= p.start < 10 and p.steps == 3 for p in pushed)
    largest = max(p.translation_m for p in pushed)
    assert 0.019 < largest <= 0.02
    assert max(p.tilt_rad for p in pushed) <= 0.1
    mask, actions = pushed_actions(plans[:4], pushed[0].start, np.tile([1.0, 0, 0, 0], (4, 1)))
    assert not np.any(actions[~mask]) and mask.sum() >= 1
    for bad in (dict(share=1.5), dict(translation_m=-0.01), dict(steps=0)):
        with pytest.raises(ValueError, match="expected"):
            Pushes(**bad)


def test_dagger_rollouts_execute_the_push_and_label_it_with_the_teacher():
    from us_train.policies.deng import DengConfig, DengPolicy
    from us_train.rollout import executed
    from us_train.train.dagger import DaggerConfig, rollout_batch

    with pytest.raises(ValueError, match="DaggerConfig.push_"):
        DaggerConfig(push_share=2.0)
    policy = DengPolicy(DengConfig.tiny()).eval()
    scans = [(3, 11), (4, 12)]
    push = Push(start=2, steps=3, translation_m=0.006, heading_rad=0.7, tilt_rad=0.05,
                tilt_axis_rad=1.0)  # fmt: skip
    # beta = 1: the teacher executes every step the push does not.
    eps, stats = rollout_batch(us_py.VecEnv(2), policy, "searching", scans, 8, 1.0,
                               np.random.default_rng(0), [push, None])  # fmt: skip
    assert [s["pushed"] for s in stats] == [True, False]
    # The same scans replayed by hand: the push's steps, the teacher's otherwise.
    sim = us_py.VecEnv(2)
    obs = sim.reset([3, 4], [11, 12])
    for t in range(8):
        teacher = np.asarray(sim.teacher_actions())
        for j in range(2):
            np.testing.assert_allclose(eps[j]["position"][t], obs["position"][j], atol=1e-12)
            np.testing.assert_allclose(eps[j]["action"][t], teacher[j], atol=1e-12)
        act = executed(policy, teacher)
        if push.start <= t < push.start + push.steps:
            act[0] = push_action(push, np.asarray(obs["orientation"][0]))
        obs, _ = sim.step(act)
    unpushed, _ = rollout_batch(us_py.VecEnv(1), policy, "searching", scans[:1], 8, 1.0,
                                np.random.default_rng(0))  # fmt: skip
    assert np.linalg.norm(unpushed[0]["position"][-1] - eps[0]["position"][-1]) > 3e-3
