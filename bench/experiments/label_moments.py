"""How far DAgger's labels lie outside the demonstrations' action distribution, per round.

``python bench/experiments/label_moments.py DAGGER_OUT [DEMOS]`` prints, for each round's
labelled states (``DAGGER_OUT/roundNN/*.npz``) and for the demonstrations, the mean squared
normalised label per action dimension [dpx,dpy,dpz,dow,dox,doy,doz] (normalised by the
checkpoint's training statistics: 1 is the demonstrations' own spread) and the share beyond
5 standard deviations. Issue #13: in the demo's run of 2026-12-22 dox / doy grew to 32 / 36
by round 5 (bench/experiments/dagger_rotation_weights.sh).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from us_train.common import load_model
from us_train.data.dataset import load_episodes


def moments(actions: np.ndarray, mean: np.ndarray, std: np.ndarray) -> str:
    """Mean squared z per dimension and the share with |z| > 5, formatted."""
    z = (actions - mean) / std
    return f"E[z^2] {np.round((z**2).mean(0), 2)}  |z|>5 {np.round((np.abs(z) > 5).mean(0), 3)}"


def main() -> None:
    """Prints the table of the module docstring."""
    out = Path(sys.argv[1])
    stats = load_model(out / "rounds" / "00").stats()  # the behaviour cloning's statistics
    mean, std = np.asarray(stats.action_mean), np.asarray(stats.action_std)
    for r, d in enumerate(sorted(out.glob("round[0-9][0-9]"))):
        a = np.concatenate([np.load(f)["action"] for f in sorted(d.glob("*.npz"))])
        print(f"round {r + 1} ({len(a)} labels): {moments(a, mean, std)}")
    if len(sys.argv) > 2:
        a = np.concatenate([e["action"] for e in load_episodes(sys.argv[2])])
        print(f"demonstrations ({len(a)}): {moments(a, mean, std)}")


if __name__ == "__main__":
    main()
