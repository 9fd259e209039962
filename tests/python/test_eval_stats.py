"""The statistics that make a claim about a policy, and the evaluation's failure taxonomy."""

from __future__ import annotations

import math

import numpy as np
import pytest
from us_train import stats
from us_train.train import eval as evaluate


def test_wilson_interval_matches_hand_computed_values():
    # 5 of 10: centre 0.5, half-width z sqrt(0.025 + z^2/400) / (1 + z^2/10).
    lo, hi = stats.wilson_interval(5, 10)
    assert lo == pytest.approx(0.2366, abs=1e-4) and hi == pytest.approx(0.7634, abs=1e-4)
    # At 0 of 10 the interval still has width (the normal approximation would give [0, 0]).
    lo, hi = stats.wilson_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.2775, abs=1e-4)
    # 190 of 200: the target needs a lower bound >= 90 %.
    lo, _ = stats.wilson_interval(190, 200)
    assert lo == pytest.approx(0.9102, abs=1e-3)
    with pytest.raises(ValueError, match="successes"):
        stats.wilson_interval(11, 10)


def test_mcnemar_exact_counts_only_the_discordant_scans():
    a = [True] * 10 + [False] * 2 + [True] * 50 + [False] * 30
    b = [False] * 10 + [True] * 2 + [True] * 50 + [False] * 30
    r = stats.mcnemar_exact(a, b)
    assert (r["a_only"], r["b_only"]) == (10, 2)
    # Two-sided exact: 2 P(X <= 2), X ~ Bin(12, 1/2) = 2 (1 + 12 + 66) / 4096.
    assert r["p"] == pytest.approx(2 * 79 / 4096)
    # The 10 won vs 16 lost: p = 0.33, not a difference.
    r = stats.mcnemar_exact([True] * 10 + [False] * 16, [False] * 10 + [True] * 16)
    expected = 2 * sum(math.comb(26, i) for i in range(11)) / 2**26
    assert r["p"] == pytest.approx(expected) and 0.3 < r["p"] < 0.35
    assert stats.mcnemar_exact([True, False], [True, False])["p"] == 1.0
    with pytest.raises(ValueError, match="same scans"):
        stats.mcnemar_exact([True], [True, False])


def test_paired_bootstrap_brackets_the_mean_difference():
    rng = np.random.default_rng(0)
    base = rng.normal(0.01, 0.005, 200)
    r = stats.paired_bootstrap(base + 0.002, base)  # a constant +2 mm per scan
    assert r["mean"] == pytest.approx(0.002) and r["lo"] == pytest.approx(0.002)
    noisy = stats.paired_bootstrap(base + rng.normal(0.002, 0.004, 200), base)
    assert noisy["lo"] < noisy["mean"] < noisy["hi"] and noisy["lo"] > 0
    assert stats.paired_bootstrap(base, base + 0.001, seed=3) == stats.paired_bootstrap(
        base, base + 0.001, seed=3
    )


def _scan(**kw):
    n = len(kw.get("distance_trace", [0.02] * 5))
    s = {
        "success": False,
        "first_acceptable_step": None,
        "start_distance_m": 0.02,
        "final_distance_m": kw.get("distance_trace", [0.02] * 5)[-1],
        "distance_trace": [0.02] * n,
        "visible_trace": [0.8] * n,
        "contact_trace": [1.0] * n,
        "force_trace": [8.0] * n,
    }
    s.update(kw)
    return s


def test_each_failure_mode_is_recognised():
    assert evaluate.failure_mode(_scan(success=True)) is None
    assert evaluate.failure_mode(_scan(contact_trace=[1.0, 0.3, 1.0])) == "lost_contact"
    assert evaluate.failure_mode(_scan(first_acceptable_step=3)) == "passed_it"
    assert evaluate.failure_mode(_scan(distance_trace=[0.02, 0.03, 0.04])) == "drifted_off"
    wobble = [0.02, 0.01, 0.02, 0.01, 0.02, 0.012]
    assert evaluate.failure_mode(_scan(distance_trace=wobble)) == "oscillated"
    assert evaluate.failure_mode(_scan(visible_trace=[0.1] * 5)) == "never_found"
    assert evaluate.failure_mode(_scan(distance_trace=[0.02, 0.015, 0.012])) == "stopped_short"


def test_reversals_ignore_moves_below_the_step():
    assert evaluate.reversals([0.0, 0.002, 0.0, 0.002], 0.001) == 2
    assert evaluate.reversals([0.0, 0.0005, 0.0, 0.0005], 0.001) == 0


def test_start_direction_names_the_axis_and_side():
    assert evaluate.start_direction(np.array([0.02, 0.005, 0.0])) == ("along", "+x")
    assert evaluate.start_direction(np.array([0.001, -0.02, 0.0])) == ("across", "-y")


def test_scan_list_is_the_same_for_every_policy_and_held_out():
    cfg = evaluate.EvalConfig(scans=7, starts_per_phantom=2, phantom_seed_start=1000)
    scans = cfg.scan_list()
    assert len(scans) == 7 and scans == cfg.scan_list()
    assert [p for p, _ in scans] == [1000, 1000, 1001, 1001, 1002, 1002, 1003]
    assert len({s for _, s in scans}) == 7
    with pytest.raises(ValueError, match="held-out"):
        evaluate.EvalConfig(phantom_seed_start=5)
    with pytest.raises(ValueError, match="start_distance_m"):
        evaluate.EvalConfig(start_distance_m=[0.05, 0.03])


def test_the_start_range_goes_into_the_sim_config(tmp_path):
    sim = tmp_path / "sim.toml"
    sim.write_text("[sim]\nseed = 3\n")
    cfg = evaluate.EvalConfig(
        sim_config=str(sim), start_distance_m=[0.03, 0.05], start_tilt_deg=[5.0, 10.0]
    )
    text = evaluate.sim_config_toml(cfg)
    import us_py

    env = us_py.Env(config_toml=text)
    assert "distance_max_m = 0.05" in env.config_toml and "seed = 3" in env.config_toml
