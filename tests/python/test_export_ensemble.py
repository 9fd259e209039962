"""An ensemble of policies with memory exported as one ONNX graph (us_train.train.export_ensemble):
it steps like us_train.rollout.EnsembleRunner, each member on its own memory."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from conftest import onnx_scan, runner_scan, synthetic_episode

from us_train import common
from us_train.data import compute_stats
from us_train.policies.deng import DengConfig, DengPolicy
from us_train.rollout import ENSEMBLE_FILE, PolicyRunner, load_policy, make_runner
from us_train.train import export


def memory_policy(seed: int, ep: dict, **cfg) -> DengPolicy:
    """A tiny untrained policy with memory, the episode's statistics."""
    torch.manual_seed(seed)
    config = {**DengConfig.tiny().to_dict(), "history_motion": "full", **cfg}
    model = DengPolicy(DengConfig(**config))
    model.set_stats(compute_stats([ep], config["history_lag"]))
    return model.eval()


@pytest.fixture(scope="module")
def ensemble_dir(tmp_path_factory):
    """Two members that differ in memory (lag 3; lag 2 with the since-start translation)."""
    ep = synthetic_episode(5, 9)
    root = tmp_path_factory.mktemp("ensemble")
    members = [
        memory_policy(0, ep, history_lag=3),
        memory_policy(1, ep, history_lag=2, history_since_start="translation"),
    ]
    for i, m in enumerate(members):
        common.save_model(root / f"m{i}", m)
    spec = {"members": [str(root / "m0"), str(root / "m1")]}
    for name, extra in (("ens", {}), ("ens_gain", {"gain": 1.3})):
        (root / name).mkdir()
        (root / name / ENSEMBLE_FILE).write_text(json.dumps({**spec, **extra}))
    return root, ep


def export_and_scan(root, name: str, ep: dict, out) -> tuple[dict, dict, np.ndarray, dict]:
    """Ensemble ``name`` exported into ``out`` (its quality graph member 0's), and its graph
    stepped through the scan ``ep`` from reset: (export.run's results, the policy sidecar, the
    actions, the state after the scan)."""
    import onnxruntime as ort

    res = export.run(
        export.ExportConfig(
            policy_checkpoint=str(root / name), quality_checkpoint=str(root / "m0"),
            out=str(out), image_dtype="uint8",
        )
    )  # fmt: skip
    meta = json.loads((out / "policy.json").read_text())
    sess = ort.InferenceSession(str(out / "policy.onnx"))
    assert [i.name for i in sess.get_inputs()] == [i["name"] for i in meta["inputs"]]
    reset = {s["input"]: np.zeros([1, *s["shape"][1:]], s["dtype"]) for s in meta["state"]}
    return res, meta, *onnx_scan(sess, ep, reset)


def test_an_exported_ensemble_steps_like_the_ensemble_runner(ensemble_dir, tmp_path):
    root, ep = ensemble_dir
    res, meta, got, state = export_and_scan(root, "ens", ep, tmp_path / "models")
    assert res["policy"]["max_abs_diff"] < 1e-4
    names = [s["input"] for s in meta["state"]]
    assert names[:4] == ["m0_memory_images", "m0_memory_positions", "m0_memory_orientations",
                         "m0_memory_steps"]  # fmt: skip
    assert names[4:] == ["m1_" + n for n in ("memory_images", "memory_positions",
                         "memory_orientations", "memory_steps", "memory_start_position",
                         "memory_start_orientation")]  # fmt: skip
    assert meta["state"][0]["shape"] == ["N", 3, 224, 224]  # each member its own lag
    assert meta["state"][4]["shape"] == ["N", 2, 224, 224]
    assert [i["name"] for i in meta["inputs"]] == [*export.INPUT_NAMES, "position", *names]
    assert (tmp_path / "models" / "quality.json").is_file()
    # Stepped through a scan on its own state, the graph gives the runner's mean action.
    want = runner_scan(make_runner(load_policy(str(root / "ens"))), ep)
    np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-4, atol=1e-6)
    # Each member's memory moves on its own: the lag-3 member holds three frames.
    np.testing.assert_array_equal(state["m0_memory_images"][0, -1], ep["images"][-1])
    np.testing.assert_array_equal(state["m1_memory_start_position"][0], ep["position"][0])
    # The mean differs from either member's action (both count).
    alone = [runner_scan(PolicyRunner(m), ep)[-1] for m in load_policy(str(root / "ens")).members]
    assert all(np.abs(got[-1] - a).max() > 1e-9 for a in alone)


def test_an_ensemble_that_cannot_be_one_graph_is_refused_by_name(ensemble_dir, tmp_path):
    from us_train.train import export_ensemble

    root, ep = ensemble_dir
    with pytest.raises(ValueError, match="give quality_checkpoint"):
        export.run(export.ExportConfig(policy_checkpoint=str(root / "ens"), out=str(tmp_path)))
    stateless = memory_policy(2, ep, history_lag=0)
    members = load_policy(str(root / "ens")).members
    with pytest.raises(ValueError, match="member 1 has history_lag = 0"):
        export_ensemble.check_members([members[0], stateless])
    faster = memory_policy(3, ep, history_lag=2, execution_scale=2.0)
    with pytest.raises(ValueError, match="member 1 has execution_scale = 2.0, member 0 1.0"):
        export_ensemble.check_members([members[0], faster])
    with pytest.raises(ValueError, match="no members"):
        export_ensemble.check_members([])
    assert export_ensemble.check_members(members[:1]) == members[:1]  # a policy with a gain


def test_an_ensembles_gain_scales_its_mean_action_in_python_and_in_the_graph(
    ensemble_dir, tmp_path
):
    root, ep = ensemble_dir
    plain = np.asarray(runner_scan(make_runner(load_policy(str(root / "ens"))), ep))
    scaled = np.asarray(runner_scan(make_runner(load_policy(str(root / "ens_gain"))), ep))
    # The members' memories read the scan's recorded states, so only the action is scaled.
    np.testing.assert_allclose(scaled, 1.3 * plain, rtol=1e-6, atol=1e-9)
    assert np.abs(plain).max() > 1e-4  # m: not a zero action scaled
    res, meta, got, _ = export_and_scan(root, "ens_gain", ep, tmp_path / "models")
    assert res["policy"]["max_abs_diff"] < 1e-4
    assert meta["ensemble_gain"] == 1.3 and meta["outputs"][0]["meaning"].startswith("1.3 x ")
    np.testing.assert_allclose(np.asarray(got), scaled, rtol=1e-4, atol=1e-6)
