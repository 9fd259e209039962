"""The policy's short memory: the observation ``lag`` actions ago, and how the probe moved since.

One frame cannot tell on which side of the image plane the kidney lies; a sonographer finds
out by moving and watching the section grow or shrink. A policy with ``history_lag = k``
(``DengConfig``) also sees the image of k actions ago and the probe's motion since then,
expressed in the probe frame now (+x along the array, +y across the image plane), so "I went
+y and the section shrank" is something it can see.

"k actions ago" is k samples in a demonstration (the hand acts at every 10 Hz sample) and k
control steps in the closed loop (one action per 2 Hz control period, executed as dP per
period): both are the same k actions of motion, so the frame pairs look alike.
"""

from __future__ import annotations

import numpy as np
import torch

from us_train.policies.deng.configuration_deng import MOTION_DIM
from us_train.policies.deng.modeling_deng import (
    DengPolicy,
    best_view_input,
    motion_in_probe_torch,
)

__all__ = [
    "MOTION_DIM",
    "episode_best_view",
    "episode_history",
    "episode_since_start",
    "motion_in_probe",
    "previous_index",
]


def previous_index(n: int, lag: int) -> np.ndarray:
    """Index of the observation ``lag`` steps before each of ``n`` (the first one at the start)."""
    return np.maximum(np.arange(n) - max(0, lag), 0)


def motion_in_probe(
    p_prev: np.ndarray, o_prev: np.ndarray, p_now: np.ndarray, o_now: np.ndarray
) -> np.ndarray:
    """(N, 6) float32: the probe's translation from ``p_prev`` to ``p_now`` in the probe frame
    now, and the rotation from ``o_prev`` to ``o_now`` as a rotation vector in the probe frame
    ([w,x,y,z] quaternions in base; either sign): ``motion_in_probe_torch``, the exported
    graph's own function, on float64 arrays."""

    def t(a: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(np.atleast_2d(np.asarray(a, np.float64)))

    m = motion_in_probe_torch(t(p_prev), t(o_prev), t(p_now), t(o_now))
    return m.numpy().astype(np.float32)


def episode_history(ep: dict, lag: int) -> tuple[np.ndarray, np.ndarray]:
    """(previous-frame index (N,), motion (N, 6)) of every sample of an episode."""
    n = len(ep["images"])
    prev = previous_index(n, lag)
    motion = motion_in_probe(
        ep["position"][prev], ep["orientation"][prev], ep["position"], ep["orientation"]
    )
    return prev, motion


def episode_since_start(ep: dict) -> np.ndarray:
    """(N, 3) float32: the probe's translation since the episode's first sample, in the probe
    frame of each sample (the ``history_since_start`` input; an episode starts at its scan's
    first observation, as the closed loop's memory starts at reset)."""
    n = len(ep["images"])
    first = np.zeros(n, np.int64)
    p, o = ep["position"], ep["orientation"]
    return motion_in_probe(p[first], o[first], p, o)[:, :3]


@torch.no_grad()
def episode_best_view(ep: dict, model: DengPolicy, batch_size: int = 256) -> np.ndarray:
    """(N, 5) float32: the ``history_best_view`` input of every sample of an episode (the
    episode starting at reset): ``model``'s view score of each frame, the best score of the
    samples so far (itself included; ties: the newer) and where it was seen, through
    ``best_view_input``, the exported graph's own function."""
    n = len(ep["images"])
    device = next(model.parameters()).device
    was_training = model.training
    model.eval()
    logits = []
    for s in range(0, n, batch_size):
        img = torch.from_numpy(ep["images"][s : s + batch_size]).unsqueeze(1).to(device)
        o = torch.as_tensor(ep["orientation"][s : s + batch_size], device=device)
        w = torch.as_tensor(ep["wrench"][s : s + batch_size], device=device)
        logits.append(model.view_logit(img, o, w).cpu())
    model.train(was_training)
    q = torch.cat(logits).to(torch.float32)  # (N, 1)
    best_at = np.zeros(n, np.int64)
    for i in range(1, n):
        best_at[i] = i if q[i, 0] >= q[best_at[i - 1], 0] else best_at[i - 1]
    p = torch.from_numpy(np.asarray(ep["position"], np.float64))
    o = torch.from_numpy(np.asarray(ep["orientation"], np.float32))
    idx = torch.from_numpy(best_at)
    return best_view_input(q, q[idx], p, o, p[idx]).numpy().astype(np.float32)
