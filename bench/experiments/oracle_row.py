"""Collects the oracle row of ``oracle_and_aggregate.sh`` for the report:
``python oracle_row.py EVAL_JSON OUT_JSON`` writes the oracle policy's summary on its
held-out scans (``us_train.report`` shows it as an experiment row, labelled as such)."""

from __future__ import annotations

import json
import sys
from pathlib import Path


def main(argv: list[str]) -> None:
    """Entry point."""
    ev = json.loads(Path(argv[0]).read_text())
    (name,) = ev["policies"]
    s = ev["policies"][name]["summary"]
    cfg = ev["config"]
    row = {
        "policy": name,
        "source": "bench/experiments/oracle_and_aggregate.sh",
        "scans": s["episodes"],
        "phantom_seed_start": cfg.get("phantom_seed_start"),
        "start_seed": cfg.get("start_seed"),
        **{k: s[k] for k in ("success_rate", "success_ci95", "overshoot_rate",
                             "median_final_distance_m", "median_final_angle_rad",
                             "mean_steps_to_target")},
    }  # fmt: skip
    Path(argv[1]).write_text(json.dumps(row, indent=2) + "\n")
    lo, hi = row["success_ci95"]
    print(f"{name}: {row['success_rate']:.1%} [{lo:.1%}-{hi:.1%}] of {row['scans']}")


if __name__ == "__main__":
    main(sys.argv[1:])
