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


def test_fisher_exact_matches_textbook_tables():
    # Fisher's tea-tasting table [[3, 1], [1, 3]]: two-sided p = 34 / 70 (Fisher 1935).
    assert stats.fisher_exact(3, 4, 1, 4) == pytest.approx(34 / 70, rel=1e-12)
    # [[1, 9], [11, 3]]: 0.002759, the worked example of Wikipedia's "Fisher's exact test".
    assert stats.fisher_exact(1, 10, 11, 14) == pytest.approx(0.0027594, rel=1e-4)
    # Symmetric in the two runs, 1 for equal rates, and it separates 54.5 % from 33.5 % of 200.
    swapped = stats.fisher_exact(67, 200, 109, 200)
    assert stats.fisher_exact(109, 200, 67, 200) == pytest.approx(swapped)
    assert stats.fisher_exact(50, 100, 50, 100) == pytest.approx(1.0)
    assert stats.fisher_exact(109, 200, 67, 200) < 1e-4 < stats.fisher_exact(109, 200, 89, 200)


def test_fisher_exact_names_a_bad_count():
    with pytest.raises(ValueError, match="b: 201 successes of 200 scans"):
        stats.fisher_exact(3, 10, 201, 200)
    with pytest.raises(ValueError, match="at least one scan"):
        stats.fisher_exact(0, 0, 1, 2)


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
    """A failed 5-step scan, 20 mm from the plane throughout, with ``kw`` replaced."""
    t = {
        "acceptable": [False] * 5,
        "q": [0.3] * 6,
        "forces": [8.0] * 5,
        "distance": [0.02] * 5,
        "visible": [0.8] * 5,
        "contact": [1.0] * 5,
        "start_distance_m": 0.02,
        "start_target_in_probe_m": [0.001, -0.02, 0.0],
    }
    t.update(kw)
    n = len(t["acceptable"])
    for k in ("forces", "distance", "visible", "contact"):
        if len(t[k]) != n:
            t[k] = (list(t[k]) * n)[:n] if len(t[k]) == 1 else t[k]
    final = {"distance_m": t["distance"][-1], "angle_rad": 0.01, "centroid_offset_mm": 1.0}
    return evaluate.scan_metrics(**t, final_gt=final)


def test_each_failure_mode_is_recognised():
    ok = _scan(acceptable=[False, False, True, True, True])
    assert ok["success"] and ok["failure"] is None and ok["steps_to_target"] == 3
    assert _scan(contact=[1.0, 0.3, 1.0, 1.0, 1.0])["failure"] == "lost_contact"
    assert _scan(acceptable=[False, True, True, False, False])["failure"] == "passed_it"
    assert _scan(distance=[0.02, 0.03, 0.04, 0.04, 0.04])["failure"] == "drifted_off"
    wobble = [0.02, 0.01, 0.02, 0.01, 0.02]
    assert _scan(distance=wobble)["failure"] == "oscillated"
    assert _scan(visible=[0.1] * 5)["failure"] == "never_found"
    assert _scan(distance=[0.02, 0.015, 0.012, 0.012, 0.012])["failure"] == "stopped_short"
    assert set(evaluate.FAILURE_MODES) == {
        "lost_contact", "passed_it", "drifted_off", "oscillated", "never_found", "stopped_short"
    }  # fmt: skip


def test_overshoot_is_a_high_q_then_a_low_one():
    assert _scan(q=[0.1, 0.9, 0.5, 0.1, 0.3, 0.3])["overshoot"]
    assert not _scan(q=[0.1, 0.5, 0.9, 0.7, 0.9, 0.9])["overshoot"]


def test_trace_lengths_must_agree():
    with pytest.raises(ValueError, match="one per executed step"):
        _scan(distance=[0.02] * 4)


def test_start_direction_names_the_axis_and_side():
    assert _scan(start_target_in_probe_m=[0.02, 0.005, 0.0])["start_side"] == "+x"
    m = _scan(start_target_in_probe_m=[0.001, -0.02, 0.0])
    assert (m["start_direction"], m["start_side"]) == ("across", "-y")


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


def test_force_tracking_judges_every_period_after_the_contact_settles():
    """The largest error over each period's smallest and largest true normal force against the
    setpoint, from FORCE_SETTLE_S on (at 2 Hz: the first two periods are not judged)."""
    lo = [5.0, 7.5, 7.6, 7.9, 6.8]
    hi = [8.1, 8.2, 8.4, 8.1, 8.0]
    sp = [8.0] * 5
    t = evaluate.force_tracking(lo, hi, sp, 2.0)
    assert t["max_force_error_n"] == pytest.approx(1.2)  # the last period's 6.8 N
    assert t["force_in_band_share"] == pytest.approx(2 / 3)
    assert evaluate.force_tracking(lo[:2], hi[:2], sp[:2], 2.0)["max_force_error_n"] is None
