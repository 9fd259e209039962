"""Running trained policies (ours, LeRobot peers, ensembles) on ``us_py`` observations (one
state at a time, CPU or GPU)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

from us_train.policies.deng import DengPolicy
from us_train.policies.deng.modeling_deng import MemoryState, memory_step, scale_action


def as_frames(image: Any) -> tuple[np.ndarray, bool]:
    """Image(s) -> (N, H, W) uint8 and whether a single frame was given.

    Accepts us_py's (H, W) / stacked (N, H, W) and the gym env's (H, W, 1) / (N, H, W, 1).
    """
    img = np.asarray(image)
    if img.dtype != np.uint8:
        raise ValueError(f"observation image: expected uint8, got {img.dtype}")
    if img.ndim >= 3 and img.shape[-1] == 1:
        img = img[..., 0]
    if img.ndim == 2:
        return img[None], True
    if img.ndim == 3:
        return img, False
    raise ValueError(f"observation image: expected (H, W) or (N, H, W)[, 1], got {img.shape}")


def obs_tensors(
    obs: dict[str, Any], device: torch.device | str = "cpu"
) -> tuple[torch.Tensor, ...]:
    """An observation dict (single or stacked) -> (image (N,1,H,W) uint8, orientation, wrench)."""
    img, _ = as_frames(obs["image"])
    image = torch.from_numpy(np.ascontiguousarray(img)).unsqueeze(1).to(device)
    o = torch.as_tensor(np.atleast_2d(obs["orientation"]), dtype=torch.float32, device=device)
    w = torch.as_tensor(np.atleast_2d(obs["wrench"]), dtype=torch.float32, device=device)
    return image, o, w


@torch.no_grad()
def policy_action(
    model: DengPolicy, obs: dict[str, Any], oracle: np.ndarray | None = None
) -> np.ndarray:
    """The policy's raw action(s) for an observation: (7,) for one state, (N, 7) for stacked;
    ``oracle``: the oracle diagnostic's input (``DengConfig.oracle``)."""
    model.eval()
    device = next(model.parameters()).device
    extra = {}
    if oracle is not None:
        o = np.atleast_2d(np.asarray(oracle, np.float32))
        extra["oracle"] = torch.from_numpy(o).to(device)
    a = model(*obs_tensors(obs, device), **extra).cpu().numpy().astype(np.float64)
    return a[0] if as_frames(obs["image"])[1] else a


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
    k = float(model.config.execution_scale)
    if k == 1.0:
        return action
    a = torch.as_tensor(np.atleast_2d(action), dtype=torch.float64)
    out = scale_action(a, 1.0 / k if inverse else k).numpy()
    return out.reshape(np.shape(action))


class PolicyRunner:
    """Runs a policy in closed loop over a batch of ``n`` envs, feeding a policy with memory
    (``history_lag`` = k > 0) the observation of k control steps ago and the probe's motion
    since (``us_train.data.history``), as the demonstrations' samples carry them: before k
    steps have passed, the scan's first observation. The memory is a ``MemoryState`` stepped
    by ``memory_step``, the function the exported ONNX graph runs in Rust.

    ``reset()`` at the start of the scans, then ``act(obs)`` once per control step with the
    observation just received.
    """

    def __init__(self, model: DengPolicy):
        self.model = model
        self.lag = int(model.config.history_lag)
        self.state: MemoryState | None = None
        #: The history inputs of the last ``act``: (previous frames (n, H, W), motion (n, 6),
        #: translation since the scan began (n, 3), best-view input (n, 5); each of the last
        #: two None for a memory that does not read it).
        self.last_inputs: (
            tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None] | None
        ) = None

    def reset(self) -> None:
        """Forgets the history (a new scan starts)."""
        self.state = None
        self.last_inputs = None

    @torch.no_grad()
    def act(self, obs: dict[str, Any], truth: dict[str, Any] | None = None) -> np.ndarray:
        """The policy's raw action(s) now: (7,) for one env, (n, 7) for a batch. ``truth``
        (``VecEnv.ground_truth()``) feeds the oracle diagnostic (``DengConfig.oracle``)."""
        if self.model.config.oracle:
            if truth is None:
                raise ValueError("an oracle policy acts on the ground truth: pass truth=")
            return policy_action(self.model, obs, oracle=truth["target_in_probe_m"])
        if not self.model.uses_history:
            return policy_action(self.model, obs)
        self.model.eval()
        device = next(self.model.parameters()).device
        image, o, w = obs_tensors(obs, device)
        pos = torch.as_tensor(np.atleast_2d(np.asarray(obs["position"], np.float64)), device=device)
        if self.state is None:
            self.state = MemoryState.for_model(self.model, image.shape[0], torch.uint8, device)
        out = memory_step(self.model, image, o, w, pos, self.state)
        self.state = out.state

        def optional(t: torch.Tensor | None) -> np.ndarray | None:
            return None if t is None else t.cpu().numpy().astype(np.float32)

        self.last_inputs = (
            out.prev_image[:, 0].cpu().numpy(),
            out.motion.cpu().numpy().astype(np.float32),
            optional(out.since_start),
            optional(out.best_view),
        )
        a = out.action.cpu().numpy().astype(np.float64)
        return a[0] if as_frames(obs["image"])[1] else a


#: The file that makes a directory an ensemble of policies (``load_policy``).
ENSEMBLE_FILE = "ensemble.json"


class EnsembleRunner:
    """Runs several policies side by side on the same observations, each with its own memory,
    and executes the mean of their raw actions (an ensemble's variance is lower than each
    member's)."""

    def __init__(self, members: list[Any]):
        if not members:
            raise ValueError("an ensemble needs at least one member")
        self.members = [make_runner(m) for m in members]
        #: No single history to record (DAgger and post-optimization read this).
        self.last_inputs = None

    def reset(self) -> None:
        """Forgets every member's history (a new scan starts)."""
        for m in self.members:
            m.reset()

    def act(self, obs: dict[str, Any], truth: dict[str, Any] | None = None) -> np.ndarray:
        """The mean of the members' raw actions."""
        return np.mean([np.asarray(m.act(obs, truth=truth)) for m in self.members], axis=0)


def load_policy(path: str, device: torch.device | str = "cpu") -> Any:
    """A policy checkpoint: ours (``common.load_model``), a LeRobot peer's
    (``us_train.policies.lerobot_peer``, a ``lerobot-train`` ``pretrained_model`` directory), or
    an ensemble (a directory whose ``ensemble.json`` lists member checkpoints: ``{"members":
    [PATH, ...]}``, paths absolute or relative to the working directory)."""
    from us_train import common
    from us_train.policies import lerobot_peer

    spec = Path(path) / ENSEMBLE_FILE
    if spec.is_file():
        members = json.loads(spec.read_text()).get("members")
        if not isinstance(members, list) or not members:
            raise ValueError(f'{spec}: expected {{"members": [CHECKPOINT, ...]}}, not empty')
        return [load_policy(str(m), device) for m in members]
    if lerobot_peer.is_checkpoint(path):
        return lerobot_peer.load(path, device)
    return common.load_model(path, device)


def make_runner(policy: Any) -> Any:
    """The closed-loop runner of a policy ``load_policy`` gave (``reset``, ``act``)."""
    from us_train.policies import lerobot_peer

    if isinstance(policy, list):
        return EnsembleRunner(policy)
    if isinstance(policy, lerobot_peer.LeRobotPolicy):
        return lerobot_peer.LeRobotRunner(policy)
    return PolicyRunner(policy)
