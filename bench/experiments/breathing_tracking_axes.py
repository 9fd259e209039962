"""Where a 10 Hz policy's (or the hand's) breathing error lies (issue #16): replays the first N
scans of an evaluation and prints the RMS of the standard position in the probe frame over the
last breath (the judged 40 steps of a 4 s breath at 10 Hz), along the array (x, where the breath
moves the kidney) and across the image plane (y), for all scans and split by the evaluation's
outcome, each split into the scan's steady offset (its mean over the breath, RMS over the scans)
and what moves around it (the rest). CHECKPOINT: a policy or an ensemble directory
(``us_train.rollout.load_policy``); ``hand`` replays the searching teacher
(``VecEnv.teacher_actions``) in its own loop instead, on the same scans.

``python breathing_tracking_axes.py EVAL.json NAME CHECKPOINT|hand SIM_CONFIG [N=60]``
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from breathing_replay import HAND, replay

#: Steps of the last breath judged (us_sim::metrics: 4 s at 10 Hz).
LAST_BREATH = 40


def main(argv: list[str]) -> None:
    """Entry point."""
    eval_path, name, checkpoint, sim_config = argv[:4]
    n = int(argv[4]) if len(argv) > 4 else 60
    ev = json.loads(Path(eval_path).read_text())
    scans = ev["policies"][name]["episodes"][:n]
    seeds = [e["phantom_seed"] for e in scans], [e["start_seed"] for e in scans]
    target = [
        np.asarray(sim.ground_truth()["target_in_probe_m"]) * 1e3
        for _, sim, _ in replay(checkpoint, sim_config, *seeds, int(ev["config"]["max_steps"]))
    ]
    last = np.array(target)[-LAST_BREATH:]  # (steps, scans, 3) mm
    ok = np.array([e["success"] for e in scans])
    who = "the hand" if checkpoint == HAND else checkpoint
    for label, m in (("all", np.ones_like(ok)), ("succeeded", ok), ("failed", ~ok)):
        if not m.any():
            continue
        t = last[:, m]
        rms = np.sqrt((t**2).mean(axis=(0, 1)))
        steady = np.sqrt((t.mean(axis=0) ** 2).mean(axis=0))  # each scan's offset over the breath
        moving = np.sqrt(np.maximum(rms**2 - steady**2, 0.0))
        print(
            f"{who}, {label} in the evaluation ({m.sum()} scans): RMS over the last breath along "
            f"the array {rms[0]:.2f} mm (steady {steady[0]:.2f}, moving {moving[0]:.2f}), "
            f"across the image plane {rms[1]:.2f} mm (steady {steady[1]:.2f}, moving "
            f"{moving[1]:.2f})"
        )


if __name__ == "__main__":
    main(sys.argv[1:])
