"""Micro benchmark: training samples/s of the compact and paper models, log/npz read samples/s.

``python python/train/scripts/bench_train.py [--threads N] [--log PATH] [--json]`` prints one
JSON object (with
``--json``: the full object on stderr and, as the last stdout line, the figure list that
bench/collect.py merges). The training number is forward + backward + Adam step of the policy
path on random 224x224 inputs (no data loading), so it is the model's ceiling on this machine.
The read number is ``us_py.read_log`` (through ``load_episodes``) on ``--log`` or, by default,
on a recording of ``--demos`` demonstrations made here; best of ``--read-runs``.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from us_train.policies.deng import DengConfig, DengPolicy


def train_throughput(preset: str, batch: int, steps: int, warmup: int = 2) -> dict:
    """Samples/s of training the policy path of a preset on random data."""
    model = DengPolicy(DengConfig.preset(preset)).train()
    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=1e-3)
    g = torch.Generator().manual_seed(0)
    img = torch.randint(0, 256, (batch, 1, 224, 224), dtype=torch.uint8, generator=g)
    o = torch.randn(batch, 4, generator=g)
    w = torch.randn(batch, 6, generator=g)
    a = torch.randn(batch, 7, generator=g)
    for i in range(warmup + steps):
        if i == warmup:
            t0 = time.perf_counter()
        loss = F.mse_loss(model.action_normalized(model.features(img, o, w)), a)
        opt.zero_grad()
        loss.backward()
        opt.step()
    dt = time.perf_counter() - t0
    return {
        "preset": preset,
        "parameters": model.num_parameters(),
        "batch": batch,
        "steps": steps,
        "samples_per_s": batch * steps / dt,
    }


def read_throughput(path: str | None, demos: int = 20, runs: int = 3) -> dict:
    """Samples/s of loading episodes: an MCAP log through us_py.read_log (one of ``demos``
    demonstrations recorded here when no path is given and us_py is installed), else a
    temporary npz. Best of ``runs`` (the machine may be shared)."""
    from us_train.data import load_episodes, save_episode_npz

    if path is None:
        try:
            import us_py

            tmp = tempfile.mkdtemp()
            path = us_py.record_demos(str(Path(tmp) / "bench.mcap"), demos, None, 0)
        except ImportError:
            pass
    if path is None:
        n = 200
        rng = np.random.default_rng(0)
        ep = {
            "images": rng.integers(0, 256, (n, 224, 224), dtype=np.uint8),
            "orientation": np.tile([1.0, 0, 0, 0], (n, 1)),
            "wrench": rng.normal(size=(n, 6)),
            "position": rng.normal(size=(n, 3)),
            "action": rng.normal(size=(n, 7)),
            "label": np.zeros(n, np.uint8),
            "time_ns": np.arange(n, dtype=np.int64),
            "joints": np.zeros((n, 6)),
            "phantom_seed": 0,
        }
        tmp = tempfile.mkdtemp()
        path = str(save_episode_npz(Path(tmp) / "bench.npz", ep))
    dt = float("inf")
    n = n_eps = 0
    for _ in range(max(1, runs)):
        t0 = time.perf_counter()
        eps = load_episodes(path)
        dt = min(dt, time.perf_counter() - t0)
        n, n_eps = sum(len(e["images"]) for e in eps), len(eps)
        # Freed outside the clock, as the Rust benchmark drops its result.
        del eps
    return {"source": path, "samples": n, "episodes": n_eps, "samples_per_s": n / dt}


def figures(result: dict) -> list[dict]:
    """The figure list of bench/collect.py from the result object."""
    figs = [
        {
            "name": f"train_{k}_samples_per_s",
            "value": result[f"train_{k}"]["samples_per_s"],
            "unit": "samples/s",
            "note": f"batch {result[f'train_{k}']['batch']}, {result['threads']} torch threads",
        }
        for k in ("compact", "paper")
    ]
    r = result["read"]
    figs.append(
        {
            "name": "read_log_samples_per_s",
            "value": r["samples_per_s"],
            "unit": "samples/s",
            "note": f"us_py.read_log via load_episodes, {r['samples']} samples in "
            f"{r['episodes']} episodes of {Path(r['source']).name} (issue target >= 20000)",
        }
    )
    return figs


def main(argv: list[str] | None = None) -> dict:
    """Runs the benchmarks and prints their JSON."""
    p = argparse.ArgumentParser(
        prog="python python/train/scripts/bench_train.py", description=__doc__
    )
    p.add_argument("--threads", type=int, default=2, help="torch intra-op threads")
    p.add_argument("--log", help="MCAP log or npz to time reading (default: a temporary npz)")
    p.add_argument("--paper-steps", type=int, default=2)
    p.add_argument("--compact-steps", type=int, default=20)
    p.add_argument("--demos", type=int, default=20, help="demonstrations of the default log")
    p.add_argument("--read-runs", type=int, default=3, help="reads of the log, best taken")
    p.add_argument("--json", action="store_true", help="last stdout line: the figure list")
    a = p.parse_args(argv)
    torch.set_num_threads(a.threads)
    result = {
        "torch": torch.__version__,
        "threads": a.threads,
        "train_compact": train_throughput("compact", 64, a.compact_steps),
        "train_paper": train_throughput("paper", 8, a.paper_steps, warmup=1),
        "read": read_throughput(a.log, a.demos, a.read_runs),
    }
    if a.json:
        print(json.dumps(result, indent=2), file=sys.stderr)
        print(json.dumps(figures(result)))
    else:
        print(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
