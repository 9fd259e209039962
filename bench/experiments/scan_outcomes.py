"""Keeps an evaluation's per-scan outcomes beside the row it reports (``runs/`` is not
committed, and a later run can only be paired against scans whose outcomes it still has):
``python scan_outcomes.py EVAL.json OUT.json`` writes ``us_train.train.eval.scan_outcomes``
of it (the traces dropped: ~26 MB -> ~65 kB for 200 breathing scans), which
``pair_evals.py`` reads as it reads the full result."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from us_train.train.eval import scan_outcomes


def main(argv: list[str]) -> None:
    """Entry point."""
    if len(argv) != 2:
        raise SystemExit("usage: scan_outcomes.py EVAL.json OUT.json")
    src, dst = Path(argv[0]), Path(argv[1])
    compact = scan_outcomes(json.loads(src.read_text()))
    dst.parent.mkdir(parents=True, exist_ok=True)
    dst.write_text(json.dumps(compact, separators=(",", ":")) + "\n")
    print(f"{src} -> {dst}: {sum(len(p['episodes']) for p in compact['policies'].values())} scans")


if __name__ == "__main__":
    main(sys.argv[1:])
