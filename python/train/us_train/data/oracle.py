"""The oracle diagnostic's input (``DengConfig.oracle``) and the auxiliary offset head's target
(``DengConfig.offset_loss_weight``): where the standard position lies in the probe frame at every
sample, from the simulator's ground truth (issue #13 item 4).

With breathing off the standard plane of a phantom is fixed, so a demonstration's oracle input
follows from its probe poses and its phantom's plane (``us_py.Env.standard_plane``); in closed
loop it is ``VecEnv.ground_truth()['target_in_probe_m']`` (the same quantity: a test checks).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import torch

from us_train.policies.deng import DengConfig
from us_train.policies.deng.modeling_deng import to_probe_frame


def plane_positions(phantom_seeds: Iterable[int], sim_config: str = "") -> dict[int, np.ndarray]:
    """The standard-plane position (base, m) of every phantom, from the simulator (``sim_config``:
    its TOML file, empty for the defaults)."""
    import us_py

    seeds = sorted(set(int(s) for s in phantom_seeds))
    missing = [s for s in seeds if (sim_config, s) not in _PLANES]
    if missing:
        env = us_py.Env(config_path=sim_config or None)
        for seed in missing:
            env.reset(seed, 0)
            _PLANES[sim_config, seed] = np.asarray(env.standard_plane()[0], np.float64)
    return {s: _PLANES[sim_config, s] for s in seeds}


# A phantom's plane depends only on its seed and the simulator config (DAgger and
# post-optimization ask again every round).
_PLANES: dict[tuple[str, int], np.ndarray] = {}


def target_in_probe(
    position: np.ndarray, orientation: np.ndarray, target: np.ndarray
) -> np.ndarray:
    """(N, 3) float32: ``target`` (base, m) in the probe frame of each pose (position (N, 3) m,
    orientation (N, 4) [w,x,y,z] probe in base)."""
    p = np.atleast_2d(np.asarray(position, np.float64))
    o = np.atleast_2d(np.asarray(orientation, np.float64))
    o = o / np.linalg.norm(o, axis=1, keepdims=True)
    v = np.asarray(target, np.float64)[None, :] - p
    return to_probe_frame(torch.from_numpy(o), torch.from_numpy(v)).numpy().astype(np.float32)


def planes_for(
    config: DengConfig, episodes: Iterable[dict], sim_config: str = ""
) -> dict[int, np.ndarray] | None:
    """The plane positions of the episodes' phantoms where a policy of ``config`` trains on
    them (the oracle input, the auxiliary offset head's target), None where it does not."""
    if not config.needs_plane:
        return None
    return plane_positions((e["phantom_seed"] for e in episodes), sim_config)
