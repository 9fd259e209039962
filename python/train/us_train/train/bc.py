"""Behaviour cloning: MSE between predicted and demonstrated actions (reference step 1).

Adam, lr 1e-3, 8:2 split by episode, normalisation statistics from the training split only.
Single process: ``us-train bc --config bc.toml``. Data-parallel:
``torchrun --nproc_per_node=2 -m us_train.bc --config bc.toml`` (DDP, gloo on CPU / NCCL on
GPU, DistributedSampler; ``batch_size`` is the global batch, split evenly over the ranks).

Column-shift augmentation is off by default (``augment_lateral_shift_px``): it contradicts the
lateral action label. What early runs measured: docs/FINDINGS.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors.torch import save_file
from torch.nn.parallel import DistributedDataParallel as DDP
from tqdm import tqdm

from us_train import common
from us_train.data import (
    AugmentConfig,
    DemoDataset,
    compute_stats,
    load_episodes,
    make_loader,
    oracle,
    split_by_episode,
)
from us_train.data.history import episode_best_view, episode_history, episode_since_start
from us_train.data.oracle import target_in_probe
from us_train.policies.deng import DengConfig, DengPolicy
from us_train.policies.deng.configuration_deng import BEST_VIEW_DIM, ORACLE_SCALE_M
from us_train.policies.deng.modeling_deng import BATCH_INPUTS
from us_train.train.distributed import DistInfo, all_mean, barrier, init_distributed, shutdown


@dataclass
class BCConfig:
    """Behaviour-cloning run; every key may be set in a TOML/JSON file."""

    #: MCAP logs, .npz episodes or directories of them.
    data: list[str] = field(default_factory=list)
    #: Output directory: checkpoints (last/, best/), history.json, results.json, plots.
    out: str = "runs/bc"
    #: Model preset name (compact, paper, tiny) or a dict of DengConfig fields.
    model: Any = "compact"
    epochs: int = 20
    #: Global batch (split over DDP ranks).
    batch_size: int = 64
    lr: float = 1e-3
    weight_decay: float = 0.0
    val_fraction: float = 0.2
    seed: int = 0
    augment: bool = True
    augment_gain_db: float = 3.0
    augment_shift_px: int = 4
    augment_speckle_sigma: float = 0.05
    #: Column (lateral) shift of training frames, pixels; 0 keeps the lateral cue intact.
    augment_lateral_shift_px: int = 0
    #: Noise on the lateral forces / tilting torques of training wrenches (N / N m): hides the
    #: friction's "already moving this way" cue (see us_train.data.augment).
    augment_wrench_force_noise_n: float = 2.0
    augment_wrench_torque_noise_nm: float = 0.3
    #: Per-dimension weights of the normalised action MSE, [dpx,dpy,dpz,dow,dox,doy,doz]
    #: (empty: all 1, the reference's plain MSE). Rescaled to mean 1.
    action_loss_weights: list[float] = field(default_factory=list)
    #: auto, cpu, cuda or cuda:N.
    device: str = "auto"
    #: torch intra-op threads (0 = torch's default).
    num_threads: int = 0
    #: Stop each epoch after this many optimizer steps (0 = whole epoch).
    max_steps_per_epoch: int = 0
    #: Write rank{r}_params.safetensors at the end (used to check DDP ranks agree).
    dump_rank_params: bool = False
    plots: bool = True
    #: Continue from ``out/last`` (weights, optimizer, RNG, history).
    resume: bool = False
    #: The quality network whose frozen copy scores every frame for the best-view memory
    #: (``DengConfig.history_best_view``; required then, unused otherwise).
    view_scorer_checkpoint: str = ""

    def __post_init__(self) -> None:
        if isinstance(self.data, str):
            self.data = [self.data]
        for name in ("epochs", "batch_size"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"BCConfig.{name} = {getattr(self, name)}: expected >= 1")
        if not self.lr > 0:
            raise ValueError(f"BCConfig.lr = {self.lr}: expected > 0")
        loss_weights(self.action_loss_weights)  # validates early, with the key's name
        # An unknown or out-of-range model key fails here, named.
        if self.model_config().history_best_view and not self.view_scorer_checkpoint:
            raise ValueError(
                "BCConfig.view_scorer_checkpoint is empty: the model has history_best_view = "
                "true; expected a quality network's checkpoint (e.g. runs/.../quality/best)"
            )

    def model_config(self) -> DengConfig:
        """The DengConfig named or given by ``model``."""
        if isinstance(self.model, DengConfig):
            return self.model
        if isinstance(self.model, str):
            return DengConfig.preset(self.model)
        if isinstance(self.model, dict):
            return DengConfig.from_dict(self.model)
        raise ValueError(f"BCConfig.model = {self.model!r}: expected a preset name or a dict")

    def augment_config(self) -> AugmentConfig | None:
        """Augmentation of training images, or None when disabled."""
        if not self.augment:
            return None
        return AugmentConfig(
            gain_db=self.augment_gain_db,
            max_shift_px=self.augment_shift_px,
            speckle_sigma=self.augment_speckle_sigma,
            max_lateral_shift_px=self.augment_lateral_shift_px,
            wrench_force_noise_n=self.augment_wrench_force_noise_n,
            wrench_torque_noise_nm=self.augment_wrench_torque_noise_nm,
        )


def loss_weights(weights: list[float] | None) -> torch.Tensor | None:
    """The (7,) weights of the action MSE, rescaled to mean 1; None for the plain MSE."""
    if not weights:
        return None
    w = torch.as_tensor([float(v) for v in weights], dtype=torch.float32)
    if w.shape != (7,) or not bool(torch.all(w >= 0)) or not float(w.sum()) > 0:
        raise ValueError(
            f"action_loss_weights = {list(weights)}: expected 7 non-negative numbers "
            "[dpx,dpy,dpz,dow,dox,doy,doz], not all zero"
        )
    return w * (7.0 / w.sum())


def _to(batch: dict[str, torch.Tensor], device: torch.device) -> dict[str, torch.Tensor]:
    return {k: v.to(device, non_blocking=True) for k, v in batch.items()}


@torch.no_grad()
def evaluate_policy(
    model: DengPolicy,
    dataset: DemoDataset,
    device: torch.device,
    batch_size: int = 256,
    weights: torch.Tensor | None = None,
) -> dict[str, Any]:
    """Validation MSE (normalised units, weighted as in training), zero-action baseline (same
    weighting), the plain MSE, and per-dim RMSE in raw units and normalised units (and the
    auxiliary head's per-axis RMSE of the standard position, m, where the policy has one)."""
    model.eval()
    sq = torch.zeros(7, dtype=torch.float64)
    sq_zero = torch.zeros(7, dtype=torch.float64)
    sq_raw = torch.zeros(7, dtype=torch.float64)
    sq_offset = torch.zeros(3, dtype=torch.float64)
    with_offset = model.offset_head is not None and dataset.has_plane
    n = 0
    for start in range(0, len(dataset), batch_size):
        b = _to(dataset.__getitems__(range(start, min(len(dataset), start + batch_size))), device)
        o = b["orientation"]
        target = model.normalize_action(b["action"], o)
        f = model.policy_features(*(b[k] for k in BATCH_INPUTS))
        pred = model.action_normalized(f)
        if with_offset:
            err = model.offset_normalized(f) * ORACLE_SCALE_M - b["oracle"].to(torch.float32)
            sq_offset += (err**2).sum(0).double().cpu()
        zero = model.normalize_action(torch.zeros_like(b["action"]), o)
        sq += ((pred - target) ** 2).sum(0).double().cpu()
        sq_zero += ((zero - target) ** 2).sum(0).double().cpu()
        sq_raw += ((model.denormalize_action(pred, o) - b["action"]) ** 2).sum(0).double().cpu()
        n += len(target)
    w = torch.ones(7, dtype=torch.float64) if weights is None else weights.double().cpu()
    offset = {"offset_rmse_m": (sq_offset / n).sqrt().tolist()} if with_offset else {}
    return {
        **offset,
        "val_loss": float((sq * w).sum() / (7 * n)),
        "zero_action_loss": float((sq_zero * w).sum() / (7 * n)),
        "val_loss_unweighted": float(sq.sum() / (7 * n)),
        "mse_normalized_per_dim": (sq / n).tolist(),
        "rmse_raw": (sq_raw / n).sqrt().tolist(),
        "samples": n,
    }


def train_epochs(
    model: DengPolicy,
    train_ds: DemoDataset,
    val_ds: DemoDataset | None,
    *,
    epochs: int,
    batch_size: int,
    lr: float,
    seed: int,
    info: DistInfo,
    weight_decay: float = 0.0,
    max_steps_per_epoch: int = 0,
    start_epoch: int = 0,
    optimizer: torch.optim.Optimizer | None = None,
    history: list[dict] | None = None,
    on_epoch_end=None,
    desc: str = "bc",
    weights: torch.Tensor | None = None,
    huber_delta: float = 0.0,
) -> tuple[list[dict], torch.optim.Optimizer]:
    """The MSE training loop shared by behaviour cloning, post-optimization and DAgger
    (``weights``, ``huber_delta``: as ``action_mse``)."""
    model.to(info.device)
    model.quality_head.requires_grad_(False)  # BC trains front + action head only
    params = [p for p in model.parameters() if p.requires_grad]
    if optimizer is None:
        optimizer = torch.optim.Adam(params, lr=lr, weight_decay=weight_decay)
    net: torch.nn.Module = model
    if info.distributed:
        net = DDP(net, device_ids=[info.device.index] if info.device.type == "cuda" else None)
    loader = make_loader(
        train_ds, batch_size, True, seed, info.world_size, info.rank, drop_last=True
    )
    if len(loader) == 0:
        raise ValueError(
            f"training split has {len(train_ds)} samples, fewer than one batch of {batch_size}"
        )
    if model.offset_head is not None and not train_ds.has_plane:
        raise ValueError(
            f"{desc}: this policy has offset_loss_weight = {model.config.offset_loss_weight} but "
            "the training set has no standard-plane positions; expected a DemoDataset built "
            "with plane_positions (us_train.data.oracle.plane_positions)"
        )
    history = history if history is not None else []
    for epoch in range(start_epoch, epochs):
        model.train()
        loader.sampler.set_epoch(epoch)
        train_ds.set_epoch(epoch)
        total, count, t0 = 0.0, 0, time.perf_counter()
        steps = len(loader) if max_steps_per_epoch <= 0 else min(len(loader), max_steps_per_epoch)
        bar = tqdm(
            loader, total=steps, desc=f"{desc} {epoch + 1}/{epochs}", disable=not info.is_main,
            leave=False, mininterval=1.0,
        )  # fmt: skip
        for step, batch in enumerate(bar):
            if step >= steps:
                break
            b = _to(batch, info.device)
            loss, _ = net(b, weights, huber_delta)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            total += float(loss.item()) * len(b["action"])
            count += len(b["action"])
            bar.set_postfix(loss=f"{loss.item():.4f}")
        dt = time.perf_counter() - t0
        rec: dict[str, Any] = {
            "epoch": epoch + 1,
            "train_loss": all_mean(total / max(1, count), info),
            "samples_per_s": count * info.world_size / dt,
        }
        if val_ds is not None:
            rec.update(evaluate_policy(model, val_ds, info.device, weights=weights))
        history.append(rec)
        if info.is_main:
            tqdm.write(
                f"{desc} epoch {epoch + 1}: train {rec['train_loss']:.4f}"
                + (f" val {rec['val_loss']:.4f}" if "val_loss" in rec else "")
                + f" ({rec['samples_per_s']:.0f} samples/s)"
            )
        if on_epoch_end is not None:
            on_epoch_end(epoch, history, optimizer)
    return history, optimizer


def predict_episode(
    model: DengPolicy, ep: dict, device: torch.device, plane: np.ndarray | None = None
) -> np.ndarray:
    """Raw predicted actions for every sample of an episode (eval mode); ``plane``: its
    phantom's standard-plane position, for the oracle diagnostic."""
    model.eval()
    prev, motion = episode_history(ep, model.config.history_lag)
    since_start = episode_since_start(ep)
    best_view = (
        episode_best_view(ep, model)
        if model.config.history_best_view
        else np.zeros((len(ep["images"]), BEST_VIEW_DIM), np.float32)
    )
    oracle = (
        target_in_probe(ep["position"], ep["orientation"], plane)
        if plane is not None
        else np.zeros((len(ep["images"]), 3), np.float32)
    )
    with torch.no_grad():
        out = []
        for s in range(0, len(ep["images"]), 256):
            img = torch.from_numpy(ep["images"][s : s + 256]).unsqueeze(1).to(device)
            o = torch.as_tensor(ep["orientation"][s : s + 256], device=device)
            w = torch.as_tensor(ep["wrench"][s : s + 256], device=device)
            pi = torch.from_numpy(ep["images"][prev[s : s + 256]]).unsqueeze(1).to(device)
            m = torch.from_numpy(motion[s : s + 256]).to(device)
            ora = torch.from_numpy(oracle[s : s + 256]).to(device)
            st = torch.from_numpy(since_start[s : s + 256]).to(device)
            bv = torch.from_numpy(best_view[s : s + 256]).to(device)
            out.append(model.action(img, o, w, pi, m, ora, st, bv).cpu().numpy())
    return np.concatenate(out).astype(np.float64)


def with_view_scorer(config: DengConfig, stats, scorer_checkpoint: str) -> DengPolicy:
    """A new policy of ``config``; with ``history_best_view``, its frozen view scorer is a copy
    of the quality network at ``scorer_checkpoint`` (config and weights)."""
    if not config.history_best_view:
        return DengPolicy(config, stats)
    quality = common.load_model(scorer_checkpoint)
    config = dataclasses.replace(config, view_scorer=quality.config.to_dict())
    model = DengPolicy(config, stats)
    assert model.view_scorer is not None
    model.view_scorer.load_state_dict(quality.state_dict())
    return model


def run(cfg: BCConfig) -> dict[str, Any]:
    """Trains a policy by behaviour cloning; returns (and writes) the results summary."""
    info = init_distributed(cfg.device)
    try:
        return _run(cfg, info)
    finally:
        shutdown(info)


def _run(cfg: BCConfig, info: DistInfo) -> dict[str, Any]:
    from us_train import plots

    if cfg.num_threads > 0:
        torch.set_num_threads(cfg.num_threads)
    if not cfg.data:
        raise ValueError("BCConfig.data is empty: give MCAP logs, .npz episodes or directories")
    common.seed_everything(cfg.seed)
    out = Path(cfg.out)
    episodes = load_episodes(cfg.data)
    train_ids, val_ids = split_by_episode(len(episodes), cfg.val_fraction, cfg.seed)
    train_eps = [episodes[i] for i in train_ids]
    val_eps = [episodes[i] for i in val_ids]
    model_cfg = cfg.model_config()
    lag = model_cfg.history_lag
    stats = compute_stats(train_eps, lag)
    planes = oracle.planes_for(model_cfg, episodes)
    model = with_view_scorer(model_cfg, stats, cfg.view_scorer_checkpoint).to(info.device)
    scorer = model if model.view_scorer is not None else None
    train_ds = DemoDataset(
        train_eps, cfg.augment_config(), seed=cfg.seed, history_lag=lag, plane_positions=planes,
        view_scorer=scorer,
    )  # fmt: skip
    val_ds = DemoDataset(val_eps, history_lag=lag, plane_positions=planes, view_scorer=scorer)
    weights = loss_weights(cfg.action_loss_weights)
    history: list[dict] = []
    start_epoch = 0
    optimizer = None
    if cfg.resume:
        model = common.load_model(out / "last", info.device)
        model.quality_head.requires_grad_(False)
        optimizer = torch.optim.Adam(
            [p for p in model.parameters() if p.requires_grad],
            lr=cfg.lr,
            weight_decay=cfg.weight_decay,
        )
        meta = common.load_train_state(out / "last", optimizer)
        start_epoch, history, initial = meta["epoch"], meta["history"], meta["initial"]
    else:
        initial = evaluate_policy(model, val_ds, info.device, weights=weights)
    run_meta = {
        "kind": "bc",
        "train_config": common.to_jsonable(cfg),
        "train_episodes": train_ids,
        "val_episodes": val_ids,
    }
    best = {"val_loss": math.inf}
    for h in history:
        if h["val_loss"] < best["val_loss"]:
            best = h

    def on_epoch_end(epoch, hist, opt):
        nonlocal best
        if not info.is_main:
            return
        common.save_model(out / "last", model, run_meta)
        common.save_train_state(
            out / "last", opt, {"epoch": epoch + 1, "history": hist, "initial": initial}
        )
        if hist[-1]["val_loss"] < best["val_loss"]:
            best = hist[-1]
            common.save_model(out / "best", model, {**run_meta, "epoch": epoch + 1})
        common.write_json(out / "history.json", hist)

    history, optimizer = train_epochs(
        model, train_ds, val_ds,
        epochs=cfg.epochs, batch_size=cfg.batch_size, lr=cfg.lr, seed=cfg.seed, info=info,
        weight_decay=cfg.weight_decay, max_steps_per_epoch=cfg.max_steps_per_epoch,
        start_epoch=start_epoch, optimizer=optimizer, history=history,
        on_epoch_end=on_epoch_end, weights=weights,
    )  # fmt: skip
    if cfg.dump_rank_params:
        state = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
        save_file(state, str(out / f"rank{info.rank}_params.safetensors"))
    barrier(info)
    results = {
        "initial_val_loss": initial["val_loss"],
        "zero_action_val_loss": initial["zero_action_loss"],
        "final_train_loss": history[-1]["train_loss"] if history else None,
        "final_val_loss": history[-1]["val_loss"] if history else None,
        "best_val_loss": best.get("val_loss"),
        "best_epoch": best.get("epoch"),
        "val_rmse_raw": history[-1]["rmse_raw"] if history else None,
        "val_offset_rmse_m": history[-1].get("offset_rmse_m") if history else None,
        "samples_per_s": float(np.mean([h["samples_per_s"] for h in history])) if history else 0,
        "num_parameters": model.num_parameters("policy"),
        "train_samples": len(train_ds),
        "val_samples": len(val_ds),
        "world_size": info.world_size,
    }
    if info.is_main:
        common.write_json(out / "results.json", results)
        if cfg.plots and history:
            plots.plot_losses(out / "loss_curves.png", history, initial["zero_action_loss"])
            ep = val_eps[0]
            plots.plot_actions(
                out / "actions_val_episode.png",
                ep["action"],
                predict_episode(
                    model, ep, info.device, planes[ep["phantom_seed"]] if planes else None
                ),
                title=f"validation episode {val_ids[0]} (phantom {ep['phantom_seed']})",
            )
    return results


def add_arguments(p: argparse.ArgumentParser) -> None:
    """CLI flags of ``us-train bc`` (each overrides the config file)."""
    common.add_config_options(p, BCConfig)
    p.add_argument("--data", nargs="+", help="MCAP logs, .npz episodes or directories")
    p.add_argument("--out", help="output directory")
    p.add_argument("--model", help="model preset: compact, paper or tiny")
    p.add_argument("--epochs", type=int)
    p.add_argument("--batch-size", dest="batch_size", type=int)
    p.add_argument("--lr", type=float)
    p.add_argument("--seed", type=int)
    p.add_argument("--device")
    p.add_argument("--resume", action="store_true", default=None, help="continue from OUT/last")
    p.add_argument(
        "--action-loss-weights", dest="action_loss_weights", type=float, nargs=7,
        metavar="W", help="weights of the action MSE, [dpx,dpy,dpz,dow,dox,doy,doz]",
    )  # fmt: skip


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Entry point of ``us-train bc`` and ``python -m us_train.bc``."""
    p = argparse.ArgumentParser(prog="us-train bc", description=__doc__)
    add_arguments(p)
    a = vars(p.parse_args(argv))
    path, sets = a.pop("config"), a.pop("set")
    cfg = common.load_config(BCConfig, path, a, sets)
    return run(cfg)


if __name__ == "__main__":
    main()
