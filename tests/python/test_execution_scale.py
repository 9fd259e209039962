"""The execution scale (``DengConfig.execution_scale``): a policy trained on one sample's hand
step executes that many samples' worth over one control period, in torch and in the graph."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from conftest import synthetic_episode

from us_train.data import compute_stats
from us_train.policies.deng import DengConfig, DengPolicy
from us_train.policies.deng.modeling_deng import scale_action
from us_train.rollout import PolicyRunner, executed


def _turn(angle_rad: float, axis) -> np.ndarray:
    axis = np.asarray(axis, np.float64) / np.linalg.norm(axis)
    return np.concatenate([[np.cos(angle_rad / 2)], np.sin(angle_rad / 2) * axis])


def _angle(q: np.ndarray) -> float:
    q = q / np.linalg.norm(q)
    return 2.0 * np.arctan2(np.linalg.norm(q[1:]), abs(q[0]))


def test_scale_multiplies_the_translation_and_the_rotation_angle():
    d_o = _turn(np.radians(1.0), [0.3, -1.0, 0.2])
    a = torch.tensor([[8e-4, -2e-4, 1e-5, *d_o]], dtype=torch.float64)
    out = scale_action(a, 2.5).numpy()[0]
    np.testing.assert_allclose(out[:3], 2.5 * a[0, :3].numpy(), rtol=1e-12)
    # Same axis, 2.5 times the angle (within (k^2 - 1) theta^2 / 12 = 1.3e-4 of it at a degree),
    # same norm.
    np.testing.assert_allclose(_angle(out[3:]), 2.5 * np.radians(1.0), rtol=2e-4)
    np.testing.assert_allclose(out[4:] / np.linalg.norm(out[4:]), d_o[1:] / np.linalg.norm(d_o[1:]))
    np.testing.assert_allclose(np.linalg.norm(out[3:]), 1.0, rtol=1e-12)
    # 1 / scale undoes it exactly; 1 is the identity (the very tensor).
    back = scale_action(torch.from_numpy(out[None]), 1 / 2.5).numpy()[0]
    np.testing.assert_allclose(back, a[0].numpy(), rtol=1e-12, atol=1e-15)
    assert scale_action(a, 1.0) is a


def test_a_scaled_policy_executes_k_samples_worth_and_labels_stay_one_samples():
    torch.manual_seed(0)
    ep = synthetic_episode(6, 3)
    base = DengPolicy(DengConfig.tiny())
    base.set_stats(compute_stats([ep], 3))
    base.eval()
    scaled = DengPolicy(DengConfig.from_dict({**base.config.to_dict(), "execution_scale": 2.0}))
    scaled.load_state_dict(base.state_dict())
    scaled.eval()
    obs = {k: ep[k][0] for k in ("orientation", "wrench", "position")}
    obs["image"] = ep["images"][0]
    a1, a2 = PolicyRunner(base).act(obs), PolicyRunner(scaled).act(obs)
    np.testing.assert_allclose(a2[:3], 2.0 * a1[:3], rtol=1e-6)
    want = scale_action(torch.from_numpy(np.asarray(a1)[None]), 2.0).numpy()[0]
    np.testing.assert_allclose(a2, want, rtol=1e-6, atol=1e-9)
    # A sample's action (a label) runs as the policy's own; the executed one maps back.
    np.testing.assert_allclose(executed(scaled, a1), a2, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(executed(scaled, a2, inverse=True), a1, rtol=1e-6, atol=1e-9)
    batch = np.stack([a1, a1])
    assert executed(scaled, batch).shape == (2, 7)
    assert executed(base, batch) is batch


@pytest.mark.parametrize("bad", [0.0, -1.0, 11.0, float("nan")])
def test_an_execution_scale_out_of_range_is_refused(bad):
    with pytest.raises(ValueError, match="execution_scale"):
        DengConfig(execution_scale=bad)


def test_the_rotation_can_run_at_its_own_scale(tmp_path):
    import onnxruntime as ort

    from us_train.train import export

    d_o = _turn(np.radians(1.0), [0.3, -1.0, 0.2])
    a = torch.tensor([[8e-4, -2e-4, 1e-5, *d_o]], dtype=torch.float64)
    out = scale_action(a, 2.0, 1.0).numpy()[0]
    np.testing.assert_allclose(out[:3], 2.0 * a[0, :3].numpy(), rtol=1e-12)
    np.testing.assert_array_equal(out[3:], d_o)  # the rotation as one sample's
    half = scale_action(a, 2.0, 0.5).numpy()[0]
    np.testing.assert_allclose(_angle(half[3:]), 0.5 * np.radians(1.0), rtol=2e-4)
    torch.manual_seed(0)
    ep = synthetic_episode(7, 3)
    cfg = {**DengConfig.tiny().to_dict(), "execution_scale": 2.0, "rotation_execution_scale": 1.0}
    model = DengPolicy(DengConfig.from_dict(cfg))
    model.set_stats(compute_stats([ep], 3))
    model.eval()
    assert model.config.rotation_scale == 1.0
    assert DengConfig(execution_scale=2.0).rotation_scale == 2.0
    obs = {k: ep[k][0] for k in ("orientation", "wrench", "position")}
    obs["image"] = ep["images"][0]
    act = PolicyRunner(model).act(obs)
    # Labels (one sample's) execute as the policy's own actions do, and map back.
    label = executed(model, act, inverse=True)
    np.testing.assert_allclose(label[:3], act[:3] / 2.0, rtol=1e-9)
    np.testing.assert_allclose(label[3:], act[3:], rtol=1e-9)
    np.testing.assert_allclose(executed(model, label), act, rtol=1e-9, atol=1e-12)
    # The exported graph carries both scales.
    path = export.export_model(model, "policy", tmp_path / "p.onnx")
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    feeds = {
        "image": ep["images"][:1, None].astype(np.float32),
        "orientation": ep["orientation"][:1].astype(np.float32),
        "wrench": ep["wrench"][:1].astype(np.float32),
    }
    np.testing.assert_allclose(sess.run(None, feeds)[0][0], act, rtol=1e-4, atol=1e-7)
    with pytest.raises(ValueError, match="rotation_execution_scale"):
        DengConfig(rotation_execution_scale=0.0)
