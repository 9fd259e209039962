"""An ensemble of policies (a directory with ``ensemble.json``) in the closed loop: each member
keeps its own memory, the executed action is the mean of theirs."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from conftest import SHORT_SCANS

import us_py
from us_train import common
from us_train.policies.deng import DengConfig, DengPolicy
from us_train.rollout import PolicyRunner, load_policy, make_runner


def test_an_ensemble_executes_the_mean_of_its_members(tmp_path):
    members = []
    for seed, lag in ((0, 0), (1, 2)):  # a single frame and a memory, side by side
        torch.manual_seed(seed)
        model = DengPolicy(DengConfig(**{**DengConfig.tiny().to_dict(), "history_lag": lag}))
        common.save_model(tmp_path / f"m{seed}", model, {"kind": "test"})
        members.append(str(tmp_path / f"m{seed}"))
    (tmp_path / "ens").mkdir()
    (tmp_path / "ens" / "ensemble.json").write_text(json.dumps({"members": members}))
    ensemble = make_runner(load_policy(str(tmp_path / "ens")))
    alone = [PolicyRunner(common.load_model(m)) for m in members]
    sim = us_py.VecEnv(2, config_toml=SHORT_SCANS)
    obs = sim.reset([1000, 1001], [3, 4])
    for _ in range(4):
        a = ensemble.act(obs)
        each = [r.act(obs) for r in alone]
        np.testing.assert_allclose(a, np.mean(each, axis=0), rtol=1e-12, atol=0)
        assert np.abs(each[0] - each[1]).max() > 0  # two different members
        obs, _ = sim.step(a)
    ensemble.reset()
    assert all(m.last_inputs is None for m in ensemble.members)


@pytest.mark.parametrize(
    "spec, message",
    [
        ({"members": []}, "members = \\[\\]"),
        ({"members": ["m0"], "gain": 0}, "gain = 0;"),
        ({"members": ["m0"], "gain": "1.3"}, "gain = '1.3';"),
        ({"members": ["m0"], "gain": float("nan")}, "gain = nan;"),
        ({"members": ["m0"], "weights": [1, 2]}, "unknown keys \\['weights'\\]"),
        (["m0"], "members = None"),
    ],
)
def test_a_bad_ensemble_file_is_refused_by_name(tmp_path, spec, message):
    (tmp_path / "ensemble.json").write_text(json.dumps(spec))
    with pytest.raises(ValueError, match=f"ensemble.json: {message}.*expected"):
        load_policy(str(tmp_path))
    (tmp_path / "ensemble.json").write_text("{members: ")
    with pytest.raises(ValueError, match="not JSON"):
        load_policy(str(tmp_path))


def test_an_ensembles_digest_is_its_file_and_its_members_weights(tmp_path):
    """What `us-train eval --reuse` matches an ensemble's results by: its members and gain, not
    the evaluations written beside its file."""
    from us_train.train.eval import checkpoint_digest

    torch.manual_seed(0)
    common.save_model(tmp_path / "m0", DengPolicy(DengConfig.tiny()), {"kind": "test"})
    ens = tmp_path / "ens"
    ens.mkdir()
    (ens / "ensemble.json").write_text(json.dumps({"members": [str(tmp_path / "m0")]}))
    digest = checkpoint_digest(str(ens))
    (ens / "breathing_on").mkdir()
    (ens / "breathing_on" / "eval.json").write_text("{}")
    assert checkpoint_digest(str(ens)) == digest
    (ens / "ensemble.json").write_text(json.dumps({"members": [str(tmp_path / "m0")], "gain": 2}))
    with_gain = checkpoint_digest(str(ens))
    assert with_gain != digest
    torch.manual_seed(1)
    common.save_model(tmp_path / "m0", DengPolicy(DengConfig.tiny()), {"kind": "test"})
    assert checkpoint_digest(str(ens)) != with_gain
