"""Latency of the Rust control loop in real time (issue #15): from each control tick's
publication by the sim node to the controller's command arriving back at it (the policy
node's ONNX inference, the gate, and the IPC hops between three nodes).

``python python/train/scripts/bench_loop.py [--json] [--models DIR] [--scans N]`` runs
``us-runtime`` in
real-time mode (``policy.lockstep = false``: a late action would be replaced by a hold) on N
held-out scans with the exported networks of the default demo (``runs/demo/default/models``)
when they exist, else the committed test networks (``tests/data/infer``, a tiny policy), and
reports the session's p50 / p99 / max and the deadline misses. The last stdout line is the
JSON list of figures bench/collect.py reads.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
from pathlib import Path

from us_train.train import rust_loop

ROOT = Path(__file__).resolve().parents[3]


def main(argv: list[str] | None = None) -> list[dict]:
    """Entry point."""
    p = argparse.ArgumentParser(
        prog="python python/train/scripts/bench_loop.py", description=__doc__
    )
    p.add_argument("--json", action="store_true")
    p.add_argument("--models", default="")
    p.add_argument("--scans", type=int, default=4)
    a = p.parse_args(argv)
    demo = ROOT / "runs" / "demo" / "default" / "models"
    models = Path(a.models) if a.models else demo if (demo / "policy.onnx").exists() else None
    models = models or ROOT / "tests" / "data" / "infer"
    target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    scans = [(1000 + i, 7 + i) for i in range(a.scans)]
    with tempfile.TemporaryDirectory() as tmp:
        s = rust_loop.run(
            target / "debug" / "us-runtime", "[sim]\nseed = 0\n", models, scans, tmp,
            lockstep=False,
        )  # fmt: skip
    lat, gate = s["sim"]["loop_latency"], s["controller"]["gate"]
    note = f"{lat['count']} control periods of {a.scans} scans, models {models}, real time"
    figs = [
        {"name": f"loop latency {k}", "value": lat[f"{k}_s"] * 1e3, "unit": "ms", "note": note}
        for k in ("p50", "p99", "max")
    ]
    figs.append(
        {"name": "loop deadline misses", "value": gate["deadline_misses"], "unit": "periods"}
    )
    for f in figs:
        print(f"{f['name']}: {f['value']:.3g} {f['unit']}")
    if a.json:
        print(json.dumps(figs))
    return figs


if __name__ == "__main__":
    main()
