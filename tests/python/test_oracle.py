"""The oracle diagnostic (issue #13 item 4): the reference's network plus the ground truth
of where the standard position lies in the probe frame."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import us_py
from conftest import SHORT_SCANS
from us_train.data import load_episodes
from us_train.data.dataset import DemoDataset
from us_train.data.oracle import plane_positions, target_in_probe
from us_train.policies.deng import DengConfig, DengPolicy
from us_train.rollout import PolicyRunner
from us_train.train import bc, export


def test_the_oracle_input_is_the_ground_truth_of_the_closed_loop():
    # Demonstrations get it from their poses and the phantom's plane; the closed loop from
    # VecEnv.ground_truth(): both must be the same quantity.
    env = us_py.Env()
    planes = plane_positions([1003, 1004])
    for phantom, start in ((1003, 5), (1004, 9)):
        obs = env.reset(phantom, start)
        want = env.ground_truth()["target_in_probe_m"]
        got = target_in_probe(obs["position"], obs["orientation"], planes[phantom])[0]
        np.testing.assert_allclose(got, want, atol=1e-6)
        assert np.linalg.norm(want) > 0.005  # a start 1-3 cm away, not the plane itself


def test_an_oracle_policy_trains_acts_on_the_truth_and_does_not_export(demo_log, tmp_path):
    cfg = {**DengConfig.tiny().to_dict(), "oracle": True}
    res = bc.run(
        bc.BCConfig(data=[demo_log], out=str(tmp_path / "bc"), model=cfg, epochs=2, batch_size=32)
    )
    assert res["best_val_loss"] < res["zero_action_val_loss"]
    eps = load_episodes(demo_log)
    ds = DemoDataset(eps[:2], plane_positions=plane_positions(e["phantom_seed"] for e in eps[:2]))
    b = ds.__getitems__([0, 1])
    assert float(b["oracle"].abs().max()) > 0.001
    from us_train import common

    model = common.load_model(tmp_path / "bc" / "best")
    sim = us_py.VecEnv(2, config_toml=SHORT_SCANS)
    obs = sim.reset([1000, 1001], [1, 2])
    runner = PolicyRunner(model)
    with pytest.raises(ValueError, match="ground truth"):
        runner.act(obs)
    a = runner.act(obs, truth=sim.ground_truth())
    assert a.shape == (2, 7) and np.isfinite(a).all()
    # The truth is read: another target gives another action.
    moved = {"target_in_probe_m": sim.ground_truth()["target_in_probe_m"] + 0.01}
    assert np.abs(runner.act(obs, truth=moved) - a).max() > 0
    with pytest.raises(ValueError, match="oracle"):
        export.export_model(model, "policy", tmp_path / "p.onnx")


def test_oracle_and_memory_do_not_mix():
    with pytest.raises(ValueError, match="oracle"):
        DengConfig(oracle=True, history_lag=2)
    model = DengPolicy(DengConfig(**{**DengConfig.tiny().to_dict(), "oracle": True}))
    img = torch.zeros(1, 1, 224, 224, dtype=torch.uint8)
    with pytest.raises(ValueError, match="oracle"):
        model(img, torch.tensor([[0.0, 1.0, 0.0, 0.0]]), torch.zeros(1, 6))
