"""How the failed scans of one policy went: ``python failure_anatomy.py EVAL.json NAME``.

Per failed scan: the start (side, distance), the closest approach to the standard plane and
when, how many steps (and the longest run of them) it spent within the acceptable 5 mm, the
largest visible fraction of the kidney, and the end; then success by start side and how many
failures came within 5 mm at all (found and lost) against never getting there.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

#: The acceptable plane's distance bound (us_sim::ground_truth::ACCEPT_DISTANCE_M), mm.
ACCEPT_MM = 5.0


def runs_of(flags: list[bool]) -> int:
    """Length of the longest run of True."""
    best = cur = 0
    for f in flags:
        cur = cur + 1 if f else 0
        best = max(best, cur)
    return best


def main(argv: list[str]) -> None:
    """Entry point."""
    path, name = argv
    eps = json.loads(Path(path).read_text())["policies"][name]["episodes"]
    fails = [e for e in eps if not e["success"]]
    print(f"{name}: {len(eps) - len(fails)} / {len(eps)} succeeded")
    print("phantom start side start_mm min_mm @step near_steps longest max_vis final_mm mode")
    for e in fails:
        d = 1000 * np.asarray(e["distance_trace"])
        near = [bool(x < ACCEPT_MM) for x in d]
        k = int(np.argmin(d))
        print(
            f"{e['phantom_seed']:7d} {e['start_seed']:>10d} {e['start_side']:>4s} "
            f"{1000 * e['start_distance_m']:8.1f} {d[k]:7.1f} {k:5d}  {sum(near):10d} "
            f"{runs_of(near):7d} {max(e['visible_trace']):7.2f} {d[-1]:8.1f}  {e['failure']}"
        )
    for side in ("+x", "-x", "+y", "-y"):
        s = [e for e in eps if e["start_side"] == side]
        if s:
            print(f"start side {side}: {sum(e['success'] for e in s)} / {len(s)}")
    near = sum(1000 * min(e["distance_trace"]) < ACCEPT_MM for e in fails)
    print(f"failures that came within {ACCEPT_MM:.0f} mm of the plane: {near} / {len(fails)}")


if __name__ == "__main__":
    main(sys.argv[1:])
