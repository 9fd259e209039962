"""The demo's report generator on tiny hand-made run directories, and the demo's config logic."""

from __future__ import annotations

import json
import signal
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from us_train import demo, report
from us_train.data.video import Mp4Writer
from us_train.train import eval as evaluate

ROOT = Path(__file__).resolve().parents[2]


def _episode(phantom: int, success: bool, overshoot: bool, dist: float, q: list[float]) -> dict:
    n = len(q) - 1
    e = {
        "success": success,
        "overshoot": overshoot,
        "steps_to_target": 3 if success else None,
        "first_acceptable_step": 3 if success else None,
        "final_distance_m": dist,
        "final_angle_rad": 0.01,
        "final_centroid_offset_mm": 1.0,
        "peak_force_n": 9.0,
        "steps": n,
        "phantom_seed": phantom,
        "start_seed": 7,
        "start_distance_m": 0.02,
        "start_direction": "across",
        "start_side": "-y",
        "q_trace": q,
        "distance_trace": [0.02] * (n - 1) + [dist],
        "visible_trace": [0.8] * n,
        "contact_trace": [1.0] * n,
        "force_trace": [8.0] * n,
    }
    e["failure"] = evaluate.scan_metrics(
        [False] * (n - 1) + [success], q, e["force_trace"], e["distance_trace"],
        e["visible_trace"], e["contact_trace"], 0.02, [0.0, -0.02, 0.0],
        {"distance_m": dist, "angle_rad": 0.01, "centroid_offset_mm": 1.0},
    )["failure"]  # fmt: skip
    return e


def _summary(eps: list[dict]) -> dict:
    return evaluate.summarize(eps)


def _write(path: Path, obj) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(obj))


def make_run(tmp: Path, overshoot: bool = True) -> Path:
    """A run directory with every file the report reads, breathing-on eval left out."""
    run = tmp / "run"
    _write(
        run / "dataset.json",
        {
            "path": "logs/demos.mcap",
            "status": "complete",
            "file_size": 2_000_000,
            "episodes": [
                {"index": 0, "phantom_seed": 0, "outcome": "reached", "samples": 91},
                {"index": 1, "phantom_seed": 1, "outcome": "reached", "samples": 42},
            ],
            "labels": {"acceptable": 75, "not_acceptable": 58},
            "force": {"mean_normal_n": 7.8, "max_normal_n": 8.1},
        },
    )
    _write(
        run / "bc" / "results.json",
        {"initial_val_loss": 0.9, "zero_action_val_loss": 1.0, "best_val_loss": 0.4321,
         "best_epoch": 3, "train_samples": 100, "val_samples": 33, "num_parameters": 1234},
    )  # fmt: skip
    split = {"accuracy": 0.9, "balanced_accuracy": 0.85, "majority_rate": 0.55, "samples": 10}
    _write(run / "quality" / "results.json", {"train": split, "val": {**split, "accuracy": 0.8}})
    _write(
        run / "post_opt" / "rounds.json",
        [{"labelled_states": 40, "human_win_rate": 0.25, "tie_rate": 0.5,
          "mean_reward_policy": 0.01, "mean_reward_human": 0.02,
          "exploration_success_rate": 0.5, "mean_final_distance_m": 0.004}],
    )  # fmt: skip
    q_over = [0.1, 0.5, 0.9, 0.95, 0.1, 0.05]
    q_stop = [0.1, 0.4, 0.85, 0.9, 0.92, 0.93]
    pre = [
        _episode(1000, False, overshoot, 0.02, q_over if overshoot else [0.1] * 6),
        _episode(1001, False, False, 0.03, [0.1] * 6),
    ]
    opt = [
        _episode(1000, True, False, 0.002, q_stop),
        _episode(1001, False, False, 0.01, [0.2] * 6),
    ]
    ev = {
        "config": {"phantom_seeds": [1000, 1001], "starts_per_phantom": 1, "start_seed": 5,
                   "max_steps": 5, "video_scans": 1},
        "policies": {
            "pre-trained": {"summary": _summary(pre), "episodes": pre},
            "optimized": {"summary": _summary(opt), "episodes": opt},
        },
        "pairs": {"pre-trained vs optimized": evaluate.compare(pre, opt)},
    }  # fmt: skip
    _write(run / "eval_breathing_off" / "eval.json", ev)
    vids = run / "eval_breathing_off" / "videos"
    for name, i, q in (("pre-trained", 0, q_over), ("optimized", 0, q_stop)):
        with Mp4Writer(vids / f"{name}_phantom1000_{i}.mp4", fps=2.0) as w:
            for t in range(len(q)):
                w.write(np.full((32, 32), 40 * t, dtype=np.uint8))
    _write(
        run / "rust_eval" / "rust_eval.json",
        {"available": False, "config": "x.toml", "reason": "us-runtime exited 1: not implemented"},
    )
    _write(
        run / "timings.json",
        {"scale": "default", "stages": {"record": 1.5, "bc": 10.25},
         "commands": {"record": [f"{Path.cwd()}/target/debug/us-runtime record --demos 2"]}},
    )  # fmt: skip
    return run


def test_report_tables_come_from_the_run(tmp_path):
    """Every number in the tables is the one in the run's JSON; missing parts say so."""
    run = make_run(tmp_path)
    md = report.generate(run, tmp_path / "report").read_text()
    # Dataset: episodes, summed samples and label counts of the inspect JSON.
    assert "| demonstrations (episodes) | 2 |" in md
    assert "| samples (10 Hz) | 133 |" in md
    assert "| acceptable (standard plane) | 75 |" in md
    # Quality accuracy beside the reference's numbers.
    assert "| validation | 10 | 80.0 % | 85.0 % | 55.0 % | 95.04 % |" in md
    assert "head trained on the policy's frozen front" in md  # results.json has no train_front
    # Comparison: 0/2 vs 1/2 successes with their Wilson intervals, 1/2 vs 0/2 overshoots,
    # median final distances 25.0 / 6.0 mm.
    assert "| breathing off | behaviour-cloned | 2 | 0.0 % [0-66] | 50.0 % | 25.0 |" in md
    assert "| breathing off | post-optimized | 2 | 50.0 % [9-91] | 0.0 % | 6.0 |" in md
    # One scan of two: McNemar cannot tell them apart, and the report says so.
    assert "**not distinguishable from**" in md and "p = 1" in md
    assert "| breathing off | behaviour-cloned vs post-optimized | 0 | 1 | 1 |" in md
    # The failure taxonomy and the side table come from the episodes.
    # 20 mm at the end from a 20 mm start: stopped short; 30 mm: drifted off.
    assert "| breathing off | behaviour-cloned | 0.0 % [0-66] | 0 | 0 | 1 | 0 | 0 | 1 |" in md
    assert "| breathing off | behaviour-cloned | — | — | — | 0/2 (0.0 %) |" in md
    assert "Free breathing: not available" in md
    assert "Starts beyond training: not available" in md
    assert (tmp_path / "report" / "success_vs_start_distance.png").stat().st_size > 5000
    # The Rust step failed: its reason is reported, not hidden.
    assert "Not available: us-runtime exited 1: not implemented" in md
    # Timings: per stage and the sum; commands without the machine's absolute path.
    assert "| **whole demo** (record → report) | **11.8** |" in md
    assert "\ntarget/debug/us-runtime record --demos 2\n" in md


def test_report_strips_videos_and_html(tmp_path):
    """Strips are drawn from the eval's MP4s, the MP4s are linked, HTML has the same tables."""
    run = make_run(tmp_path)
    out = tmp_path / "report"
    md = report.generate(run, out).read_text()
    for stem in ("bc_overshoot", "optimized_target"):
        assert (out / f"{stem}.png").stat().st_size > 1000
        assert (out / f"{stem}.mp4").stat().st_size > 0
        assert f"]({stem}.mp4)" in md
    assert "memory_dagger_target" not in md  # no memory policy in this run
    # An optimized policy that never stops at the target on video; a memory + DAgger one that does.
    ev_path = run / "eval_breathing_off" / "eval.json"
    ev = json.loads(ev_path.read_text())
    stop = ev["policies"]["optimized"]["episodes"][0]
    miss = [
        _episode(1000, False, False, 0.02, [0.1] * 6),
        *ev["policies"]["optimized"]["episodes"][1:],
    ]
    ev["policies"]["optimized"]["episodes"] = miss
    ev["policies"]["memory+dagger"] = {"summary": _summary([stop]), "episodes": [stop]}
    _write(ev_path, ev)
    with Mp4Writer(
        run / "eval_breathing_off" / "videos" / "memory+dagger_phantom1000_0.mp4", 2.0
    ) as w:
        for t in range(6):
            w.write(np.full((32, 32), 40 * t, dtype=np.uint8))
    md2 = report.generate(run, tmp_path / "r_ours").read_text()
    assert "among those recorded on video (the first 1 of each evaluation)" in md2
    assert "](optimized_same_start.mp4)" in md2 and "](memory_dagger_target.mp4)" in md2
    assert "Memory + DAgger scan (ours) that stops at the target: phantom 1000" in md2
    page = (out / "index.html").read_text()
    assert page.startswith("<!DOCTYPE html>")
    n_md_rows = sum(1 for ln in md.splitlines() if ln.startswith("| ") and "---" not in ln)
    assert page.count("<tr>") == n_md_rows
    assert '<a href="bc_overshoot.mp4">' in page


def test_report_says_when_nothing_overshoots(tmp_path):
    """No overshooting behaviour-cloned scan: the report says so instead of showing one."""
    run = make_run(tmp_path, overshoot=False)
    out = tmp_path / "report"
    md = report.generate(run, out).read_text()
    assert "No behaviour-cloned scan that overshoots" in md
    assert not (out / "bc_overshoot.png").exists()


def test_verdict_is_the_paired_test_not_the_rates():
    """Better or worse only where McNemar's exact test says so on the same scans."""

    def ev(pre_ok: list[bool], opt_ok: list[bool]) -> dict:
        pre = [_episode(1000 + i, ok, False, 0.01, [0.1, 0.9]) for i, ok in enumerate(pre_ok)]
        opt = [_episode(1000 + i, ok, False, 0.01, [0.1, 0.9]) for i, ok in enumerate(opt_ok)]
        return {
            "policies": {"pre-trained": {"summary": _summary(pre)},
                         "optimized": {"summary": _summary(opt)}},
            "pairs": {"pre-trained vs optimized": evaluate.compare(pre, opt)},
        }  # fmt: skip

    assert "**better than**" in report.verdict(ev([False] * 12, [True] * 10 + [False] * 2))
    assert "**worse than**" in report.verdict(ev([True] * 12, [False] * 12))
    # +1 scan of 20 is noise.
    assert "**not distinguishable from**" in report.verdict(
        ev([True] * 12 + [False] * 8, [True] * 13 + [False] * 7)
    )


@pytest.mark.parametrize("scale", ["default", "paper"])
def test_demo_scale_configs_load(scale):
    """Both shipped scale configs have every table; paper scale records 100 demonstrations."""
    cfg = demo.load_scale(ROOT / "configs" / "demo" / f"{scale}.toml")
    ev = evaluate.EvalConfig(**cfg["eval"])
    assert len(ev.scan_list()) >= 200 and all(p >= 1000 for p, _ in ev.scan_list())
    for table in ("eval_far", "eval_breathing"):
        evaluate.EvalConfig(**{**cfg["eval"], **cfg.get(table, {})})
    if scale == "paper":
        assert cfg["record"]["demos"] == 100
    if "dagger" in cfg:  # the memory + DAgger stages' tables are valid configs of theirs
        from us_train.policies.deng import DengConfig
        from us_train.train.dagger import DaggerConfig

        DaggerConfig(**cfg["dagger"])
        model = DengConfig(**cfg["memory_bc"]["model"])
        assert model.history_lag > 0
        # The searching row is the memory policy's ceiling at its own speed.
        assert ev.teacher_execution_scale == model.execution_scale
        assert (ROOT / cfg["sim_config_search"]).is_file()


def test_a_half_configured_memory_stage_is_refused(tmp_path):
    p = tmp_path / "half.toml"
    text = (ROOT / "configs" / "demo" / "default.toml").read_text()
    p.write_text(text.replace("[dagger]", "[dagger_unused]").replace("\nteacher =", "\n#"))
    with pytest.raises(ValueError):
        demo.load_scale(p)
    p.write_text(text.replace('sim_config_search = "configs/demo/sim_search.toml"', ""))
    with pytest.raises(ValueError, match="go together"):
        demo.load_scale(p)


def _stub_pipeline(tmp_path, monkeypatch, jobs, stage_fn):
    cfg = demo.load_scale(ROOT / "configs" / "demo" / "default.toml")
    cfg = {**cfg, "out": str(tmp_path / "run"), "report": str(tmp_path / "report"), "jobs": jobs}
    pipeline = demo.Pipeline(cfg, ROOT)
    for stage in [*demo.STAGES, "report"]:
        monkeypatch.setattr(pipeline, stage, lambda stage=stage: stage_fn(stage))
    return pipeline


def test_demo_runs_a_range_of_stages_without_the_report(tmp_path, monkeypatch):
    """``--from A --to B`` runs A..B in order, times them, and writes no report."""
    ran: list[str] = []
    pipeline = _stub_pipeline(tmp_path, monkeypatch, 1, ran.append)
    pipeline.run("bc", "dagger")
    assert ran == ["bc", "quality", "post_opt", "eval_reference", "memory_bc", "dagger"]
    timings = json.loads((tmp_path / "run" / "timings.json").read_text())
    assert set(timings["stages"]) == set(ran) and "total_s" not in timings
    with pytest.raises(SystemExit, match="--to bc comes before --from dagger"):
        demo.main(["--from", "dagger", "--to", "bc"])


def test_demo_runs_the_two_training_chains_side_by_side(tmp_path, monkeypatch):
    """With 2 jobs, bc and memory_bc run at the same time (each waits for the other at a
    barrier, which would time out if they ran one after the other); each chain stays in order,
    and the whole run counts the slower chain, not the sum."""
    import threading

    meet = threading.Barrier(2, timeout=10)
    last = threading.Barrier(2, timeout=10)
    ran: list[str] = []

    def stage(name):
        if name in ("bc", "memory_bc"):
            meet.wait()
        if name in ("eval", "rust_eval"):  # the last evaluations beside the Rust loop
            last.wait()
        ran.append(name)

    pipeline = _stub_pipeline(tmp_path, monkeypatch, 2, stage)
    steps = pipeline.schedule(demo.STAGES)
    assert steps[2] == [list(lane) for lane in demo.LANES]
    assert steps[-1] == [list(lane) for lane in demo.FINAL_LANES]
    pipeline.run()
    assert sorted(set(ran)) == sorted([*demo.STAGES, "report"])
    for lane in demo.LANES:
        assert [s for s in ran if s in lane] == list(lane)
    assert ran.index("dagger") < ran.index("export") and ran.index("post_opt") < ran.index("export")
    pipeline.timings["stages"] = {s: 1.0 for s in demo.STAGES}
    pipeline.timings["stages"].update(quality=10.0, dagger=20.0)
    # record, inspect, max(bc + quality + post_opt + eval_reference, memory_bc + dagger),
    # export, then max(eval, rust_eval).
    assert pipeline.whole_run_s() == 2 + 21 + 1 + 1
    # Each Python stage gets its share of the cores, unless its table says otherwise.
    assert json.loads(Path(pipeline.write_config("bc", {})).read_text()) == {
        "num_threads": pipeline.threads
    }
    assert json.loads(Path(pipeline.write_config("bc", {"num_threads": 3})).read_text()) == {
        "num_threads": 3
    }


def test_demo_evaluates_the_reference_policies_first_and_reuses_them(tmp_path, monkeypatch):
    """``eval_reference`` evaluates every policy but the memory one's into reference_evals/;
    ``eval`` then evaluates every policy, pointing each evaluation at its earlier results."""
    pipeline = _stub_pipeline(tmp_path, monkeypatch, 2, lambda s: None)
    monkeypatch.undo()  # the real eval_reference / eval; only their commands are stubbed
    argvs: list[list[str]] = []
    monkeypatch.setattr(pipeline, "sh", lambda stage, argv, **kw: argvs.append(argv) or (0, ""))
    pipeline.eval_reference()
    early = {Path(a[-1]).stem: json.loads(Path(a[-1]).read_text()) for a in argvs}
    assert set(early) == {f"{name}_reference" for name, _ in pipeline.eval_runs()}
    off = early["eval_breathing_off_reference"]
    assert set(off["policies"]) == {"pre-trained", "optimized", "sonographer", "searching"}
    assert Path(off["out"]) == pipeline.reference_eval_dir("eval_breathing_off")
    # Only the breathing-off evaluation has results to reuse here.
    (Path(off["out"]) / "eval.json").parent.mkdir(parents=True)
    (Path(off["out"]) / "eval.json").write_text("{}")
    argvs.clear()
    pipeline.eval()
    final = {Path(a[-1]).stem: json.loads(Path(a[-1]).read_text()) for a in argvs}
    assert "memory+dagger" in final["eval_breathing_off"]["policies"]
    assert final["eval_breathing_off"]["reuse"] == [str(Path(off["out"]) / "eval.json")]
    assert final["eval_far"]["reuse"] == []
    assert Path(final["eval_far"]["out"]) == Path(pipeline.out) / "eval_far"
    assert pipeline._breathing_off_done.is_set()  # the Rust loop beside it may go on


def test_demo_reference_evaluations_take_a_second_core_once_the_other_lane_is_done(
    tmp_path, monkeypatch
):
    """While a lane runs beside it, ``eval_reference`` runs one evaluation at a time; once the
    other lane has finished, two."""
    import threading

    pipeline = _stub_pipeline(tmp_path, monkeypatch, 2, lambda s: None)
    monkeypatch.undo()
    lock, running, most = threading.Lock(), [0], []

    def sh(stage, argv, **kw):
        with lock:
            running[0] += 1
            most.append(running[0])
        time.sleep(0.3)  # long beside the waits below, on a slow machine too
        with lock:
            running[0] -= 1
        return 0, ""

    monkeypatch.setattr(pipeline, "sh", sh)
    pipeline._lane_finished.clear()  # DAgger's lane still runs
    t = threading.Thread(target=pipeline.eval_reference)
    t.start()
    time.sleep(0.4)
    beside = list(most)
    pipeline._lane_finished.set()  # it is done
    t.join(timeout=10)
    assert len(most) == len(pipeline.eval_runs()) and max(beside) == 1 and max(most) == 2


def test_demo_stops_the_other_chain_when_one_fails(tmp_path, monkeypatch):
    """A failing stage terminates the command running beside it, and the run fails."""
    codes: dict[str, int] = {}
    pipeline = _stub_pipeline(tmp_path, monkeypatch, 2, lambda s: None)
    assert pipeline.sh("bc", [sys.executable, "-c", "print('to stdout')"]) == (0, "to stdout\n")

    def failing():
        time.sleep(0.5)  # the other chain's command is running by now
        pipeline.sh("bc", [sys.executable, "-c", "raise SystemExit(3)"])

    def slow():
        codes["memory_bc"] = pipeline.sh("memory_bc", ["sleep", "60"], check=False)[0]

    monkeypatch.setattr(pipeline, "bc", failing)
    monkeypatch.setattr(pipeline, "memory_bc", slow)
    with pytest.raises(SystemExit, match=r"stage bc failed \(exit 3\)"):
        pipeline.run("bc", "dagger")
    assert codes["memory_bc"] == -signal.SIGTERM  # stopped, not waited out
    assert "dagger" not in pipeline.timings["stages"]  # nothing after it started


def test_demo_jobs_key_is_checked(tmp_path):
    p = tmp_path / "jobs.toml"
    text = (ROOT / "configs" / "demo" / "default.toml").read_text()
    assert "\njobs = 2" in text
    p.write_text(text.replace("\njobs = 2", "\njobs = 0"))
    with pytest.raises(ValueError, match="jobs = 0; expected an integer >= 1"):
        demo.load_scale(p)


def test_demo_set_overrides_keys_of_the_scale_config_through_its_tables():
    path = ROOT / "configs" / "demo" / "default.toml"
    base = demo.load_scale(path)
    sets = ["dagger.rounds=2", "memory_bc.model.history_lag=3", "record.demos=20",
            "eval_far.start_tilt_deg=[4.0, 8.0]"]  # fmt: skip
    cfg = demo.load_scale(path, sets)
    assert cfg["dagger"]["rounds"] == 2 and cfg["record"]["demos"] == 20
    assert cfg["memory_bc"]["model"] == {**base["memory_bc"]["model"], "history_lag": 3}
    assert cfg["eval_far"]["start_tilt_deg"] == [4.0, 8.0]
    assert demo.load_scale(path) == base  # the file is untouched
    with pytest.raises(ValueError, match="record.demos must be >= 2"):
        demo.load_scale(path, ["record.demos=1"])
    with pytest.raises(ValueError, match=r"unknown keys \['dager'\]"):
        demo.load_scale(path, ["dager.rounds=2"])


def test_demo_config_errors_name_the_problem(tmp_path):
    """A missing table and an unknown key are errors that name them."""
    p = tmp_path / "bad.toml"
    text = (ROOT / "configs" / "demo" / "default.toml").read_text()
    p.write_text(text.replace("[post_opt]", "[post_optimisation]"))
    with pytest.raises(
        ValueError, match=r"missing .*'post_opt'.*unknown keys \['post_optimisation'\]"
    ):
        demo.load_scale(p)


def test_report_rust_closed_loop_against_python_on_the_same_scans(tmp_path):
    """A Rust run that worked: both loops' rates on the same scans and their agreement."""
    run = make_run(tmp_path)
    eps = [
        _episode(1000, True, False, 0.001, [0.2, 0.9]),
        _episode(1001, False, True, 0.02, [0.9, 0.1]),
    ]
    from us_train.train import rust_loop

    for e in eps:
        e["action_trace"] = [[1e-3] * 7]
    agree = rust_loop.agreement(eps, eps, [1e-3] * 7)
    _write(
        run / "rust_eval" / "rust_eval.json",
        {"available": True, "policy": "optimized", "python": _summary(eps),
         "rust": _summary(eps), "pair": evaluate.compare(eps, eps), "agreement": agree,
         "gate": {"fresh": 20, "deadline_misses": 0, "rejected_non_finite": 0},
         "replay": {"scans": 2, "steps": 20, "max_state_diff_m": 0.0,
                    "max_action_diff_normalised": 3.4e-7},
         "loop_latency": {"count": 20, "p50_s": 0.0042, "p99_s": 0.011, "max_s": 0.012}},
    )  # fmt: skip
    md = report.generate(run, tmp_path / "report").read_text()
    assert "Same outcome on 2 of 2 scans" in md
    assert "20 steps of 2 scans, states equal to 0 m, torch's action within 3.4e-07" in md
    assert "p50 4.2 ms, p99 11.0 ms, max 12.0 ms over 20 periods" in md
    assert "| Rust (us-runtime: iceoryx2 nodes, tract) | 2 | 50.0 % [9-91] |" in md
    assert "20 fresh actions, 0 deadline misses" in md


def test_success_vs_start_plots_bins_where_every_or_no_scan_succeeded(tmp_path):
    from us_train import plots

    # Wilson's bounds at k = n and k = 0 are 1 and 0 only up to rounding; the error bars
    # must not come out negative (the sonographer succeeds on every scan).
    d = [0.011, 0.012, 0.013, 0.021, 0.022, 0.023]
    scans = {"all": [(x, True) for x in d], "none": [(x, False) for x in d]}
    plots.plot_success_vs_start(tmp_path / "s.png", scans)
    assert (tmp_path / "s.png").stat().st_size > 5_000


def test_learning_curve_plots_rates_at_the_edges(tmp_path):
    """0 % and 100 % points (Wilson's bounds round past 0 and 1) still plot."""
    from us_train import plots

    pts = [(100, 0, 200), (300, 103, 200), (1000, 200, 200)]
    plots.plot_learning_curve(tmp_path / "lc.png", {"bc": pts})
    assert (tmp_path / "lc.png").stat().st_size > 5000


def test_report_breathing_section_reads_each_protocol_and_its_breath(tmp_path):
    """Issue #16: the breathing table (free breathing and breath hold, each policy) with the
    tracking error, and the breath's numbers read from the evaluation's own sim config."""
    run = make_run(tmp_path)
    root = Path(__file__).resolve().parents[2]
    for d, sim, rms in (
        ("eval_breathing_on", "configs/demo/sim_breathing.toml", 0.0061),
        ("eval_breath_hold", "configs/demo/sim_breath_hold.toml", 0.0012),
    ):
        _write(run / d / "eval.json", _breathing_eval(root / sim, "pre-trained", rms))
    md = report.generate(run, tmp_path / "report").read_text()
    # No 10 Hz breathing policy in this run (make demo without BREATHING=1): no such rows.
    assert "policy's 10 Hz loop |" not in md and "policy's 10 Hz loop: not" not in md
    assert "## A breathing patient (free breathing and breath hold)" in md
    row = "| free breathing | behaviour-cloned | 1 | 100.0 % [21-100] | 6.1 | 2.0 | 0.42 / 0.42 |"
    assert row + " 100.0 % |" in md
    assert "| breath-hold protocol | behaviour-cloned | 1 | 100.0 % [21-100] | 1.2 | 2.0 |" in md
    assert "periods within ±1 N" in md and "from 1 s into the scan on" in md
    assert "±10 mm cranio-caudally with a 4 s breath (peak speed 15.7 mm/s)" in md
    assert "holds at end-expiration for 12 s, breathes 2 times" in md
    # The distance from the moving plane over time, both protocols, at the sims' 2 Hz.
    assert "![distance from the moving standard plane over time" in md
    assert (tmp_path / "report" / "breathing_tracking.png").stat().st_size > 5_000
    # `make demo BREATHING=1` adds the 10 Hz breathing ensemble under both protocols.
    for d, sim in (("breathing_on", "sim_hand_breathing"), ("breath_hold", "sim_hand_breath_hold")):
        ev = _breathing_eval(root / f"configs/demo/{sim}.toml", "breathing ensemble", 0.0023)
        _write(run / "breathing_10hz" / "ensemble" / d / "eval.json", ev)
    q_png = run / "breathing_10hz" / "ensemble" / "breathing_on" / "confidence.png"
    cv2.imwrite(str(q_png), np.full((8, 8, 3), 200, np.uint8))  # eval's q(s) plot, as it writes
    md = report.generate(run, tmp_path / "report").read_text()
    label = "breathing ensemble (ours: three 1 s memory policies) | 1 | 100.0 % [21-100] | 2.3 |"
    assert f"| free breathing, policy's 10 Hz loop | {label}" in md
    assert f"| breath hold, policy's 10 Hz loop | {label}" in md
    assert "| free breathing | behaviour-cloned | 1 | 100.0 % [21-100] | 6.1 |" in md
    # q(s) through the breaths: the 10 Hz policy's plot beside the 2 Hz ones.
    assert "](confidence_breathing_on_10hz.png)" in md
    assert (
        tmp_path / "report" / "confidence_breathing_on_10hz.png"
    ).read_bytes() == q_png.read_bytes()


def _breathing_eval(sim: Path, policy: str, rms: float) -> dict:
    """A breathing evaluation of one scan by ``policy`` with tracking RMS ``rms`` under ``sim``."""
    eps = [_episode(1000, True, False, 0.002, [0.5] * 6)]
    eps[0]["tracking_rms_m"] = rms
    eps[0].update(max_force_error_n=0.42, force_in_band_share=1.0)
    return {
        "config": {"sim_config": str(sim)},
        "policies": {policy: {"summary": _summary(eps), "episodes": eps}},
        "pairs": {},
    }


def test_report_shows_the_experiment_rows_labelled_as_such(tmp_path):
    """Issue #13: the oracle row and the learning curve, from the experiment scripts' committed
    results, named as experiments (not measured by the run)."""
    figs = tmp_path / "figures"
    _write(
        figs / "oracle_row.json",
        {"policy": "oracle", "source": "bench/experiments/oracle_and_aggregate.sh", "scans": 200,
         "phantom_seed_start": 1000, "start_seed": 20210, "success_rate": 1.0,
         "success_ci95": [0.981, 1.0], "overshoot_rate": 0.0,
         "median_final_distance_m": 0.0006, "mean_steps_to_target": 27.8},
    )  # fmt: skip
    _write(
        figs / "learning_curve_bc.json",
        [{"demos": 100, "scans": 200, "success_rate": 0.33, "success_ci95": [0.27, 0.40]},
         {"demos": 300, "scans": 200, "success_rate": 0.515, "success_ci95": [0.446, 0.583]}],
    )  # fmt: skip
    blocks = report.experiments_section(tmp_path / "out", figs)
    md = report.to_markdown(blocks)
    assert "(experiment scripts)" in md
    row = "| ground-truth offset as an input (oracle) | 200 | 100.0 % [98-100] | 0.0 % | 0.6 |"
    assert row in md
    assert "100 demonstrations 33.0 % [27-40], 300 demonstrations 51.5 % [45-58]" in md
    assert "Not available" in report.to_markdown(report.experiments_section(tmp_path, tmp_path))


def test_report_shows_the_peer_table_from_the_peer_script(tmp_path):
    """Issue #17: bench/experiments/peers_table.py turns the peers' evaluation into the table the
    report shows (labelled as an experiment), with each row's training time and paired test."""
    import subprocess
    import sys

    q = [0.1, 0.5, 0.9]
    eps = [_episode(1000 + i, True, False, 0.001, q) for i in range(4)]
    worse = [_episode(1000 + i, i == 0, False, 0.001 if i == 0 else 0.02, q) for i in range(4)]
    ev = {
        "config": {"phantom_seed_start": 1000, "start_seed": 20210},
        "policies": {
            "pre-trained": {"summary": _summary(eps), "episodes": eps},
            "act": {"summary": _summary(worse), "episodes": worse},
        },
        "pairs": {
            "pre-trained vs act": {"mcnemar": {"a_only": 3, "b_only": 0, "p": 0.25}},
        },
    }
    _write(tmp_path / "peers" / "eval" / "eval.json", ev)
    _write(tmp_path / "timings.json", {"stages": {"bc": 374.4, "post_opt": 369.0}})
    elapsed = "\tElapsed (wall clock) time (h:mm:ss or m:ss): 1:02:03.5\n"
    (tmp_path / "act_time.txt").write_text(elapsed)
    figs = tmp_path / "figures"
    figs.mkdir()
    script = ROOT / "bench" / "experiments" / "peers_table.py"
    args = [tmp_path / "peers" / "eval" / "eval.json", tmp_path / "timings.json",
            tmp_path / "act_time.txt", figs / "peers.json"]  # fmt: skip
    subprocess.run([sys.executable, str(script), *map(str, args)], check=True)
    table = json.loads((figs / "peers.json").read_text())
    act = next(r for r in table["rows"] if r["policy"] == "act")
    assert act["train_wall_s"] == pytest.approx(3723.5)
    assert act["vs_pre_trained"]["a_only"] == 3
    # Another evaluation of the same scans adds its row, paired against its own behaviour
    # cloning (a second run of the same script replaces it, no duplicate).
    ev2 = {
        "config": {"phantom_seed_start": 1000, "start_seed": 20210},
        "policies": {
            "pre-trained": {"summary": _summary(worse), "episodes": worse, "checkpoint": "b"},
            "diffusion": {"summary": _summary(eps), "episodes": eps},
        },
        "pairs": {"pre-trained vs diffusion": {"mcnemar": {"a_only": 0, "b_only": 3, "p": 0.25}}},
    }
    _write(tmp_path / "peers" / "eval_diffusion" / "eval.json", ev2)
    add = [str(script), "--add", str(tmp_path / "peers" / "eval_diffusion" / "eval.json"),
           "diffusion", str(tmp_path / "missing_time.txt"), str(figs / "peers.json")]  # fmt: skip
    for _ in range(2):
        subprocess.run([sys.executable, *add], check=True)
    table = json.loads((figs / "peers.json").read_text())
    assert [r["policy"] for r in table["rows"]] == ["pre-trained", "act", "diffusion"]
    diff = table["rows"][-1]
    assert diff["paired_pre_trained"] == {"checkpoint": "b", "success_rate": 0.25}
    assert diff["train_wall_s"] is None
    # Inference times (bench/experiments/peer_inference.py's fields): a chunking peer's
    # planning call beside its median, our network's rows tract's figure.
    diff["inference_ms"] = {"median": 0.8, "p99": 40.0, "plan_ms": 35.2}
    table["tract_ms"] = {"median": 0.4926, "p99": 0.6}
    (figs / "peers.json").write_text(json.dumps(table))
    md = report.to_markdown(report.peers_section(figs))
    assert "(experiment script)" in md
    assert "| pre-trained | 4 | 100.0 % [51-100] |" in md and "| 374 | 0.49 (tract) | — |" in md
    assert "| act | 4 | 25.0 % [5-70] |" in md and "| 3724 | — | 3 / 0, p = 0.25 |" in md
    assert "| 0.8 (planning 35) | 0 / 3, p = 0.25 (against a behaviour-cloned 25.0 %) |" in md
    assert "Not available" in report.to_markdown(report.peers_section(tmp_path / "none"))


def test_peer_inference_times_a_policy_in_the_closed_loop_and_fills_the_table(tmp_path):
    """bench/experiments/peer_inference.py: every act() of a real policy in the real env, timed,
    lands in its row of the peer table (and tract's figure from make bench's results)."""
    import subprocess
    import sys

    from us_train import common
    from us_train.policies.deng import DengConfig, DengPolicy

    common.save_model(tmp_path / "tiny", DengPolicy(DengConfig.tiny()), {"kind": "test"})
    table = {"phantom_seed_start": 1000, "start_seed": 20210,
             "rows": [{"policy": "tiny"}, {"policy": "pre-trained"}]}  # fmt: skip
    (tmp_path / "peers.json").write_text(json.dumps(table))
    bench = {"figures": [{"name": "infer.policy_step_median.tract", "value": 492.6},
                         {"name": "infer.policy_step_p99.tract", "value": 599.6}]}  # fmt: skip
    (tmp_path / "results.json").write_text(json.dumps(bench))
    script = ROOT / "bench" / "experiments" / "peer_inference.py"
    args = [str(tmp_path / "peers.json"), f"tiny={tmp_path / 'tiny'}",
            f"tract={tmp_path / 'results.json'}", "--scans", "1", "--steps", "8"]  # fmt: skip
    subprocess.run([sys.executable, str(script), *args], check=True, cwd=ROOT)
    out = json.loads((tmp_path / "peers.json").read_text())
    t = out["rows"][0]["inference_ms"]
    assert 0 < t["median"] <= t["p99"] < 1000
    assert "inference_ms" not in out["rows"][1]  # not measured: left alone
    assert out["tract_ms"]["median"] == pytest.approx(0.4926)


def test_report_dagger_section_shows_each_round_and_the_policy_kept(tmp_path):
    run = make_run(tmp_path)
    per_round = [
        {"round": r, "validation_success_rate": k / 4, "validation_successes": k,
         "validation_median_final_distance_m": d}
        for r, k, d in ((0, 1, 0.02), (1, 3, 0.002), (2, 2, 0.003))
    ]  # fmt: skip
    rounds = [
        {"round": r, "beta": 0.5**r, "labelled_states": 120, "pushed_scans": 3 - r,
         "exploration_success_rate": 0.5, "direction_cosine": 0.8, **per_round[r]}
        for r in (1, 2)
    ]  # fmt: skip
    rounds[0].update(rollout_s=31.6, retrain_s=72.9)  # round 2 as a run from before they were kept
    validation = {"scans": 4, "phantom_seeds": [900, 903], "per_round": per_round}
    res = {"rounds": rounds, "selected_round": 1, "validation": validation}
    _write(run / "dagger" / "results.json", res)
    pushes = {"push_share": 1.0, "push_translation_m": 0.03, "push_tilt_rad": 0.14,
              "push_steps": 6, "push_latest_start": 30}  # fmt: skip
    _write(run / "configs" / "dagger.json", pushes)
    md = report.generate(run, tmp_path / "report").read_text()
    # 3 of 4 with its Wilson interval, the median distance in mm, and the kept round marked.
    assert "| 1 | 0.500 | 120 | 2 | 50.0 % | 0.80 | 75.0 % [30-95] | 2.0 | 32 / 73 | yes |" in md
    assert "| 2 | 0.250 | 120 | 1 | 50.0 % | 0.80 | 50.0 % [15-85] | 3.0 | — |  |" in md
    assert "| 0 (start) | — | — | — | — | — | 25.0 % [5-70] | 20.0 | — |  |" in md
    assert "phantoms 900-903" in md and "(round 1)" in md
    # How the scans were pushed, from the run's DAgger config.
    assert "from a random step in 0-29, for 6 steps, by up to 30 mm across the beam and 8°" in md
    assert (tmp_path / "report" / "dagger_rounds.png").stat().st_size > 5000
    # The mean of the rounds' weights as one more candidate, here the one kept.
    mean = {"averaged_rounds": [1, 2], "validation_success_rate": 1.0, "validation_successes": 4,
            "validation_median_final_distance_m": 0.001}  # fmt: skip
    _write(run / "dagger" / "results.json", {**res, "selected_round": "mean", "mean": mean})
    md = report.generate(run, tmp_path / "r_mean").read_text()
    mean_row = "| mean of rounds 1-2 (weights) | — | — | — | — | — | 100.0 % [51-100] | 1.0 | — |"
    assert mean_row + " yes |" in md
    assert "| 1 | 0.500 | 120 | 2 | 50.0 % | 0.80 | 75.0 % [30-95] | 2.0 | 32 / 73 |  |" in md
    assert "(the mean of the rounds)" in md and "one more candidate" in md
    # No scan pushed: no word of pushes.
    unpushed = [{**e, "pushed_scans": 0} for e in rounds]
    _write(run / "dagger" / "results.json", {**res, "rounds": unpushed})
    assert "moved off its course" not in report.generate(run, tmp_path / "r_nopush").read_text()
    # A run without the policy with memory has no such section.
    (run / "dagger" / "results.json").unlink()
    assert "DAgger rounds" not in report.generate(run, tmp_path / "r2").read_text()
