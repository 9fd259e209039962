"""Regenerates the Rust inference parity vectors in tests/data/infer/.

``python python/train/scripts/make_test_vectors.py [--out tests/data/infer]`` builds a small seeded
``DengPolicy`` (the ``tiny`` preset) with non-trivial normalisation statistics and batch-norm
running statistics, exports it through the project's exporter (legacy, opset 17) and writes:

    policy.onnx, policy.json, quality.onnx, quality.json   the graphs and their sidecars
    image.npy (N,224,224) uint8, orientation.npy (N,4) f32, wrench.npy (N,6) f32   inputs
    action.npy (N,7) f32, quality.npy (N,1) f32            torch's outputs on those inputs
    nan/policy.onnx, nan/policy.json, nan/quality.onnx, nan/quality.json
        a micro network whose head biases are NaN: every output is NaN for any input, the way a
        diverged training run would export; crates/us_infer checks it reports NonFinite.
    u8/policy.onnx, u8/policy.json, u8/quality.*, u8/action.npy
        a micro network exported with a uint8 image input, and torch's actions on the inputs.
    memory/policy.onnx, memory/policy.json, memory/quality.*
        a micro policy with memory (history_lag 2, full motion), and a scan of MEMORY_STEPS
        observations: image.npy (S,224,224) u8, orientation.npy (S,4) f32, wrench.npy (S,6)
        f32, position.npy (S,3) f64, and action.npy (S,7) f32, torch's actions stepped from
        reset through the scan (``modeling_deng.memory_step``, batch 1).
    memory_best/...
        the same scan through a micro policy whose memory also carries the scan's start pose
        (``history_since_start``) and its best view (``history_best_view``, scored by a frozen
        micro quality network inside the graph): eight state tensors.
    memory_ensemble/...
        the same scan through an ensemble of two micro memory policies (the second also carrying
        the start pose) exported as one graph (``us_train.train.export_ensemble``: the mean
        action, each member's state prefixed ``m0_`` / ``m1_``): ten state tensors, and
        action.npy, the mean of the members' ``memory_step`` actions on memory/'s scan (member 0
        is memory/'s policy).

The Rust test ``crates/us_infer/tests/parity.rs`` checks tract's outputs against these.
Everything is deterministic given the seed (torch CPU kernels, fixed numpy generator).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from us_train import common
from us_train.policies.deng import DengConfig, DengPolicy, NormStats
from us_train.policies.deng.modeling_deng import memory_step
from us_train.train import export

#: Repository root (this file is python/train/scripts/make_test_vectors.py).
ROOT = Path(__file__).resolve().parents[3]

#: Plausible training-split statistics: probe pointing down into the flank (orientation near
#: a 180 deg turn about base x), ~8 N of contact along the beam (DESIGN.md: clinical probe
#: forces are typically 5-10 N), mm-scale position steps per 0.1 s sample.
STATS = NormStats(
    image_mean=0.31,
    image_std=0.22,
    orientation_reference=[0.08, 0.99, 0.05, 0.02],
    orientation_mean=[0.08, 0.99, 0.05, 0.02],
    orientation_std=[0.05, 0.01, 0.06, 0.04],
    wrench_mean=[0.3, -0.2, -8.0, 0.01, 0.02, 0.0],
    wrench_std=[1.2, 1.1, 2.5, 0.05, 0.06, 0.01],
    action_mean=[1e-4, -2e-4, 0.0, 1e-5, 0.0, -2e-5, 1e-5],
    action_std=[2e-3, 2e-3, 5e-4, 4e-3, 1e-3, 5e-3, 3e-3],
)


def build(config: DengConfig, seed: int) -> DengPolicy:
    """Seeded model in eval mode with randomised batch-norm running statistics.

    Freshly initialised batch norm is the identity in eval mode (mean 0, var 1), which would
    leave the exported BatchNormalization untested; random running stats exercise it.
    """
    torch.manual_seed(seed)
    model = DengPolicy(config, STATS)
    g = torch.Generator().manual_seed(seed + 1)
    for m in model.modules():
        if isinstance(m, torch.nn.BatchNorm2d):
            n = m.num_features
            m.running_mean.copy_(torch.randn(n, generator=g) * 0.2)
            m.running_var.copy_(torch.rand(n, generator=g) * 1.5 + 0.5)
            m.weight.data.copy_(torch.rand(n, generator=g) + 0.5)
            m.bias.data.copy_(torch.randn(n, generator=g) * 0.1)
    return model.eval()


def micro_config() -> DengConfig:
    """A few thousand parameters: enough structure to be a real graph, a few KB on disk."""
    return DengConfig(
        image_convs=[[4, 3, 2, 0], [4, 3, 2, 0]],
        feature_dim=16,
        state_hidden=8,
        action_hidden=[16],
        quality_hidden=[8],
    )


def write_pair(
    model: DengPolicy, out: Path, seed: int, allow_nan: bool = False, image_dtype: str = "float32"
) -> None:
    """Exports policy and quality of ``model`` into ``out`` with their sidecars."""
    cfg = export.ExportConfig(out=str(out), seed=seed, image_dtype=image_dtype)
    for kind in ("policy", "quality"):
        path = export.export_model(model, kind, out / f"{kind}.onnx", cfg.opset, cfg.image_dtype)
        if allow_nan:
            diff = 0.0  # every output is NaN by construction; nothing finite to compare
        else:
            diff = export.onnx_parity(model, kind, path, cfg.check_samples, seed, cfg.image_dtype)
            export.check_tolerance(path, diff, cfg)
        meta = export.sidecar(model, kind, path, cfg, diff, f"make_test_vectors seed {seed}")
        common.write_json(out / f"{kind}.json", meta)


#: Observations of the memory scan: past the lag, so the memory fills and rolls.
MEMORY_STEPS = 6


def memory_model(seed: int, **extra) -> DengPolicy:
    """A micro policy with memory (history_lag 2, full motion; ``extra``: more config)."""
    cfg = DengConfig(
        **{**micro_config().to_dict(), "history_lag": 2, "history_motion": "full", **extra}
    )
    stats = NormStats(
        **{
            **STATS.to_dict(),
            "motion_mean": [0.0, 4e-4, 0.0, 0.0, 0.0, 0.0],
            "motion_std": [1e-3, 1e-3, 3e-4, 5e-3, 5e-3, 5e-3],
        }
    )
    model = build(cfg, seed)
    model.set_stats(stats)
    if model.view_scorer is not None:
        model.view_scorer.set_stats(STATS)
    return model


def scan_actions(model: DengPolicy, feeds: dict[str, np.ndarray]) -> list[np.ndarray]:
    """Torch's actions stepped from reset through the scan ``feeds`` (batch 1)."""
    state = export.memory_state(model, 1, "float32")
    actions = []
    with torch.no_grad():
        for t in range(MEMORY_STEPS):
            args = [
                torch.from_numpy(feeds[k][t : t + 1]) for k in (*export.INPUT_NAMES, "position")
            ]
            r = memory_step(model, *args, state)
            state = r.state
            actions.append(r.action.numpy()[0])
    return actions


def memory_scan_feeds(model: DengPolicy, seed: int) -> dict[str, np.ndarray]:
    """A scan: the probe moves ~1 mm per step across the image plane and turns a little."""
    feeds = export.sample_inputs(model, MEMORY_STEPS, seed + 31)
    feeds["position"] = feeds["position"][0] + np.outer(np.arange(MEMORY_STEPS), [2e-4, 1e-3, 0.0])
    return feeds


def save_scan(out: Path, feeds: dict[str, np.ndarray], actions: list[np.ndarray]) -> None:
    """The scan's inputs and torch's actions, as ``crates/us_infer/tests/parity.rs`` reads them."""
    np.save(out / "image.npy", feeds["image"][:, 0].astype(np.uint8))
    np.save(out / "orientation.npy", feeds["orientation"].astype(np.float32))
    np.save(out / "wrench.npy", feeds["wrench"].astype(np.float32))
    np.save(out / "position.npy", feeds["position"].astype(np.float64))
    np.save(out / "action.npy", np.asarray(actions, np.float32))


def write_memory_scan(out: Path, seed: int, best_view: bool = False) -> None:
    """The ``memory/`` vectors of the module docstring (``best_view``: ``memory_best/``)."""
    extra: dict = {}
    if best_view:
        extra = {
            "history_since_start": "translation",
            "history_best_view": True,
            "view_scorer": micro_config().to_dict(),
        }
    model = memory_model(seed + 30, **extra)
    write_pair(model, out, seed)
    feeds = memory_scan_feeds(model, seed)
    save_scan(out, feeds, scan_actions(model, feeds))


def write_memory_ensemble(out: Path, seed: int) -> None:
    """The ``memory_ensemble/`` vectors of the module docstring."""
    from us_train.train import export_ensemble

    members = [memory_model(seed + 30), memory_model(seed + 40, history_since_start="translation")]
    cfg = export.ExportConfig(out=str(out), seed=seed)
    meta, _ = export_ensemble.write(
        members, out / "policy.onnx", cfg, f"make_test_vectors seed {seed}"
    )
    common.write_json(out / "policy.json", meta)
    # Member 0 is built as memory/'s policy is, so the scan is memory/'s (not repeated here).
    feeds = memory_scan_feeds(members[0], seed)
    actions = np.mean([scan_actions(m, feeds) for m in members], axis=0)
    np.save(out / "action.npy", actions.astype(np.float32))


def main(argv: list[str] | None = None) -> None:
    """Writes every file listed in the module docstring."""
    p = argparse.ArgumentParser(
        prog="python python/train/scripts/make_test_vectors.py", description=__doc__
    )
    p.add_argument("--out", default=str(ROOT / "tests" / "data" / "infer"))
    p.add_argument("--samples", type=int, default=4)
    p.add_argument("--seed", type=int, default=20210)
    a = p.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)

    model = build(DengConfig.tiny(), a.seed)
    write_pair(model, out, a.seed)
    feeds = export.sample_inputs(model, a.samples, a.seed + 2)
    # Make one sample an edge case: a black frame and an unloaded sensor (probe off the skin).
    feeds["image"][0] = 0.0
    feeds["wrench"][0] = 0.0
    # And one orientation on the far side of w = 0 from the reference (w >= 0 still holds):
    # the network's hemisphere flip (see modeling_deng) must run the same in every runtime.
    far = -np.asarray(STATS.orientation_reference, dtype=np.float64)
    far[0] = 0.0
    feeds["orientation"][-1] = (far / np.linalg.norm(far)).astype(np.float32)
    image = feeds["image"][:, 0].astype(np.uint8)
    with torch.no_grad():
        t = [torch.from_numpy(feeds[k]) for k in export.INPUT_NAMES]
        action = model.action(*t).numpy().astype(np.float32)
        quality = model.quality(*t).numpy().astype(np.float32)
    np.save(out / "image.npy", image)
    np.save(out / "orientation.npy", feeds["orientation"].astype(np.float32))
    np.save(out / "wrench.npy", feeds["wrench"].astype(np.float32))
    np.save(out / "action.npy", action)
    np.save(out / "quality.npy", quality)

    nan_model = build(micro_config(), a.seed + 10)
    with torch.no_grad():
        nan_model.action_head[-1].bias[0] = float("nan")
        nan_model.quality_head[-1].bias[0] = float("nan")
    write_pair(nan_model, out / "nan", a.seed, allow_nan=True)

    # The exporter's other image dtype: a uint8 input, on the micro network (a few KB).
    u8_model = build(micro_config(), a.seed + 20)
    write_pair(u8_model, out / "u8", a.seed, image_dtype="uint8")
    with torch.no_grad():
        t = [
            torch.from_numpy(image[:, None]),
            *(torch.from_numpy(feeds[k]) for k in export.INPUT_NAMES[1:]),
        ]
        np.save(out / "u8" / "action.npy", u8_model.action(*t).numpy().astype(np.float32))

    write_memory_scan(out / "memory", a.seed)
    write_memory_scan(out / "memory_best", a.seed, best_view=True)
    write_memory_ensemble(out / "memory_ensemble", a.seed)

    total = sum(f.stat().st_size for f in out.rglob("*") if f.is_file())
    print(f"wrote {out} ({total / 1e6:.2f} MB); action[0] = {action[0].tolist()}")


if __name__ == "__main__":
    main()
