"""Running trained policies (ours, LeRobot peers, ensembles) on ``us_py`` observations (one
state at a time, CPU or GPU)."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from us_train.policies.deng import DengPolicy
from us_train.policies.deng.modeling_deng import as_frames, obs_tensors, scale_action

__all__ = [
    "ENSEMBLE_FILE",
    "Ensemble",
    "EnsembleRunner",
    "PolicyRunner",
    "as_frames",
    "executed",
    "load_policy",
    "make_runner",
    "obs_tensors",
    "quality_of",
]


@torch.no_grad()
def quality_of(model: DengPolicy, obs: dict[str, Any]) -> float | np.ndarray:
    """q(s) in [0, 1] of an observation (float for one state, (N,) array for stacked)."""
    model.eval()
    device = next(model.parameters()).device
    q = model.quality(*obs_tensors(obs, device)).squeeze(1).cpu().numpy().astype(np.float64)
    return float(q[0]) if as_frames(obs["image"])[1] else q


def executed(model: DengPolicy, action: np.ndarray, inverse: bool = False) -> np.ndarray:
    """A sample's action (a label: the sonographer's, the teacher's) as ``model`` executes its
    own over one control period (``DengConfig.execution_scale`` samples' worth); ``inverse``:
    an executed action back to the sample's, the form a label takes."""
    k, r = float(model.config.execution_scale), float(model.config.rotation_scale)
    if k == 1.0 and r == 1.0:
        return action
    a = torch.as_tensor(np.atleast_2d(action), dtype=torch.float64)
    out = scale_action(a, *((1.0 / k, 1.0 / r) if inverse else (k, r))).numpy()
    return out.reshape(np.shape(action))


class PolicyRunner:
    """The closed-loop runner of one of our policies: ``reset()`` at the start of the scans,
    then ``act(obs)`` once per control step with the observation just received. The policy
    itself carries its memory (``DengPolicy.select_action`` / ``reset``, as a LeRobot policy
    does); this is the interface the ensemble's and the LeRobot peers' runners share.
    """

    def __init__(self, model: DengPolicy):
        self.model = model
        model.reset()

    @property
    def last_inputs(
        self,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None] | None:
        """What the history branch read at the last ``act`` (``DengPolicy.last_inputs``)."""
        return self.model.last_inputs

    def reset(self) -> None:
        """Forgets the history (a new scan starts)."""
        self.model.reset()

    def act(self, obs: dict[str, Any], truth: dict[str, Any] | None = None) -> np.ndarray:
        """The policy's raw action(s) now: (7,) for one env, (n, 7) for a batch. ``truth``
        (``VecEnv.ground_truth()``) feeds the oracle diagnostic (``DengConfig.oracle``)."""
        return self.model.select_action(obs, truth)


#: The file that makes a directory an ensemble of policies (``load_policy``).
ENSEMBLE_FILE = "ensemble.json"


@dataclass
class Ensemble:
    """Policies executed together (``ENSEMBLE_FILE``): each steps on the same observations with
    its own memory, and the executed action is ``gain`` times the mean of their raw actions."""

    members: list[Any]
    #: The mean action's multiplier: averaging members that disagree, and each member's
    #: regression to the mean, shrink the action (a follower's lag grows as its gain falls).
    gain: float = 1.0


class EnsembleRunner:
    """Runs an ``Ensemble``: its members side by side on the same observations, each with its
    own memory, executing ``gain`` times the mean of their raw actions (an ensemble's variance is
    lower than each member's)."""

    def __init__(self, members: list[Any], gain: float = 1.0):
        if not members:
            raise ValueError("an ensemble needs at least one member")
        self.members = [make_runner(m) for m in members]
        self.gain = float(gain)
        #: No single history to record (DAgger and post-optimization read this).
        self.last_inputs = None

    def reset(self) -> None:
        """Forgets every member's history (a new scan starts)."""
        for m in self.members:
            m.reset()

    def act(self, obs: dict[str, Any], truth: dict[str, Any] | None = None) -> np.ndarray:
        """``gain`` times the mean of the members' raw actions."""
        return self.gain * np.mean(
            [np.asarray(m.act(obs, truth=truth)) for m in self.members], axis=0
        )


def load_policy(path: str, device: torch.device | str = "cpu") -> Any:
    """A policy checkpoint: ours (``common.load_model``), a LeRobot peer's
    (``us_train.policies.lerobot_peer``, a ``lerobot-train`` ``pretrained_model`` directory), or
    an ``Ensemble`` (a directory whose ``ensemble.json`` lists member checkpoints, paths absolute
    or relative to the working directory, and optionally the gain: ``{"members": [PATH, ...],
    "gain": 1.3}``)."""
    from us_train import common
    from us_train.policies import lerobot_peer

    spec = Path(path) / ENSEMBLE_FILE
    if spec.is_file():
        return Ensemble(*_ensemble_spec(spec, device))
    if lerobot_peer.is_checkpoint(path):
        return lerobot_peer.load(path, device)
    return common.load_model(path, device)


def _ensemble_spec(spec: Path, device: torch.device | str) -> tuple[list[Any], float]:
    """An ``ENSEMBLE_FILE``'s loaded members and gain, or an error naming what is wrong."""
    expected = 'expected {"members": [CHECKPOINT, ...], "gain": G > 0 (optional, default 1)}'
    try:
        doc = json.loads(spec.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{spec}: not JSON ({e}); {expected}") from None
    unknown = sorted(set(doc) - {"members", "gain"}) if isinstance(doc, dict) else []
    members = doc.get("members") if isinstance(doc, dict) else None
    if unknown or not isinstance(members, list) or not members:
        what = f"unknown keys {unknown}" if unknown else f"members = {members!r}"
        raise ValueError(f"{spec}: {what}; {expected}")
    gain = doc.get("gain", 1.0)
    ok = isinstance(gain, int | float) and not isinstance(gain, bool)
    if not ok or not math.isfinite(gain) or gain <= 0:
        raise ValueError(f"{spec}: gain = {gain!r}; {expected}")
    return [load_policy(str(m), device) for m in members], float(gain)


def make_runner(policy: Any) -> Any:
    """The closed-loop runner of a policy ``load_policy`` gave (``reset``, ``act``)."""
    from us_train.policies import lerobot_peer

    if isinstance(policy, Ensemble):
        return EnsembleRunner(policy.members, policy.gain)
    if isinstance(policy, lerobot_peer.LeRobotPolicy):
        return lerobot_peer.LeRobotRunner(policy)
    return PolicyRunner(policy)
