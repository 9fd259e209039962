"""Post-optimization with guided explorations (reference step 3).

The pre-trained policy scans in ``us_py.Env`` from fresh start poses. At every state s the
simulated sonographer proposes an action a' (``env.sonographer_action()``) besides the
policy's a. Both are tried from the same state through ``env.snapshot()`` / ``restore()``:
the reward of each is r(s, x) = q(f_p(s, x)) - q(s), with q the frozen state-quality network
and f_p the simulator's transition over one control period. The state is labelled with the
action of higher reward. Where q is flat (far from the target, q ~ 0 after both actions) the
difference of the two rewards is the quality network's noise, not evidence: ``tie_margin``
(default 0.01) counts |r(s, a) - r(s, a')| <= tie_margin as a tie (0 = the reference's strict
argmax), and ``ties`` says what a tie labels: ``skip`` (default: nothing, the reward could
not tell the actions apart) or ``sonographer`` (a', i.e. DAgger wherever q is flat). Labels
are aggregated over rounds, together with the original demonstrations, and the policy is
retrained on them with MSE (reference: 200 epochs, lr 1e-3) and the same augmentation as
behaviour cloning.

What early runs measured with each choice: docs/FINDINGS.md.

Which action continues the scan (``execute``): ``policy`` (default) executes the policy's own
action, as the reference lets the policy scan under supervision; this is what makes the
labels cover the states the policy itself reaches (its overshoots included), which is the
point of DAgger. ``winner`` executes the better action instead (faster, better-behaved
exploration, but fewer of the policy's own mistakes get labelled).

Loss weighting (``action_loss_weights``): the sonographer's labels on the policy's own states
carry orientation corrections far outside the demonstrations' distribution (the demos mostly
hold a settled orientation, so dO's normalisation std is small; measured ~55x the demos'
normalised second moment in dox/doy). With the plain MSE they dominate retraining and the
position skill degrades; the default down-weights dO 5x (success needs 5 mm but tolerates
10 deg; measured: docs/FINDINGS.md).

The quality network is a separate frozen copy (loaded from its own checkpoint), so
retraining the policy's front network cannot move the reward.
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
from us_train.data import (
    AugmentConfig,
    DemoDataset,
    closed_loop_episode,
    load_episodes,
    save_episode_npz,
)
from us_train.data.oracle import planes_for
from us_train.rollout import PolicyRunner, executed, quality_of
from us_train.train.bc import loss_weights, train_epochs
from us_train.train.distributed import DistInfo


@dataclass
class PostOptConfig:
    """Guided-exploration run; every key may be set in a TOML/JSON file."""

    #: Pre-trained (behaviour-cloned) policy checkpoint.
    policy_checkpoint: str = "runs/bc/best"
    #: State-quality checkpoint (frozen; gives the reward).
    quality_checkpoint: str = "runs/quality/best"
    #: Original demonstrations to keep in the training set (empty: labels only).
    demos: list[str] = field(default_factory=list)
    out: str = "runs/post_opt"
    #: us_core config TOML file of the simulator (empty: defaults).
    sim_config: str = ""
    rounds: int = 4
    episodes_per_round: int = 8
    #: Control steps per exploration scan (2 Hz: 40 steps = 20 s).
    max_steps: int = 40
    #: policy (reference: the policy scans under supervision) or winner.
    execute: str = "policy"
    #: Reward differences up to this are ties.
    tie_margin: float = 0.01
    #: What a tie labels: ``skip`` (no label: the reward saw no difference) or
    #: ``sonographer`` (the human's action, i.e. DAgger wherever q is flat).
    ties: str = "skip"
    #: Retraining epochs after each round (reference: 200 in all, lr 1e-3).
    epochs_per_round: int = 50
    batch_size: int = 64
    lr: float = 1e-3
    #: Phantom seeds of explorations are drawn from [0, phantom_seed_max) (eval uses >= 1000).
    phantom_seed_max: int = common.EVALUATION_SEED_START
    seed: int = 0
    device: str = "auto"
    num_threads: int = 0
    max_steps_per_epoch: int = 0
    #: Retrain with behaviour cloning's default augmentation (images and wrench noise).
    augment: bool = True
    resume: bool = False
    #: Per-dimension weights of the retraining MSE (as BCConfig.action_loss_weights; empty =
    #: the reference's plain MSE). Default: dO down-weighted 5x (see the module notes).
    action_loss_weights: list[float] = field(
        default_factory=lambda: [1.0, 1.0, 1.0, 0.2, 0.2, 0.2, 0.2]
    )

    def __post_init__(self) -> None:
        if isinstance(self.demos, str):
            self.demos = [self.demos]
        if self.execute not in ("policy", "winner"):
            raise ValueError(f"PostOptConfig.execute = {self.execute!r}: expected policy|winner")
        if not 0 < self.phantom_seed_max <= common.EVALUATION_SEED_START:
            raise ValueError(
                f"PostOptConfig.phantom_seed_max = {self.phantom_seed_max}: expected "
                f"1..{common.EVALUATION_SEED_START} (seeds >= {common.EVALUATION_SEED_START} are "
                "held out for evaluation)"
            )
        if self.ties not in ("skip", "sonographer"):
            raise ValueError(f"PostOptConfig.ties = {self.ties!r}: expected skip|sonographer")
        if not 0.0 <= self.tie_margin < 1.0:
            raise ValueError(f"PostOptConfig.tie_margin = {self.tie_margin}: expected [0, 1)")
        for k in ("rounds", "episodes_per_round", "max_steps", "epochs_per_round", "batch_size"):
            if getattr(self, k) < 1:
                raise ValueError(f"PostOptConfig.{k} = {getattr(self, k)}: expected >= 1")
        loss_weights(self.action_loss_weights)


def make_env(sim_config: str = ""):
    """A ``us_py.Env`` from a config file (defaults when empty)."""
    import us_py

    return us_py.Env(config_path=sim_config or None)


def explore_episode(
    env,
    policy,
    quality,
    phantom_seed: int,
    start_seed: int,
    max_steps: int,
    execute: str,
    tie_margin: float = 0.0,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """One guided exploration: (labelled episode in read_log form, its statistics)."""
    obs = env.reset(phantom_seed, start_seed)
    runner = PolicyRunner(policy)
    rec: dict[str, list] = {
        k: []
        for k in (
            "images",
            "orientation",
            "wrench",
            "position",
            "prev_images",
            "motion",
            "since_start",
            "best_view",
        )
    }
    labels, acceptable, human_won, r_pol, r_hum, q_trace, ties = [], [], [], [], [], [], []
    time_ns = []
    for _ in range(max_steps):
        gt = env.ground_truth()
        a = runner.act(obs)
        if runner.last_inputs is not None:  # what a policy with memory saw here
            rec["prev_images"].append(runner.last_inputs[0][0])
            rec["motion"].append(runner.last_inputs[1][0])
            for key, x in zip(("since_start", "best_view"), runner.last_inputs[2:], strict=True):
                if x is not None:
                    rec[key].append(x[0])
        a_h = np.asarray(env.sonographer_action(), dtype=np.float64)  # one sample's step
        q_s = quality_of(quality, obs)
        snap = env.snapshot()
        obs_a, info_a = env.step(a)
        q_a = quality_of(quality, obs_a)
        snap_a = env.snapshot()
        env.restore(snap)
        obs_h, info_h = env.step(executed(policy, a_h))  # at the policy's execution scale
        q_h = quality_of(quality, obs_h)
        ra, rh = q_a - q_s, q_h - q_s
        tie = abs(ra - rh) <= tie_margin
        human = tie or rh > ra
        for k, src in (("images", "image"), ("orientation", "orientation"), ("wrench", "wrench")):
            rec[k].append(np.asarray(obs[src]))
        rec["position"].append(np.asarray(obs["position"]))
        time_ns.append(int(obs["time_ns"]))
        labels.append(a_h if human else executed(policy, a, inverse=True))
        acceptable.append(bool(gt["acceptable"]))
        human_won.append(human)
        ties.append(tie)
        r_pol.append(ra)
        r_hum.append(rh)
        q_trace.append(q_s)
        if execute == "winner" and human:
            obs, info = obs_h, info_h  # the env already holds the post-sonographer state
        else:
            env.restore(snap_a)
            obs, info = obs_a, info_a
        if bool(info["done"]):
            break
    final = env.ground_truth()
    steps = {k: rec[k] for k in ("images", "orientation", "wrench", "position")}
    steps.update(action=labels, label=acceptable, time_ns=time_ns)
    history = (rec["prev_images"], rec["motion"], rec["since_start"], rec["best_view"])
    episode = closed_loop_episode(steps, phantom_seed, history)
    episode["tie"] = np.array(ties, bool)
    stats = {
        "phantom_seed": phantom_seed,
        "start_seed": start_seed,
        "steps": len(labels),
        "human_win_rate": float(np.mean(human_won)),
        "tie_rate": float(np.mean(ties)),
        "mean_reward_policy": float(np.mean(r_pol)),
        "mean_reward_human": float(np.mean(r_hum)),
        "mean_reward_label": float(np.mean(np.maximum(r_pol, r_hum))),
        "final_acceptable": bool(final["acceptable"]),
        "final_distance_m": float(final["distance_m"]),
        "q_trace": q_trace,
    }
    return episode, stats


def select_states(ep: dict[str, Any], keep: np.ndarray) -> dict[str, Any]:
    """The episode restricted to the states where ``keep`` is true (per-state arrays only)."""
    n = len(keep)
    return {k: (v[keep] if isinstance(v, np.ndarray) and len(v) == n else v) for k, v in ep.items()}


def run(cfg: PostOptConfig) -> dict[str, Any]:
    """Runs the rounds of guided exploration and retraining; returns the per-round log."""
    device = common.prepare_run(cfg.num_threads, cfg.seed, cfg.device)
    info = DistInfo(device=device)
    out = Path(cfg.out)
    quality = common.load_model(cfg.quality_checkpoint, device)
    quality.requires_grad_(False)
    demos = load_episodes(cfg.demos) if cfg.demos else []
    start_round, log, optimizer = 0, [], None
    if cfg.resume:
        policy = common.load_model(out / "last", device)
        policy.quality_head.requires_grad_(False)
        optimizer = torch.optim.Adam([p for p in policy.parameters() if p.requires_grad], lr=cfg.lr)
        meta = common.load_train_state(out / "last", optimizer)
        start_round, log = meta["round"], meta["log"]
    else:
        policy = common.load_model(cfg.policy_checkpoint, device)
    aggregated = [
        ep
        for r in range(start_round)
        if any((out / f"round{r:02d}").glob("*.npz"))  # a round may have labelled nothing
        for ep in load_episodes(out / f"round{r:02d}")
    ]
    env = make_env(cfg.sim_config)
    rng = np.random.default_rng([cfg.seed, 0x9057])
    seeds = rng.integers(
        0, [cfg.phantom_seed_max, 2**31 - 1], size=(cfg.rounds, cfg.episodes_per_round, 2)
    )
    run_meta = {"kind": "post_opt", "train_config": common.to_jsonable(cfg)}
    for r in range(start_round, cfg.rounds):
        round_eps, round_stats = [], []
        for e in tqdm(range(cfg.episodes_per_round), desc=f"explore round {r + 1}", leave=False):
            ph, st = (int(v) for v in seeds[r, e])
            ep, stats = explore_episode(
                env, policy, quality, ph, st, cfg.max_steps, cfg.execute, cfg.tie_margin
            )
            tie = ep.pop("tie")
            keep = ~tie if cfg.ties == "skip" else np.ones_like(tie)
            stats["labelled_states"] = int(keep.sum())
            round_stats.append(stats)
            if keep.any():
                ep = select_states(ep, keep)
                save_episode_npz(out / f"round{r:02d}" / f"ep{e:03d}.npz", ep)
                round_eps.append(ep)
        aggregated += round_eps
        train_ds = DemoDataset(
            demos + aggregated,
            augment=AugmentConfig() if cfg.augment else None,
            seed=cfg.seed + r,
            history_lag=policy.config.history_lag,
            plane_positions=planes_for(policy.config, demos + aggregated, cfg.sim_config),
            view_scorer=policy if policy.view_scorer is not None else None,
        )
        hist, optimizer = train_epochs(
            policy, train_ds, None,
            epochs=cfg.epochs_per_round, batch_size=min(cfg.batch_size, len(train_ds)),
            lr=cfg.lr, seed=cfg.seed + r, info=info, optimizer=optimizer,
            max_steps_per_epoch=cfg.max_steps_per_epoch, desc=f"retrain {r + 1}",
            weights=loss_weights(cfg.action_loss_weights),
        )  # fmt: skip
        entry = {
            "round": r + 1,
            "episodes": len(round_eps),
            "explored_states": sum(s["steps"] for s in round_stats),
            "labelled_states": sum(len(e["action"]) for e in round_eps),
            "aggregated_states": sum(len(e["action"]) for e in aggregated),
            "human_win_rate": float(np.mean([s["human_win_rate"] for s in round_stats])),
            "tie_rate": float(np.mean([s["tie_rate"] for s in round_stats])),
            "mean_reward_policy": float(np.mean([s["mean_reward_policy"] for s in round_stats])),
            "mean_reward_human": float(np.mean([s["mean_reward_human"] for s in round_stats])),
            "mean_reward_label": float(np.mean([s["mean_reward_label"] for s in round_stats])),
            "exploration_success_rate": float(
                np.mean([s["final_acceptable"] for s in round_stats])
            ),
            "mean_final_distance_m": float(np.mean([s["final_distance_m"] for s in round_stats])),
            "final_train_loss": hist[-1]["train_loss"],
            "episodes_detail": [
                {k: v for k, v in s.items() if k != "q_trace"} for s in round_stats
            ],
        }
        log.append(entry)
        tqdm.write(
            f"post-opt round {r + 1}: human won {entry['human_win_rate']:.0%}, "
            f"r_policy {entry['mean_reward_policy']:+.4f}, "
            f"r_human {entry['mean_reward_human']:+.4f}, "
            f"loss {entry['final_train_loss']:.4f}"
        )
        common.save_model(out / "last", policy, {**run_meta, "round": r + 1})
        common.save_train_state(out / "last", optimizer, {"round": r + 1, "log": log})
        common.write_json(out / "rounds.json", log)
    common.save_model(out / "final", policy, {**run_meta, "round": cfg.rounds})
    results = {"rounds": log, "quality_checkpoint": cfg.quality_checkpoint}
    common.write_json(out / "results.json", results)
    return results


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Entry point of ``us-train post-opt``."""
    p = argparse.ArgumentParser(prog="us-train post-opt", description=__doc__)
    common.add_config_options(p, PostOptConfig)
    p.add_argument("--policy", dest="policy_checkpoint")
    p.add_argument("--quality", dest="quality_checkpoint")
    p.add_argument("--demos", nargs="+")
    p.add_argument("--out")
    p.add_argument("--sim-config", dest="sim_config")
    p.add_argument("--rounds", type=int)
    p.add_argument("--episodes-per-round", dest="episodes_per_round", type=int)
    p.add_argument("--max-steps", dest="max_steps", type=int)
    p.add_argument("--epochs-per-round", dest="epochs_per_round", type=int)
    p.add_argument("--execute", choices=["policy", "winner"])
    p.add_argument("--tie-margin", dest="tie_margin", type=float)
    p.add_argument("--ties", choices=["skip", "sonographer"])
    p.add_argument("--lr", type=float)
    p.add_argument("--seed", type=int)
    p.add_argument("--resume", action="store_true", default=None)
    p.add_argument(
        "--action-loss-weights", dest="action_loss_weights", type=float, nargs=7,
        metavar="W", help="weights of the retraining MSE, [dpx,dpy,dpz,dow,dox,doy,doz]",
    )  # fmt: skip
    a = vars(p.parse_args(argv))
    path, sets = a.pop("config"), a.pop("set")
    return run(common.load_config(PostOptConfig, path, a, sets))


if __name__ == "__main__":
    main()
