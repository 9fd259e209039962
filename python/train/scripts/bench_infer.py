"""One policy step (batch 1, one thread) in tract vs onnxruntime vs torch, same model and input.

``python python/train/scripts/bench_infer.py [--json] [--runs N] [--checkpoint DIR]`` exports
the compact
``DengPolicy`` (a trained checkpoint with ``--checkpoint``, else a seeded random one: latency
does not depend on the weights' values) through the project's exporter into a temporary
directory, writes one input, then times

* tract: the Rust example ``crates/us_infer/examples/bench_infer.rs`` (release build, run as a
  subprocess; ``PolicyNetwork::act`` including input checks and conversion),
* onnxruntime: ``InferenceSession.run`` on the same ONNX file (CPU provider),
* torch: the eager model under ``torch.inference_mode()``,

all pinned to one intra-op thread, so the figures compare the runtimes rather than the core
count (the runtime's policy node runs on one thread). It also checks the three agree on the
action. The last stdout line is the JSON list of figures bench/collect.py reads.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from us_train import common
from us_train.policies.deng import DengConfig, DengPolicy
from us_train.train import export

ROOT = Path(__file__).resolve().parents[3]


def _stats(times: list[float]) -> dict[str, float]:
    t = np.sort(np.asarray(times))
    return {
        "median_s": float(np.median(t)),
        "p99_s": float(np.quantile(t, 0.99)),
        "min_s": float(t[0]),
    }


def prepare(out: Path, checkpoint: str | None, seed: int) -> tuple[DengPolicy, dict]:
    """Exports the policy graph + sidecar into ``out``; returns the model and one input."""
    if checkpoint:
        model = common.load_model(checkpoint)
    else:
        torch.manual_seed(seed)
        model = DengPolicy(DengConfig.compact()).eval()
    cfg = export.ExportConfig(out=str(out), seed=seed)
    path = export.export_model(model, "policy", out / "policy.onnx", cfg.opset)
    diff = export.onnx_parity(model, "policy", path, 2, seed, cfg.image_dtype)
    meta = export.sidecar(model, "policy", path, cfg, diff, checkpoint or f"random seed {seed}")
    common.write_json(out / "policy.json", meta)
    feeds = export.sample_inputs(model, 1, seed + 1)
    feeds["image"] = np.round(feeds["image"])  # uint8 pixel values, as the runtime sends
    return model, feeds


def write_input(path: Path, feeds: dict) -> None:
    """The raw input file bench_infer.rs reads: u8 image, 4 f32 orientation, 6 f32 wrench."""
    data = feeds["image"].astype(np.uint8).tobytes()
    data += feeds["orientation"].astype("<f4").tobytes() + feeds["wrench"].astype("<f4").tobytes()
    path.write_bytes(data)


def bench_tract(model_dir: Path, input_path: Path, runs: int) -> dict:
    """Runs the Rust example; its JSON result."""
    cmd = ["cargo", "run", "-q", "--release", "-p", "us_infer", "--example", "bench_infer"]
    cmd += ["--", "--json", "--runs", str(runs), "--input", str(input_path), str(model_dir)]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stderr[-4000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def bench_ort(onnx_path: Path, feeds: dict, runs: int) -> tuple[dict, np.ndarray]:
    """onnxruntime, one intra-op thread, full graph optimisation."""
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    so.inter_op_num_threads = 1
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    sess = ort.InferenceSession(str(onnx_path), so, providers=["CPUExecutionProvider"])
    for _ in range(max(1, runs // 10)):
        out = sess.run(None, feeds)[0]
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        out = sess.run(None, feeds)[0]
        times.append(time.perf_counter() - t0)
    return _stats(times), out[0]


def bench_torch(model: DengPolicy, feeds: dict, runs: int) -> tuple[dict, np.ndarray]:
    """Eager torch, one intra-op thread, inference mode."""
    args = [torch.from_numpy(feeds[k]) for k in export.INPUT_NAMES]
    times = []
    with torch.inference_mode():
        for _ in range(max(1, runs // 10)):
            out = model.action(*args)
        for _ in range(runs):
            t0 = time.perf_counter()
            out = model.action(*args)
            times.append(time.perf_counter() - t0)
    return _stats(times), out[0].numpy()


def figures(tract: dict, ort_s: dict, torch_s: dict, agree: float, params: int) -> list[dict]:
    """The figures list: tract's latency with onnxruntime (and torch) as baselines."""
    us = 1e6
    note = f"compact DengPolicy ({params} parameters), batch 1, 1 thread"
    figs = []
    for q in ("median", "p99"):
        t, o, p = tract[f"{q}_s"] * us, ort_s[f"{q}_s"] * us, torch_s[f"{q}_s"] * us
        base = {"name": f"onnxruntime {q}", "value": o, "unit": "us"}
        figs.append(
            {"name": f"infer.policy_step_{q}.tract", "value": t, "unit": "us",
             "baseline": base, "ratio": t / o, "note": note}
        )  # fmt: skip
        figs.append(
            {"name": f"infer.policy_step_{q}.torch", "value": p, "unit": "us",
             "baseline": base, "ratio": p / o, "note": note}
        )  # fmt: skip
        figs.append({"name": f"infer.policy_step_{q}.onnxruntime", "value": o, "unit": "us"})
    figs.append(
        {"name": "infer.policy_load.tract", "value": tract["load_s"] * 1e3, "unit": "ms",
         "note": "parse + check + optimise + first step"}
    )  # fmt: skip
    figs.append(
        {"name": "infer.policy_max_abs_diff.tract_vs_torch", "value": agree, "unit": "raw action"}
    )
    plain = tract.get("without_recycling")
    if plain is not None:
        # tract allocates every op output; us_infer's recycling pool serves them after warm-up.
        figs.append(
            {"name": "infer.policy_step_system_allocations", "unit": "calls/step",
             "value": tract["system_allocations_per_step"],
             "baseline": {"name": "without the recycling pool", "unit": "calls/step",
                          "value": plain["system_allocations_per_step"]},
             "note": "calls reaching the system allocator per step after warm-up"}
        )  # fmt: skip
        figs.append(
            {"name": "infer.policy_step_median.tract_without_recycling", "unit": "us",
             "value": plain["median_s"] * us,
             "baseline": {"name": "tract median (recycling)", "unit": "us",
                          "value": tract["median_s"] * us},
             "ratio": plain["median_s"] / tract["median_s"], "note": note}
        )  # fmt: skip
    return figs


def main(argv: list[str] | None = None) -> list[dict]:
    """Exports, times the three runtimes, prints the figures."""
    p = argparse.ArgumentParser(
        prog="python python/train/scripts/bench_infer.py", description=__doc__
    )
    p.add_argument("--json", action="store_true", help="print only the figures' JSON line")
    p.add_argument("--runs", type=int, default=1000)
    p.add_argument("--checkpoint", help="trained checkpoint (default: a random compact model)")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        model, feeds = prepare(d, a.checkpoint, a.seed)
        write_input(d / "input.bin", feeds)
        tract = bench_tract(d, d / "input.bin", a.runs)
        ort_s, ort_out = bench_ort(d / "policy.onnx", feeds, a.runs)
        torch_s, torch_out = bench_torch(model, feeds, a.runs)
    t_out = np.asarray(tract["action"])
    agree = float(max(np.abs(t_out - torch_out).max(), np.abs(ort_out - torch_out).max()))
    if not agree <= 1e-4:
        raise AssertionError(
            f"runtimes disagree on the action by {agree:.3g}: tract {t_out}, "
            f"onnxruntime {ort_out}, torch {torch_out}"
        )
    figs = figures(tract, ort_s, torch_s, agree, model.num_parameters("policy"))
    if not a.json:
        for f in figs:
            print(f"{f['name']}: {f['value']:.4g} {f['unit']}", file=sys.stderr)
    print(json.dumps(figs))
    return figs


if __name__ == "__main__":
    main()
