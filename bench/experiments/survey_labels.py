"""Which way DAgger's labels point across the image plane, by how far the probe had gone across
it since the scan began (issue #13, the surveying teacher): ``python survey_labels.py DAGGER_OUT``
prints, for each round's labelled episodes (``DAGGER_OUT/roundNN``), per band of the since-start
translation along the probe's y, the number of labels and how many say +y and -y (more than
0.2 mm). A teacher that keeps its survey's plan says -y beyond the first leg's end (+30 mm);
one that follows the policy says +y there (``docs/EXPERIMENTS.md``, 2026-12-24)."""

from __future__ import annotations

import sys
from pathlib import Path

import torch

from us_train.data.dataset import load_episodes
from us_train.policies.deng.modeling_deng import to_probe_frame

#: Bands of the since-start translation along the probe's y, m.
BANDS = ((-1, -0.03), (-0.03, -0.01), (-0.01, 0.01), (0.01, 0.02), (0.02, 0.03), (0.03, 0.05),
         (0.05, 1))  # fmt: skip


def main(argv: list[str]) -> None:
    """Entry point."""
    for d in sorted(Path(argv[0]).glob("round[0-9][0-9]")):
        counts = {b: [0, 0, 0] for b in BANDS}
        for ep in load_episodes([str(d)]):
            if "since_start" not in ep:
                raise SystemExit(f"{d}: the policy has no since-start memory to band by")
            y = ep["since_start"][:, 1]
            a = to_probe_frame(
                torch.from_numpy(ep["orientation"]), torch.from_numpy(ep["action"][:, :3])
            )
            ay = a[:, 1].numpy()
            for lo, hi in BANDS:
                m = (y >= lo) & (y < hi)
                c = counts[lo, hi]
                c[0] += int(m.sum())
                c[1] += int((ay[m] > 2e-4).sum())
                c[2] += int((ay[m] < -2e-4).sum())
        cells = [f"{lo * 1e3:.0f}..{hi * 1e3:.0f} mm: {n} ({p} +y, {m} -y)"
                 for (lo, hi), (n, p, m) in counts.items()]  # fmt: skip
        print(d.name, "; ".join(cells))


if __name__ == "__main__":
    main(sys.argv[1:])
