"""Dataset, split, statistics and augmentation of us_train.data."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch
from conftest import synthetic_episode

from us_train.data import (
    AugmentConfig,
    DemoDataset,
    ImageDraw,
    apply_image_augmentation,
    augment_image,
    augment_wrench,
    compute_stats,
    load_episodes,
    make_loader,
    split_by_episode,
    validate_episode,
)


def test_split_by_episode_is_disjoint_seeded_and_8_to_2():
    tr, va = split_by_episode(10, 0.2, seed=3)
    assert len(tr) == 8 and len(va) == 2
    assert set(tr).isdisjoint(va) and set(tr) | set(va) == set(range(10))
    assert (tr, va) == split_by_episode(10, 0.2, seed=3)
    assert va != split_by_episode(10, 0.2, seed=4)[1] or tr != split_by_episode(10, 0.2, 4)[0]
    with pytest.raises(ValueError, match="at least 2 episodes"):
        split_by_episode(1)


def test_stats_come_from_the_training_split_only(synthetic_dir):
    eps = load_episodes(synthetic_dir)
    tr, va = split_by_episode(len(eps), 0.2, 0)
    st = compute_stats([eps[i] for i in tr])
    train_actions = np.concatenate([eps[i]["action"] for i in tr])
    all_actions = np.concatenate([e["action"] for e in eps])
    np.testing.assert_allclose(st.action_mean, train_actions.mean(0), rtol=1e-12)
    assert not np.allclose(st.action_mean, all_actions.mean(0), rtol=1e-6, atol=0)
    assert 0.0 < st.image_mean < 1.0 and st.image_std > 0


def test_dataset_batches_have_contract_shapes(synthetic_dir):
    eps = load_episodes(synthetic_dir)
    ds = DemoDataset(eps[:2])
    assert len(ds) == 120
    b = ds.__getitems__([0, 5, 119])
    assert b["image"].shape == (3, 1, 224, 224) and str(b["image"].dtype) == "torch.uint8"
    assert b["orientation"].shape == (3, 4) and b["wrench"].shape == (3, 6)
    assert b["action"].shape == (3, 7) and b["label"].shape == (3,)
    np.testing.assert_allclose(b["action"][2].numpy(), eps[1]["action"][59], atol=1e-7)
    loader = make_loader(ds, 32, shuffle=True, seed=0, drop_last=True)
    batches = list(loader)
    assert len(batches) == 3 and all(x["image"].shape[0] == 32 for x in batches)


def test_validate_episode_names_the_bad_key():
    ep = synthetic_episode(0, n=5)
    ep["wrench"] = ep["wrench"][:, :5]
    with pytest.raises(ValueError, match=r"wrench has shape \(5, 5\), expected \(5, 6\)"):
        validate_episode(ep)
    ep = synthetic_episode(0, n=5)
    ep["images"] = ep["images"].astype(np.float32)
    with pytest.raises(ValueError, match="expected uint8"):
        validate_episode(ep)


def test_augmentation_is_deterministic_bounded_and_keeps_speckle():
    frame = synthetic_episode(1, n=1)["images"][0]
    cfg = AugmentConfig(gain_db=3.0, max_shift_px=4, speckle_sigma=0.05)
    a = augment_image(frame, np.random.default_rng(7), cfg)
    b = augment_image(frame, np.random.default_rng(7), cfg)
    c = augment_image(frame, np.random.default_rng(8), cfg)
    assert a.dtype == np.uint8 and a.shape == frame.shape
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    # Gain of at most 3 dB over a 60 dB range moves the mean by at most 12.75 grey levels.
    assert abs(float(a.mean()) - float(frame.mean())) < 13.5
    # Multiplicative noise keeps the texture: strongly correlated with the (shifted) original.
    only_noise = augment_image(frame, np.random.default_rng(0), AugmentConfig(0, 60, 0, 0.05))
    r = np.corrcoef(only_noise.ravel().astype(float), frame.ravel().astype(float))[0, 1]
    assert r > 0.95
    dark = np.zeros_like(frame)
    assert augment_image(dark, np.random.default_rng(0), AugmentConfig(0, 60, 0, 0.2)).max() == 0


def test_default_augmentation_shifts_depth_but_keeps_the_lateral_cue():
    # A bright column stands for the kidney's lateral position (the cue of the lateral
    # action): the default shifts rows only, so that column never moves.
    frame = np.zeros((224, 224), np.uint8)
    frame[:, 150] = 200
    frame[60, :] = 120
    cfg = AugmentConfig(gain_db=0.0, max_shift_px=4, speckle_sigma=0.0)
    rows_moved = 0
    for seed in range(20):
        out = augment_image(frame, np.random.default_rng(seed), cfg)
        assert int(np.argmax(out.sum(axis=0))) == 150
        rows_moved += int(np.argmax(out[:, 10])) != 60
    assert rows_moved > 10
    lateral = AugmentConfig(gain_db=0.0, max_shift_px=0, speckle_sigma=0.0, max_lateral_shift_px=4)
    cols = {
        int(np.argmax(augment_image(frame, np.random.default_rng(s), lateral).sum(axis=0)))
        for s in range(20)
    }
    assert len(cols) > 3 and all(abs(c - 150) <= 4 for c in cols)
    with pytest.raises(ValueError, match=">= 0"):
        AugmentConfig(max_lateral_shift_px=-1)


def test_integer_shift_matches_opencvs_warp_and_batches_match_single_frames(synthetic_dir):
    # The shift is a slice copy with zero fill; OpenCV's nearest-neighbour warp by the same
    # integer offset is the reference it must equal (content moves by +dy rows, +dx columns).
    frame = synthetic_episode(2, n=1)["images"][0]
    off = AugmentConfig(gain_db=0.0, max_shift_px=0, speckle_sigma=0.0)
    for dy, dx in [(3, 0), (-4, 0), (0, 2), (-2, -3), (5, 4), (0, 0)]:
        ours = apply_image_augmentation(frame[None], [ImageDraw(dy=dy, dx=dx)], off)[0]
        m = np.float32([[1, 0, dx], [0, 1, dy]])
        ref = cv2.warpAffine(
            frame.astype(np.float32), m, frame.shape[::-1],
            flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
        )  # fmt: skip
        np.testing.assert_array_equal(ours, np.clip(ref + 0.5, 0, 255).astype(np.uint8))
    # The dataset's batch: each frame and its predecessor augmented by the sample's one draw,
    # exactly what augment_image gives each of them alone from that (seed, epoch, index).
    eps = load_episodes(synthetic_dir)
    cfg = AugmentConfig(max_lateral_shift_px=2)
    ds = DemoDataset(eps[:2], augment=cfg, seed=5, history_lag=3)
    ds.set_epoch(2)
    idx = [0, 9, 64, 119]
    batch = ds.__getitems__(idx)
    for j, i in enumerate(idx):
        for key, frame_index in (("image", i), ("prev_image", int(ds.prev[i]))):
            stored = ds.images[torch.tensor([frame_index])][0].numpy()
            alone = augment_image(stored, np.random.default_rng([5, 2, i]), cfg)
            np.testing.assert_array_equal(batch[key][j, 0].numpy(), alone)
    assert not torch.equal(batch["image"][1, 0], ds.images[torch.tensor([9])][0])
    with pytest.raises(ValueError, match="2 draws for 1 frames"):
        apply_image_augmentation(frame[None], [ImageDraw(), ImageDraw()], off)


def test_wrench_noise_hides_lateral_friction_but_keeps_the_contact_force(synthetic_dir):
    cfg = AugmentConfig()
    w = np.array([1.5, -1.2, -8.0, 0.1, -0.1, 0.002])
    draws = np.stack([augment_wrench(w, np.random.default_rng(k), cfg) for k in range(2000)])
    # fz (coupling) and tz untouched; fx, fy, tx, ty noisy at the configured strength.
    np.testing.assert_allclose(draws[:, [2, 5]], np.tile(w[[2, 5]], (2000, 1)), rtol=1e-6)
    std = draws.std(0)
    assert std[0] == pytest.approx(cfg.wrench_force_noise_n, rel=0.1)
    assert std[3] == pytest.approx(cfg.wrench_torque_noise_nm, rel=0.1)
    # Noise of the friction's size: the sign of fx no longer says which way the probe slides.
    assert 0.2 < np.mean(draws[:, 0] < 0) < 0.4
    # Same (seed, epoch, index), same noise; the dataset applies it only when augmenting.
    eps = load_episodes(synthetic_dir)
    ds = DemoDataset(eps[:1], augment=cfg, seed=3)
    a, b = ds.__getitems__([4, 7]), ds.__getitems__([7])
    torch.testing.assert_close(a["wrench"][1], b["wrench"][0])
    assert not torch.equal(
        a["wrench"][0], torch.as_tensor(eps[0]["wrench"][4], dtype=torch.float32)
    )
    plain = DemoDataset(eps[:1]).__getitems__([4])["wrench"][0]
    torch.testing.assert_close(plain, torch.as_tensor(eps[0]["wrench"][4], dtype=torch.float32))
