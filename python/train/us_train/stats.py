"""Statistics that make a claim about a policy: intervals and paired tests.

- :func:`wilson_interval`: the 95 % score interval of a success rate (Wilson 1927), which
  keeps its coverage at rates near 0 or 1 where the normal approximation does not;
- :func:`mcnemar_exact`: two policies on the same scans, success vs failure: the exact
  two-sided binomial test on the discordant pairs (McNemar 1947, exact form);
- :func:`paired_bootstrap`: the mean paired difference of a per-scan figure (e.g. final
  distance) with a percentile bootstrap interval over scans (Efron & Tibshirani 1993).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

#: Two-sided 95 % normal quantile.
Z95 = 1.959963984540054


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval (lo, hi) of ``successes`` out of ``n`` (both in [0, 1])."""
    if n <= 0:
        return (0.0, 1.0)
    if not 0 <= successes <= n:
        raise ValueError(f"wilson_interval: successes = {successes} not in [0, n = {n}]")
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def mcnemar_exact(a: list[bool] | np.ndarray, b: list[bool] | np.ndarray) -> dict[str, Any]:
    """McNemar's exact test of paired successes ``a`` vs ``b`` (same scans, same order).

    Returns ``a_only`` (scans only ``a`` succeeded on), ``b_only``, and the two-sided p-value
    ``p`` = P(|X - n/2| >= |a_only - n/2|) for X ~ Binomial(n = a_only + b_only, 1/2).
    """
    a = np.asarray(a, bool)
    b = np.asarray(b, bool)
    if a.shape != b.shape:
        raise ValueError(f"mcnemar_exact: {a.shape} vs {b.shape} scans; expected the same scans")
    a_only = int((a & ~b).sum())
    b_only = int((b & ~a).sum())
    n = a_only + b_only
    if n == 0:
        return {"a_only": 0, "b_only": 0, "p": 1.0}
    k = min(a_only, b_only)
    # Two-sided: twice the smaller tail, capped at 1 (the binomial is symmetric at 1/2).
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2.0**n
    return {"a_only": a_only, "b_only": b_only, "p": min(1.0, 2.0 * tail)}


def paired_bootstrap(
    a: list[float] | np.ndarray,
    b: list[float] | np.ndarray,
    resamples: int = 10_000,
    seed: int = 0,
) -> dict[str, float]:
    """Mean of ``a - b`` over paired scans with its 95 % percentile bootstrap interval."""
    d = np.asarray(a, np.float64) - np.asarray(b, np.float64)
    if d.ndim != 1 or len(d) == 0:
        raise ValueError(f"paired_bootstrap: expected two equal-length 1-d samples, got {d.shape}")
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(d), (resamples, len(d)))
    means = d[idx].mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return {"mean": float(d.mean()), "lo": float(lo), "hi": float(hi), "n": int(len(d))}
