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

from us_train.policies.deng.configuration_deng import MOTION_DIM

__all__ = ["MOTION_DIM", "episode_history", "motion_in_probe", "previous_index"]


def previous_index(n: int, lag: int) -> np.ndarray:
    """Index of the observation ``lag`` steps before each of ``n`` (the first one at the start)."""
    return np.maximum(np.arange(n) - max(0, lag), 0)


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def _conj(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``v`` rotated by unit quaternions ``q`` [w,x,y,z] (both (N, .))."""
    qv = np.concatenate([np.zeros((*v.shape[:-1], 1)), v], axis=-1)
    return _quat_mul(_quat_mul(q, qv), _conj(q))[..., 1:]


def motion_in_probe(
    p_prev: np.ndarray, o_prev: np.ndarray, p_now: np.ndarray, o_now: np.ndarray
) -> np.ndarray:
    """(N, 6) float32: the probe's translation from ``p_prev`` to ``p_now`` in the probe frame
    now, and the rotation from ``o_prev`` to ``o_now`` as a rotation vector in the probe frame
    ([w,x,y,z] quaternions in base; either sign)."""
    p_prev, p_now = (
        np.atleast_2d(p_prev).astype(np.float64),
        np.atleast_2d(p_now).astype(np.float64),
    )
    o_prev, o_now = (
        np.atleast_2d(o_prev).astype(np.float64),
        np.atleast_2d(o_now).astype(np.float64),
    )
    o_prev = o_prev / np.linalg.norm(o_prev, axis=1, keepdims=True)
    o_now = o_now / np.linalg.norm(o_now, axis=1, keepdims=True)
    dp = _rotate(_conj(o_now), p_now - p_prev)
    rel = _quat_mul(_conj(o_now), o_prev)  # now <- prev, in the probe frame now
    rel = rel * np.where(rel[:, :1] < 0.0, -1.0, 1.0)  # the short way round
    s = np.linalg.norm(rel[:, 1:], axis=1, keepdims=True)
    angle = 2.0 * np.arctan2(s, rel[:, :1])
    # Rotation vector of prev relative to now, negated: the rotation the probe made.
    rotvec = -np.where(s > 1e-12, rel[:, 1:] * angle / np.maximum(s, 1e-12), 2.0 * rel[:, 1:])
    return np.concatenate([dp, rotvec], axis=1).astype(np.float32)


def episode_history(ep: dict, lag: int) -> tuple[np.ndarray, np.ndarray]:
    """(previous-frame index (N,), motion (N, 6)) of every sample of an episode."""
    n = len(ep["images"])
    prev = previous_index(n, lag)
    motion = motion_in_probe(
        ep["position"][prev], ep["orientation"][prev], ep["position"], ep["orientation"]
    )
    return prev, motion
