"""Behaviour cloning and the quality head train for real on small data and learn."""

from __future__ import annotations

import json

import numpy as np
import pytest

from us_train import common
from us_train.policies.deng.modeling_deng import action_mse
from us_train.train import bc, quality


@pytest.fixture(scope="module")
def bc_run(synthetic_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("bc")
    cfg = bc.BCConfig(
        data=[str(synthetic_dir)], out=str(out), model="tiny", epochs=3, batch_size=32,
        augment=True, seed=0,
    )  # fmt: skip
    return out, bc.run(cfg)


def test_bc_validation_loss_falls_below_the_zero_action_baseline(bc_run):
    out, res = bc_run
    assert res["train_samples"] == 480 and res["val_samples"] == 120  # 8:2 by episode
    assert res["initial_val_loss"] == pytest.approx(res["zero_action_val_loss"], rel=0.5)
    assert res["final_val_loss"] < 0.6 * res["zero_action_val_loss"]
    assert res["best_val_loss"] < 0.6 * res["initial_val_loss"]
    hist = json.loads((out / "history.json").read_text())
    assert [h["epoch"] for h in hist] == [1, 2, 3]
    for name in ("loss_curves.png", "actions_val_episode.png"):
        assert (out / name).stat().st_size > 10_000  # a real figure, not an empty canvas
    assert json.loads((out / "results.json").read_text())["best_epoch"] in (1, 2, 3)
    meta = common.read_meta(out / "best")
    assert sorted(meta["train_episodes"] + meta["val_episodes"]) == list(range(10))


def test_bc_resume_continues_from_the_last_epoch(bc_run, synthetic_dir):
    out, _ = bc_run
    before = common.load_model(out / "last")
    cfg = bc.BCConfig(
        data=[str(synthetic_dir)], out=str(out), model="tiny", epochs=4, batch_size=32,
        resume=True, plots=False,
    )  # fmt: skip
    res = bc.run(cfg)
    # The untrained baseline is the first run's, not a re-evaluation of the resumed weights.
    assert res["initial_val_loss"] == bc_run[1]["initial_val_loss"]
    hist = json.loads((out / "history.json").read_text())
    assert [h["epoch"] for h in hist] == [1, 2, 3, 4]
    after = common.load_model(out / "last")
    assert common.weights_hash(before) != common.weights_hash(after)
    # The normalisation statistics are those of the first run's training split.
    np.testing.assert_allclose(after.stats().action_mean, before.stats().action_mean)


def test_quality_head_beats_the_majority_class(bc_run, synthetic_dir, tmp_path):
    out, _ = bc_run
    cfg = quality.QualityConfig(
        bc_checkpoint=str(out / "best"), data=[str(synthetic_dir)], out=str(tmp_path / "q"),
        epochs=40,
    )  # fmt: skip
    res = quality.run(cfg)
    assert res["pos_weight"] > 1.0  # acceptable states are the minority
    assert res["train"]["accuracy"] > res["train"]["majority_rate"]
    assert res["best_val"]["balanced_accuracy"] > 0.75
    # The front network stayed frozen: identical to the BC checkpoint's.
    bcm = common.load_model(out / "best")
    qm = common.load_model(tmp_path / "q" / "best")
    for a, b in zip(bcm.image_branch.parameters(), qm.image_branch.parameters(), strict=True):
        assert (a == b).all()


def test_a_quality_network_trained_end_to_end_learns_with_its_own_front(
    bc_run, synthetic_dir, tmp_path
):
    out, _ = bc_run
    cfg = quality.QualityConfig(
        bc_checkpoint=str(out / "best"), data=[str(synthetic_dir)], out=str(tmp_path / "q"),
        epochs=6, batch_size=32, lr=1e-3, front_lr=1e-3, train_front=True,
    )  # fmt: skip
    res = quality.run(cfg)
    assert res["train_front"] is True
    assert res["best_val"]["balanced_accuracy"] > 0.75
    # Its front trained (no longer the policy's); the policy's action head is untouched.
    bcm = common.load_model(out / "best")
    qm = common.load_model(tmp_path / "q" / "best")
    pairs = zip(bcm.image_branch.parameters(), qm.image_branch.parameters(), strict=True)
    assert any(not (a == b).all() for a, b in pairs)
    for a, b in zip(bcm.action_head.parameters(), qm.action_head.parameters(), strict=True):
        assert (a == b).all()
    # The saved probabilities are the checkpoint's own: re-scored from disk, same accuracy.
    from us_train.data import DemoDataset, load_episodes

    meta = common.read_meta(tmp_path / "q" / "best")
    eps = load_episodes([str(synthetic_dir)])
    val = DemoDataset([eps[i] for i in meta["val_episodes"]])
    prob = quality.dataset_probs(qm, val, "cpu")
    hist = json.loads((tmp_path / "q" / "history.json").read_text())
    want = hist[meta["epoch"] - 1]["val"]["accuracy"]
    assert quality.classification_metrics(prob, val.label.numpy())["accuracy"] == want
    with pytest.raises(ValueError, match="front_lr"):
        quality.QualityConfig(front_lr=0.0)


def test_config_file_rejects_unknown_keys(tmp_path):
    p = tmp_path / "bc.toml"
    p.write_text('data = ["x"]\nepochz = 3\n')
    with pytest.raises(ValueError, match=r"unknown BCConfig keys \['epochz'\]"):
        common.load_config(bc.BCConfig, p)


def test_example_configs_parse():
    from pathlib import Path

    from us_train.train import eval as evaluate
    from us_train.train import export, post_opt

    d = Path(__file__).resolve().parents[2] / "python" / "train" / "configs"
    kinds = {
        "bc_compact": bc.BCConfig, "bc_paper": bc.BCConfig, "quality": quality.QualityConfig,
        "post_opt": post_opt.PostOptConfig, "eval": evaluate.EvalConfig,
        "export": export.ExportConfig,
    }  # fmt: skip
    for name, cls in kinds.items():
        cfg = common.load_config(cls, d / f"{name}.toml")
        assert isinstance(cfg, cls)
    assert bc.BCConfig(model="paper").model_config().image_fc == [4096, 4096]


def test_action_loss_weights_rescale_to_mean_one_and_weight_the_mse():
    import torch

    assert bc.loss_weights([]) is None
    w = bc.loss_weights([3, 3, 1, 1, 1, 1, 1])
    assert float(w.mean()) == pytest.approx(1.0)
    assert float(w[0] / w[2]) == pytest.approx(3.0)
    pred = torch.zeros(4, 7)
    target = torch.zeros(4, 7)
    target[:, 0] = 1.0  # all the error sits in dpx
    plain = float(action_mse(pred, target, None))
    assert plain == pytest.approx(1.0 / 7.0)
    assert float(action_mse(pred, target, w)) == pytest.approx(float(w[0]) / 7.0)
    for bad in ([1, 2, 3], [1, 1, 1, 1, 1, 1, -1], [0] * 7):
        with pytest.raises(ValueError, match="action_loss_weights"):
            bc.BCConfig(data=["x"], action_loss_weights=bad)


def test_huber_action_loss_is_the_mse_near_the_label_and_linear_far_from_it():
    import torch

    from us_train.train.dagger import DaggerConfig

    pred = torch.zeros(2, 7)
    target = torch.zeros(2, 7)
    target[0, 0] = 0.5  # within delta = 1: the squared error
    target[1, 1] = 10.0  # beyond: 2 * delta * (|e| - delta / 2) = 19, not 100
    per_sample = [float(action_mse(pred[i : i + 1], target[i : i + 1], None, 1.0)) for i in (0, 1)]
    assert per_sample[0] == pytest.approx(0.25 / 7.0)
    assert per_sample[1] == pytest.approx(19.0 / 7.0)
    w = bc.loss_weights([1, 4, 1, 1, 1, 1, 1])
    weighted = float(action_mse(pred[1:], target[1:], w, 1.0))
    assert weighted == pytest.approx(float(w[1]) * 19.0 / 7.0)
    with pytest.raises(ValueError, match="action_loss_huber_delta"):
        DaggerConfig(action_loss_huber_delta=-1.0)
