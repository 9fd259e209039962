"""LeRobot's policies (ACT, Diffusion Policy, ...) as peers on our benchmark (issue #17): a
checkpoint written by ``lerobot-train`` on our LeRobot export (``us_train.data.lerobot``) runs
in ``us-train eval`` on the same held-out scans as ours, through its own pre- and
post-processors (normalisation with the dataset's statistics).

It sees what the export gave it: the frame (grey in three channels, [0, 1], resized as the
export resized it) and ``observation.state`` = orientation + wrench. One ``select_action`` per
control step; a chunking policy (ACT) executes its queued actions one per step, as LeRobot's
own evaluation does. Needs the ``lerobot`` venv (``make lerobot``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from us_train.data.lerobot import IMAGE_KEY, TASK, resized


def is_checkpoint(path: str | Path) -> bool:
    """Whether ``path`` is a LeRobot ``pretrained_model`` directory (its config names a type)."""
    cfg = Path(path) / "config.json"
    if not cfg.is_file():
        return False
    try:
        return "type" in json.loads(cfg.read_text())
    except (json.JSONDecodeError, TypeError):
        return False


@dataclass
class LeRobotPolicy:
    """A loaded LeRobot policy with the processors it was trained with."""

    policy: Any
    preprocessor: Any
    postprocessor: Any
    #: The policy type (``act``, ``diffusion``, ...).
    kind: str


def load(path: str | Path, device: torch.device | str = "cpu") -> LeRobotPolicy:
    """Loads a ``lerobot-train`` checkpoint (``.../checkpoints/last/pretrained_model``)."""
    try:
        from lerobot.policies.factory import get_policy_class, make_pre_post_processors
    except ImportError as e:
        raise ImportError(
            f"{path} is a LeRobot policy: evaluate it from the LeRobot venv (`make lerobot`, then "
            ".venv-lerobot/bin/us-train eval ...)"
        ) from e
    kind = json.loads((Path(path) / "config.json").read_text())["type"]
    policy = get_policy_class(kind).from_pretrained(str(path))
    policy.config.device = str(torch.device(device))
    policy.to(device).eval()
    pre, post = make_pre_post_processors(
        policy.config,
        pretrained_path=str(path),
        preprocessor_overrides={"device_processor": {"device": str(torch.device(device))}},
    )
    return LeRobotPolicy(policy, pre, post, kind)


class LeRobotRunner:
    """``PolicyRunner``'s interface (``reset``, ``act``) for a LeRobot policy."""

    def __init__(self, loaded: LeRobotPolicy):
        self.loaded = loaded
        # The frame size the policy was trained on (the export may have resized the frames).
        feature = loaded.policy.config.input_features[IMAGE_KEY]
        self.image_size = int(feature.shape[-1])
        #: No memory inputs to record (DAgger and post-optimization read this).
        self.last_inputs = None
        self.reset()

    def reset(self) -> None:
        """Clears the policy's queues (a new scan starts)."""
        self.loaded.policy.reset()

    @torch.no_grad()
    def act(self, obs: dict[str, Any], truth: dict[str, Any] | None = None) -> np.ndarray:
        """The policy's raw action(s) now: (7,) for one env, (n, 7) for a batch."""
        del truth  # a LeRobot peer reads only what the dataset gave it
        from us_train.rollout import as_frames

        img, single = as_frames(obs["image"])
        img = np.stack([resized(f, self.image_size) for f in img])
        frames = torch.from_numpy(np.ascontiguousarray(img)).to(torch.float32) / 255.0
        state = np.concatenate(
            [np.atleast_2d(obs["orientation"]), np.atleast_2d(obs["wrench"])], axis=1
        )
        batch = {
            IMAGE_KEY: frames[:, None].expand(-1, 3, -1, -1).contiguous(),
            "observation.state": torch.as_tensor(state, dtype=torch.float32),
            "task": [TASK] * len(frames),
        }
        batch = self.loaded.preprocessor(batch)
        action = self.loaded.postprocessor(self.loaded.policy.select_action(batch))
        a = action.detach().cpu().numpy().astype(np.float64).reshape(len(frames), -1)
        return a[0] if single else a
