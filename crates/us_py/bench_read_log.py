"""Throughput of ``us_py.read_log``: samples per second into numpy arrays.

Usage: python crates/us_py/bench_read_log.py [--episodes 5] [--samples 1000] [--repeat 3]
Prints one JSON object. Measure a release build (``pip install ./crates/us_py``): the dev
profile used by ``maturin develop`` runs the workspace crates at opt-level 1.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time

import us_py


def bench(path: str, repeat: int) -> dict:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        eps = us_py.read_log(path)
        best = min(best, time.perf_counter() - t0)
    n = sum(e["num_samples"] for e in eps)
    assert all(e["images"].flags["C_CONTIGUOUS"] for e in eps)
    return {
        "samples": n,
        "file_mb": round(os.path.getsize(path) / 1e6, 1),
        "seconds": round(best, 4),
        "samples_per_s": round(n / best),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=5)
    ap.add_argument("--samples", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--demos", type=int, default=4, help="recorded sim demos (0: skip)")
    args = ap.parse_args()
    out = {"cpus": os.cpu_count(), "load_avg_1min": os.getloadavg()[0]}
    with tempfile.TemporaryDirectory() as d:
        for comp in ("zstd", "lz4", "none"):
            p = us_py.write_synthetic_log(
                os.path.join(d, f"syn_{comp}.mcap"), args.episodes, args.samples, comp
            )
            out[f"synthetic_{comp}"] = bench(p, args.repeat)
            os.remove(p)
        if args.demos:
            p = us_py.record_demos(os.path.join(d, "demos.mcap"), args.demos)
            out["recorded_demos_zstd"] = bench(p, args.repeat)
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
