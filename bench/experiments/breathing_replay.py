"""The closed loop the breathing analysis scripts replay (``breathing_plane_loss.py``,
``breathing_tracking_axes.py``, ``breathing_attenuation.py``): scans of an evaluation, or any
phantoms, stepped together in one ``us_py.VecEnv`` by a policy or by the DAgger teacher."""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np

import us_py
from us_train.rollout import load_policy, make_runner

#: The ``checkpoint`` that replays the searching teacher (``VecEnv.teacher_actions``) instead.
HAND = "hand"


def replay(
    checkpoint: str,
    sim_config: str,
    phantom_seeds: Sequence[int],
    start_seeds: Sequence[int],
    steps: int,
) -> Iterator[tuple[int, us_py.VecEnv, np.ndarray]]:
    """Yields ``(t, sim, action)`` at every control step, before ``action`` (n, 7) is stepped:
    ``sim`` still shows the state the action was chosen in. ``checkpoint``: a policy or an
    ensemble directory (``us_train.rollout.load_policy``), or ``HAND``."""
    runner = None if checkpoint == HAND else make_runner(load_policy(checkpoint))
    sim = us_py.VecEnv(len(phantom_seeds), config_path=sim_config)
    obs = sim.reset(list(phantom_seeds), list(start_seeds))
    if runner is not None:
        runner.reset()
    for t in range(steps):
        if runner is None:
            action = np.asarray(sim.teacher_actions())
        else:
            action = np.atleast_2d(runner.act(obs))
        yield t, sim, action
        obs, _ = sim.step(action)
