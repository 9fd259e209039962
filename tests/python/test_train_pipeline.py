"""The whole method on demonstrations recorded by the real simulator: BC -> quality ->
post-optimization -> evaluation on held-out phantoms -> ONNX export."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import NUM_DEMOS, SHORT_SCANS

import us_py  # noqa: E402,F401  (required: make py-bindings builds it)
from us_train import common  # noqa: E402
from us_train.data import load_episodes  # noqa: E402
from us_train.train import bc, export, post_opt, quality  # noqa: E402
from us_train.train import eval as evaluate

#: The repository root (the bench scripts the tests run live under it).
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def sim_config(tmp_path_factory):
    p = tmp_path_factory.mktemp("sim") / "sim.toml"
    p.write_text(SHORT_SCANS)
    return str(p)


@pytest.fixture(scope="module")
def trained(demo_log, tmp_path_factory):
    root = tmp_path_factory.mktemp("pipeline")
    bc_res = bc.run(
        bc.BCConfig(data=[demo_log], out=str(root / "bc"), model="tiny", epochs=8, batch_size=32)
    )
    q_res = quality.run(
        quality.QualityConfig(
            bc_checkpoint=str(root / "bc" / "best"),
            data=[demo_log],
            out=str(root / "q"),
            epochs=40,
        )
    )
    return root, bc_res, q_res


def test_recorded_demos_have_the_log_contract(demo_log):
    eps = load_episodes(demo_log)
    assert len(eps) == NUM_DEMOS
    for ep in eps:
        assert ep["images"].dtype == np.uint8 and ep["images"].shape[1:] == (224, 224)
        np.testing.assert_allclose(np.linalg.norm(ep["orientation"], axis=1), 1.0, atol=1e-6)
        assert np.all(ep["orientation"][:, 0] >= 0)
        # The action of sample i is the motion to sample i+1, up to controller tracking, in
        # the lateral axes (base x, y); along the beam the force loop owns the motion.
        dp = np.diff(ep["position"], axis=0)[:, :2]
        assert np.abs(ep["action"][:-1, :2] - dp).mean() < 0.3 * np.abs(dp).mean()
    labels = np.concatenate([e["label"] for e in eps])
    assert 0 < labels.mean() < 1, "the demos need both acceptable and unacceptable states"


def test_bc_learns_the_sonographer(trained):
    _, res, _ = trained
    # It fits the demonstrations: actions are normalised to unit variance on the
    # training split, so predicting zero scores >= 1 there.
    assert res["final_train_loss"] < 0.5
    # And it beats doing nothing on scans it has not seen. Three held-out 5 s scans
    # are a noisy validation set (best / zero-action ranged 0.80-0.93 over 16, 20 and
    # 24 recorded demos), so the margin here is small; `make demo` measures it at
    # scale.
    assert res["best_val_loss"] < 0.95 * res["zero_action_val_loss"]


def test_quality_beats_the_majority_class(trained):
    _, _, res = trained
    assert res["train"]["accuracy"] > res["train"]["majority_rate"]
    assert res["best_val"]["balanced_accuracy"] > 0.6


def test_post_opt_eval_and_export(trained, sim_config, tmp_path):
    root, _, _ = trained

    def run_post_opt(out: str, **kw):
        """post_opt.run from the trained BC and quality checkpoints into tmp_path / out."""
        return post_opt.run(
            post_opt.PostOptConfig(
                policy_checkpoint=str(root / "bc" / "best"),
                quality_checkpoint=str(root / "q" / "best"),
                out=str(tmp_path / out),
                sim_config=sim_config,
                **kw,
            )
        )

    po = run_post_opt(
        "po", rounds=2, episodes_per_round=2, max_steps=5, epochs_per_round=2, ties="sonographer"
    )
    assert [r["round"] for r in po["rounds"]] == [1, 2]
    for r in po["rounds"]:
        assert 0.0 <= r["human_win_rate"] <= 1.0
        assert 0.0 <= r["tie_rate"] <= r["human_win_rate"]  # ties are labelled with a'
        assert (
            r["mean_reward_label"] >= max(r["mean_reward_policy"], r["mean_reward_human"]) - 1e-12
        )
    assert po["rounds"][1]["aggregated_states"] == 2 * po["rounds"][0]["labelled_states"]
    labelled = load_episodes(tmp_path / "po" / "round00")
    assert len(labelled) == 2 and labelled[0]["action"].shape[1] == 7
    resumed = run_post_opt(
        "po",
        rounds=3,
        episodes_per_round=1,
        max_steps=3,
        epochs_per_round=1,
        resume=True,
        ties="sonographer",
    )
    # Resuming keeps the two finished rounds and their labels, and adds the third.
    assert [r["round"] for r in resumed["rounds"]] == [1, 2, 3]
    assert resumed["rounds"][2]["aggregated_states"] == po["rounds"][1]["aggregated_states"] + 3

    # ties = "skip": only the states where the reward told the two actions apart get a label.
    skip = run_post_opt(
        "po_skip",
        rounds=1,
        episodes_per_round=2,
        max_steps=5,
        epochs_per_round=1,
        tie_margin=0.0,
        ties="skip",
    )["rounds"][0]
    ties = sum(round(e["tie_rate"] * e["steps"]) for e in skip["episodes_detail"])
    assert skip["labelled_states"] == skip["explored_states"] - ties
    round_dir = tmp_path / "po_skip" / "round00"
    has_files = any(round_dir.glob("*.npz"))
    saved = sum(len(e["action"]) for e in load_episodes(round_dir)) if has_files else 0
    assert saved == skip["labelled_states"]

    both = {"pre-trained": str(root / "bc" / "best"), "optimized": str(tmp_path / "po" / "final")}

    def eval_config(**kw):
        c = dict(
            policies=both,
            quality_checkpoint=str(root / "q" / "best"),
            phantom_seeds=[1000],
            max_steps=4,
            sim_config=sim_config,
            out=str(tmp_path / "ev"),
            video_scans=1,
        )
        return evaluate.EvalConfig(**{**c, **kw})

    ev = evaluate.run(eval_config())
    saved = json.loads((tmp_path / "ev" / "eval.json").read_text())
    for name in ("pre-trained", "optimized"):
        s = saved["policies"][name]["summary"]
        assert s["episodes"] == 1 and 0 <= s["success_rate"] <= 1
        assert s["max_peak_force_n"] >= 0
        ep = ev["policies"][name]["episodes"][0]
        assert ep["phantom_seed"] == 1000 and len(ep["q_trace"]) == ep["steps"] + 1
    assert (tmp_path / "ev" / "confidence.png").stat().st_size > 10_000
    assert len(list((tmp_path / "ev" / "videos").glob("*.mp4"))) == 2
    with pytest.raises(ValueError, match="held-out seeds >= 1000"):
        evaluate.EvalConfig(phantom_seeds=[3])

    # A later evaluation on the same scans takes the results of the same weights as they are
    # (and their videos), and runs the rest; other weights or settings are run again.
    def later(**kw):
        c = dict(
            policies={**both, "sonographer": ""},
            out=str(tmp_path / "ev2"),
            reuse=[str(tmp_path / "ev" / "eval.json")],
        )
        return eval_config(**{**c, **kw})

    assert sorted(evaluate.reusable(later())) == ["optimized", "pre-trained"]
    assert evaluate.reusable(later(max_steps=5)) == {}
    swapped = {
        "pre-trained": str(tmp_path / "po" / "final"),
        "optimized": str(root / "bc" / "best"),
    }
    assert evaluate.reusable(later(policies=swapped)) == {}
    ev2 = evaluate.run(later())
    for name in ("pre-trained", "optimized"):
        assert ev2["policies"][name] == ev["policies"][name]
    assert ev2["policies"]["sonographer"]["summary"]["episodes"] == 1
    assert "pre-trained vs sonographer" in ev2["pairs"]
    assert len(list((tmp_path / "ev2" / "videos").glob("*.mp4"))) == 3
    with pytest.raises(ValueError, match="EvalConfig.reuse"):
        evaluate.reusable(later(reuse=[str(tmp_path / "nothing.json")]))

    res = export.run(
        export.ExportConfig(
            policy_checkpoint=str(tmp_path / "po" / "final"),
            quality_checkpoint=str(root / "q" / "best"),
            out=str(tmp_path / "models"),
        )
    )
    assert res["policy"]["max_abs_diff"] < 1e-4 and res["quality"]["max_abs_diff"] < 1e-4
    meta = json.loads((tmp_path / "models" / "policy.json").read_text())
    assert meta["weights_sha256"] == common.weights_hash(
        common.load_model(tmp_path / "po" / "final")
    )


def test_dagger_labels_the_states_the_policy_reaches_with_the_teacher(
    trained, sim_config, tmp_path
):
    from us_train.train import dagger

    root, _, _ = trained

    def run(out: str, beta: float, **kw):
        return dagger.run(
            dagger.DaggerConfig(
                policy_checkpoint=str(root / "bc" / "best"),
                out=str(tmp_path / out),
                sim_config=sim_config,
                rounds=2,
                scans_per_round=2,
                num_envs=2,
                max_steps=4,
                beta=beta,
                epochs_per_round=1,
                batch_size=4,
                **kw,
            )
        )

    # beta = 1: the teacher executes every step, so the saved labels are exactly the actions
    # of a searching teacher replayed from the same starts.
    res = run("teach", 1.0)
    assert [r["round"] for r in res["rounds"]] == [1, 2]
    assert res["rounds"][1]["aggregated_states"] == 2 * res["rounds"][0]["labelled_states"] == 16
    eps = load_episodes(tmp_path / "teach" / "round00")
    scans = [(ep["phantom_seed"], None) for ep in eps]
    rng = np.random.default_rng([0, 0xDA66])
    seeds = rng.integers(0, [1000, 2**31 - 1], size=(2, 2))
    assert [int(p) for p, _ in seeds] == [p for p, _ in scans]
    sim = us_py.VecEnv(2, config_path=sim_config)
    sim.reset([int(p) for p, _ in seeds], [int(s) for _, s in seeds])
    for t in range(4):
        a = np.asarray(sim.teacher_actions())
        for j in range(2):
            np.testing.assert_allclose(eps[j]["action"][t], a[j], atol=1e-12)
        sim.step(a)
    # beta = 0: the policy drives, and retraining on its labelled states changes it.
    before = common.load_model(root / "bc" / "best").state_dict()
    run("own", 0.0, action_loss_huber_delta=1.0)  # the robust retraining loss's path too
    after = common.load_model(tmp_path / "own" / "final").state_dict()
    assert any(not torch.equal(before[k], after[k]) for k in before if "action_head" in k)


def test_dagger_returns_the_policy_of_the_sequence_best_on_validation(
    trained, sim_config, tmp_path
):
    from us_train.train import dagger

    root, _, _ = trained
    cfg = dagger.DaggerConfig(
        policy_checkpoint=str(root / "bc" / "best"),
        out=str(tmp_path / "val"),
        sim_config=sim_config,
        rounds=2,
        scans_per_round=2,
        num_envs=2,
        max_steps=4,
        beta=0.0,
        epochs_per_round=1,
        batch_size=4,
        phantom_seed_max=997,
        validation_scans=3,
    )
    res = dagger.run(cfg)
    val = res["validation"]
    # The start and both rounds ran the same validation phantoms, never drawn for training.
    assert [v["round"] for v in val["per_round"]] == [0, 1, 2]
    assert val["phantom_seeds"] == [997, 999]
    train_phantoms = [ep["phantom_seed"] for r in ("round00", "round01")
                      for ep in load_episodes(tmp_path / "val" / r)]  # fmt: skip
    assert all(p < 997 for p in train_phantoms)
    # Each validation figure is the policy of that round driving alone on those scans.
    sim = us_py.VecEnv(3, config_path=sim_config)
    for v in val["per_round"]:
        ckpt = common.load_model(tmp_path / "val" / "rounds" / f"{v['round']:02d}")
        again = dagger.validate(ckpt, cfg.validation_list(), cfg, {3: sim})
        assert again["validation_successes"] == v["validation_successes"]
        assert again["validation_median_final_distance_m"] == pytest.approx(
            v["validation_median_final_distance_m"], abs=1e-9
        )
    # final is the selected round's policy, last the last round's.
    sel = res["selected_round"]
    assert sel == dagger.select_round(val["per_round"])
    final = common.load_model(tmp_path / "val" / "final").state_dict()
    chosen = common.load_model(tmp_path / "val" / "rounds" / f"{sel:02d}").state_dict()
    assert all(torch.equal(final[k], chosen[k]) for k in final)
    assert common.read_meta(tmp_path / "val" / "final")["round"] == sel


def test_dagger_mean_of_rounds_averages_every_weight_and_running_statistic(
    trained, sim_config, tmp_path
):
    from us_train.train import dagger

    root, _, _ = trained
    cfg = dagger.DaggerConfig(
        policy_checkpoint=str(root / "bc" / "best"), out=str(tmp_path / "avg"),
        sim_config=sim_config, rounds=2, scans_per_round=2, num_envs=2, max_steps=4, beta=0.0,
        epochs_per_round=1, batch_size=4, phantom_seed_max=997, validation_scans=3,
        average_rounds=True,
    )  # fmt: skip
    res = dagger.run(cfg)
    rounds = [common.load_model(tmp_path / "avg" / "rounds" / f"{r:02d}").state_dict()
              for r in (1, 2)]  # fmt: skip
    mean = common.load_model(tmp_path / "avg" / "mean").state_dict()
    moved = 0
    for k, v in mean.items():
        if v.is_floating_point():
            torch.testing.assert_close(v, (rounds[0][k] + rounds[1][k]) / 2)
            moved += int(not torch.equal(rounds[0][k], rounds[1][k]))
        else:
            assert torch.equal(v, rounds[0][k])
    assert moved > 0, "the two rounds' weights are equal: not a test of the mean"
    # Validated like the rounds, and a candidate of the selection.
    assert res["mean"]["averaged_rounds"] == [1, 2]
    assert 0 <= res["mean"]["validation_successes"] <= 3
    assert [v["round"] for v in res["validation"]["per_round"]] == [0, 1, 2]
    cands = [*res["validation"]["per_round"], {"round": "mean", **res["mean"]}]
    assert res["selected_round"] == dagger.select_round(cands)
    sel = res["selected_round"]
    kept = tmp_path / "avg" / ("mean" if sel == "mean" else f"rounds/{sel:02d}")
    final = common.load_model(tmp_path / "avg" / "final").state_dict()
    assert all(torch.equal(final[k], common.load_model(kept).state_dict()[k]) for k in final)


def test_dagger_background_validation_changes_nothing_but_where_it_runs(
    trained, sim_config, tmp_path
):
    """Validating in a background process (beside the next round) gives the same rounds,
    validations, mean and selection as validating between rounds."""
    from us_train.train import dagger

    root, _, _ = trained
    kw = dict(
        policy_checkpoint=str(root / "bc" / "best"), sim_config=sim_config, rounds=2,
        scans_per_round=2, num_envs=2, max_steps=4, beta=0.0, epochs_per_round=1, batch_size=4,
        phantom_seed_max=997, validation_scans=3, average_rounds=True, num_threads=1,
    )  # fmt: skip
    here = dagger.run(dagger.DaggerConfig(out=str(tmp_path / "here"), **kw))
    away = dagger.run(
        dagger.DaggerConfig(out=str(tmp_path / "away"), background_validation=True, **kw)
    )
    assert json.loads((tmp_path / "away" / "rounds.json").read_text()) == away["rounds"]
    # Everything equal but the rounds' own wall times (kept for the report).
    for res in (here, away):
        for e in res["rounds"]:
            assert e.pop("rollout_s") > 0 and e.pop("retrain_s") > 0
    assert away == here
    assert all("validation_successes" in e for e in away["rounds"])


def test_dagger_selection_prefers_success_then_distance_then_the_later_round():
    from us_train.train.dagger import DaggerConfig, select_round

    def e(r, s, d):
        return {"round": r, "validation_success_rate": s, "validation_median_final_distance_m": d}

    assert select_round([e(0, 0.2, 0.01), e(1, 0.8, 0.02), e(2, 0.6, 0.001)]) == 1
    assert select_round([e(0, 0.2, 0.01), e(1, 0.8, 0.02), e(2, 0.8, 0.003)]) == 2
    assert select_round([e(1, 0.5, 0.002), e(2, 0.5, 0.002)]) == 2
    # The rounds' mean is one more candidate: kept on a tie, not over a better round.
    assert select_round([e(1, 0.8, 0.002), e("mean", 0.8, 0.002), e(2, 0.8, 0.002)]) == "mean"
    assert select_round([e(1, 0.9, 0.002), e("mean", 0.8, 0.001)]) == 1
    with pytest.raises(ValueError, match="held-out seeds"):
        DaggerConfig(validation_scans=1)  # phantom 1000 is held out for evaluation
    with pytest.raises(ValueError, match="action_loss_weights"):
        DaggerConfig(phantom_seed_max=900, validation_scans=100, action_loss_weights=[1.0, 2.0])
    val = DaggerConfig(phantom_seed_max=900, validation_scans=100).validation_list()
    assert val[-1][0] == 999
    # Another DAgger seed is judged on the same scans; another validation seed is not.
    assert DaggerConfig(phantom_seed_max=900, validation_scans=100, seed=3).validation_list() == val
    other = DaggerConfig(phantom_seed_max=900, validation_scans=100, validation_seed=1)
    assert other.validation_list() != val


def test_the_searching_teacher_first_moves_to_the_probe_plus_y_side():
    n = 16
    sim = us_py.VecEnv(n, config_toml=SHORT_SCANS)
    obs = sim.reset(list(range(1000, 1000 + n)), list(range(n)))
    target_y = np.asarray(sim.ground_truth()["target_in_probe_m"])[:, 1]
    teacher, hand = np.asarray(sim.teacher_actions()), np.asarray(sim.sonographer_actions())
    w, x, y, z = np.asarray(obs["orientation"]).T
    # The probe's +y axis in base: the second column of the rotation matrix of [w, x, y, z].
    probe_y = np.stack([2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)], 1)
    across_teacher = np.einsum("ij,ij->i", teacher[:, :3], probe_y)
    across_hand = np.einsum("ij,ij->i", hand[:, :3], probe_y)
    far = np.abs(target_y) >= 0.003
    minus = far & (target_y < 0)
    assert minus.any() and (far & ~minus).any(), target_y
    # Whichever side the plane is on, the searching teacher's first move is +y; the
    # ground-truth hand goes straight to the side it knows.
    assert np.all(across_teacher[far] > 0)
    assert np.all(np.sign(across_hand[far]) == np.sign(target_y[far]))
    # Reset starts a new search: the same first move again.
    sim.reset(list(range(1000, 1000 + n)), list(range(n)))
    np.testing.assert_allclose(np.asarray(sim.teacher_actions()), teacher, atol=1e-12)


def test_the_searching_teacher_finds_a_kidney_out_of_view_from_beyond_the_training_starts():
    """From 4-5 cm (beyond the training starts), where the kidney is often out of the image,
    the searching teacher (DAgger's) finds the plane at its own 10 Hz and holds it at the end
    of the scan: the far starts' ceiling."""
    n = 8
    sim = us_py.VecEnv(
        n,
        config_toml="[sim]\ncontrol_rate_hz = 10.0\n"
        "[start]\ndistance_min_m = 0.04\ndistance_max_m = 0.05\n",
    )
    sim.reset(list(range(1000, 1000 + n)), list(range(n)))
    unseen = np.asarray(sim.ground_truth()["kidney_visible_fraction"]) <= 0.0
    assert unseen.sum() >= 2, "too few starts with the kidney out of view to test the survey"
    for _ in range(300):  # the 30 s scan
        _, info = sim.step(np.asarray(sim.teacher_actions()))
    assert np.all(info["acceptable"]), sim.ground_truth()["distance_m"]


def test_the_force_loop_holds_its_setpoint_while_the_breathing_tissue_moves():
    """Issue #16, contact under motion: on a breathing patient (10 mm / 4 s) with the probe
    following the moving plane at the hand's 10 Hz, the true normal force stays within about
    1 N of the setpoint on every servo tick once the contact has settled, by the evaluation's
    own measure (``force_tracking``)."""
    root = Path(__file__).resolve().parents[2]
    n = 8
    sim = us_py.VecEnv(n, config_path=str(root / "configs/demo/sim_hand_breathing.toml"))
    sim.reset(list(range(1000, 1000 + n)), list(range(n)))
    lo, hi, sp = [], [], []
    for _ in range(300):  # the 30 s scan: 7.5 breaths
        _, info = sim.step(np.asarray(sim.teacher_actions()))
        lo.append(info["min_normal_force_n"])
        hi.append(info["max_normal_force_n"])
        sp.append(info["force_setpoint_n"])
    lo, hi, sp = (np.asarray(v) for v in (lo, hi, sp))
    assert np.all(lo <= hi)
    tracked = [
        evaluate.force_tracking(lo[:, j], hi[:, j], sp[:, j], sim.control_rate_hz) for j in range(n)
    ]
    assert np.mean([t["force_in_band_share"] for t in tracked]) > 0.995
    assert max(t["max_force_error_n"] for t in tracked) < 1.5
    assert np.median([t["max_force_error_n"] for t in tracked]) < 0.6
    # Before it settles the error is larger: the band starts at FORCE_SETTLE_S for a reason.
    first = np.maximum(np.abs(hi[0] - sp[0]), np.abs(lo[0] - sp[0]))
    assert first.max() > evaluate.FORCE_BAND_N


def test_the_searching_row_executes_the_teacher_at_the_policy_speed_it_is_set_to(trained):
    """``teacher_execution_scale`` k: the searching teacher's first executed step is k samples'
    worth of its action (dP times k), the first action being the same at any speed."""
    root, _, _ = trained
    quality = common.load_model(root / "q" / "best")
    firsts = []
    for k in (1.0, 2.0):
        sim = us_py.VecEnv(2, config_toml=SHORT_SCANS)
        eps = evaluate.rollout_batch(
            sim, None, quality, [(1000, 0), (1001, 1)], 1, {}, evaluate.SEARCHING, k
        )
        firsts.append(np.asarray([e["action_trace"][0] for e in eps]))
    np.testing.assert_allclose(firsts[1][:, :3], 2.0 * firsts[0][:, :3], rtol=1e-12)
    assert np.abs(firsts[0][:, :3]).max() > 1e-4
    with pytest.raises(ValueError, match="teacher_execution_scale = 0"):
        evaluate.EvalConfig(teacher_execution_scale=0)


@pytest.mark.parametrize("memory", [False, True], ids=["single_frame", "memory"])
def test_the_rust_loop_scans_like_the_python_evaluation(
    trained, demo_log, sim_config, tmp_path, memory
):
    """Issue #15: the same policy on the same held-out scans, once through Python (torch,
    us_py.VecEnv) and once through the Rust loop (iceoryx2 nodes, tract, lockstep): the same
    trajectory up to float arithmetic, and the same per-scan outcome."""
    import os
    from pathlib import Path

    from us_train.policies.deng import DengConfig
    from us_train.train import rust_loop

    root_dir = Path(__file__).resolve().parents[2]
    runtime = Path(os.environ.get("CARGO_TARGET_DIR", root_dir / "target")) / "debug" / "us-runtime"
    root, _, _ = trained
    policy = root / "bc" / "best"
    if memory:  # a stateful policy: its memory crosses the ONNX boundary as state tensors
        cfg = {
            **DengConfig.tiny().to_dict(),
            "history_lag": 2,
            "history_motion": "direction",
            "history_since_start": "distance",  # the scan's start pose is state too
            # So are the best view and where it was (a frozen quality network in the graph).
            "history_best_view": True,
            "execution_scale": 2.0,  # the graph executes two samples' worth per action
        }
        bc.run(
            bc.BCConfig(
                data=[demo_log], out=str(tmp_path / "mem"), model=cfg, epochs=2, batch_size=32,
                view_scorer_checkpoint=str(root / "q" / "best"),
            )
        )  # fmt: skip
        policy = tmp_path / "mem" / "best"
    export.run(
        export.ExportConfig(
            policy_checkpoint=str(policy), quality_checkpoint=str(root / "q" / "best"),
            out=str(tmp_path / "models"),
        )
    )  # fmt: skip
    ev_cfg = evaluate.EvalConfig(
        policies={"p": str(policy)}, quality_checkpoint=str(root / "q" / "best"), scans=4,
        sim_config=sim_config, max_steps=10, num_envs=4, out=str(tmp_path / "eval"),
    )  # fmt: skip
    py = evaluate.run(ev_cfg)["policies"]["p"]["episodes"]
    sim_toml = evaluate.sim_config_toml(ev_cfg)
    # A fifth scan starts at an explicit pose (a held-out phantom's, from another start seed).
    start = us_py.Env(config_toml=sim_toml).reset(1002, 7)
    explicit = {
        "phantom_seed": 1003,
        "start_position": np.asarray(start["position"]).tolist(),
        "start_orientation": np.asarray(start["orientation"]).tolist(),
    }
    scans = [*ev_cfg.scan_list(), explicit]
    summary = rust_loop.run(runtime, sim_toml, tmp_path / "models", scans, tmp_path / "rust")
    rs = rust_loop.episodes(summary)
    assert [len(e["action_trace"]) for e in rs] == [10] * 5
    np.testing.assert_allclose(rs[4]["start_position"], explicit["start_position"], atol=1e-9)
    # Teacher-forced: Python's env stepped with the Rust loop's commands reaches its states
    # exactly, and torch's action at every one of them is tract's (the 1e-4 bound).
    forced = rust_loop.replay(sim_toml, policy, scans, rs)
    assert forced["steps"] == 50, forced
    assert forced["max_state_diff_m"] < 1e-12, forced["per_scan"]
    assert forced["max_action_diff_normalised"] < 1e-4, forced
    rs = rs[:4]
    assert all(k == "fresh" for e in rs for k in e["command_kinds"])
    std = common.load_model(str(policy)).stats().action_std
    agree = rust_loop.agreement(py, rs, std)
    # From the same reset both networks see the same observation: the first actions differ
    # only by torch vs tract arithmetic (measured 2e-7 normalised)...
    first = max(
        float(np.abs((np.asarray(p["action_trace"][0]) - r["action_trace"][0]) / std).max())
        for p, r in zip(py, rs, strict=True)
    )
    assert first < 1e-5, first
    # ...and after that the states differ by ~1e-10 m, which the 8-bit image and the contact
    # amplify (measured: states within 1e-7 to 1e-6 m after 10 steps, actions within ~5e-4).
    assert agree["max_action_diff_normalised"] < 2e-3, agree
    assert agree["same_success"] == agree["same_failure"] == agree["same_steps"] == 4, agree
    # The Rust summary's metrics are the evaluation's own (us_sim::metrics on both sides).
    for p, r in zip(py, rs, strict=True):
        assert p["steps_to_target"] == r["steps_to_target"]
        assert p["final_distance_m"] == pytest.approx(r["final_distance_m"], abs=1e-5)


def test_the_evaluation_judges_a_breathing_scan_by_its_protocol(trained, tmp_path):
    """Issue #16: Python's evaluation judges each scan by its patient's breathing, through the
    one definition in us_sim::metrics: held to the end (breath held), most of the last breath
    (free breathing, with the tracking RMS over it), or a plane held inside a breath hold."""
    root, _, _ = trained
    seen = {}
    for pattern, amplitude in (("free", 0.0), ("free", 0.01), ("breath_hold", 0.01)):
        sim = tmp_path / f"{pattern}{amplitude}.toml"
        sim.write_text(
            "[sim]\ncontrol_rate_hz = 10.0\n[phantom]\n"
            f'breathing_amplitude_m = {amplitude}\nbreathing_pattern = "{pattern}"\n'
            "breath_hold_s = 2.0\nbreaths_between_holds = 1\n"
        )
        cfg = evaluate.EvalConfig(
            policies={"searching": ""}, quality_checkpoint=str(root / "q" / "best"), scans=2,
            sim_config=str(sim), max_steps=40, num_envs=2, out=str(tmp_path / sim.stem),
        )  # fmt: skip
        eps = evaluate.run(cfg)["policies"]["searching"]["episodes"]
        seen[(pattern, amplitude)] = {e["judgement"] for e in eps}
        rms = [e["tracking_rms_m"] for e in eps]
        if amplitude == 0.0:
            assert rms == [None, None]
        else:
            assert all(r is not None and 0.0 <= r < 0.05 for r in rms), rms
    assert seen == {
        ("free", 0.0): {"held_to_end"},
        ("free", 0.01): {"last_cycle"},
        ("breath_hold", 0.01): {"during_hold"},
    }
    # The breath-hold scan's judgement counts the hold: 2 s held, 4 s breathing, at 10 Hz.
    truth = us_py.VecEnv(1, config_toml=(tmp_path / "breath_hold0.01.toml").read_text())
    truth.reset([1000], [0])
    assert truth.ground_truth()["judgement"] == [("during_hold", 10)]
    held = []
    for _ in range(40):
        truth.step(np.zeros((1, 7)))
        held.append(bool(truth.ground_truth()["breath_held"][0]))
    assert held == [True] * 19 + [False] * 21, held


def test_each_patient_breathes_its_own_breath_and_the_evaluation_keeps_it(trained):
    """Issue #16: with amplitude and period ranges each phantom draws its own breath (the
    phantom seed decides, the start does not); the ground truth of VecEnv and Env and every
    evaluated scan carry it."""
    toml = (
        "[phantom]\nbreathing_amplitude_m = 0.005\nbreathing_amplitude_max_m = 0.015\n"
        "breathing_period_s = 3.0\nbreathing_period_max_s = 5.0\n"
    )
    sim = us_py.VecEnv(6, config_toml=toml)
    sim.reset(list(range(1000, 1006)), list(range(6)))
    gt = sim.ground_truth()
    amp, period = np.asarray(gt["breathing_amplitude_m"]), np.asarray(gt["breathing_period_s"])
    assert np.all((0.005 <= amp) & (amp <= 0.015)) and np.all((3.0 <= period) & (period <= 5.0))
    assert len(set(amp.round(6))) == 6 and len(set(period.round(6))) == 6
    sim.reset(list(range(1000, 1006)), [7] * 6)  # other starts, the same patients
    np.testing.assert_array_equal(sim.ground_truth()["breathing_amplitude_m"], amp)
    env = us_py.Env(config_toml=toml)
    env.reset(1003, 0)
    assert env.ground_truth()["breathing_period_s"] == period[3]
    quality = common.load_model(trained[0] / "q" / "best")
    eps = evaluate.rollout_batch(
        us_py.VecEnv(2, config_toml=toml), None, quality, [(1000, 0), (1001, 1)], 1, {},
        "sonographer",
    )  # fmt: skip
    assert [e["breathing_amplitude_m"] for e in eps] == amp[:2].tolist()


def test_scan_outcomes_keep_an_evaluation_pairable_without_its_traces(trained, tmp_path):
    """bench/experiments/scan_outcomes.py on a real eval.json: the per-step traces go, each
    scan's identity and outcome stay, and pair_evals.py pairs the compact file exactly as the
    full one."""
    root, _, _ = trained
    cfg = evaluate.EvalConfig(
        policies={"searching": ""}, quality_checkpoint=str(root / "q" / "best"), scans=3,
        max_steps=20, num_envs=3, out=str(tmp_path / "ev"),
    )  # fmt: skip
    evaluate.run(cfg)
    full_path, compact_path = tmp_path / "ev" / "eval.json", tmp_path / "kept" / "ev.json"
    script = ROOT / "bench" / "experiments"
    subprocess.run(
        [sys.executable, str(script / "scan_outcomes.py"), str(full_path), str(compact_path)],
        check=True,
    )
    full = json.loads(full_path.read_text())["policies"]["searching"]
    kept = json.loads(compact_path.read_text())["policies"]["searching"]
    assert kept["summary"] == full["summary"]
    assert [set(e) for e in kept["episodes"]] == [
        {k for k in evaluate.OUTCOME_KEYS if k in e} for e in full["episodes"]
    ]
    assert all("q_trace" not in e and "action_trace" not in e for e in kept["episodes"])
    for k in ("phantom_seed", "start_seed", "success", "final_distance_m"):
        assert [e[k] for e in kept["episodes"]] == [e[k] for e in full["episodes"]]
    assert compact_path.stat().st_size < full_path.stat().st_size / 5
    paired = [
        subprocess.run(
            [sys.executable, str(script / "pair_evals.py"), str(a), "searching", str(b),
             "searching"],
            check=True, capture_output=True, text=True,
        ).stdout
        for a, b in ((full_path, full_path), (full_path, compact_path))
    ]  # fmt: skip
    assert paired[0] == paired[1] and "McNemar 0 / 0" in paired[1], paired
