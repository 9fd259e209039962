"""State-quality network (reference step 2): the front network frozen, a head -> q(s) in [0, 1].

Binary cross-entropy on the acceptable (1) / not acceptable (0) labels. Acceptable states are
the minority (reference: 4,055 of 21,221), so the loss weighs positives by n_neg / n_pos
(``balance = "pos_weight"``) or batches are drawn class-balanced (``balance = "sampler"``).
Accuracy and balanced accuracy (mean of the two class recalls) are reported for both splits
(reference: 98.52 % train, 95.04 % validation accuracy). The front is frozen and runs in eval
mode, so its 384-d features are computed once and the head trains on them.

Beyond the reference, ``train_front = true`` trains the front network with the head, end to
end on (augmented) images: the checkpoint's front then differs from the policy's, so its q(s)
is a network of its own (its action head is the policy's, untouched and unused).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from tqdm import tqdm

from us_train import common
from us_train.data import DemoDataset, load_episodes, make_loader, split_by_episode
from us_train.data.augment import AugmentConfig
from us_train.data.dataset import compute_stats
from us_train.data.visibility import VISIBLE_THRESHOLD, with_visible_labels
from us_train.policies.deng import DengConfig, DengPolicy


@dataclass
class QualityConfig:
    """Quality-head run; every key may be set in a TOML/JSON file."""

    #: Behaviour-cloning checkpoint directory whose front network is reused (frozen); empty:
    #: a fresh network of preset ``model`` (normalised on the training split), which needs
    #: ``train_front = true``.
    bc_checkpoint: str = "runs/bc/best"
    #: Preset of the fresh network (``DengConfig.preset``) where ``bc_checkpoint`` is empty.
    model: str = "compact"
    #: Labelled episodes (MCAP / npz / directories); split by episode like BC (same seed).
    data: list[str] = field(default_factory=list)
    out: str = "runs/quality"
    epochs: int = 30
    batch_size: int = 256
    lr: float = 1e-3
    val_fraction: float = 0.2
    seed: int = 0
    #: Class-imbalance handling: pos_weight (weighted BCE) or sampler (balanced batches).
    balance: str = "pos_weight"
    device: str = "auto"
    num_threads: int = 0
    resume: bool = False
    #: Train the front network with the head (end to end, augmented images) instead of the
    #: reference's frozen front; ``front_lr`` is its learning rate (the head's is ``lr``).
    train_front: bool = False
    front_lr: float = 1e-4
    #: What the network learns: ``"acceptable"``, the reference's label (an acceptable standard
    #: plane); ``"visible"``, whether the kidney is in view (its section at least
    #: ``visible_threshold`` of the standard plane's, from the simulator's ground truth at each
    #: sample's pose: ``us_train.data.visibility``), the scorer of a best-view memory.
    target: str = "acceptable"
    visible_threshold: float = VISIBLE_THRESHOLD
    #: Simulator TOML of the episodes' phantoms (``target = "visible"``; empty: the defaults).
    sim_config: str = ""

    def __post_init__(self) -> None:
        if isinstance(self.data, str):
            self.data = [self.data]
        if not self.front_lr > 0:
            raise ValueError(f"QualityConfig.front_lr = {self.front_lr}: expected > 0")
        if not self.bc_checkpoint and not self.train_front:
            raise ValueError(
                "QualityConfig: bc_checkpoint is empty (a fresh network) with train_front = "
                "false: a fresh front has nothing to keep frozen; expected train_front = true "
                "or a behaviour-cloning checkpoint"
            )
        if self.target not in ("acceptable", "visible"):
            raise ValueError(
                f"QualityConfig.target = {self.target!r}: expected 'acceptable' or 'visible'"
            )
        if not 0.0 < self.visible_threshold <= 1.0:
            raise ValueError(
                f"QualityConfig.visible_threshold = {self.visible_threshold}: expected a "
                "fraction in (0, 1]"
            )
        if self.balance not in ("pos_weight", "sampler"):
            raise ValueError(
                f"QualityConfig.balance = {self.balance!r}: expected 'pos_weight' or 'sampler'"
            )
        if self.epochs < 1 or self.batch_size < 1 or not self.lr > 0:
            raise ValueError(f"QualityConfig: epochs, batch_size and lr must be positive ({self})")


@torch.no_grad()
def dataset_probs(
    model: DengPolicy, ds: DemoDataset, device: torch.device, batch: int = 256
) -> np.ndarray:
    """q(s) (eval mode) of every sample of ``ds``."""
    model.eval()
    out = []
    for s in range(0, len(ds), batch):
        b = ds.__getitems__(range(s, min(len(ds), s + batch)))
        q = model.quality(
            b["image"].to(device), b["orientation"].to(device), b["wrench"].to(device)
        )
        out.append(q.squeeze(1).cpu().numpy())
    return np.concatenate(out)


@torch.no_grad()
def front_features(
    model: DengPolicy, ds: DemoDataset, device: torch.device, batch: int = 256
) -> tuple[torch.Tensor, torch.Tensor]:
    """384-d features (eval mode) and labels of every sample of ``ds``."""
    model.eval()
    feats, labels = [], []
    for s in range(0, len(ds), batch):
        b = ds.__getitems__(range(s, min(len(ds), s + batch)))
        feats.append(
            model.features(
                b["image"].to(device), b["orientation"].to(device), b["wrench"].to(device)
            ).cpu()
        )
        labels.append(b["label"])
    return torch.cat(feats), torch.cat(labels)


def classification_metrics(prob: np.ndarray, label: np.ndarray) -> dict[str, float]:
    """Accuracy, balanced accuracy, class recalls and the majority-class rate at threshold 0.5."""
    pred = prob >= 0.5
    pos = label > 0.5
    tpr = float((pred & pos).sum() / max(1, pos.sum()))
    tnr = float((~pred & ~pos).sum() / max(1, (~pos).sum()))
    return {
        "accuracy": float((pred == pos).mean()),
        "balanced_accuracy": 0.5 * (tpr + tnr),
        "recall_acceptable": tpr,
        "recall_unacceptable": tnr,
        "majority_rate": float(max(pos.mean(), 1 - pos.mean())),
        "positives": int(pos.sum()),
        "samples": int(len(label)),
    }


def run(cfg: QualityConfig) -> dict[str, Any]:
    """Trains the quality head on the frozen front; returns (and writes) the results."""
    if not cfg.data:
        raise ValueError("QualityConfig.data is empty: give labelled MCAP logs or npz episodes")
    device = common.prepare_run(cfg.num_threads, cfg.seed, cfg.device)
    out = Path(cfg.out)
    episodes = load_episodes(cfg.data)
    if cfg.target == "visible":
        episodes = with_visible_labels(episodes, cfg.sim_config, cfg.visible_threshold)
    train_ids, val_ids = split_by_episode(len(episodes), cfg.val_fraction, cfg.seed)
    if cfg.resume or cfg.bc_checkpoint:
        src = Path(cfg.out) / "last" if cfg.resume else Path(cfg.bc_checkpoint)
        model = common.load_model(src, device)
    else:
        stats = compute_stats([episodes[i] for i in train_ids])
        model = DengPolicy(DengConfig.preset(cfg.model), stats).to(device)
    ds_tr = DemoDataset([episodes[i] for i in train_ids])
    ds_va = DemoDataset([episodes[i] for i in val_ids])
    if cfg.train_front:
        y_tr, y_va = ds_tr.label, ds_va.label
        f_tr = f_va = torch.zeros(0)
    else:
        f_tr, y_tr = front_features(model, ds_tr, device)
        f_va, y_va = front_features(model, ds_va, device)
    n_pos = int(y_tr.sum())
    n_neg = len(y_tr) - n_pos
    if n_pos == 0 or n_neg == 0:
        raise ValueError(
            f"training split ({cfg.target!r} labels) has {n_pos} positive and {n_neg} negative "
            "states: the quality head needs both classes"
        )
    front = [p for m in model.front_modules() for p in m.parameters()]
    model.requires_grad_(False)
    head = model.quality_head
    head.requires_grad_(True)
    groups = [{"params": list(head.parameters()), "lr": cfg.lr}]
    if cfg.train_front:
        for p in front:
            p.requires_grad_(True)
        groups.append({"params": front, "lr": cfg.front_lr})
    opt = torch.optim.Adam(groups)
    history: list[dict] = []
    start = 0
    if cfg.resume:
        meta = common.load_train_state(out / "last", opt)
        start, history = meta["epoch"], meta["history"]
    pos_weight = torch.tensor([n_neg / n_pos]) if cfg.balance == "pos_weight" else None
    f_tr, y_tr = f_tr.to(device), y_tr.to(device)
    g = torch.Generator().manual_seed(cfg.seed)
    run_meta = {
        "kind": "quality",
        "train_config": common.to_jsonable(cfg),
        "bc_checkpoint": str(cfg.bc_checkpoint),
        "train_episodes": train_ids,
        "val_episodes": val_ids,
    }
    best = max((h["val"]["balanced_accuracy"] for h in history), default=-1.0)

    def probs(f: torch.Tensor) -> np.ndarray:
        head.eval()
        with torch.no_grad():
            return torch.sigmoid(head(f.to(device))).squeeze(1).cpu().numpy()

    pw = None if pos_weight is None else pos_weight.to(device)
    if cfg.train_front:
        ds_tr.augment = AugmentConfig()
    for epoch in tqdm(range(start, cfg.epochs), desc="quality", leave=False):
        if cfg.train_front:
            total = _train_front_epoch(model, ds_tr, cfg, epoch, opt, pw, device, n_pos, n_neg)
            rec = {
                "epoch": epoch + 1,
                "train_loss": total,
                "train": classification_metrics(
                    _unaugmented_probs(model, ds_tr, device), y_tr.numpy()
                ),
                "val": classification_metrics(dataset_probs(model, ds_va, device), y_va.numpy()),
            }
            history.append(rec)
            best = _save_epoch(model, opt, out, run_meta, history, best)
            continue
        head.train()
        if cfg.balance == "sampler":
            order = balanced_order(y_tr.cpu(), n_pos, n_neg, g)
        else:
            order = torch.randperm(len(y_tr), generator=g)
        total = 0.0
        for s in range(0, len(order), cfg.batch_size):
            idx = order[s : s + cfg.batch_size].to(device)
            logit = head(f_tr[idx]).squeeze(1)
            loss = F.binary_cross_entropy_with_logits(logit, y_tr[idx], pos_weight=pw)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            total += float(loss.item()) * len(idx)
        rec = {
            "epoch": epoch + 1,
            "train_loss": total / len(order),
            "train": classification_metrics(probs(f_tr), y_tr.cpu().numpy()),
            "val": classification_metrics(probs(f_va), y_va.numpy()),
        }
        history.append(rec)
        best = _save_epoch(model, opt, out, run_meta, history, best)
    final = history[-1]
    best_rec = max(history, key=lambda h: h["val"]["balanced_accuracy"])
    results = {
        "train": final["train"],
        "val": final["val"],
        "best_epoch": best_rec["epoch"],
        "best_val": best_rec["val"],
        "pos_weight": None if pos_weight is None else float(pos_weight),
        "balance": cfg.balance,
        # The reference's figures are for its label, the acceptable plane.
        "reference_accuracy": (
            {"train": 0.9852, "val": 0.9504} if cfg.target == "acceptable" else None
        ),
        "target": cfg.target,
        "num_parameters_head": sum(p.numel() for p in head.parameters()),
        "train_front": cfg.train_front,
    }
    common.write_json(out / "results.json", results)
    return results


def balanced_order(
    labels: torch.Tensor, n_pos: int, n_neg: int, generator: torch.Generator
) -> torch.Tensor:
    """An epoch's sample order for ``balance = "sampler"``: drawn with replacement, each class
    half of the draws."""
    w = torch.where(labels > 0.5, 0.5 / n_pos, 0.5 / n_neg)
    return torch.multinomial(w, len(labels), replacement=True, generator=generator)


def _save_epoch(model, opt, out: Path, run_meta: dict, history: list[dict], best: float) -> float:
    """Writes ``last`` (and ``best`` when this epoch's balanced validation accuracy is the best
    so far) and the history; returns the best balanced accuracy."""
    rec = history[-1]
    common.save_model(out / "last", model, run_meta)
    common.save_train_state(out / "last", opt, {"epoch": rec["epoch"], "history": history})
    if rec["val"]["balanced_accuracy"] > best:
        best = rec["val"]["balanced_accuracy"]
        common.save_model(out / "best", model, {**run_meta, "epoch": rec["epoch"]})
    common.write_json(out / "history.json", history)
    return best


def _train_front_epoch(
    model: DengPolicy,
    ds: DemoDataset,
    cfg: QualityConfig,
    epoch: int,
    opt: torch.optim.Optimizer,
    pos_weight: torch.Tensor | None,
    device: torch.device,
    n_pos: int,
    n_neg: int,
) -> float:
    """One end-to-end epoch (``train_front``) over augmented images; the mean loss."""
    ds.set_epoch(epoch)
    if cfg.balance == "sampler":
        g = torch.Generator().manual_seed(cfg.seed + epoch)
        order = balanced_order(ds.label, n_pos, n_neg, g).tolist()
        batches = [order[s : s + cfg.batch_size] for s in range(0, len(order), cfg.batch_size)]
        loader = (ds.__getitems__(b) for b in batches)
    else:
        loader = iter(make_loader(ds, cfg.batch_size, shuffle=True, seed=cfg.seed + epoch))
    model.train()
    total, count = 0.0, 0
    for b in loader:
        logit = model.quality_logit(
            b["image"].to(device), b["orientation"].to(device), b["wrench"].to(device)
        ).squeeze(1)
        loss = F.binary_cross_entropy_with_logits(
            logit, b["label"].to(device), pos_weight=pos_weight
        )
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        total += float(loss.item()) * len(logit)
        count += len(logit)
    return total / max(1, count)


def _unaugmented_probs(model: DengPolicy, ds: DemoDataset, device: torch.device) -> np.ndarray:
    """q(s) of the training split's own frames (the augmentation switched off meanwhile)."""
    aug, ds.augment = ds.augment, None
    try:
        return dataset_probs(model, ds, device)
    finally:
        ds.augment = aug


def add_arguments(p: argparse.ArgumentParser) -> None:
    """CLI flags of ``us-train quality``."""
    common.add_config_options(p, QualityConfig)
    p.add_argument("--bc-checkpoint", dest="bc_checkpoint")
    p.add_argument("--data", nargs="+")
    p.add_argument("--out")
    p.add_argument("--epochs", type=int)
    p.add_argument("--balance", choices=["pos_weight", "sampler"])
    p.add_argument("--seed", type=int)
    p.add_argument("--resume", action="store_true", default=None)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Entry point of ``us-train quality``."""
    p = argparse.ArgumentParser(prog="us-train quality", description=__doc__)
    add_arguments(p)
    a = vars(p.parse_args(argv))
    path, sets = a.pop("config"), a.pop("set")
    return run(common.load_config(QualityConfig, path, a, sets))


if __name__ == "__main__":
    main()
