"""Paired comparison of two policies evaluated in different runs on the same scans:
``python pair_evals.py EVAL_A.json NAME_A EVAL_B.json NAME_B`` prints McNemar's exact test on
success and the bootstrap interval of the mean final-distance difference (``us-train eval``'s
own ``compare``; it refuses scans that differ)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from us_train.train.eval import compare


def main(argv: list[str]) -> None:
    """Entry point."""
    a_path, a_name, b_path, b_name = argv
    a = json.loads(Path(a_path).read_text())["policies"][a_name]["episodes"]
    b = json.loads(Path(b_path).read_text())["policies"][b_name]["episodes"]
    c = compare(a, b)
    mc, d = c["mcnemar"], c["final_distance_diff_m"]
    rate = [sum(e["success"] for e in x) / len(x) for x in (a, b)]
    print(
        f"{a_name} {rate[0]:.1%} vs {b_name} {rate[1]:.1%} on {len(a)} scans: McNemar "
        f"{mc['a_only']} / {mc['b_only']} (p = {mc['p']:.3g}); final distance difference "
        f"{1000 * d['mean']:+.1f} mm [{1000 * d['lo']:+.1f}, {1000 * d['hi']:+.1f}]"
    )


if __name__ == "__main__":
    main(sys.argv[1:])
