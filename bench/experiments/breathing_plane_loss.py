"""How a 10 Hz policy loses a breathing plane it had found (issue #16): replays the first N
"passed_it" scans of an evaluation with the policy and, at the last step where a run of at
least 10 acceptable steps ended, prints the standard position in the probe frame (x along the
array, y across the image plane) and the mean action of the policy and of the DAgger teacher
(``VecEnv.teacher_actions``) over the 50 steps before. CHECKPOINT: a policy or an ensemble
directory.

``python breathing_plane_loss.py EVAL.json NAME CHECKPOINT SIM_CONFIG [N=12]``
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from breathing_replay import replay

#: Steps of the window before the loss that the means are taken over.
WINDOW = 50
#: Acceptable steps in a row that count as having found the plane.
FOUND = 10


def last_loss(acceptable: np.ndarray) -> int | None:
    """The last step that ended a run of at least ``FOUND`` acceptable steps."""
    run, lost = 0, None
    for k, ok in enumerate(acceptable):
        if ok:
            run += 1
            continue
        if run >= FOUND:
            lost = k
        run = 0
    return lost


def main(argv: list[str]) -> None:
    """Entry point."""
    eval_path, name, checkpoint, sim_config = argv[:4]
    n = int(argv[4]) if len(argv) > 4 else 12
    ev = json.loads(Path(eval_path).read_text())
    scans = [e for e in ev["policies"][name]["episodes"] if e["failure"] == "passed_it"][:n]
    if not scans:
        raise SystemExit(f"{eval_path}: {name} has no passed_it scans")
    target, ok, policy, teacher = [], [], [], []
    seeds = [e["phantom_seed"] for e in scans], [e["start_seed"] for e in scans]
    for _, sim, a in replay(checkpoint, sim_config, *seeds, int(ev["config"]["max_steps"])):
        gt = sim.ground_truth()
        target.append(np.asarray(gt["target_in_probe_m"]) * 1e3)
        ok.append(np.asarray(gt["acceptable"], bool))
        policy.append(a[:, :3] * 1e3)
        teacher.append(np.asarray(sim.teacher_actions())[:, :3] * 1e3)
    target, ok, policy, teacher = map(np.array, (target, ok, policy, teacher))
    for j, e in enumerate(scans):
        k = last_loss(ok[:, j])
        if k is None:
            print(f"phantom {e['phantom_seed']}: no run of {FOUND} acceptable steps")
            continue
        w = slice(max(0, k - WINDOW), k)
        print(
            f"phantom {e['phantom_seed']}: lost at step {k}, standard position in the probe "
            f"frame {target[k, j].round(1)} mm; over the {WINDOW} steps before, mean |x| "
            f"{np.abs(target[w, j, 0]).mean():.1f} mm, |y| {np.abs(target[w, j, 1]).mean():.1f} "
            f"mm; mean action (mm, base) policy {policy[w, j].mean(0).round(2)}, teacher "
            f"{teacher[w, j].mean(0).round(2)}"
        )


if __name__ == "__main__":
    main(sys.argv[1:])
