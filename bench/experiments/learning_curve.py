"""Collects the learning curve of ``learning_curve.sh``: ``python learning_curve.py DIR N...``
reads ``DIR/eval-n<N>/eval.json`` and writes ``DIR/learning_curve.json`` and ``.png``."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from us_train import plots


def main(argv: list[str]) -> None:
    """Entry point."""
    out, sizes = Path(argv[0]), [int(n) for n in argv[1:]]
    rows = []
    for n in sizes:
        ev = json.loads((out / f"eval-n{n}" / "eval.json").read_text())
        (name,) = ev["policies"]
        s = ev["policies"][name]["summary"]
        k = sum(bool(e["success"]) for e in ev["policies"][name]["episodes"])
        rows.append({"demos": n, "successes": k, "scans": s["episodes"],
                     "success_rate": s["success_rate"], "success_ci95": s["success_ci95"],
                     "median_final_distance_m": s["median_final_distance_m"],
                     "success_by_side": s["success_by_side"]})  # fmt: skip
    (out / "learning_curve.json").write_text(json.dumps(rows, indent=2) + "\n")
    pts = [(r["demos"], r["successes"], r["scans"]) for r in rows]
    plots.plot_learning_curve(out / "learning_curve.png", {"behaviour cloning (single frame)": pts})
    for r in rows:
        lo, hi = r["success_ci95"]
        print(f"{r['demos']:>5} demos: {r['success_rate']:.1%} [{lo:.1%}-{hi:.1%}]")


if __name__ == "__main__":
    main(sys.argv[1:])
