"""The oracle diagnostic (issue #13 item 4): the reference's network plus the ground truth
of where the standard position lies in the probe frame."""

from __future__ import annotations

import numpy as np
import onnx
import pytest
import torch
from conftest import SHORT_SCANS

import us_py
from us_train.data import load_episodes
from us_train.data.dataset import DemoDataset
from us_train.data.oracle import plane_positions, target_in_probe
from us_train.policies.deng import DengConfig, DengPolicy
from us_train.rollout import PolicyRunner
from us_train.train import bc, export
from us_train.train.distributed import DistInfo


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
        model.action(img, torch.tensor([[0.0, 1.0, 0.0, 0.0]]), torch.zeros(1, 6))


def test_the_offset_head_learns_the_plane_and_the_export_leaves_it_out(demo_log, tmp_path):
    # The auxiliary head (offset_loss_weight > 0) is trained on the ground truth of where the
    # plane lies; what is exported and run is the same graph as without it.
    cfg = {**DengConfig.tiny().to_dict(), "history_lag": 2, "offset_loss_weight": 1.0}
    res = bc.run(
        bc.BCConfig(data=[demo_log], out=str(tmp_path / "bc"), model=cfg, epochs=3, batch_size=32)
    )
    assert res["best_val_loss"] < res["zero_action_val_loss"]
    from us_train import common

    model = common.load_model(tmp_path / "bc" / "best")
    assert model.offset_head is not None
    eps = load_episodes(demo_log)
    planes = plane_positions(e["phantom_seed"] for e in eps)
    ds = DemoDataset(eps, history_lag=2, plane_positions=planes)
    rec = bc.evaluate_policy(model, ds, torch.device("cpu"))
    # Better than guessing the plane under the probe (the head starts near zero): the RMS of
    # the truth is what a zero guess scores.
    truth_rms = ds.oracle.double().pow(2).mean(0).sqrt()
    assert np.all(np.asarray(rec["offset_rmse_m"]) < truth_rms.numpy())
    plain = DengPolicy(DengConfig(**{**cfg, "offset_loss_weight": 0.0}))
    with_head = export.export_model(model, "policy", tmp_path / "head.onnx")
    without = export.export_model(plain, "policy", tmp_path / "plain.onnx")
    a, b = onnx.load(str(with_head)), onnx.load(str(without))
    assert [i.name for i in a.graph.input] == [i.name for i in b.graph.input]
    assert [o.name for o in a.graph.output] == [o.name for o in b.graph.output]
    assert not any("offset_head" in init.name for init in a.graph.initializer)


def test_the_offset_head_needs_the_plane_and_a_sane_weight(demo_log):
    model = DengPolicy(DengConfig(**{**DengConfig.tiny().to_dict(), "offset_loss_weight": 0.5}))
    eps = load_episodes(demo_log)[:2]
    with pytest.raises(ValueError, match="plane_positions"):
        bc.train_epochs(
            model, DemoDataset(eps), None, epochs=1, batch_size=8, lr=1e-3, seed=0,
            info=DistInfo(device=torch.device("cpu")),
        )  # fmt: skip
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="offset_loss_weight"):
            DengConfig(offset_loss_weight=bad)
    with pytest.raises(ValueError, match="offset_loss_weight"):
        DengConfig(oracle=True, offset_loss_weight=1.0)
