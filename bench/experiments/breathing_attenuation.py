"""How much a 10 Hz breathing policy shrinks its teacher's motion (issue #16): runs POLICY (a
checkpoint or an ensemble directory, ``us_train.rollout.load_policy``) on N scans of phantoms
from FIRST (default: DAgger's validation phantoms 900-999, never trained on nor held out) and, on
every step from SETTLE on, asks the DAgger teacher what it would do in that state
(``VecEnv.teacher_actions``). The least-squares slope of the policy's translation on the
teacher's, sum(a_p . a_t) / sum(a_t . a_t), is the share of the teacher's motion the policy
executes; 1 / slope is the gain that would give the teacher's. Prints both and the per-axis
slopes (base frame) with each axis's share of the teacher's motion.

``python breathing_attenuation.py POLICY SIM_CONFIG [N=16] [FIRST=900] [START_SEED=20210]``
"""

from __future__ import annotations

import sys

import numpy as np
from breathing_replay import replay

#: Steps (10 Hz) before the slope is taken: the first search for the plane, not the tracking.
SETTLE = 100


def slope(policy: np.ndarray, teacher: np.ndarray) -> float:
    """Least-squares slope of ``policy`` on ``teacher`` (no intercept), over all rows."""
    return float((policy * teacher).sum() / (teacher * teacher).sum())


def main(argv: list[str]) -> None:
    """Entry point."""
    checkpoint, sim_config = argv[:2]
    n = int(argv[2]) if len(argv) > 2 else 16
    first = int(argv[3]) if len(argv) > 3 else 900
    start_seed = int(argv[4]) if len(argv) > 4 else 20210
    starts = np.random.default_rng(start_seed).integers(0, 2**31, n).tolist()
    pol, tea = [], []
    for t, sim, a in replay(checkpoint, sim_config, range(first, first + n), starts, 300):
        if t >= SETTLE:
            pol.append(a[:, :3])
            tea.append(np.asarray(sim.teacher_actions())[:, :3])
    p, q = np.concatenate(pol), np.concatenate(tea)
    s = slope(p, q)
    share = (q * q).sum(axis=0) / (q * q).sum()  # an axis's slope means little where it is ~0
    axes = ", ".join(
        f"{k} {slope(p[:, i], q[:, i]):.3f} ({100 * share[i]:.0f} % of the motion)"
        for i, k in enumerate("xyz")
    )
    print(
        f"{checkpoint}: {len(p)} steps of {n} scans (phantoms {first}-{first + n - 1}); the "
        f"policy executes {s:.3f} of its teacher's translation (per axis: {axes}); gain "
        f"1 / slope = {1 / s:.2f}; |teacher| {1e3 * np.linalg.norm(q, axis=1).mean():.2f} mm, "
        f"|policy| {1e3 * np.linalg.norm(p, axis=1).mean():.2f} mm per step"
    )


if __name__ == "__main__":
    main(sys.argv[1:])
