"""Pushes of the probe during DAgger's rollouts: noise injected into the executed actions so
that the aggregated states reach further from the plane than the policy's own mistakes take it
(DART, Laskey et al. 2017, "DART: Noise Injection for Robust Imitation Learning").

A pushed scan is, for a few control steps starting at a random step, moved by a tangential
translation and a tilt of random direction and size instead of by the policy's (or the
teacher's) action; the teacher labels every state as usual, so what the aggregate gains is
the way back from where the push left the probe. Evaluation and validation never push.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from us_train.policies.deng.modeling_deng import quat_mul


@dataclass(frozen=True)
class Pushes:
    """How DAgger pushes its scans (``share`` 0: never)."""

    #: Share of the scans pushed (once each).
    share: float = 0.0
    #: Largest tangential translation of a push, m (its size is drawn from [0, this]).
    translation_m: float = 0.02
    #: Largest tilt of a push (about an axis across the beam), rad (drawn from [0, this]).
    tilt_rad: float = 0.105
    #: Control steps a push lasts (its motion is spread evenly over them).
    steps: int = 5
    #: A push begins at a step drawn from [0, latest_start).
    latest_start: int = 30

    def __post_init__(self) -> None:
        if not 0.0 <= self.share <= 1.0:
            raise ValueError(f"push share = {self.share}: expected a number in [0, 1]")
        if not (self.translation_m >= 0.0 and self.tilt_rad >= 0.0):
            raise ValueError(
                f"push translation {self.translation_m} m / tilt {self.tilt_rad} rad: "
                "expected sizes >= 0"
            )
        if self.steps < 1 or self.latest_start < 1:
            raise ValueError(
                f"push steps = {self.steps}, latest_start = {self.latest_start}: expected >= 1"
            )


@dataclass(frozen=True)
class Push:
    """One scan's push: from control step ``start`` for ``steps`` steps, a translation of
    ``translation_m`` along probe-frame direction ``heading_rad`` (0: +x, the array) and a
    tilt of ``tilt_rad`` about the probe-frame axis at ``tilt_axis_rad``."""

    start: int
    steps: int
    translation_m: float
    heading_rad: float
    tilt_rad: float
    tilt_axis_rad: float


def plan(pushes: Pushes, scans: int, rng: np.random.Generator) -> list[Push | None]:
    """Which of ``scans`` scans are pushed, and how (``None``: not pushed). Draws nothing from
    ``rng`` when ``pushes.share`` is 0, so an unpushed run's other draws are unchanged."""
    if pushes.share <= 0.0:
        return [None] * scans
    out: list[Push | None] = []
    for _ in range(scans):
        pushed, start, u_t, heading, u_r, axis = rng.random(6)
        out.append(
            Push(
                start=int(start * pushes.latest_start),
                steps=pushes.steps,
                translation_m=float(u_t * pushes.translation_m),
                heading_rad=float(heading * 2.0 * np.pi),
                tilt_rad=float(u_r * pushes.tilt_rad),
                tilt_axis_rad=float(axis * 2.0 * np.pi),
            )
            if pushed < pushes.share
            else None
        )
    return out


def push_action(push: Push, orientation: np.ndarray) -> np.ndarray:
    """The action (7,) of one step of ``push`` for a probe at ``orientation`` ([w,x,y,z],
    probe in ``base``): 1 / steps of its translation (in ``base``) and of its tilt (``dO``,
    the change of the orientation quaternion, as the controller reads it)."""
    f64 = torch.float64
    q = torch.as_tensor(np.asarray(orientation), dtype=f64)
    q = q / q.norm()
    n = push.steps
    h = push.heading_rad
    along = torch.tensor([0.0, np.cos(h), np.sin(h), 0.0], dtype=f64)
    dp = quat_mul(quat_mul(q, along), q * torch.tensor([1.0, -1.0, -1.0, -1.0], dtype=f64))[1:]
    half, a = 0.5 * push.tilt_rad / n, push.tilt_axis_rad
    # The tilt's axis is in the probe frame (across the beam): right-multiplied.
    turn = torch.tensor([np.cos(half), np.sin(half) * np.cos(a), np.sin(half) * np.sin(a), 0.0],
                        dtype=f64)  # fmt: skip
    q_new = quat_mul(q, turn)
    return torch.cat([dp * push.translation_m / n, q_new - q]).numpy()


def pushed_actions(
    plans: list[Push | None], step: int, orientation: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Which scans are being pushed at control ``step`` (bool (n,)) and their push actions
    ((n, 7), zero where not pushed); ``orientation`` (n, 4) the probes' orientations."""
    n = len(plans)
    mask = np.zeros(n, bool)
    actions = np.zeros((n, 7))
    for j, p in enumerate(plans):
        if p is not None and p.start <= step < p.start + p.steps:
            mask[j] = True
            actions[j] = push_action(p, orientation[j])
    return mask, actions
