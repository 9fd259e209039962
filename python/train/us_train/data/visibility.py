"""Whether the kidney is in view at every sample of an episode, from the simulator's ground truth.

A sonographer who has lost the organ remembers whether it was ever on the screen; the
state-quality label (an acceptable standard plane) cannot tell that, because it is 0 both for a
kidney seen off the plane and for none at all. ``QualityConfig.target = "visible"`` trains the
same network on this label instead, the scorer of a best-view memory that remembers the best
view of the kidney itself (``DengConfig.history_best_view``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: Default least visible section (fraction of the standard plane's) that counts as "in view":
#: the edge of the kidney, the first frames in which a sonographer sweeping towards it sees it.
VISIBLE_THRESHOLD = 0.05


def visible_fractions(episodes: Sequence[dict], sim_config: str = "") -> list[np.ndarray]:
    """(N,) float64 per episode: the kidney's visible section at each sample's probe pose
    (``us_py.Env.visible_fraction_at`` on the episode's phantom; ``sim_config``: its TOML file,
    empty for the defaults). Episodes without a phantom seed are an error naming them."""
    import us_py

    env = us_py.Env(config_path=sim_config or None)
    out = []
    for i, ep in enumerate(episodes):
        seed = int(ep.get("phantom_seed", -1))
        if seed < 0:
            raise ValueError(
                f"episode {i} has no phantom seed: the visibility label needs the phantom it "
                "was recorded on (expected phantom_seed >= 0)"
            )
        env.reset(seed, 0)
        out.append(np.asarray(env.visible_fraction_at(ep["position"], ep["orientation"])))
    return out


def with_visible_labels(
    episodes: Sequence[dict], sim_config: str = "", threshold: float = VISIBLE_THRESHOLD
) -> list[dict]:
    """The episodes with ``label`` replaced by 1 where the visible section is at least
    ``threshold`` (copies; the arrays are shared otherwise)."""
    if not 0.0 < threshold <= 1.0:
        raise ValueError(f"visible threshold = {threshold}: expected a fraction in (0, 1]")
    fractions = visible_fractions(episodes, sim_config)
    return [
        {**ep, "label": (f >= threshold).astype(np.uint8)}
        for ep, f in zip(episodes, fractions, strict=True)
    ]
