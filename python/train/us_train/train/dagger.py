"""DAgger (Ross et al. 2011): the policy scans, a teacher labels every state it reaches, and the
policy is retrained on the demonstrations plus everything labelled so far.

Each round runs ``scans_per_round`` scans on training phantoms (seeds < 1000), ``num_envs`` at
a time on ``us_py.VecEnv``. At every control step the teacher's action is the label; the action
executed is the teacher's with probability ``beta ** r`` in round r = 1, 2, ... (the
behaviour-cloned start is DAgger's round 0, all teacher) and the policy's otherwise, so later
rounds visit the policy's own mistakes. The teacher
(``teacher``):

- ``searching``: ``VecEnv.teacher_actions``, a noise-free sonographer who remembers its scan:
  where the plane lies across the image it first moves to the probe's +y side and turns back
  when the section shrinks (the search convention of the demonstrations with
  ``sonographer.search_probability`` = 1). Its labels are a function of what a policy with
  memory saw, so they can be imitated.
- ``sonographer``: ``VecEnv.sonographer_actions``, the stateless ground-truth hand (textbook
  DAgger with a privileged expert; where one frame cannot tell the side, its label cannot be
  predicted from what the policy sees).

A policy with memory (``history_lag`` > 0) stores the history it saw at each labelled state
(``prev_images``, ``motion``, ``since_start``, ``best_view``), as post-optimization does.

Which policy DAgger returns: Ross et al. (2011) bound the best policy of the sequence on the
learner's own state distribution, not the last one, and their Algorithm 1 ends "return best
policy on validation". With ``validation_scans`` > 0 every policy of the sequence (the start, then
each round's) scans the same validation phantoms, seeds ``phantom_seed_max`` onwards (never
drawn for training, below the held-out evaluation's), with no teacher executing, and
``final`` is the one with the highest success there (ties: the smaller median final
distance, then the later round); ``last`` is always the last round's. With
``average_rounds`` the mean of the rounds' weights (``mean``) is one more candidate.
"""

from __future__ import annotations

import argparse
import multiprocessing
import time
from concurrent.futures import Future, ProcessPoolExecutor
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
from us_train.envs.vector import sized_vec_env
from us_train.rollout import PolicyRunner, executed
from us_train.train.bc import loss_weights, train_epochs
from us_train.train.distributed import DistInfo
from us_train.train.pushes import Push, Pushes, plan, pushed_actions

TEACHERS = ("searching", "sonographer")


@dataclass
class DaggerConfig:
    """DAgger run; every key may be set in a TOML/JSON file."""

    #: Behaviour-cloned policy to start from.
    policy_checkpoint: str = "runs/bc/best"
    #: Demonstrations kept in the training set.
    demos: list[str] = field(default_factory=list)
    out: str = "runs/dagger"
    #: us_core config TOML file of the simulator (empty: defaults).
    sim_config: str = ""
    teacher: str = "searching"
    rounds: int = 3
    scans_per_round: int = 64
    #: Control steps per scan (2 Hz: 60 steps = 30 s, the sim's episode limit).
    max_steps: int = 60
    num_envs: int = 16
    #: Probability of executing the teacher's action: ``beta ** r`` in round r = 1, 2, ...
    beta: float = 0.5
    epochs_per_round: int = 2
    batch_size: int = 64
    lr: float = 3e-4
    #: Phantom seeds of the scans are drawn from [0, phantom_seed_max) (eval uses >= 1000).
    phantom_seed_max: int = common.EVALUATION_SEED_START
    seed: int = 0
    device: str = "auto"
    num_threads: int = 0
    augment: bool = True
    #: Per-dimension weights of the retraining MSE (as BCConfig.action_loss_weights).
    action_loss_weights: list[float] = field(default_factory=list)
    #: Huber threshold of the retraining loss, normalised action units (0: the plain MSE):
    #: the teacher's labels on the policy's own states reach far outside the demonstrations'
    #: range (``bench/experiments/label_moments.py``), and beyond it their pull stays bounded.
    action_loss_huber_delta: float = 0.0
    #: Validation scans each policy of the sequence runs (0: off, ``final`` is the last
    #: round's): phantoms ``phantom_seed_max`` .. ``phantom_seed_max + validation_scans - 1``.
    validation_scans: int = 0
    #: Seed of the validation scans' start poses: fixed apart from ``seed``, so that runs of
    #: different DAgger seeds are judged on the same scans.
    validation_seed: int = 0
    #: The mean of every round's weights (rounds 1..``rounds``; each round fine-tunes the
    #: last, so they share one basin: stochastic weight averaging, Izmailov et al. 2018,
    #: across rounds) is one more candidate of the selection, validated like the rounds and
    #: kept on a tie; without validation it is ``final``.
    average_rounds: bool = False
    #: Validate each policy of the sequence in a background process, beside the next round's
    #: scans and retraining (with ``num_threads`` torch threads; results unchanged), instead
    #: of between rounds: on a 2-core CPU retraining leaves one core idle.
    background_validation: bool = False
    #: Share of each round's scans pushed once off their course (``us_train.train.pushes``:
    #: DART's noise injection; 0: none). Validation never pushes.
    push_share: float = Pushes.share
    #: Largest tangential translation of a push, m.
    push_translation_m: float = Pushes.translation_m
    #: Largest tilt of a push, rad.
    push_tilt_rad: float = Pushes.tilt_rad
    #: Control steps a push lasts.
    push_steps: int = Pushes.steps
    #: A push begins at a control step drawn from [0, push_latest_start).
    push_latest_start: int = Pushes.latest_start

    def __post_init__(self) -> None:
        if isinstance(self.demos, str):
            self.demos = [self.demos]
        if self.teacher not in TEACHERS:
            raise ValueError(f"DaggerConfig.teacher = {self.teacher!r}: expected one of {TEACHERS}")
        if not 0.0 <= self.beta <= 1.0:
            raise ValueError(f"DaggerConfig.beta = {self.beta}: expected a number in [0, 1]")
        if not 0 < self.phantom_seed_max <= common.EVALUATION_SEED_START:
            raise ValueError(
                f"DaggerConfig.phantom_seed_max = {self.phantom_seed_max}: expected "
                f"1..{common.EVALUATION_SEED_START} (seeds >= {common.EVALUATION_SEED_START} are "
                "held out for evaluation)"
            )
        for k in ("rounds", "scans_per_round", "max_steps", "num_envs", "epochs_per_round"):
            if int(getattr(self, k)) < 1:
                raise ValueError(f"DaggerConfig.{k} = {getattr(self, k)}: expected >= 1")
        end = self.phantom_seed_max + self.validation_scans
        if self.validation_scans < 0 or end > common.EVALUATION_SEED_START:
            raise ValueError(
                f"DaggerConfig.validation_scans = {self.validation_scans}: expected 0 or a "
                f"count whose phantoms {self.phantom_seed_max}..{end - 1} stay below the "
                f"held-out seeds ({common.EVALUATION_SEED_START}); lower phantom_seed_max to "
                "make room"
            )
        loss_weights(self.action_loss_weights)
        try:
            self.pushes()
        except ValueError as e:
            raise ValueError(f"DaggerConfig.push_*: {e}") from None
        if not self.action_loss_huber_delta >= 0.0:
            raise ValueError(
                f"DaggerConfig.action_loss_huber_delta = {self.action_loss_huber_delta}: "
                "expected 0 (the plain MSE) or a positive threshold in normalised units"
            )

    def pushes(self) -> Pushes:
        """The rollouts' pushes."""
        return Pushes(
            share=self.push_share,
            translation_m=self.push_translation_m,
            tilt_rad=self.push_tilt_rad,
            steps=self.push_steps,
            latest_start=self.push_latest_start,
        )

    def validation_list(self) -> list[tuple[int, int]]:
        """The validation scans (phantom seed, start seed), the same for every round."""
        rng = np.random.default_rng([self.validation_seed, 0x7A11D])
        starts = rng.integers(0, 2**31 - 1, size=self.validation_scans)
        return [(self.phantom_seed_max + i, int(s)) for i, s in enumerate(starts)]


@torch.no_grad()
def rollout_batch(
    sim,
    policy,
    teacher: str,
    scans: list[tuple[int, int]],
    max_steps: int,
    beta: float,
    rng,
    pushes: list[Push | None] | None = None,
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Scans ``scans`` (phantom, start seed) on ``sim`` (a VecEnv of len(scans) envs), each
    pushed as ``pushes`` plans it (default: none); returns the labelled episodes (read_log
    form) and per-scan statistics."""
    n = len(scans)
    pushes = pushes or [None] * n
    obs = sim.reset([p for p, _ in scans], [s for _, s in scans])
    runner = PolicyRunner(policy)
    keys = ("images", "orientation", "wrench", "position", "action", "label", "time_ns")
    rec: dict[str, list[list[Any]]] = {k: [[] for _ in range(n)] for k in keys}
    hist: list[list[tuple[np.ndarray, ...]]] = [[] for _ in range(n)]
    agree: list[float] = []
    taught = 0
    for step in range(max_steps):
        gt = sim.ground_truth()
        a_pol = np.atleast_2d(runner.act(obs))
        label = np.asarray(
            sim.teacher_actions() if teacher == "searching" else sim.sonographer_actions(),
            np.float64,
        )
        by_teacher = rng.random(n) < beta
        taught += int(by_teacher.sum())
        for j in range(n):
            rec["images"][j].append(np.asarray(obs["image"][j]))
            rec["orientation"][j].append(np.asarray(obs["orientation"][j]))
            rec["wrench"][j].append(np.asarray(obs["wrench"][j]))
            rec["position"][j].append(np.asarray(obs["position"][j]))
            rec["action"][j].append(label[j])
            rec["label"][j].append(bool(gt["acceptable"][j]))
            rec["time_ns"][j].append(int(np.asarray(obs["time_ns"]).reshape(-1)[j]))
            if runner.last_inputs is not None:
                hist[j].append(tuple(None if x is None else x[j] for x in runner.last_inputs))
            u, v = a_pol[j, :3], label[j, :3]
            nu, nv = np.linalg.norm(u), np.linalg.norm(v)
            if nu > 0 and nv > 0:
                agree.append(float(u @ v / (nu * nv)))
        # The teacher's step runs at the policy's execution scale (a label is one sample's).
        act = np.where(by_teacher[:, None], executed(policy, label), a_pol)
        pushed, push = pushed_actions(pushes, step, np.asarray(obs["orientation"]))
        obs, info = sim.step(np.where(pushed[:, None], push, act))
        if bool(np.all(info["done"])):
            break
    final = sim.ground_truth()
    episodes, stats = [], []
    for j, (phantom, start) in enumerate(scans):
        steps = len(rec["action"][j])
        # A memory without the since-start or best-view input records none of it.
        history = (
            tuple([h[i] for h in hist[j] if h[i] is not None] for i in range(4))
            if hist[j]
            else None
        )
        ep = closed_loop_episode({k: v[j] for k, v in rec.items()}, phantom, history)
        episodes.append(ep)
        stats.append(
            {
                "phantom_seed": phantom,
                "start_seed": start,
                "steps": steps,
                "final_acceptable": bool(final["acceptable"][j]),
                "final_distance_m": float(final["distance_m"][j]),
                "pushed": pushes[j] is not None,
            }
        )
    summary = {
        "teacher_share": taught / max(1, n * len(rec["action"][0])),
        "direction_cosine": float(np.mean(agree)) if agree else float("nan"),
    }
    return episodes, [{**s, **summary} for s in stats]


def validate(
    policy, scans: list[tuple[int, int]], cfg: DaggerConfig, sims: dict[int, Any]
) -> dict[str, Any]:
    """Success and median final distance of ``policy`` driving alone on ``scans``; ``sims``
    caches a VecEnv per batch size."""
    stats = []
    rng = np.random.default_rng(0)  # unused: beta = 0, no teacher executes
    for b in range(0, len(scans), cfg.num_envs):
        batch = scans[b : b + cfg.num_envs]
        sim = sized_vec_env(sims, len(batch), config_path=cfg.sim_config or None)
        _, st = rollout_batch(sim, policy, cfg.teacher, batch, cfg.max_steps, 0.0, rng)
        stats += st
    return {
        "validation_success_rate": float(np.mean([s["final_acceptable"] for s in stats])),
        "validation_successes": int(sum(s["final_acceptable"] for s in stats)),
        "validation_median_final_distance_m": float(
            np.median([s["final_distance_m"] for s in stats])
        ),
    }


#: The background validation worker's VecEnvs, one per batch size (state of that process).
_WORKER_SIMS: dict[int, Any] = {}


def _validate_checkpoint(
    checkpoint: str, scans: list[tuple[int, int]], cfg: DaggerConfig
) -> dict[str, Any]:
    """``validate`` of a saved policy: the background worker's job."""
    if cfg.num_threads > 0:
        torch.set_num_threads(cfg.num_threads)
    policy = common.load_model(checkpoint, common.pick_device(cfg.device))
    return validate(policy, scans, cfg, _WORKER_SIMS)


class Validation:
    """The validation of every policy of the sequence, by key (round number or ``MEAN``): at
    once, or in one background process (``DaggerConfig.background_validation``), where the
    policy is read back from its saved checkpoint."""

    def __init__(self, cfg: DaggerConfig, scans: list[tuple[int, int]]):
        self.cfg, self.scans = cfg, scans
        self.results: dict[int | str, dict[str, Any] | Future] = {}
        self._sims: dict[int, Any] = {}
        self._pool = (
            ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"))
            if cfg.background_validation and scans
            else None
        )

    def submit(self, key: int | str, policy, checkpoint: Path, here: bool = False) -> None:
        """Validates ``policy``, saved at ``checkpoint`` (read back in the background), or in
        this process if ``here`` (the last one, beside the background's last)."""
        if not self.scans:
            return
        if self._pool is None or here:
            self.results[key] = validate(policy, self.scans, self.cfg, self._sims)
            self.report(key)
        else:
            self.results[key] = self._pool.submit(
                _validate_checkpoint, str(checkpoint), self.scans, self.cfg
            )

    def done(self, key: int | str) -> bool:
        """Whether ``key``'s validation has finished."""
        r = self.results.get(key)
        return r is not None and (not isinstance(r, Future) or r.done())

    def result(self, key: int | str) -> dict[str, Any]:
        """``key``'s validation (waits for it)."""
        r = self.results[key]
        if isinstance(r, Future):
            r = self.results[key] = r.result()
            self.report(key)
        return r

    def report(self, key: int | str) -> None:
        """Prints ``key``'s validation success."""
        name = "start" if key == 0 else "mean of rounds" if key == MEAN else f"round {key}"
        result = self.results[key]
        assert isinstance(result, dict)
        tqdm.write(f"dagger {name}: validation success {result['validation_success_rate']:.0%}")

    def close(self) -> None:
        """Stops the background worker."""
        if self._pool is not None:
            self._pool.shutdown()


#: ``selected_round`` of a DAgger run that kept the mean of its rounds (``average_rounds``).
MEAN = "mean"


def select_round(log: list[dict[str, Any]]) -> int | str:
    """The round (0 = the start; ``MEAN``: the rounds' mean) of the best validation success;
    ties: the smaller median final distance, then the mean, then the later round."""
    best = max(
        log,
        key=lambda e: (
            e["validation_success_rate"],
            -e["validation_median_final_distance_m"],
            e["round"] == MEAN,
            e["round"] if e["round"] != MEAN else -1,
        ),
    )
    return best["round"] if best["round"] == MEAN else int(best["round"])


def mean_policy(checkpoints: list[Path], device: torch.device | str = "cpu"):
    """The first checkpoint's policy with every floating tensor of its state (weights and
    BatchNorm running statistics) the mean over ``checkpoints`` (integer counters: the
    first's)."""
    if not checkpoints:
        raise ValueError("mean_policy: expected at least one checkpoint")
    models = [common.load_model(c, device) for c in checkpoints]
    states = [m.state_dict() for m in models]
    mean = {
        k: torch.stack([st[k] for st in states]).mean(0) if v.is_floating_point() else v
        for k, v in states[0].items()
    }
    models[0].load_state_dict(mean)
    return models[0]


def run(cfg: DaggerConfig) -> dict[str, Any]:
    """Runs the DAgger rounds; returns (and writes) the per-round log."""
    device = common.prepare_run(cfg.num_threads, cfg.seed, cfg.device)
    info = DistInfo(device=device)
    policy = common.load_model(cfg.policy_checkpoint, device)
    demos = load_episodes(cfg.demos) if cfg.demos else []
    run_meta = {"kind": "dagger", "train_config": common.to_jsonable(cfg)}
    val_scans = cfg.validation_list()
    validation = Validation(cfg, val_scans)
    try:
        return _rounds(cfg, policy, demos, run_meta, validation, info)
    finally:
        validation.close()


def _rounds(
    cfg: DaggerConfig,
    policy,
    demos: list[dict[str, Any]],
    run_meta: dict[str, Any],
    validation: Validation,
    info: DistInfo,
) -> dict[str, Any]:
    """``run``'s rounds, the mean and the selection, with the start ``policy``."""
    out = Path(cfg.out)
    device = info.device
    sims: dict[int, Any] = {}
    rng = np.random.default_rng([cfg.seed, 0xDA66])
    # Its own stream, so that a run without pushes draws what it drew before they existed.
    push_rng = np.random.default_rng([cfg.seed, 0x9054])
    aggregated: list[dict[str, Any]] = []
    log: list[dict[str, Any]] = []
    optimizer = None
    val_scans = validation.scans
    if val_scans:
        common.save_model(out / "rounds" / "00", policy, {**run_meta, "round": 0})
        validation.submit(0, policy, out / "rounds" / "00")
    for r in range(cfg.rounds):
        beta = cfg.beta ** (r + 1)
        seeds = rng.integers(0, [cfg.phantom_seed_max, 2**31 - 1], size=(cfg.scans_per_round, 2))
        scans = [(int(p), int(s)) for p, s in seeds]
        round_eps, round_stats = [], []
        t_round = time.perf_counter()
        for b in tqdm(range(0, len(scans), cfg.num_envs), desc=f"dagger round {r + 1}"):
            batch = scans[b : b + cfg.num_envs]
            sim = sized_vec_env(sims, len(batch), config_path=cfg.sim_config or None)
            plans = plan(cfg.pushes(), len(batch), push_rng)
            eps, st = rollout_batch(
                sim, policy, cfg.teacher, batch, cfg.max_steps, beta, rng, plans
            )
            round_eps += eps
            round_stats += st
        for e, ep in enumerate(round_eps):
            save_episode_npz(out / f"round{r:02d}" / f"ep{e:03d}.npz", ep)
        aggregated += round_eps
        t_rollouts = time.perf_counter()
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
            desc=f"dagger retrain {r + 1}", weights=loss_weights(cfg.action_loss_weights),
            huber_delta=cfg.action_loss_huber_delta,
        )  # fmt: skip
        # Its per-sample tensors (not the images: it reads the episodes' own) are freed
        # before the next round builds its own.
        del train_ds
        t_trained = time.perf_counter()
        entry = {
            "round": r + 1,
            "beta": beta,
            "scans": len(round_eps),
            "labelled_states": sum(len(e["action"]) for e in round_eps),
            "aggregated_states": sum(len(e["action"]) for e in aggregated),
            "exploration_success_rate": float(
                np.mean([s["final_acceptable"] for s in round_stats])
            ),
            "mean_final_distance_m": float(np.mean([s["final_distance_m"] for s in round_stats])),
            "pushed_scans": int(sum(s["pushed"] for s in round_stats)),
            "direction_cosine": float(np.nanmean([s["direction_cosine"] for s in round_stats])),
            "final_train_loss": hist[-1]["train_loss"],
            # Wall times of the round's phases (the background validation runs beside them).
            "rollout_s": round(t_rollouts - t_round, 2),
            "retrain_s": round(t_trained - t_rollouts, 2),
        }
        log.append(entry)
        tqdm.write(
            f"dagger round {r + 1} (beta {beta:.2f}): explored success "
            f"{entry['exploration_success_rate']:.0%}, policy/teacher direction cosine "
            f"{entry['direction_cosine']:.2f}, loss {entry['final_train_loss']:.4f}"
        )
        common.save_model(out / "last", policy, {**run_meta, "round": r + 1})
        # Every round's policy, so success over rounds can be evaluated afterwards.
        common.save_model(out / "rounds" / f"{r + 1:02d}", policy, {**run_meta, "round": r + 1})
        validation.submit(r + 1, policy, out / "rounds" / f"{r + 1:02d}")
        for e in log:  # the validations finished so far
            if validation.done(e["round"]):
                e.update(validation.result(e["round"]))
        common.write_json(out / "rounds.json", log)
    results: dict[str, Any] = {"rounds": log}
    if cfg.average_rounds:
        averaged = list(range(1, cfg.rounds + 1))
        mean = mean_policy([out / "rounds" / f"{r:02d}" for r in averaged], device)
        common.save_model(out / MEAN, mean, {**run_meta, "round": MEAN, "averaged": averaged})
        results["mean"] = {"averaged_rounds": averaged}
        # Here, while the background validates the last round: nothing else is left to do.
        validation.submit(MEAN, mean, out / MEAN, here=True)
    candidates: list[dict[str, Any]] = []
    if val_scans:
        keys = [0, *(e["round"] for e in log), *([MEAN] if cfg.average_rounds else [])]
        candidates = [{"round": k, **validation.result(k)} for k in keys]
        for e in log:
            e.update(validation.result(e["round"]))
        common.write_json(out / "rounds.json", log)
        if cfg.average_rounds:
            results["mean"].update(validation.result(MEAN))
    selected = (
        select_round(candidates) if candidates else MEAN if cfg.average_rounds else cfg.rounds
    )
    if selected == MEAN:
        policy = common.load_model(out / MEAN, device)
    elif selected != cfg.rounds:
        policy = common.load_model(out / "rounds" / f"{selected:02d}", device)
    common.save_model(out / "final", policy, {**run_meta, "round": selected})
    results["selected_round"] = selected
    if val_scans:
        results["validation"] = {
            "scans": len(val_scans),
            "phantom_seeds": [val_scans[0][0], val_scans[-1][0]],
            "per_round": [c for c in candidates if c["round"] != MEAN],
        }
    common.write_json(out / "results.json", results)
    return results


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Entry point of ``us-train dagger``."""
    p = argparse.ArgumentParser(prog="us-train dagger", description=__doc__)
    common.add_config_options(p, DaggerConfig)
    p.add_argument("--policy", dest="policy_checkpoint")
    p.add_argument("--demos", nargs="+")
    p.add_argument("--out")
    p.add_argument("--sim-config", dest="sim_config")
    p.add_argument("--teacher", choices=list(TEACHERS))
    p.add_argument("--rounds", type=int)
    p.add_argument("--scans-per-round", dest="scans_per_round", type=int)
    p.add_argument("--beta", type=float)
    p.add_argument("--epochs-per-round", dest="epochs_per_round", type=int)
    p.add_argument("--lr", type=float)
    p.add_argument("--seed", type=int)
    p.add_argument("--validation-scans", dest="validation_scans", type=int)
    a = vars(p.parse_args(argv))
    path, sets = a.pop("config"), a.pop("set")
    return run(common.load_config(DaggerConfig, path, a, sets))


if __name__ == "__main__":
    main()
