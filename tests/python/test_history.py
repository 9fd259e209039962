"""The policy's memory: previous frame and motion in the probe frame, the same in the
demonstrations' samples and in the closed loop."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from conftest import onnx_scan, runner_scan, synthetic_episode

from us_train.data import (
    DemoDataset,
    closed_loop_episode,
    compute_stats,
    load_episodes,
    save_episode_npz,
    validate_episode,
)
from us_train.data.dataset import PREV_INDEX_KEY, FrameBank
from us_train.data.history import (
    episode_best_view,
    episode_history,
    episode_since_start,
    motion_in_probe,
    previous_index,
)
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
        pi, m, since_start, best_view = runner.last_inputs
        # This memory reads neither, so nothing is recorded.
        assert since_start is None and best_view is None
        np.testing.assert_array_equal(pi[0], ep["images"][prev[i]])
        np.testing.assert_allclose(m[0], motion[i], atol=1e-6)
    # And the action is the model's on those inputs, as in training.
    with torch.no_grad():
        model.eval()
        want = model.action(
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
        model.action(img, o, w)
    assert model.action(img, o, w, img, torch.zeros(2, 6)).shape == (2, 7)
    # q(s) reads the reference's single frame: the memory is the action head's.
    assert model.quality(img, o, w).shape == (2, 1)
    plain = DengPolicy(DengConfig.tiny())
    assert model.num_parameters("quality") == plain.num_parameters("quality")
    assert model.num_parameters("policy") > plain.num_parameters("policy")


def test_the_graphs_motion_is_the_training_datas():
    from us_train.policies.deng.modeling_deng import motion_in_probe_torch

    rng = np.random.default_rng(3)
    o0 = rng.normal(size=(64, 4))
    o0 /= np.linalg.norm(o0, axis=1, keepdims=True)
    o1 = o0 + rng.normal(0, 0.02, o0.shape)
    o1 /= np.linalg.norm(o1, axis=1, keepdims=True)
    o1[::3] *= -1  # either sign is the same orientation
    p0 = np.array([0.45, -0.1, 0.25]) + rng.normal(0, 0.05, (64, 3))
    p1 = p0 + rng.normal(0, 1e-3, p0.shape)
    want = motion_in_probe(p0, o0, p1, o1)
    got = motion_in_probe_torch(
        torch.from_numpy(p0), torch.tensor(o0, dtype=torch.float32),
        torch.from_numpy(p1), torch.tensor(o1, dtype=torch.float32),
    ).numpy()  # fmt: skip
    # Millimetre steps of half-metre positions survive: positions are float64 in the graph.
    np.testing.assert_allclose(got[:, :3], want[:, :3], atol=1e-9)
    np.testing.assert_allclose(got[:, 3:], want[:, 3:], atol=1e-6)


def best_view_policy(ep: dict, **cfg) -> DengPolicy:
    """A tiny policy with a best-view memory whose scorer is another tiny network (random
    weights, the episode's stats), as ``train.bc.with_view_scorer`` builds one."""
    torch.manual_seed(1)
    scorer = DengPolicy(DengConfig.tiny())
    scorer.set_stats(compute_stats([ep]))
    torch.manual_seed(0)
    config = {**DengConfig.tiny().to_dict(), "history_lag": 2, **cfg}
    config.update(history_best_view=True, view_scorer=scorer.config.to_dict())
    model = DengPolicy(DengConfig(**config))
    model.set_stats(compute_stats([ep], config["history_lag"]))
    assert model.view_scorer is not None
    model.view_scorer.load_state_dict(scorer.state_dict())
    return model.eval()


@pytest.mark.parametrize(
    ("since_start", "execution_scale", "best_view", "motion"),
    [("off", 1.0, False, "full"), ("translation", 1.0, False, "full"),
     ("off", 2.5, False, "full"), ("translation", 1.0, True, "full"),
     ("across", 1.0, False, "full"), ("off", 1.0, False, "none")],
)  # fmt: skip
def test_an_exported_memory_policy_steps_like_the_closed_loop(
    tmp_path, since_start, execution_scale, best_view, motion
):
    import onnxruntime as ort

    from us_train.train import export

    ep = synthetic_episode(5, 9)
    if since_start == "across":  # the clamp is crossed on the way
        assert np.abs(episode_since_start(ep)[:, 1]).max() > 0.001
    cfg = {
        **DengConfig.tiny().to_dict(),
        "history_lag": 3,
        "history_motion": motion,
        "history_since_start": since_start,
        # The across-the-plane distance clamped where the synthetic scan passes it (in the graph).
        "history_since_start_clip_m": 0.001 if since_start == "across" else 0.0,
        "execution_scale": execution_scale,
    }
    if best_view:
        model = best_view_policy(ep, **cfg)
    else:
        model = DengPolicy(DengConfig(**cfg))
        model.set_stats(compute_stats([ep], 3))
        model.eval()
    path = export.export_model(model, "policy", tmp_path / "policy.onnx", image_dtype="uint8")
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    assert [i.name for i in sess.get_inputs()] == export.policy_input_names(model)
    assert [o.name for o in sess.get_outputs()] == export.policy_output_names(model)
    names = export.state_names(model)
    assert len(names) == 4 + 2 * (since_start != "off") + 2 * best_view

    reset = export.memory_state(model, 1, "uint8").tensors()
    got, state = onnx_scan(sess, ep, {n: t.numpy() for n, t in zip(names, reset, strict=True)})
    runner = PolicyRunner(model)
    want = runner_scan(runner, ep)
    np.testing.assert_allclose(got, np.asarray(want), rtol=1e-4, atol=1e-6)
    assert state["memory_steps"][0, 0] == len(ep["images"])
    np.testing.assert_array_equal(state["memory_images"][0, -1], ep["images"][-1])
    if since_start != "off":  # the scan's first pose, kept from the first step on
        np.testing.assert_array_equal(state["memory_start_position"][0], ep["position"][0])
    if best_view:  # the best score of the scan and where it was seen, as training has it
        logits = episode_best_view(ep, model)[:, 0]
        best = len(logits) - 1 - int(np.argmax(logits[::-1]))  # ties: the newer
        np.testing.assert_allclose(state["memory_best_logit"][0, 0], logits[best], atol=1e-5)
        np.testing.assert_array_equal(state["memory_best_position"][0], ep["position"][best])
    # The memory matters: from reset, the last observation gets another action (by more than
    # a hundredth of how much this untrained network's actions vary over the whole scan; the
    # frame pair alone, without motion, moves this network's ~1e-6 m actions by ~1e-7 m).
    runner.reset()
    last = {k: ep[k][-1] for k in ("orientation", "wrench", "position")}
    last["image"] = ep["images"][-1]
    spread = np.ptp(np.asarray(want), axis=0).max()
    moved = np.abs(runner.act(last) - want[-1]).max()
    assert moved > 1e-2 * spread > 0
    if motion == "full":  # the motion input alone moves it by more than this
        assert moved > 1e-7
    # Its sidecar lists the state for the runtime to carry.
    meta = export.sidecar(model, "policy", path, export.ExportConfig(image_dtype="uint8"), 0.0, "t")
    assert [(s["input"], s["output"]) for s in meta["state"]] == [(n, n + "_next") for n in names]
    assert [i["name"] for i in meta["inputs"]] == export.policy_input_names(model)
    assert meta["state"][0]["shape"] == ["N", 3, 224, 224]
    # onnx_parity steps it too, state outputs included.
    assert export.onnx_parity(model, "policy", path, 4, 0, "uint8") < 1e-4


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


def test_a_memory_without_motion_sees_the_frame_pair_but_not_how_the_probe_moved():
    torch.manual_seed(0)
    cfg = {**DengConfig.tiny().to_dict(), "history_lag": 2, "history_motion": "none"}
    model = DengPolicy(DengConfig(**cfg)).eval()
    img = torch.zeros(2, 1, 224, 224, dtype=torch.uint8)
    moved = img.clone()
    moved[:, :, 80:140, 80:140] = 200
    still = torch.zeros(2, 6)
    went = torch.tensor([[0.004, -0.01, 0.0, 0.1, 0.0, 0.0]] * 2)
    with torch.no_grad():
        f_still = model.history_features(img, img, still)
        f_went = model.history_features(img, img, went)
        f_seen = model.history_features(img, moved, still)
    # Which way and how far the probe went are not read; what changed in the image is.
    torch.testing.assert_close(f_still, f_went)
    assert not torch.allclose(f_still, f_seen)


def test_a_since_start_memory_sees_how_far_the_scan_has_gone_as_training_does():
    torch.manual_seed(0)
    ep = synthetic_episode(6, 10)
    cfg = {**DengConfig.tiny().to_dict(), "history_lag": 2, "history_since_start": "translation"}
    model = DengPolicy(DengConfig(**cfg))
    model.set_stats(compute_stats([ep], 2))
    model.eval()
    want = episode_since_start(ep)
    # The probe frame now, from the first sample: zero there, the translation after.
    np.testing.assert_array_equal(want[0], [0, 0, 0])
    np.testing.assert_allclose(
        want, motion_in_probe(ep["position"][[0] * 10], ep["orientation"][[0] * 10],
                              ep["position"], ep["orientation"])[:, :3], atol=1e-9,
    )  # fmt: skip
    ds = DemoDataset([ep], history_lag=2)
    np.testing.assert_allclose(ds.__getitems__(range(10))["since_start"].numpy(), want)
    runner = PolicyRunner(model)
    for i in range(10):
        obs = {k: ep[k][i] for k in ("orientation", "wrench", "position")}
        obs["image"] = ep["images"][i]
        runner.act(obs)
        np.testing.assert_allclose(runner.last_inputs[2][0], want[i], atol=1e-6)
    # The input is read: the same frames and recent motion, 15 mm further from the start.
    img = torch.from_numpy(ep["images"][:1]).unsqueeze(1)
    o = torch.as_tensor(ep["orientation"][:1], dtype=torch.float32)
    w = torch.as_tensor(ep["wrench"][:1], dtype=torch.float32)
    m = torch.zeros(1, 6)
    with torch.no_grad():
        near = model.action(img, o, w, img, m, since_start=torch.zeros(1, 3))
        far = model.action(img, o, w, img, m, since_start=torch.tensor([[0.0, 0.015, 0.0]]))
        with pytest.raises(ValueError, match="since_start"):
            model.action(img, o, w, img, m)
    assert float((near - far).abs().max()) > 1e-7
    # A reset forgets the start: the first observation of the next scan is its own start.
    runner.reset()
    obs = {k: ep[k][5] for k in ("orientation", "wrench", "position")}
    obs["image"] = ep["images"][5]
    runner.act(obs)
    np.testing.assert_array_equal(runner.last_inputs[2][0], [0, 0, 0])
    with pytest.raises(ValueError, match="history_since_start"):
        DengConfig(history_since_start="translation")
    with pytest.raises(ValueError, match="history_since_start"):
        DengConfig(history_lag=2, history_since_start="speed")
    # "distance" reads how far, not which way: a sweep 15 mm to -y looks like one to +y.
    dist = DengPolicy(DengConfig(**{**cfg, "history_since_start": "distance"})).eval()
    with torch.no_grad():
        plus = dist.action(img, o, w, img, m, since_start=torch.tensor([[0.0, 0.015, 0.0]]))
        minus = dist.action(img, o, w, img, m, since_start=torch.tensor([[0.0, -0.015, 0.0]]))
        home = dist.action(img, o, w, img, m, since_start=torch.zeros(1, 3))
    torch.testing.assert_close(plus, minus)
    assert float((plus - home).abs().max()) > 1e-7
    # "across" reads only how far across the image plane: 15 mm along the array reads as home.
    across = DengPolicy(DengConfig(**{**cfg, "history_since_start": "across"})).eval()
    with torch.no_grad():
        y = across.action(img, o, w, img, m, since_start=torch.tensor([[0.0, -0.015, 0.0]]))
        x = across.action(img, o, w, img, m, since_start=torch.tensor([[0.015, 0.0, 0.004]]))
        home = across.action(img, o, w, img, m, since_start=torch.zeros(1, 3))
    torch.testing.assert_close(x, home)
    assert float((y - home).abs().max()) > 1e-7
    # Clamped at 20 mm: 30 and 50 mm read alike, and both unlike 10 mm.
    clip = DengPolicy(DengConfig(**{**cfg, "history_since_start_clip_m": 0.02})).eval()
    with torch.no_grad():
        at = [clip.action(img, o, w, img, m, since_start=torch.tensor([[0.0, y, 0.0]]))
              for y in (0.01, 0.03, 0.05)]  # fmt: skip
    torch.testing.assert_close(at[1], at[2])
    assert float((at[0] - at[1]).abs().max()) > 1e-7
    with pytest.raises(ValueError, match="history_since_start_clip_m"):
        DengConfig(history_lag=2, history_since_start_clip_m=0.02)
    with pytest.raises(ValueError, match="history_since_start_clip_m"):
        DengConfig(history_lag=2, history_since_start="distance", history_since_start_clip_m=-1)


def test_a_best_view_memory_remembers_where_the_view_was_best_as_training_does():
    ep = synthetic_episode(7, 12)
    model = best_view_policy(ep)
    want = episode_best_view(ep, model)
    img = torch.from_numpy(ep["images"]).unsqueeze(1)
    o = torch.as_tensor(ep["orientation"], dtype=torch.float32)
    w = torch.as_tensor(ep["wrench"], dtype=torch.float32)
    with torch.no_grad():
        logits = model.view_scorer.quality_logit(img, o, w)[:, 0].numpy()
    # The score now, its shortfall from the best so far (itself included) and the way there.
    np.testing.assert_allclose(want[:, 0], logits, atol=1e-6)
    np.testing.assert_allclose(want[:, 1], np.maximum.accumulate(logits) - logits, atol=1e-6)
    assert np.all(want[:, 1] >= 0)
    for i in range(12):
        best = i - int(np.argmax(logits[: i + 1][::-1]))  # ties: the newer
        to_best = motion_in_probe(ep["position"][i], ep["orientation"][i],
                                  ep["position"][best], ep["orientation"][i])[0, :3]  # fmt: skip
        np.testing.assert_allclose(want[i, 2:], to_best, atol=1e-6)
    np.testing.assert_array_equal(want[0, 1:], [0, 0, 0, 0])
    # Training reads the same input, and the closed loop feeds it step by step.
    ds = DemoDataset([ep], history_lag=2, view_scorer=model)
    np.testing.assert_allclose(ds.__getitems__(range(12))["best_view"].numpy(), want)
    runner = PolicyRunner(model)
    for i in range(12):
        obs = {k: ep[k][i] for k in ("orientation", "wrench", "position")}
        obs["image"] = ep["images"][i]
        runner.act(obs)
        np.testing.assert_allclose(runner.last_inputs[3][0], want[i], atol=1e-5)
    # A reset forgets the best view: the next scan's first frame is its own best.
    runner.reset()
    obs = {k: ep[k][5] for k in ("orientation", "wrench", "position")}
    obs["image"] = ep["images"][5]
    runner.act(obs)
    np.testing.assert_allclose(runner.last_inputs[3][0, 1:], [0, 0, 0, 0], atol=1e-7)
    # The input is read: the same frame with the best view 10 mm across the plane.
    m = torch.zeros(1, 6)
    with torch.no_grad():
        here = model.action(img[:1], o[:1], w[:1], img[:1], m, best_view=torch.zeros(1, 5))
        away = model.action(img[:1], o[:1], w[:1], img[:1], m,
                     best_view=torch.tensor([[0.0, 4.0, 0.0, 0.01, 0.0]]))  # fmt: skip
        with pytest.raises(ValueError, match="best_view"):
            model.action(img[:1], o[:1], w[:1], img[:1], m)
    assert float((here - away).abs().max()) > 1e-7
    # The scorer is frozen: no gradient, and eval mode while the policy trains.
    model.train()
    assert not model.view_scorer.training
    assert not any(p.requires_grad for p in model.view_scorer.parameters())
    with pytest.raises(ValueError, match="history_lag"):
        DengConfig(history_best_view=True)
    with pytest.raises(ValueError, match="view_scorer"):
        DengPolicy(DengConfig(history_lag=2, history_best_view=True))
    with pytest.raises(ValueError, match="stateless quality network"):
        DengConfig(view_scorer=DengConfig(history_lag=2).to_dict())


def _closed_loop_steps(ep: dict) -> dict[str, list]:
    keys = ("images", "orientation", "wrench", "position", "action", "label", "time_ns")
    return {k: list(ep[k]) for k in keys}


def test_a_closed_loop_scans_history_is_stored_as_indices_into_its_own_frames(tmp_path):
    ep = synthetic_episode(5, 10)
    prev, motion = episode_history(ep, 3)
    history = ([ep["images"][i] for i in prev], list(motion))
    compact = closed_loop_episode(_closed_loop_steps(ep), 5, history)
    # Every previous frame is one of the scan's own: no second copy of it.
    assert "prev_images" not in compact
    np.testing.assert_array_equal(compact[PREV_INDEX_KEY], prev)
    # A state whose previous frame is not among the scan's (post-optimization's, which are not
    # contiguous) keeps the frames themselves.
    foreign = history[0][:4] + [np.full((224, 224), 7, np.uint8)] + history[0][5:]
    full = closed_loop_episode(_closed_loop_steps(ep), 5, (foreign, list(motion)))
    assert PREV_INDEX_KEY not in full and full["prev_images"].shape == (10, 224, 224)
    # The dataset pairs each frame with the same previous frame and motion either way, beside a
    # demonstration that rebuilds its own; and the compact form survives an npz round trip.
    path = save_episode_npz(tmp_path / "ep.npz", compact)
    (reread,) = load_episodes(path)
    np.testing.assert_array_equal(reread[PREV_INDEX_KEY], prev)
    demo = synthetic_episode(6, 8)
    for stored in (reread, full):
        ds = DemoDataset([demo, stored], history_lag=3)
        b = ds.__getitems__(list(range(8, 18)))
        want = np.stack(history[0] if stored is reread else foreign)
        np.testing.assert_array_equal(b["prev_image"][:, 0].numpy(), want)
        np.testing.assert_allclose(b["motion"].numpy(), motion)
        np.testing.assert_array_equal(b["image"][:, 0].numpy(), ep["images"])
        np.testing.assert_array_equal(
            ds.__getitems__([7])["prev_image"][0, 0].numpy(), demo["images"][4]
        )


def test_a_stored_history_index_out_of_the_scan_or_beside_the_frames_is_refused():
    ep = synthetic_episode(5, 6)
    ep["motion"] = np.zeros((6, 6), np.float32)
    ep[PREV_INDEX_KEY] = np.array([0, 0, 1, 2, 3, 6])
    with pytest.raises(ValueError, match=r"prev_index .* integers indexing the episode's 6"):
        validate_episode(ep)
    ep[PREV_INDEX_KEY] = np.array([0, 0, 1, 2, 3, 4])
    ep["prev_images"] = ep["images"]
    with pytest.raises(ValueError, match="both prev_images and prev_index"):
        validate_episode(ep)
    del ep["prev_images"], ep["motion"]
    with pytest.raises(ValueError, match="not motion"):
        validate_episode(ep)


def test_the_frame_bank_gathers_across_episodes_as_one_array_would():
    blocks = [synthetic_episode(s, n)["images"] for s, n in ((1, 3), (2, 5), (3, 1))]
    bank = FrameBank(blocks)
    whole = np.concatenate(blocks)
    index = np.array([8, 0, 3, 2, 7, 3])
    assert len(bank) == 9
    np.testing.assert_array_equal(bank[torch.from_numpy(index)].numpy(), whole[index])
    with pytest.raises(IndexError, match="holds 9 frames"):
        bank[np.array([9])]
