"""Inference time per control step of the peer benchmark's policies (issue #17 item 3):
``python peer_inference.py OUT_JSON NAME=CHECKPOINT ...`` runs each policy in the closed loop
(``us_train.rollout``'s runner, batch 1, one torch thread) on the first 5 of the evaluation's
held-out scans (``EvalConfig.scan_list``), 60 control steps each, and
records the wall time of every ``act`` call (the observation's preprocessing included), then
writes each row's median and 99th percentile, ms, into OUT_JSON's rows (``peers.json``) as
``inference_ms``. A chunking peer (Diffusion Policy, ACT with n_action_steps > 1) plans on
some calls and pops its queue on the others: the median is then the pop, and ``plan_ms``
(the median of the calls above twice the median) the planning. Our network's tract figure is
``make bench``'s (``infer.policy_step_median.tract``), added by name where it is given:
``tract=bench/results.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch


def step_times(checkpoint: str, scans: int = 5, steps: int = 60) -> list[float]:
    """Wall time of every ``act`` of the policy at ``checkpoint`` over ``scans`` scans, s."""
    import us_py
    from us_train.rollout import load_policy, make_runner
    from us_train.train.eval import EvalConfig

    runner = make_runner(load_policy(checkpoint))
    env = us_py.Env(config_path="configs/demo/sim.toml")
    times = []
    for phantom, start in EvalConfig(scans=scans).scan_list():
        obs = env.reset(phantom, start)
        runner.reset()
        for _ in range(steps):
            t0 = time.perf_counter()
            action = runner.act(obs)
            times.append(time.perf_counter() - t0)
            obs, *_ = env.step(np.asarray(action, np.float64))
    return times


def tract_ms(results: Path) -> dict[str, float]:
    """``make bench``'s tract figures of our compact network, ms."""
    figs = {f["name"]: f["value"] for f in json.loads(results.read_text())["figures"]}
    return {
        "median": figs["infer.policy_step_median.tract"] / 1e3,
        "p99": figs["infer.policy_step_p99.tract"] / 1e3,
        "source": "make bench (tract, batch 1, 1 thread)",
    }


def main(argv: list[str]) -> None:
    """Entry point."""
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("out", type=Path)
    p.add_argument("policies", nargs="+", metavar="NAME=CHECKPOINT")
    p.add_argument("--scans", type=int, default=5)
    p.add_argument("--steps", type=int, default=60)
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    out = a.out
    table = json.loads(out.read_text())
    measured: dict[str, dict] = {}
    for item in a.policies:
        name, path = item.split("=", 1)
        if name == "tract":
            measured[name] = tract_ms(Path(path))
            continue
        t = np.asarray(step_times(path, a.scans, a.steps)) * 1e3
        med = float(np.median(t))
        plans = t[t > 2 * med]
        measured[name] = {
            "median": med,
            "p99": float(np.percentile(t, 99)),
            "plan_ms": float(np.median(plans)) if len(plans) else None,
            "source": "torch, batch 1, 1 thread (bench/experiments/peer_inference.py)",
        }
        print(f"{name}: median {med:.2f} ms, p99 {measured[name]['p99']:.2f} ms")
    for row in table["rows"]:
        if row["policy"] in measured:
            row["inference_ms"] = measured[row["policy"]]
    # Our network runs the same graph for every one of our rows: tract's figure for each.
    if "tract" in measured:
        table["tract_ms"] = measured["tract"]
    out.write_text(json.dumps(table, indent=2) + "\n")


if __name__ == "__main__":
    main(sys.argv[1:])
