"""The three-branch Deng network: structure, sizes, in-graph normalisation."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from us_train.policies.deng import DengConfig, DengPolicy, NormStats


def _stats() -> NormStats:
    return NormStats(
        image_mean=0.3,
        image_std=0.2,
        orientation_mean=[0.9, 0.1, -0.2, 0.05],
        orientation_std=[0.05, 0.1, 0.1, 0.02],
        wrench_mean=[0.1, -0.2, 8.0, 0.0, 0.01, 0.0],
        wrench_std=[0.5, 0.5, 2.0, 0.01, 0.02, 0.01],
        action_mean=[1e-4, -2e-4, 0.0, 0.0, 1e-4, 0.0, 0.0],
        action_std=[5e-4, 5e-4, 2e-4, 1e-4, 3e-4, 3e-4, 2e-4],
    )


def test_three_branches_of_128_features_concatenate_to_384():
    m = DengPolicy(DengConfig.tiny(), _stats()).eval()
    img = torch.randint(0, 256, (3, 1, 224, 224), dtype=torch.uint8)
    o, w = torch.randn(3, 4), torch.randn(3, 6)
    f = m.features(img, o, w)
    assert f.shape == (3, 384)
    assert m.image_branch(torch.zeros(1, 1, 224, 224)).shape == (1, 128)
    assert m.orientation_branch(o).shape == (3, 128) and m.wrench_branch(w).shape == (3, 128)
    assert m.action(img, o, w).shape == (3, 7)
    q = m.quality(img, o, w)
    assert q.shape == (3, 1) and torch.all((q >= 0) & (q <= 1))


def test_parameter_counts_of_presets():
    compact = DengPolicy(DengConfig.compact())
    assert 3e5 < compact.num_parameters() < 2e6
    assert compact.num_parameters() == compact.num_parameters("policy") + compact.num_parameters(
        "quality"
    ) - compact.num_parameters("front")
    paper = DengPolicy(DengConfig.paper())
    # Same order as the reference network's 127,424,519 parameters.
    assert 1.0e8 < paper.num_parameters() < 1.6e8


def test_normalisation_lives_in_the_module():
    st = _stats()
    m = DengPolicy(DengConfig.tiny(), st).eval()
    img = torch.randint(0, 256, (2, 1, 224, 224), dtype=torch.uint8)
    o = torch.tensor(st.orientation_mean).repeat(2, 1)
    w = torch.tensor(st.wrench_mean).repeat(2, 1)
    with torch.no_grad():
        raw = m.action(img, o, w)
        a_n = m.action_normalized(m.features(img, o, w))
        # Raw output = normalised head output * std + mean, i.e. raw action units.
        expect = a_n * torch.tensor(st.action_std) + torch.tensor(st.action_mean)
        torch.testing.assert_close(raw, expect)
        # uint8 and float pixel inputs are the same input.
        torch.testing.assert_close(m.action(img.float(), o, w), raw)
    back = m.stats()
    np.testing.assert_allclose(back.wrench_std, st.wrench_std, rtol=1e-6)
    assert back.image_mean == pytest.approx(0.3, rel=1e-6)


def test_config_rejects_non_dividing_adaptive_pool():
    with pytest.raises(ValueError, match="does not divide"):
        DengConfig(image_pool=4)
    with pytest.raises(ValueError, match="unknown DengConfig keys"):
        DengConfig.from_dict({"imag_pool": 7})
    assert DengConfig.from_dict(DengConfig.paper().to_dict()) == DengConfig.paper()


def _half_turn_stats() -> NormStats:
    # Probe pointing down: a near half-turn about a horizontal axis, w ~ 0 (as in the env).
    rng = np.random.default_rng(0)
    q = np.array([0.01, 0.73, 0.68, 0.01]) + rng.normal(0, 0.02, (200, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 0] < 0] *= -1  # the boundary convention w >= 0 flips about half of them
    a = rng.normal(0, 1e-3, (200, 7))
    img = rng.integers(0, 256, (10, 224, 224), dtype=np.uint8)
    return NormStats.from_arrays(img, q, rng.normal(0, 1, (200, 6)), a), q, a


def test_stats_put_orientations_in_one_hemisphere():
    st, q, _ = _half_turn_stats()
    ref = np.asarray(st.orientation_reference)
    assert ref[0] >= 0 and np.linalg.norm(ref) == pytest.approx(1.0)
    assert abs(ref @ np.array([0.01, 0.73, 0.68, 0.01])) > 0.99
    # Raw samples straddle the w = 0 boundary (x flips sign); aligned ones do not.
    assert np.std(q[:, 1]) > 0.5
    assert max(st.orientation_std) < 0.1


def test_sign_flipped_orientation_is_the_same_state():
    """q and -q are one rotation: same features, same dP, and dO flipped with q."""
    st, q, _ = _half_turn_stats()
    m = DengPolicy(DengConfig.tiny(), st).eval()
    img = torch.randint(0, 256, (4, 1, 224, 224), dtype=torch.uint8)
    o = torch.as_tensor(q[:4], dtype=torch.float32)
    w = torch.randn(4, 6)
    with torch.no_grad():
        a, a_flip = m.action(img, o, w), m.action(img, -o, w)
        torch.testing.assert_close(m.features(img, o, w), m.features(img, -o, w))
    torch.testing.assert_close(a_flip[:, :3], a[:, :3])
    torch.testing.assert_close(a_flip[:, 3:], -a[:, 3:])
    # The training target of a flipped sample is the same normalised action.
    act = torch.randn(4, 7) * 1e-3
    flipped = torch.cat([act[:, :3], -act[:, 3:]], dim=1)
    torch.testing.assert_close(m.normalize_action(act, o), m.normalize_action(flipped, -o))
    torch.testing.assert_close(m.denormalize_action(m.normalize_action(act, o), o), act)
