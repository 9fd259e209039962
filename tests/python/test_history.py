"""The policy's memory: previous frame and motion in the probe frame, the same in the
demonstrations' samples and in the closed loop."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from conftest import synthetic_episode
from us_train.data import DemoDataset, compute_stats
from us_train.data.history import episode_history, motion_in_probe, previous_index
from us_train.policies.deng import DengConfig, DengPolicy
from us_train.rollout import PolicyRunner

#: A probe pointing straight down: a half turn about base x ([w,x,y,z]).
DOWN = np.array([0.0, 1.0, 0.0, 0.0])


def test_motion_is_expressed_in_the_probe_frame():
    # Pointing down, probe +y is base -y and probe +z is base -z.
    m = motion_in_probe([0, 0, 0], DOWN, [0, -0.002, 0], DOWN)
    np.testing.assert_allclose(m[0], [0, 0.002, 0, 0, 0, 0], atol=1e-9)
    # A 0.1 rad turn about the probe's own beam (+z).
    turn = np.array([np.cos(0.05), 0, 0, np.sin(0.05)])
    q_now = np.array(
        [
            DOWN[0] * turn[0] - DOWN[1:] @ turn[1:],
            *(DOWN[0] * turn[1:] + turn[0] * DOWN[1:] + np.cross(DOWN[1:], turn[1:])),
        ]
    )
    m = motion_in_probe([0, 0, 0], DOWN, [0, 0, 0], q_now)
    np.testing.assert_allclose(m[0, 3:], [0, 0, 0.1], atol=1e-6)
    # Either quaternion sign is the same orientation.
    np.testing.assert_allclose(motion_in_probe([0, 0, 0], -DOWN, [0, 0, 0], q_now), m, atol=1e-6)


def test_previous_index_clamps_at_the_start():
    np.testing.assert_array_equal(previous_index(5, 2), [0, 0, 0, 1, 2])
    np.testing.assert_array_equal(previous_index(3, 0), [0, 1, 2])


def test_dataset_pairs_each_frame_with_the_one_lag_samples_before():
    eps = [synthetic_episode(1, 12), synthetic_episode(2, 9)]
    ds = DemoDataset(eps, history_lag=3)
    b = ds.__getitems__([0, 5, 12, 16])
    np.testing.assert_array_equal(b["prev_image"][1, 0].numpy(), eps[0]["images"][2])
    # Episode boundaries: the second episode's first frames pair with its own first frame.
    np.testing.assert_array_equal(b["prev_image"][2, 0].numpy(), eps[1]["images"][0])
    np.testing.assert_array_equal(b["prev_image"][3, 0].numpy(), eps[1]["images"][1])
    _, motion = episode_history(eps[0], 3)
    np.testing.assert_allclose(b["motion"][1].numpy(), motion[5])
    assert float(b["motion"][0].abs().max()) == 0.0


def test_the_runner_feeds_the_closed_loop_what_the_dataset_feeds_training():
    ep = synthetic_episode(4, 10)
    model = DengPolicy(DengConfig(**{**DengConfig.tiny().to_dict(), "history_lag": 2}))
    model.set_stats(compute_stats([ep], 2))
    runner = PolicyRunner(model)
    runner.reset()
    prev, motion = episode_history(ep, 2)
    for i in range(len(ep["images"])):
        obs = {k: ep[k][i] for k in ("orientation", "wrench", "position")}
        obs["image"] = ep["images"][i]
        runner.act(obs)
        pi, m = runner.last_inputs
        np.testing.assert_array_equal(pi[0], ep["images"][prev[i]])
        np.testing.assert_allclose(m[0], motion[i], atol=1e-6)
    # And the action is the model's on those inputs, as in training.
    with torch.no_grad():
        model.eval()
        want = model(
            torch.from_numpy(ep["images"][-1:]).unsqueeze(1),
            torch.as_tensor(ep["orientation"][-1:], dtype=torch.float32),
            torch.as_tensor(ep["wrench"][-1:], dtype=torch.float32),
            torch.from_numpy(ep["images"][prev[-1:]]).unsqueeze(1),
            torch.from_numpy(motion[-1:]),
        ).numpy()[0]
    runner.reset()
    for i in range(len(ep["images"])):
        obs = {k: ep[k][i] for k in ("orientation", "wrench", "position")}
        obs["image"] = ep["images"][i]
        got = runner.act(obs)
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-7)


def test_a_policy_with_memory_needs_its_history_and_keeps_the_quality_head():
    model = DengPolicy(DengConfig(**{**DengConfig.tiny().to_dict(), "history_lag": 3}))
    img = torch.zeros(2, 1, 224, 224, dtype=torch.uint8)
    o = torch.tensor([[0.0, 1.0, 0.0, 0.0]] * 2)
    w = torch.zeros(2, 6)
    with pytest.raises(ValueError, match="history_lag = 3"):
        model(img, o, w)
    assert model(img, o, w, img, torch.zeros(2, 6)).shape == (2, 7)
    # q(s) reads the reference's single frame: the memory is the action head's.
    assert model.quality(img, o, w).shape == (2, 1)
    plain = DengPolicy(DengConfig.tiny())
    assert model.num_parameters("quality") == plain.num_parameters("quality")
    assert model.num_parameters("policy") > plain.num_parameters("policy")


def test_export_refuses_a_policy_with_memory(tmp_path):
    from us_train.train import export

    model = DengPolicy(DengConfig(**{**DengConfig.tiny().to_dict(), "history_lag": 1}))
    with pytest.raises(NotImplementedError, match="history_lag = 1"):
        export.export_model(model, "policy", tmp_path / "p.onnx")
    # Its quality head reads one frame, as the contract has it.
    assert export.export_model(model, "quality", tmp_path / "q.onnx").stat().st_size > 1000


def test_a_direction_memory_sees_which_way_the_probe_went_not_how_fast():
    torch.manual_seed(0)
    cfg = DengConfig.tiny()
    cfg.history_lag, cfg.history_motion = 2, "direction"
    model = DengPolicy(DengConfig.from_dict(cfg.to_dict())).eval()
    img = torch.zeros(2, 1, 224, 224, dtype=torch.uint8)
    slow = torch.tensor([[0.004, -0.004, 0.0, 0.0, 0.0, 0.0]] * 2)
    with torch.no_grad():
        f_slow = model.history_features(img, img, slow)
        f_fast = model.history_features(img, img, 3 * slow)
        f_back = model.history_features(img, img, -slow)
        # The rotation part is not read at all.
        f_turn = model.history_features(img, img, slow + torch.tensor([0, 0, 0, 0.1, 0.2, 0.3]))
    # 4 mm and 12 mm of motion both saturate the direction input (tanh(8) vs tanh(24)).
    torch.testing.assert_close(f_slow, f_fast, atol=1e-5, rtol=0)
    torch.testing.assert_close(f_slow, f_turn)
    assert not torch.allclose(f_slow, f_back)
    with pytest.raises(ValueError, match="history_motion"):
        DengConfig(history_lag=2, history_motion="speed")
