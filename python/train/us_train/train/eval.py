"""Closed-loop evaluation on held-out phantoms (seeds >= 1000), pre-trained vs optimized.

Each policy scans every evaluation phantom from start poses drawn from their own seed stream
(``start_seed``), for ``max_steps`` control steps (or until the simulator's episode ends).
Per scan:
    success        an acceptable state was reached and held to the end of the scan
    overshoot      q rose above 0.8 and later fell below 0.2 (the reference's failure mode)
    steps_to_target  first step of the final, held run of acceptable states (None: never)
    final_distance_m, final_angle_rad   ground-truth errors at the end
    peak_force_n   largest normal contact force seen (max over each control period)
Writes ``OUT/eval.json`` and ``OUT/confidence.png`` (q over the steps, one colour per
policy); ``--video`` writes ``OUT/videos/<policy>_phantom<seed>.mp4`` of every scan.
The simulated sonographer can be evaluated the same way as a reference ("sonographer").
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from us_train import common
from us_train.rollout import policy_action, quality_of
from us_train.train.post_opt import make_env

#: Confidence thresholds of the overshoot criterion.
Q_HIGH = 0.8
Q_LOW = 0.2
SONOGRAPHER = "sonographer"


@dataclass
class EvalConfig:
    """Evaluation run; every key may be set in a TOML/JSON file."""

    #: name -> checkpoint directory; the name ``sonographer`` (no path needed) is the expert.
    policies: dict[str, str] = field(
        default_factory=lambda: {"pre-trained": "runs/bc/best", "optimized": "runs/post_opt/final"}
    )
    quality_checkpoint: str = "runs/quality/best"
    #: Held-out phantom seeds (each must be >= 1000).
    phantom_seeds: list[int] = field(default_factory=lambda: list(range(1000, 1010)))
    #: Seed of the start-pose stream (independent of the phantom seeds).
    start_seed: int = 20210
    episodes_per_phantom: int = 1
    max_steps: int = 60
    sim_config: str = ""
    out: str = "runs/eval"
    video: bool = False
    device: str = "auto"
    num_threads: int = 0

    def __post_init__(self) -> None:
        bad = [s for s in self.phantom_seeds if int(s) < 1000]
        if bad:
            raise ValueError(
                f"EvalConfig.phantom_seeds {bad} are < 1000: seeds below 1000 are training "
                "phantoms; evaluate on held-out seeds >= 1000"
            )
        if not self.policies:
            raise ValueError("EvalConfig.policies is empty: give name -> checkpoint entries")
        if self.max_steps < 1 or self.episodes_per_phantom < 1:
            raise ValueError("EvalConfig.max_steps and episodes_per_phantom must be >= 1")


def scan_metrics(
    acceptable: list[bool], q: list[float], forces: list[float], final_gt: dict[str, Any]
) -> dict[str, Any]:
    """Success, overshoot, steps to target, final errors and peak force of one scan."""
    held_from = None
    for i in range(len(acceptable) - 1, -1, -1):
        if not acceptable[i]:
            break
        held_from = i
    overshoot = False
    seen_high = False
    for v in q:
        seen_high = seen_high or v > Q_HIGH
        if seen_high and v < Q_LOW:
            overshoot = True
            break
    return {
        "success": held_from is not None,
        "overshoot": overshoot,
        "steps_to_target": None if held_from is None else held_from + 1,
        "first_acceptable_step": next((i + 1 for i, a in enumerate(acceptable) if a), None),
        "final_distance_m": float(final_gt["distance_m"]),
        "final_angle_rad": float(final_gt["angle_rad"]),
        "final_centroid_offset_mm": float(final_gt["centroid_offset_mm"]),
        "peak_force_n": float(max(forces)) if forces else 0.0,
        "steps": len(acceptable),
    }


def scan(env, policy, quality, phantom: int, start: int, max_steps: int, writer=None):
    """One closed-loop scan; ``policy`` None means the simulated sonographer acts."""
    obs = env.reset(phantom, start)
    q_trace = [quality_of(quality, obs)]
    acceptable, forces = [], []
    for t in range(max_steps):
        if writer is not None:
            writer.write(np.asarray(obs["image"]), f"step {t} q={q_trace[-1]:.2f}")
        a = env.sonographer_action() if policy is None else policy_action(policy, obs)
        obs, info = env.step(np.asarray(a, dtype=np.float64))
        q_trace.append(quality_of(quality, obs))
        acceptable.append(bool(info["acceptable"]))
        # The largest force over the control period when the simulator reports it.
        forces.append(float(info.get("max_normal_force_n", info["normal_force_n"])))
        if bool(info["done"]):
            break
    if writer is not None:
        writer.write(np.asarray(obs["image"]), f"end q={q_trace[-1]:.2f}")
    m = scan_metrics(acceptable, q_trace, forces, env.ground_truth())
    m.update(phantom_seed=phantom, start_seed=start, q_trace=q_trace)
    return m


def summarize(episodes: list[dict[str, Any]]) -> dict[str, Any]:
    """Rates and means over the scans of one policy."""
    steps = [e["steps_to_target"] for e in episodes if e["steps_to_target"] is not None]
    return {
        "episodes": len(episodes),
        "success_rate": float(np.mean([e["success"] for e in episodes])),
        "overshoot_rate": float(np.mean([e["overshoot"] for e in episodes])),
        "mean_final_distance_m": float(np.mean([e["final_distance_m"] for e in episodes])),
        "mean_final_angle_rad": float(np.mean([e["final_angle_rad"] for e in episodes])),
        "mean_steps_to_target": float(np.mean(steps)) if steps else None,
        "max_peak_force_n": float(max(e["peak_force_n"] for e in episodes)),
        "mean_final_q": float(np.mean([e["q_trace"][-1] for e in episodes])),
    }


def run(cfg: EvalConfig) -> dict[str, Any]:
    """Evaluates every policy on the held-out phantoms; writes eval.json and the plot."""
    from us_train import plots
    from us_train.data.video import Mp4Writer

    if cfg.num_threads > 0:
        torch.set_num_threads(cfg.num_threads)
    device = common.pick_device(cfg.device)
    out = Path(cfg.out)
    quality = common.load_model(cfg.quality_checkpoint, device)
    env = make_env(cfg.sim_config)
    phantoms = [int(s) for s in cfg.phantom_seeds for _ in range(cfg.episodes_per_phantom)]
    starts = np.random.default_rng(cfg.start_seed).integers(0, 2**31 - 1, len(phantoms))
    results: dict[str, Any] = {"config": common.to_jsonable(cfg), "policies": {}}
    curves: dict[str, list[list[float]]] = {}
    for name, ckpt in cfg.policies.items():
        policy = None if name == SONOGRAPHER else common.load_model(ckpt, device)
        eps = []
        for i, (ph, st) in enumerate(tqdm(list(zip(phantoms, starts, strict=True)), desc=name)):
            writer = None
            if cfg.video:
                writer = Mp4Writer(out / "videos" / f"{name}_phantom{ph}_{i}.mp4", fps=2.0)
            try:
                eps.append(scan(env, policy, quality, ph, int(st), cfg.max_steps, writer))
            finally:
                if writer is not None:
                    writer.close()
        results["policies"][name] = {
            "checkpoint": ckpt,
            "summary": summarize(eps),
            "episodes": eps,
        }
        curves[name] = [e["q_trace"] for e in eps]
    common.write_json(out / "eval.json", results)
    plots.plot_confidence(out / "confidence.png", curves, "state quality over held-out scans")
    return results


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Entry point of ``us-train eval``."""
    p = argparse.ArgumentParser(prog="us-train eval", description=__doc__)
    p.add_argument("--config", help="TOML or JSON file of EvalConfig keys")
    p.add_argument(
        "--policy", action="append", metavar="NAME=CHECKPOINT",
        help="policy to evaluate (repeatable); NAME 'sonographer' needs no checkpoint",
    )  # fmt: skip
    p.add_argument("--quality", dest="quality_checkpoint")
    p.add_argument("--phantom-seeds", dest="phantom_seeds", type=int, nargs="+")
    p.add_argument("--max-steps", dest="max_steps", type=int)
    p.add_argument("--sim-config", dest="sim_config")
    p.add_argument("--out")
    p.add_argument("--video", action="store_true", default=None)
    a = vars(p.parse_args(argv))
    if a.get("policy"):
        pol = {}
        for item in a.pop("policy"):
            name, _, path = item.partition("=")
            if not name or (not path and name != SONOGRAPHER):
                raise SystemExit(f"--policy {item!r}: expected NAME=CHECKPOINT")
            pol[name] = path
        a["policies"] = pol
    else:
        a.pop("policy", None)
    res = run(common.load_config(EvalConfig, a.pop("config"), a))
    for name, r in res["policies"].items():
        print(name, r["summary"])
    return res


if __name__ == "__main__":
    main()
