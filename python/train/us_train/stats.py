"""Statistics that make a claim about a policy: intervals and paired tests.

- :func:`wilson_interval`: the 95 % score interval of a success rate (Wilson 1927), which
  keeps its coverage at rates near 0 or 1 where the normal approximation does not;
- :func:`mcnemar_exact`: two policies on the same scans, success vs failure: the exact
  two-sided binomial test on the discordant pairs (McNemar 1947, exact form);
- :func:`paired_bootstrap`: the mean paired difference of a per-scan figure (e.g. final
  distance) with a percentile bootstrap interval over scans (Efron & Tibshirani 1993);
- :func:`fisher_exact`: two success rates on different (or no longer paired) scans: Fisher's
  exact two-sided test of the 2 x 2 table (Fisher 1935), weaker than McNemar's where the
  scans are the same, so a paired test is used whenever both runs' scans are at hand.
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


def fisher_exact(a_successes: int, a_n: int, b_successes: int, b_n: int) -> float:
    """Two-sided p of Fisher's exact test: ``a_successes`` of ``a_n`` scans against ``b_*``.

    The sum of the hypergeometric probabilities of every table with the same margins that is
    no more likely than the one observed (the "minimum likelihood" two-sided rule).
    """
    for name, k, n in (("a", a_successes, a_n), ("b", b_successes, b_n)):
        if n <= 0 or not 0 <= k <= n:
            raise ValueError(
                f"fisher_exact: {name}: {k} successes of {n} scans; expected 0 <= successes"
                " <= scans and at least one scan"
            )
    total, successes = a_n + b_n, a_successes + b_successes
    norm = math.comb(total, a_n)

    def prob(k: int) -> float:
        return math.comb(successes, k) * math.comb(total - successes, a_n - k) / norm

    observed = prob(a_successes)
    lo, hi = max(0, a_n - (total - successes)), min(a_n, successes)
    # The relative tolerance keeps tables exactly as likely as the observed one (ties in exact
    # arithmetic) from being dropped by float rounding.
    p = sum(q for k in range(lo, hi + 1) if (q := prob(k)) <= observed * (1 + 1e-9))
    return min(1.0, p)
