"""Issue #13: do DAgger's rounds scan better averaged than alone? Each round fine-tunes the
last, so the rounds' weights lie in one basin and their mean (stochastic weight averaging,
Izmailov et al. 2018, across rounds instead of epochs) may vary less than any one of them.

``python average_rounds.py DAGGER_RUN OUT SET [SET ...]`` with a SET like ``2-4`` (rounds 2 to
4) or ``1,3,5``: for each set, the mean of those rounds' weights (BatchNorm running statistics
averaged alike) saved as a checkpoint ``OUT/avg_<set>``, then scanned on the DAgger run's own
validation scans (its config's ``validation_list``), next to the single rounds' validation
success the run recorded. Held-out scans are left to ``us-train eval``.
``DaggerConfig.average_rounds`` does the same for all of a run's rounds, inside the run.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from us_train import common
from us_train.train.dagger import DaggerConfig, mean_policy, validate


def parse_set(spec: str) -> list[int]:
    """``2-4`` -> [2, 3, 4]; ``1,3`` -> [1, 3]."""
    if "-" in spec:
        lo, hi = (int(v) for v in spec.split("-"))
        return list(range(lo, hi + 1))
    return [int(v) for v in spec.split(",")]


def main(argv: list[str]) -> None:
    """Entry point."""
    run, out, *sets = argv
    run, out = Path(run), Path(out)
    meta = common.read_meta(run / "final")
    cfg = DaggerConfig(**meta["train_config"])
    results = json.loads((run / "results.json").read_text())
    for v in results["validation"]["per_round"]:
        print(f"round {v['round']}: validation {v['validation_success_rate']:.0%}")
    scans, sims = cfg.validation_list(), {}
    for spec in sets:
        rounds = parse_set(spec)
        model = mean_policy([run / "rounds" / f"{r:02d}" for r in rounds])
        d = common.save_model(out / f"avg_{spec}", model, {**meta, "averaged_rounds": rounds})
        v = validate(model, scans, cfg, sims)
        print(
            f"mean of rounds {rounds}: validation {v['validation_success_rate']:.0%}, median "
            f"final distance {1000 * v['validation_median_final_distance_m']:.1f} mm ({d})",
            flush=True,
        )


if __name__ == "__main__":
    main(sys.argv[1:])
