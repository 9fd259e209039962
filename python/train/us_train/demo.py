"""``make demo``: the reference method end to end, then the report.

Stages (each one a real CLI run, timed, its output kept in ``OUT/logs/<stage>.log``):
record (``us-runtime record``) -> inspect (``us-runtime inspect --json``) -> bc -> quality ->
post-opt -> eval_reference (the evaluations of the reference's policies and the teachers) ->
memory_bc -> dagger (the policy with memory, beyond the reference; with the scale's
``[memory_bc]`` / ``[dagger]``) -> export of the best policy -> eval with breathing off and on
(``us-train eval``, the same held-out phantoms and start poses for every policy; the results
of eval_reference reused) -> Rust closed loop (``us-runtime --config`` in lockstep on the
first eval scans, compared with the Python evaluation of the same policy on them; reported as
not available when it fails) -> report.

With ``jobs`` >= 2 (the scale config's top-level key, default 2), the two recordings run side
by side, the reference's chain (bc -> quality -> post-opt -> eval_reference) beside the memory
policy's (memory_bc -> dagger), and the last evaluations ``jobs`` at a time beside the Rust
loop; every Python stage then gets ``cpu_count // jobs`` torch threads (``num_threads``). On
a 2-core CPU one torch thread trains as fast as two (the compact model is bound by memory
traffic, not arithmetic), so two 1-thread processes side by side do about 1.35x the work of
one.

Each stage's table of ``configs/demo/<scale>.toml`` is written as the JSON ``--config`` of that
stage (``OUT/configs/<stage>.json``), with the paths that chain the stages filled in here, so
the report can give the exact command of every stage. Seeds are fixed in the scale config.

``python -m us_train.demo [--scale default|paper] [--config FILE] [--from STAGE] [--to STAGE]
[--set KEY=VALUE ...]``
"""

from __future__ import annotations

import argparse
import collections
import concurrent.futures
import json
import os
import shlex
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from us_train import common

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

#: The stages, in order; ``--from`` restarts at one of them (earlier outputs must exist).
STAGES = [
    "record", "inspect", "bc", "quality", "post_opt", "eval_reference", "memory_bc", "dagger",
    "export", "eval", "rust_eval",
]  # fmt: skip
#: Chains of stages that need each other's outputs only from ``export`` on; with ``jobs`` >= 2
#: they run side by side (unless the memory reads the quality network: ``history_best_view``):
#: the reference's policies are trained and evaluated while DAgger trains.
LANES = (("bc", "quality", "post_opt", "eval_reference"), ("memory_bc", "dagger"))
#: The last evaluations and the Rust loop, side by side with ``jobs`` >= 2 (the Rust loop's
#: comparison waits for the Python evaluation of its scans).
FINAL_LANES = (("eval",), ("rust_eval",))
#: Policies of ``eval`` that ``eval_reference`` evaluates first (not the memory policy's).
REFERENCE_POLICIES = ("pre-trained", "optimized", "sonographer", "searching")
#: Keys the scale config must have at its top level.
REQUIRED = ["scale", "out", "report", "sim_config", "sim_config_breathing"]
#: Tables of the scale config, one per stage that takes a config.
TABLES = ["record", "bc", "quality", "post_opt", "export", "eval", "rust_eval"]
#: Optional tables: keys over [eval] for the evaluation beyond the training starts and the
#: breathing ones (``eval_hand``: the sonographer's own 10 Hz loop); the policy with memory
#: trained by DAgger (``memory_bc``: its behaviour cloning on searching demonstrations, with
#: the top-level ``sim_config_search``; ``dagger``).
OPTIONAL_TABLES = ["eval_far", "eval_breathing", "eval_hand", "memory_bc", "dagger"]
#: Optional top-level keys (the searching demonstrations' and the breathing evaluations' sims).
OPTIONAL_KEYS = [
    "jobs",
    "sim_config_search",
    "sim_config_breath_hold",
    "sim_config_hand_breathing",
    "sim_config_hand_breath_hold",
]


def load_scale(path: str | os.PathLike, sets: list[str] | None = None) -> dict[str, Any]:
    """Reads a scale config, applies ``--set`` items (``dagger.rounds=3``), and checks it has
    every key and table the pipeline needs."""
    with open(path, "rb") as f:
        cfg = common.apply_sets(None, tomllib.load(f), sets or [])
    missing = [k for k in REQUIRED + TABLES if k not in cfg]
    known = set(REQUIRED) | set(TABLES) | set(OPTIONAL_TABLES) | set(OPTIONAL_KEYS)
    unknown = sorted(set(cfg) - known)
    if ("memory_bc" in cfg) != ("dagger" in cfg) or ("dagger" in cfg) != (
        "sim_config_search" in cfg
    ):
        raise ValueError(
            f"demo config {path}: [memory_bc], [dagger] and sim_config_search go together "
            "(the policy with memory is cloned from searching demonstrations, then DAgger)"
        )
    if missing or unknown:
        raise ValueError(
            f"demo config {path}: missing keys/tables {missing}, unknown keys {unknown}; "
            f"expected keys {REQUIRED}, tables {TABLES} and optionally {OPTIONAL_TABLES}"
        )
    jobs = cfg.get("jobs", 2)
    if not isinstance(jobs, int) or isinstance(jobs, bool) or jobs < 1:
        raise ValueError(f"demo config {path}: jobs = {jobs!r}; expected an integer >= 1")
    if int(cfg["record"].get("demos", 0)) < 2:
        raise ValueError(f"demo config {path}: record.demos must be >= 2 (train and val split)")
    return cfg


#: |dO| per component above this is a sign flip of the quaternion, not a hand motion: one
#: demonstrated step turns the probe by at most max_rotation_rad = 0.1 rad (configs/sim.toml),
#: i.e. changes a unit quaternion's components by at most ~0.05.
FLIP_THRESHOLD = 0.5


def action_stats(mcap: str | os.PathLike) -> dict[str, Any]:
    """Size of the demonstrated actions, read back through the Rust reader (us_py.read_log)."""
    import us_py

    eps = us_py.read_log(str(mcap))
    a = np.concatenate([np.asarray(e["action"], dtype=np.float64) for e in eps])
    o = np.concatenate([np.asarray(e["orientation"], dtype=np.float64) for e in eps])
    flips = np.abs(a[:, 3:]).max(axis=1) > FLIP_THRESHOLD
    return {
        "samples": int(len(a)),
        "mean_abs_dp_m": np.abs(a[:, :3]).mean(axis=0).tolist(),
        "mean_abs_do": np.abs(a[:, 3:]).mean(axis=0).tolist(),
        "quaternion_sign_flips": int(flips.sum()),
        "min_abs_w": float(np.abs(o[:, 0]).min()),
        "max_abs_w": float(np.abs(o[:, 0]).max()),
    }


class Pipeline:
    """Runs the stages of one scale config and records their commands and wall times."""

    def __init__(self, cfg: dict[str, Any], root: Path) -> None:
        self.cfg = cfg
        self.root = root
        self.out = Path(cfg["out"])
        self.bin_dir = Path(sys.executable).parent
        self.us_runtime = os.environ.get("US_RUNTIME", str(root / "target/debug/us-runtime"))
        self.us_train = str(self.bin_dir / "us-train")
        self.timings_path = self.out / "timings.json"
        #: Stages / evaluations run side by side, and each Python stage's torch threads.
        self.jobs = int(cfg.get("jobs", 2))
        self.threads = max(1, (os.cpu_count() or 1) // self.jobs)
        self._lock = threading.Lock()
        self._children: set[subprocess.Popen] = set()
        self._aborted = threading.Event()
        #: Set while no lane of a step runs beside another (a core is free): ``eval_reference``
        #: then runs a second evaluation.
        self._lane_finished = threading.Event()
        self._lane_finished.set()
        #: Set once this run's breathing-off evaluation is written (the Rust loop's reference).
        self._breathing_off_done = threading.Event()
        self._breathing_off_done.set()
        self.timings: dict[str, Any] = {"stages": {}, "commands": {}}
        if self.timings_path.exists():
            self.timings = json.loads(self.timings_path.read_text())

    # -- helpers -----------------------------------------------------------------------------
    def write_config(self, stage: str, table: dict[str, Any], side_by_side: bool = True) -> str:
        """Writes a stage's config file and returns its path; a stage that may run
        ``side_by_side`` gets ``num_threads`` (its share of the cores, unless the table sets
        it) when ``jobs`` > 1."""
        if self.jobs > 1 and side_by_side:
            table = {"num_threads": self.threads, **table}
        path = self.out / "configs" / f"{stage}.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(table, indent=2) + "\n")
        return str(path)

    def note_command(self, stage: str, argv: list[str]) -> str:
        """Prints a stage's command and keeps it for the report's reproduction list."""
        cmd = shlex.join(argv)
        print(f"[demo] {stage}: {cmd}", flush=True)
        with self._lock:
            self.timings["commands"].setdefault(stage, [])
            if cmd not in self.timings["commands"][stage]:
                self.timings["commands"][stage].append(cmd)
        return cmd

    def sh(
        self, stage: str, argv: list[str], check: bool = True, log_name: str | None = None
    ) -> tuple[int, str]:
        """Runs one command, teeing its output to OUT/logs/<log_name or stage>.log; returns
        (rc, stdout)."""
        if self._aborted.is_set():
            raise SystemExit(f"[demo] stage {stage} not started: a stage beside it failed")
        log = self.out / "logs" / f"{log_name or stage}.log"
        log.parent.mkdir(parents=True, exist_ok=True)
        cmd = self.note_command(stage, argv)
        env = dict(os.environ, PYTHONHASHSEED="0")
        with open(log, "a") as lf:
            lf.write(f"$ {cmd}\n")
            lf.flush()  # before the child writes its stderr to the same file
            p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=lf, text=True, env=env)
            with self._lock:
                self._children.add(p)
                if self._aborted.is_set():  # a peer failed between the check above and now
                    p.terminate()
            stdout, _ = p.communicate()
            with self._lock:
                self._children.discard(p)
            lf.write(stdout)
        sys.stdout.write(stdout[-2000:])
        if check and p.returncode != 0:
            raise SystemExit(
                f"[demo] stage {stage} failed (exit {p.returncode}): {cmd}\n  see {log}"
            )
        return p.returncode, stdout

    def timed(self, stage: str, fn) -> None:
        """Runs one stage and stores its wall time."""
        if self._aborted.is_set():
            raise SystemExit(f"[demo] stage {stage} not started: a stage beside it failed")
        t0 = time.perf_counter()
        fn()
        with self._lock:
            self.timings["stages"][stage] = round(time.perf_counter() - t0, 2)
        self.save_timings()

    def save_timings(self) -> None:
        """Writes OUT/timings.json (stage wall times and exact commands)."""
        with self._lock:
            self.timings["scale"] = self.cfg["scale"]
            self.timings["jobs"] = self.jobs
            self.timings_path.parent.mkdir(parents=True, exist_ok=True)
            self.timings_path.write_text(json.dumps(self.timings, indent=2) + "\n")

    def side_by_side(self, tasks: list) -> None:
        """Runs the callables ``tasks`` on ``jobs`` threads; on the first failure, stops every
        running child command and re-raises it once the others have returned."""
        if self.jobs <= 1 or len(tasks) <= 1:
            for task in tasks:
                task()
            return
        with concurrent.futures.ThreadPoolExecutor(min(self.jobs, len(tasks))) as pool:
            futures = [pool.submit(task) for task in tasks]
            done, _ = concurrent.futures.wait(
                futures, return_when=concurrent.futures.FIRST_EXCEPTION
            )
            failed = [f for f in done if f.exception() is not None]
            if failed:
                with self._lock:
                    self._aborted.set()
                    for child in self._children:
                        child.terminate()
            concurrent.futures.wait(futures)
        self._aborted.clear()
        if failed:
            raise failed[0].exception()

    def schedule(self, todo: list[str]) -> list[list[list[str]]]:
        """``todo`` as steps run one after the other; each step is a list of lanes run side by
        side, each lane a list of stages run in order."""
        best_view = False
        if self.with_memory:
            from us_train.train.bc import BCConfig

            best_view = BCConfig(**self.cfg["memory_bc"]).model_config().history_best_view
        steps: list[list[list[str]]] = []
        for stage in todo:
            group = next((g for g in (LANES, FINAL_LANES) if any(stage in ln for ln in g)), None)
            if self.jobs > 1 and group is not None and not (group is LANES and best_view):
                lanes = [[s for s in lane if s in todo] for lane in group]
                lanes = [lane for lane in lanes if lane]
                if lanes not in steps:
                    steps.append(lanes)
            else:
                steps.append([[stage]])
        return steps

    # -- paths -------------------------------------------------------------------------------
    @property
    def demos_path(self) -> Path:
        r = self.cfg["record"]
        return self.out / "logs" / f"demos-seed{int(r.get('seed', 0))}-n{int(r['demos'])}.mcap"

    @property
    def search_demos_path(self) -> Path:
        """The searching demonstrations (same phantoms and seed, ``sim_config_search``)."""
        return self.demos_path.with_name(self.demos_path.stem + "-search.mcap")

    @property
    def with_memory(self) -> bool:
        """Whether this scale trains the policy with memory (memory_bc + dagger)."""
        return "dagger" in self.cfg

    @property
    def best_policy(self) -> Path:
        """The checkpoint exported for the Rust loop: the best variant where it is trained."""
        return self.out / ("dagger" if self.with_memory else "post_opt") / "final"

    # -- stages ------------------------------------------------------------------------------
    def record(self) -> None:
        """Sonographer demonstrations -> one MCAP file (and the searching ones, with memory)."""
        r = self.cfg["record"]
        runs = [(self.cfg["sim_config"], self.demos_path)]
        if self.with_memory:
            runs.append((self.cfg["sim_config_search"], self.search_demos_path))
        self.side_by_side(
            [
                lambda sim=sim, path=path: self.sh(
                    "record",
                    [
                        self.us_runtime, "record", "--demos", str(int(r["demos"])),
                        "--seed", str(int(r.get("seed", 0))), "--config", sim, "--out", str(path),
                    ],
                    log_name=f"record_{path.stem}",
                )
                for sim, path in runs
            ]
        )  # fmt: skip

    def inspect(self) -> None:
        """Dataset statistics of the recording (validates the file too)."""
        _, stdout = self.sh("inspect", [self.us_runtime, "inspect", str(self.demos_path), "--json"])
        (self.out / "dataset.json").write_text(stdout)
        stats = action_stats(self.demos_path)
        (self.out / "dataset_actions.json").write_text(json.dumps(stats, indent=2) + "\n")

    def bc(self) -> None:
        """Behaviour cloning."""
        c = {**self.cfg["bc"], "data": [str(self.demos_path)], "out": str(self.out / "bc")}
        self.sh("bc", [self.us_train, "bc", "--config", self.write_config("bc", c)])

    def quality(self) -> None:
        """State-quality head on the frozen front network (same split as bc)."""
        c = {
            "val_fraction": self.cfg["bc"].get("val_fraction", 0.2),
            **self.cfg["quality"],
            "bc_checkpoint": str(self.out / "bc" / "best"),
            "data": [str(self.demos_path)],
            "out": str(self.out / "quality"),
        }
        self.sh("quality", [self.us_train, "quality", "--config", self.write_config("quality", c)])

    def post_opt(self) -> None:
        """Post-optimization with guided explorations."""
        c = {
            **self.cfg["post_opt"],
            "policy_checkpoint": str(self.out / "bc" / "best"),
            "quality_checkpoint": str(self.out / "quality" / "best"),
            "demos": [str(self.demos_path)],
            "sim_config": self.cfg["sim_config"],
            "out": str(self.out / "post_opt"),
        }
        argv = [self.us_train, "post-opt", "--config", self.write_config("post_opt", c)]
        self.sh("post_opt", argv)

    def memory_bc(self) -> None:
        """Behaviour cloning of the policy with memory on the searching demonstrations."""
        if not self.with_memory:
            return
        c = {
            **self.cfg["memory_bc"],
            "data": [str(self.search_demos_path)],
            "out": str(self.out / "memory_bc"),
            # The best-view memory's frozen scorer (DengConfig.history_best_view; else unused).
            "view_scorer_checkpoint": str(self.out / "quality" / "best"),
        }
        self.sh("memory_bc", [self.us_train, "bc", "--config", self.write_config("memory_bc", c)])

    def dagger(self) -> None:
        """DAgger of the policy with memory, the searching sonographer as its teacher."""
        if not self.with_memory:
            return
        c = {
            **self.cfg["dagger"],
            "policy_checkpoint": str(self.out / "memory_bc" / "best"),
            "demos": [str(self.search_demos_path)],
            "sim_config": self.cfg["sim_config"],
            "out": str(self.out / "dagger"),
        }
        self.sh("dagger", [self.us_train, "dagger", "--config", self.write_config("dagger", c)])

    def export(self) -> None:
        """ONNX export of the best policy (memory + DAgger where trained, else the
        post-optimized one) and the quality network."""
        c = {
            **self.cfg["export"],
            "policy_checkpoint": str(self.best_policy),
            "quality_checkpoint": str(self.out / "quality" / "best"),
            "out": str(self.out / "models"),
        }
        self.sh(
            "export", [self.us_train, "export", "--config", self.write_config("export", c, False)]
        )

    def eval_runs(self) -> list[tuple[str, dict[str, Any]]]:
        """Every evaluation of ``eval`` as (name, config table): breathing off (the main
        comparison), starts beyond the training range, breathing on, the breath-hold protocol
        and the sonographer's own 10 Hz loop on both; the same held-out scans for every
        policy of one evaluation."""
        policies = {
            "pre-trained": str(self.out / "bc" / "best"),
            "optimized": str(self.out / "post_opt" / "final"),
            **({"memory+dagger": str(self.best_policy)} if self.with_memory else {}),
            "sonographer": "",
        }
        breathing, at_10hz = self.cfg.get("eval_breathing", {}), self.cfg.get("eval_hand", {})
        hand = {"searching": ""}  # the stateful hand that tracks a moving plane
        runs = [
            ("eval_breathing_off", "sim_config", {}, policies),
            ("eval_far", "sim_config", self.cfg.get("eval_far", {}), policies),
            ("eval_breathing_on", "sim_config_breathing", breathing, policies),
            ("eval_breath_hold", "sim_config_breath_hold", breathing, policies),
            # The sonographer in its own 10 Hz loop on the same breathing patients.
            ("eval_hand_breathing", "sim_config_hand_breathing", at_10hz, hand),
            ("eval_hand_breath_hold", "sim_config_hand_breath_hold", at_10hz, hand),
        ]  # fmt: skip
        out = []
        for name, sim, overrides, pols in runs:
            if sim not in self.cfg:
                continue  # a scale without that simulator
            # The DAgger teacher's own scans (its ceiling), where the main comparison runs.
            extra = {"searching": ""} if self.with_memory and name == "eval_breathing_off" else {}
            c = {
                **self.cfg["eval"],
                **overrides,
                "policies": {**pols, **extra},
                "quality_checkpoint": str(self.out / "quality" / "best"),
                "sim_config": self.cfg[sim],
                "out": str(self.out / name),
            }
            out.append((name, c))
        return out

    def reference_eval_dir(self, name: str) -> Path:
        """Where ``eval_reference`` writes the evaluation ``name`` of the reference's policies."""
        return self.out / "reference_evals" / name

    def eval_reference(self) -> None:
        """The evaluations of the policies that do not wait for DAgger (``REFERENCE_POLICIES``),
        one at a time while DAgger trains beside them and ``jobs`` at a time once it is done;
        ``eval`` takes their results as they are."""
        pending: collections.deque[tuple[str, list[str]]] = collections.deque()
        for name, c in self.eval_runs():
            pols = {k: v for k, v in c["policies"].items() if k in REFERENCE_POLICIES}
            if pols:
                c = {**c, "policies": pols, "out": str(self.reference_eval_dir(name))}
                stage = f"{name}_reference"
                pending.append(
                    (stage, [self.us_train, "eval", "--config", self.write_config(stage, c)])
                )

        def worker(once_a_core_is_free: bool) -> None:
            while once_a_core_is_free and not self._lane_finished.wait(0.2):
                if not pending:
                    return
            while True:
                try:
                    stage, argv = pending.popleft()
                except IndexError:
                    return
                self.sh("eval_reference", argv, log_name=stage)

        extra = [lambda: worker(True)] * (self.jobs - 1)
        self.side_by_side([lambda: worker(False), *extra])

    def eval(self) -> None:
        """Closed-loop evaluation on the same held-out scans for every policy (``eval_runs``),
        ``jobs`` at a time, breathing off first (the Rust loop waits for it); results of
        ``eval_reference`` on the same weights and scans are reused."""
        commands: list[tuple[str, list[str]]] = []
        for name, c in self.eval_runs():
            earlier = self.reference_eval_dir(name) / "eval.json"
            c = {**c, "reuse": [str(earlier)] if earlier.exists() else []}
            commands.append((name, [self.us_train, "eval", "--config", self.write_config(name, c)]))

        def task(name: str, argv: list[str]) -> None:
            try:
                self.sh("eval", argv, log_name=name)  # its own log: progress bars interleave
            finally:
                if name == "eval_breathing_off":
                    self._breathing_off_done.set()

        try:
            self.side_by_side([lambda n=n, argv=argv: task(n, argv) for n, argv in commands])
        finally:
            self._breathing_off_done.set()

    def rust_eval(self) -> None:
        """The exported policy in the Rust loop (us-runtime, lockstep) on the first
        ``rust_eval.scans`` scans of the breathing-off evaluation, against its Python
        evaluation on the same scans; a failure is recorded, not fatal."""
        from us_train.train import eval as evaluate
        from us_train.train import rust_loop

        out = self.out / "rust_eval"
        name = "memory+dagger" if self.with_memory else "optimized"
        n = int(self.cfg["rust_eval"].get("scans", 50))
        ev_cfg = evaluate.EvalConfig(
            **{**self.cfg["eval"], "scans": n, "sim_config": self.cfg["sim_config"]},
            policies={name: str(self.best_policy)},
        )
        sim_toml, scans = evaluate.sim_config_toml(ev_cfg), ev_cfg.scan_list()
        result: dict[str, Any] = {"available": False, "policy": name, "scans": n}
        self.note_command("rust_eval", [self.us_runtime, "--config", str(out / "session.toml")])
        try:
            summary = rust_loop.run(self.us_runtime, sim_toml, self.out / "models", scans, out)
        except RuntimeError as e:
            result["reason"] = str(e)
        else:
            self._breathing_off_done.wait()  # the evaluation beside this one, in this run
            ev = json.loads((self.out / "eval_breathing_off" / "eval.json").read_text())
            python = ev["policies"][name]["episodes"][:n]
            result.update(
                available=True,
                **rust_loop.against_python(sim_toml, self.best_policy, scans, python, summary),
                gate=summary["controller"]["gate"],
                policy_report=summary["policy"],
                real_time_factor=summary["sim"]["real_time_factor"],
            )
        out.mkdir(parents=True, exist_ok=True)
        (out / "rust_eval.json").write_text(json.dumps(result, indent=2) + "\n")

    def report(self) -> None:
        """report/index.md + index.html from the run's outputs."""
        from us_train import report

        report.generate(self.out, Path(self.cfg["report"]), timings=self.timings)

    def whole_run_s(self) -> float:
        """A full run's wall time from the stage times (report excluded): each step of the
        schedule takes as long as its slowest lane."""
        t = self.timings["stages"]
        return sum(
            max(sum(float(t.get(s, 0.0)) for s in lane) for lane in step)
            for step in self.schedule(STAGES)
        )

    def _run_lane(self, lane: list[str]) -> None:
        """Runs one lane's stages in order, timed; says when it is done (a core is free)."""
        try:
            for stage in lane:
                self.timed(stage, getattr(self, stage))
        finally:
            self._lane_finished.set()

    def run(self, start: str = "record", stop: str | None = None) -> None:
        """Runs the stages from ``start`` on (to ``stop`` included, then no report; else to
        the end, then the report)."""
        t0 = time.perf_counter()
        if start == "record":
            self.timings = {"stages": {}, "commands": {}}
            for old in (self.out / "logs").glob("*.log"):  # logs of an earlier run
                old.unlink()
        todo = [] if start == "report" else STAGES[STAGES.index(start) :]
        if stop is not None:
            todo = todo[: todo.index(stop) + 1] if stop in todo else []
        for step in self.schedule(todo):
            if any("eval" in lane for lane in step):
                self._breathing_off_done.clear()
            if len(step) > 1:
                self._lane_finished.clear()
            self.side_by_side([lambda lane=lane: self._run_lane(lane) for lane in step])
            self._lane_finished.set()
        if stop is not None:  # a partial run: its stages' times, no report
            self.save_timings()
            return
        self.timings["total_s"] = round(self.whole_run_s(), 2)
        self.timings["this_invocation_s"] = round(time.perf_counter() - t0, 2)
        self.save_timings()
        self.timed("report", self.report)
        self.report()  # again, so the report's own time is in the report
        print(f"[demo] report: {self.cfg['report']}/index.md ({self.timings['total_s']:.0f} s)")


def main(argv: list[str] | None = None) -> None:
    """Entry point of ``python -m us_train.demo``."""
    p = argparse.ArgumentParser(prog="us_train.demo", description=__doc__.split("\n\n")[0])
    p.add_argument("--scale", default="default", help="configs/demo/<SCALE>.toml")
    p.add_argument("--config", help="a scale config file (overrides --scale)")
    p.add_argument("--from", dest="start", default="record", choices=[*STAGES, "report"])
    p.add_argument("--to", dest="stop", choices=STAGES, help="last stage to run (no report)")
    p.add_argument(
        "--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
        help="override a key of the scale config, dotted through its tables "
        "(dagger.rounds=3, memory_bc.model.history_lag=2); VALUE is a TOML value; repeatable",
    )  # fmt: skip
    a = p.parse_args(argv)
    early = a.stop is not None and (
        a.start == "report" or STAGES.index(a.stop) < STAGES.index(a.start)
    )
    if early:
        raise SystemExit(f"demo: --to {a.stop} comes before --from {a.start}; expected later")
    root = Path.cwd()
    path = a.config or root / "configs" / "demo" / f"{a.scale}.toml"
    if not Path(path).exists():
        raise SystemExit(f"demo: no config {path}; expected configs/demo/{{default,paper}}.toml")
    Pipeline(load_scale(path, a.sets), root).run(a.start, a.stop)


if __name__ == "__main__":
    main()
