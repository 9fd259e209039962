"""Closed-loop evaluation on held-out phantoms (seeds >= 1000), with the statistics to tell
policies apart.

Every policy scans the same list of scans (phantom seed, start seed): ``scans`` of them on
phantoms ``phantom_seed_start, ...`` with ``starts_per_phantom`` start poses each (or the
explicit ``phantom_seeds``), for ``max_steps`` control steps. The scans run in batches of
``num_envs`` on ``us_py.VecEnv`` (Rust threads), with batched network inference.

Per scan (``scan_metrics``: us_sim::metrics through us_py, the code the Rust loop's summary runs):
    success        an acceptable state was reached and held to the end of the scan
    overshoot      q rose above 0.8 and later fell below 0.2 (the reference's failure mode)
    steps_to_target  first step of the final, held run of acceptable states (None: never)
    final_distance_m, final_angle_rad   ground-truth errors at the end
    peak_force_n   largest true normal contact force (max over each control period)
    start_*        the start's distance and where the target lay in the probe frame
                   (along the array: probe x; across the image plane: probe y)
    failure        why a failed scan failed (``FAILURE_MODES``)
Per policy: success with its 95 % Wilson interval, medians, the failure taxonomy and
success by start direction; per pair of policies (same scans): McNemar's exact test on
success and the paired bootstrap of the final-distance difference.

Writes ``OUT/eval.json`` and ``OUT/confidence.png``; ``video_scans`` > 0 writes
``OUT/videos/<policy>_phantom<seed>_<i>.mp4`` of that many scans per policy. The simulated
sonographer (its noise-free hand, through the same 2 Hz control loop) is the policy named
``sonographer``; ``searching`` is the noise-free sonographer who sees only the image and
searches (``VecEnv.teacher_actions``, DAgger's imitable teacher): the ceiling of a policy that
learns from it.
"""

from __future__ import annotations

import argparse
import hashlib
import itertools
import json
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

import us_py
from us_train import common, stats
from us_train.envs.vector import sized_vec_env
from us_train.policies.deng.modeling_deng import scale_action
from us_train.rollout import ENSEMBLE_FILE, load_policy, make_runner, quality_of

SONOGRAPHER = "sonographer"
SEARCHING = "searching"
#: Policies named by what drives them rather than by a checkpoint.
TEACHERS = (SONOGRAPHER, SEARCHING)
#: First held-out phantom seed (seeds below are training phantoms).
HELD_OUT_START = common.EVALUATION_SEED_START
#: Why a failed scan failed, checked in this order (us_sim::metrics::FailureMode).
FAILURE_MODES = tuple(us_py.FAILURE_MODES)


@dataclass
class EvalConfig:
    """Evaluation run; every key may be set in a TOML/JSON file."""

    #: name -> checkpoint directory; the names in ``TEACHERS`` need no path (the teachers).
    policies: dict[str, str] = field(
        default_factory=lambda: {"pre-trained": "runs/bc/best", "optimized": "runs/post_opt/final"}
    )
    quality_checkpoint: str = "runs/quality/best"
    #: Explicit held-out phantom seeds (each >= 1000); empty: ``scans`` phantoms from
    #: ``phantom_seed_start`` on.
    phantom_seeds: list[int] = field(default_factory=list)
    #: Number of scans when ``phantom_seeds`` is empty.
    scans: int = 200
    phantom_seed_start: int = HELD_OUT_START
    #: Start poses per phantom (each its own start seed).
    starts_per_phantom: int = 1
    #: Seed of the start-pose stream (independent of the phantom seeds).
    start_seed: int = 20210
    max_steps: int = 60
    sim_config: str = ""
    #: Start annulus [min, max] in m and tilt range [min, max] in degrees; empty: the sim
    #: config's ``[start]`` (the training range).
    start_distance_m: list[float] = field(default_factory=list)
    start_tilt_deg: list[float] = field(default_factory=list)
    #: Scans stepped together (us_py.VecEnv on Rust threads).
    num_envs: int = 16
    out: str = "runs/eval"
    #: Scans per policy written as MP4 (0: none).
    video_scans: int = 0
    device: str = "auto"
    num_threads: int = 0
    #: Samples' worth of its action the ``searching`` teacher executes per control period, as
    #: a policy with ``DengConfig.execution_scale`` does its own (1: one sample's, as the
    #: ``sonographer`` row): its row is then the ceiling of that policy at that speed.
    teacher_execution_scale: float = 1.0
    #: Earlier ``eval.json`` files whose results are taken as they are for a policy of the same
    #: name and weights (``checkpoint_digest``) run on the same scans under the same settings
    #: (``REUSE_KEYS``), its videos copied; every other policy runs. ``us_train.demo``
    #: evaluates the reference's policies while DAgger trains, then the rest with this.
    reuse: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        bad = [s for s in self.phantom_seeds if int(s) < HELD_OUT_START]
        if bad or self.phantom_seed_start < HELD_OUT_START:
            raise ValueError(
                f"EvalConfig phantom seeds {bad or [self.phantom_seed_start]} are < "
                f"{HELD_OUT_START}: seeds below {HELD_OUT_START} are training phantoms; evaluate "
                f"on held-out seeds >= {HELD_OUT_START}"
            )
        if not self.policies:
            raise ValueError("EvalConfig.policies is empty: give name -> checkpoint entries")
        for name, lo in (
            ("max_steps", 1),
            ("starts_per_phantom", 1),
            ("scans", 1),
            ("num_envs", 1),
        ):
            if int(getattr(self, name)) < lo:
                raise ValueError(f"EvalConfig.{name} = {getattr(self, name)}: expected >= {lo}")
        if not 0.0 < float(self.teacher_execution_scale) <= 10.0:
            raise ValueError(
                f"EvalConfig.teacher_execution_scale = {self.teacher_execution_scale}: expected "
                "a number in (0, 10]"
            )
        for name in ("start_distance_m", "start_tilt_deg"):
            v = getattr(self, name)
            if v and (len(v) != 2 or not 0 <= v[0] <= v[1]):
                raise ValueError(
                    f"EvalConfig.{name} = {v}: expected [] or [min, max], 0 <= min <= max"
                )

    def scan_list(self) -> list[tuple[int, int]]:
        """The (phantom seed, start seed) of every scan, in order; the same for every policy."""
        if self.phantom_seeds:
            phantoms = [int(s) for s in self.phantom_seeds for _ in range(self.starts_per_phantom)]
        else:
            n_ph = -(-self.scans // self.starts_per_phantom)
            phantoms = [
                self.phantom_seed_start + i
                for i in range(n_ph)
                for _ in range(self.starts_per_phantom)
            ][: self.scans]
        starts = np.random.default_rng(self.start_seed).integers(0, 2**31 - 1, len(phantoms))
        return [(p, int(s)) for p, s in zip(phantoms, starts, strict=True)]


def sim_config_toml(cfg: EvalConfig) -> str:
    """The sim config as TOML text, with the evaluation's start ranges written in."""
    data: dict[str, Any] = {}
    if cfg.sim_config:
        data = common.tomllib.loads(Path(cfg.sim_config).read_text())
    start = dict(data.get("start", {}))
    if cfg.start_distance_m:
        start["distance_min_m"], start["distance_max_m"] = map(float, cfg.start_distance_m)
    if cfg.start_tilt_deg:
        start["tilt_min_rad"], start["tilt_max_rad"] = np.radians(cfg.start_tilt_deg).tolist()
    if start:
        data["start"] = start
    return common.to_toml(data)


#: Issue #16's contact target: the true normal force within this of the force setpoint, N.
FORCE_BAND_N = 1.0
#: The force band is judged from this time on, s: the probe is set on the skin at a lighter
#: press and the force loop brings it to the setpoint within about a second (the demo's
#: phantoms 1000-1015, the sonographer's 10 Hz loop on a breathing patient: largest error
#: 2.1 N in the first period, under 1 N from 1.0-1.1 s on).
FORCE_SETTLE_S = 1.0


def force_tracking(
    min_force: list[float], max_force: list[float], setpoint: list[float], control_rate_hz: float
) -> dict[str, Any]:
    """How well the force loop held its setpoint over one scan, from ``FORCE_SETTLE_S`` on:
    the largest error of the true normal force over any servo tick (each control period's
    smallest and largest force against the setpoint after it), N, and the share of control
    periods entirely within ``FORCE_BAND_N``; None where the scan ended before."""
    first = int(round(FORCE_SETTLE_S * control_rate_hz))
    lo, hi, sp = (np.asarray(v[first:], np.float64) for v in (min_force, max_force, setpoint))
    if len(sp) == 0:
        return {"max_force_error_n": None, "force_in_band_share": None}
    err = np.maximum(np.abs(hi - sp), np.abs(lo - sp))
    return {
        "max_force_error_n": float(err.max()),
        "force_in_band_share": float(np.mean(err <= FORCE_BAND_N)),
    }


def scan_metrics(
    acceptable: list[bool],
    q: list[float],
    forces: list[float],
    distance: list[float],
    visible: list[float],
    contact: list[float],
    start_distance_m: float,
    start_target_in_probe_m: Any,
    final_gt: dict[str, Any],
    breath_held: list[bool] | None = None,
    judgement: tuple[str, int] = ("held_to_end", 0),
) -> dict[str, Any]:
    """Success, overshoot, steps to target, final errors, peak force, failure mode and start
    direction of one scan: ``us_sim::metrics`` through ``us_py.scan_metrics``, the one
    definition the Rust loop's summary uses too. Per-step traces hold the state after each
    executed step; ``q`` one value per observation the policy saw; ``breath_held`` and
    ``judgement`` (``ground_truth()``'s) say how a breathing patient's scan is judged."""
    return us_py.scan_metrics(
        acceptable=[bool(a) for a in acceptable],
        q=np.asarray(q, np.float64),
        force_n=np.asarray(forces, np.float64),
        distance_m=np.asarray(distance, np.float64),
        visible=np.asarray(visible, np.float64),
        contact=np.asarray(contact, np.float64),
        start_distance_m=float(start_distance_m),
        start_target_in_probe_m=np.asarray(start_target_in_probe_m, np.float64),
        final_distance_m=float(final_gt["distance_m"]),
        final_angle_rad=float(final_gt["angle_rad"]),
        final_centroid_offset_mm=float(final_gt["centroid_offset_mm"]),
        breath_held=[bool(b) for b in breath_held or []],
        judgement=(str(judgement[0]), int(judgement[1])),
    )


@torch.no_grad()
def rollout_batch(
    sim,
    policy,
    quality,
    scans: list[tuple[int, int]],
    max_steps: int,
    writers,
    teacher: str = "",
    teacher_scale: float = 1.0,
):
    """Runs one batch of scans on ``sim`` (a us_py.VecEnv of len(scans) envs); ``policy`` None
    runs the teacher named ``teacher`` (``TEACHERS``), the searching one's actions executed
    ``teacher_scale`` samples' worth (``EvalConfig.teacher_execution_scale``)."""
    n = len(scans)
    obs = sim.reset([p for p, _ in scans], [s for _, s in scans])
    gt = sim.ground_truth()
    start_dist = np.asarray(gt["distance_m"], np.float64)
    start_target = np.asarray(gt["target_in_probe_m"], np.float64)
    start_breath = [
        np.asarray(gt[k], np.float64) for k in ("breathing_amplitude_m", "breathing_period_s")
    ]
    traces: dict[str, list[list[Any]]] = {
        k: [[] for _ in range(n)]
        for k in (
            "acceptable",
            "force",
            "distance",
            "visible",
            "contact",
            "q",
            "action",
            "breath_held",
            "force_min",
            "setpoint",
        )
    }
    runner = None if policy is None else make_runner(policy)
    q0 = np.atleast_1d(quality_of(quality, obs))
    for j in range(n):
        traces["q"][j].append(float(q0[j]))
    for t in range(max_steps):
        for j, w in writers.items():
            w.write(np.asarray(obs["image"][j]), f"step {t} q={traces['q'][j][-1]:.2f}")
        if policy is None:
            if teacher == SEARCHING:
                acts = torch.as_tensor(np.asarray(sim.teacher_actions(), np.float64))
                a = scale_action(acts, float(teacher_scale)).numpy()
            else:
                a = np.asarray(sim.sonographer_actions(), np.float64)
        else:
            a = np.atleast_2d(runner.act(obs, truth=gt))
        for j in range(n):
            traces["action"][j].append(a[j].tolist())
        obs, info = sim.step(a)
        gt = sim.ground_truth()
        q = np.atleast_1d(quality_of(quality, obs))
        for j in range(n):
            traces["acceptable"][j].append(bool(info["acceptable"][j]))
            traces["force"][j].append(float(info["max_normal_force_n"][j]))
            traces["force_min"][j].append(float(info["min_normal_force_n"][j]))
            traces["setpoint"][j].append(float(info["force_setpoint_n"][j]))
            traces["distance"][j].append(float(gt["distance_m"][j]))
            traces["visible"][j].append(float(gt["kidney_visible_fraction"][j]))
            traces["contact"][j].append(float(gt["contact_fraction"][j]))
            traces["breath_held"][j].append(bool(gt["breath_held"][j]))
            traces["q"][j].append(float(q[j]))
        if bool(np.all(info["done"])):
            break
    final = sim.ground_truth()
    out = []
    for j, (phantom, start) in enumerate(scans):
        steps = len(traces["acceptable"][j])
        m = scan_metrics(
            traces["acceptable"][j],
            traces["q"][j][:steps],  # the observations acted on, as the Rust loop counts them
            traces["force"][j],
            traces["distance"][j],
            traces["visible"][j],
            traces["contact"][j],
            start_dist[j],
            start_target[j],
            {k: final[k][j] for k in ("distance_m", "angle_rad", "centroid_offset_mm")},
            breath_held=traces["breath_held"][j],
            judgement=tuple(final["judgement"][j]),
        )
        m.update(
            **force_tracking(
                traces["force_min"][j],
                traces["force"][j],
                traces["setpoint"][j],
                sim.control_rate_hz,
            ),
            phantom_seed=phantom,
            start_seed=start,
            start_distance_m=float(start_dist[j]),
            start_target_in_probe_m=start_target[j].tolist(),
            # The patient's own breath (drawn per phantom where the sim config gives ranges).
            breathing_amplitude_m=float(start_breath[0][j]),
            breathing_period_s=float(start_breath[1][j]),
            q_trace=traces["q"][j],
            distance_trace=traces["distance"][j],
            visible_trace=traces["visible"][j],
            contact_trace=traces["contact"][j],
            force_trace=traces["force"][j],
            action_trace=traces["action"][j],
        )
        out.append(m)
    return out


def _rate(episodes: list[dict[str, Any]]) -> dict[str, Any]:
    k, n = sum(bool(e["success"]) for e in episodes), len(episodes)
    lo, hi = stats.wilson_interval(k, n)
    return {"n": n, "successes": k, "rate": k / n if n else None, "lo": lo, "hi": hi}


def summarize(episodes: list[dict[str, Any]]) -> dict[str, Any]:
    """Rates with intervals, medians and the failure taxonomy over the scans of one policy."""
    steps = [e["steps_to_target"] for e in episodes if e["steps_to_target"] is not None]
    rms = [e["tracking_rms_m"] for e in episodes if e.get("tracking_rms_m") is not None]
    force_err = [e["max_force_error_n"] for e in episodes if e.get("max_force_error_n") is not None]
    in_band = [
        e["force_in_band_share"] for e in episodes if e.get("force_in_band_share") is not None
    ]
    rate = _rate(episodes)
    dist = np.array([e["final_distance_m"] for e in episodes])
    ang = np.array([e["final_angle_rad"] for e in episodes])
    by_side = {
        side: _rate([e for e in episodes if e["start_side"] == side])
        for side in ("+x", "-x", "+y", "-y")
    }
    by_direction = {
        d: _rate([e for e in episodes if e["start_direction"] == d]) for d in ("along", "across")
    }
    return {
        "episodes": len(episodes),
        "success_rate": rate["rate"],
        "success_ci95": [rate["lo"], rate["hi"]],
        "overshoot_rate": float(np.mean([e["overshoot"] for e in episodes])),
        "mean_final_distance_m": float(dist.mean()),
        "median_final_distance_m": float(np.median(dist)),
        "mean_final_angle_rad": float(ang.mean()),
        "median_final_angle_rad": float(np.median(ang)),
        "mean_steps_to_target": float(np.mean(steps)) if steps else None,
        "max_peak_force_n": float(max(e["peak_force_n"] for e in episodes)),
        "mean_final_q": float(np.mean([e["q_trace"][-1] for e in episodes])),
        "failures": {m: sum(e["failure"] == m for e in episodes) for m in FAILURE_MODES},
        "judgement": sorted({e.get("judgement", "held_to_end") for e in episodes}),
        "median_tracking_rms_m": float(np.median(rms)) if rms else None,
        # The force loop (force_tracking): the median scan's largest error, the worst scan's,
        # and the share of all control periods within FORCE_BAND_N of the setpoint.
        "median_max_force_error_n": float(np.median(force_err)) if force_err else None,
        "max_force_error_n": float(max(force_err)) if force_err else None,
        "force_in_band_share": float(np.mean(in_band)) if in_band else None,
        "force_band_n": FORCE_BAND_N,
        "force_settle_s": FORCE_SETTLE_S,
        "success_by_direction": by_direction,
        "success_by_side": by_side,
    }


def compare(a: list[dict[str, Any]], b: list[dict[str, Any]]) -> dict[str, Any]:
    """Paired comparison of two policies' scans (same scans, same order)."""
    keys_a = [(e["phantom_seed"], e["start_seed"]) for e in a]
    keys_b = [(e["phantom_seed"], e["start_seed"]) for e in b]
    if keys_a != keys_b:
        raise ValueError("compare: the two policies did not run the same scans")
    mc = stats.mcnemar_exact([e["success"] for e in a], [e["success"] for e in b])
    boot = stats.paired_bootstrap(
        [e["final_distance_m"] for e in a], [e["final_distance_m"] for e in b]
    )
    return {"mcnemar": mc, "final_distance_diff_m": boot}


#: What :func:`scan_outcomes` keeps of each scan: its identity, outcome and patient.
OUTCOME_KEYS = (
    "phantom_seed", "start_seed", "success", "failure", "judgement", "final_distance_m",
    "final_angle_rad", "tracking_rms_m", "max_force_error_n", "breathing_amplitude_m",
    "breathing_period_s",
)  # fmt: skip


def scan_outcomes(result: dict[str, Any]) -> dict[str, Any]:
    """An evaluation's result (``eval.json``) without its per-step traces: the config, each
    policy's checkpoint digest and summary, and per scan only :data:`OUTCOME_KEYS`: tens of kB
    that can be kept beside a reported row, so that a later run on the same scans is still
    compared paired (:func:`compare` and ``bench/experiments/pair_evals.py`` read it as they
    read the full result)."""
    policies = {}
    for name, p in result["policies"].items():
        policies[name] = {
            "checkpoint": p.get("checkpoint", ""),
            "checkpoint_digest": p.get("checkpoint_digest", ""),
            "summary": p["summary"],
            "episodes": [{k: e[k] for k in OUTCOME_KEYS if k in e} for e in p["episodes"]],
        }
    return {"config": result["config"], "policies": policies}


#: The ``EvalConfig`` keys that decide a scan's outcome: a reused result must share them.
REUSE_KEYS = (
    "phantom_seeds", "scans", "phantom_seed_start", "starts_per_phantom", "start_seed",
    "max_steps", "start_distance_m", "start_tilt_deg", "num_envs", "device",
    "teacher_execution_scale",
)  # fmt: skip


def checkpoint_digest(ckpt: str) -> str:
    """SHA-256 over a checkpoint directory's files (names and bytes); "" for a teacher. An
    ensemble's (``ENSEMBLE_FILE``): over its file (members and gain) and each member's digest,
    so its weights count and whatever else lies in its directory does not."""
    if not ckpt:
        return ""
    h = hashlib.sha256()
    spec = Path(ckpt) / ENSEMBLE_FILE
    if spec.is_file():
        h.update(spec.read_bytes())
        try:  # a malformed file is load_policy's to refuse, by name
            members = json.loads(spec.read_text()).get("members", [])
        except (ValueError, AttributeError):
            members = []
        for member in members if isinstance(members, list) else []:
            h.update(checkpoint_digest(str(member)).encode())
        return h.hexdigest()
    for f in sorted(p for p in Path(ckpt).rglob("*") if p.is_file()):
        h.update(f.relative_to(ckpt).as_posix().encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def reusable(cfg: EvalConfig) -> dict[str, dict[str, Any]]:
    """The results of ``cfg.reuse`` that ``cfg`` may take as its own, by policy name (a policy
    of the same name and weights, the same ``REUSE_KEYS``, simulator and quality network);
    each with the directory it came from under ``"from"``."""
    found: dict[str, dict[str, Any]] = {}
    sim, quality = sim_config_toml(cfg), checkpoint_digest(cfg.quality_checkpoint)
    for path in cfg.reuse:
        try:
            old = json.loads(Path(path).read_text())
        except (OSError, ValueError) as e:
            raise ValueError(f"EvalConfig.reuse {path!r}: {e}; expected an eval.json") from e
        c = old.get("config", {})
        same = all(c.get(k) == common.to_jsonable(getattr(cfg, k)) for k in REUSE_KEYS)
        if not same or (old.get("sim_config_toml"), old.get("quality_digest")) != (sim, quality):
            continue
        for name, r in old["policies"].items():
            ckpt = cfg.policies.get(name)
            if ckpt is not None and r.get("checkpoint_digest") == checkpoint_digest(ckpt):
                found.setdefault(name, {**r, "from": str(Path(path).parent)})
    return found


def run(cfg: EvalConfig) -> dict[str, Any]:
    """Evaluates every policy on the same held-out scans; writes eval.json and the plot."""
    from us_train import plots
    from us_train.data.video import Mp4Writer

    if cfg.num_threads > 0:
        torch.set_num_threads(cfg.num_threads)
    device = common.pick_device(cfg.device)
    out = Path(cfg.out)
    quality = common.load_model(cfg.quality_checkpoint, device)
    scans = cfg.scan_list()
    batch = min(cfg.num_envs, len(scans))
    sims: dict[int, Any] = {}  # one VecEnv per batch size: the last batch is not padded
    sim_toml = sim_config_toml(cfg)
    results: dict[str, Any] = {
        "config": common.to_jsonable(cfg),
        "sim_config_toml": sim_toml,
        "quality_digest": checkpoint_digest(cfg.quality_checkpoint),
        "policies": {},
        "pairs": {},
    }
    earlier = reusable(cfg)
    for name, ckpt in cfg.policies.items():
        if name in earlier:
            r = earlier[name]
            for video in sorted((Path(r.pop("from")) / "videos").glob(f"{name}_phantom*.mp4")):
                (out / "videos").mkdir(parents=True, exist_ok=True)
                shutil.copyfile(video, out / "videos" / video.name)
            results["policies"][name] = r
            print(f"eval {name}: reused from {cfg.reuse}", flush=True)
            continue
        policy = None if name in TEACHERS else load_policy(ckpt, device)
        eps: list[dict[str, Any]] = []
        bar = tqdm(total=len(scans), desc=f"eval {name}", unit="scan")
        for i in range(0, len(scans), batch):
            chunk = scans[i : i + batch]
            writers = {
                j: Mp4Writer(out / "videos" / f"{name}_phantom{chunk[j][0]}_{i + j}.mp4", fps=2.0)
                for j in range(len(chunk))
                if i + j < cfg.video_scans
            }
            try:
                eps += rollout_batch(
                    sized_vec_env(sims, len(chunk), config_toml=sim_toml),
                    policy,
                    quality,
                    chunk,
                    cfg.max_steps,
                    writers,
                    name,
                    cfg.teacher_execution_scale,
                )
            finally:
                for w in writers.values():
                    w.close()
            bar.update(len(chunk))
            bar.set_postfix(success=f"{np.mean([e['success'] for e in eps]):.0%}")
        bar.close()
        results["policies"][name] = {
            "checkpoint": ckpt,
            "checkpoint_digest": checkpoint_digest(ckpt),
            "summary": summarize(eps),
            "episodes": eps,
        }
    names = list(results["policies"])
    for a, b in itertools.combinations(names, 2):
        results["pairs"][f"{a} vs {b}"] = compare(
            results["policies"][a]["episodes"], results["policies"][b]["episodes"]
        )
    common.write_json(out / "eval.json", results)
    curves = {n: [e["q_trace"] for e in r["episodes"]] for n, r in results["policies"].items()}
    plots.plot_confidence(out / "confidence.png", curves, "state quality over held-out scans")
    return results


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Entry point of ``us-train eval``."""
    p = argparse.ArgumentParser(prog="us-train eval", description=__doc__.split("\n\n")[0])
    common.add_config_options(p, EvalConfig)
    p.add_argument(
        "--policy", action="append", metavar="NAME=CHECKPOINT",
        help="policy to evaluate (repeatable); NAME 'sonographer' or 'searching' (the "
        "teachers) needs no checkpoint",
    )  # fmt: skip
    p.add_argument("--quality", dest="quality_checkpoint")
    p.add_argument("--phantom-seeds", dest="phantom_seeds", type=int, nargs="+")
    p.add_argument("--scans", type=int)
    p.add_argument("--max-steps", dest="max_steps", type=int)
    p.add_argument("--sim-config", dest="sim_config")
    p.add_argument("--start-distance-m", dest="start_distance_m", type=float, nargs=2)
    p.add_argument("--start-tilt-deg", dest="start_tilt_deg", type=float, nargs=2)
    p.add_argument("--num-envs", dest="num_envs", type=int)
    p.add_argument("--out")
    p.add_argument("--video-scans", dest="video_scans", type=int)
    a = vars(p.parse_args(argv))
    if a.get("policy"):
        pol = {}
        for item in a.pop("policy"):
            name, _, path = item.partition("=")
            if not name or (not path and name not in TEACHERS):
                raise SystemExit(f"--policy {item!r}: expected NAME=CHECKPOINT")
            pol[name] = path
        a["policies"] = pol
    else:
        a.pop("policy", None)
    path, sets = a.pop("config"), a.pop("set")
    res = run(common.load_config(EvalConfig, path, a, sets))
    for name, r in res["policies"].items():
        s = r["summary"]
        lo, hi = s["success_ci95"]
        print(
            f"{name}: success {s['success_rate']:.1%} [{lo:.1%}, {hi:.1%}] of {s['episodes']}, "
            f"median final distance {1000 * s['median_final_distance_m']:.1f} mm, "
            f"failures {s['failures']}"
        )
    for pair, c in res["pairs"].items():
        mc, d = c["mcnemar"], c["final_distance_diff_m"]
        print(
            f"{pair}: McNemar {mc['a_only']} vs {mc['b_only']} (p = {mc['p']:.3g}); final distance "
            f"difference {1000 * d['mean']:+.1f} mm [{1000 * d['lo']:+.1f}, {1000 * d['hi']:+.1f}]"
        )
    return res


if __name__ == "__main__":
    main()
