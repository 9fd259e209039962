"""Figures of the reference paper: loss curves, demonstrated vs predicted actions, confidence."""

from __future__ import annotations

import os
from collections.abc import Sequence

import matplotlib

matplotlib.use("Agg")  # files only; no display on training machines
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

ACTION_NAMES = ["dpx [m]", "dpy [m]", "dpz [m]", "dow", "dox", "doy", "doz"]


def plot_losses(
    path: str | os.PathLike, history: Sequence[dict], baseline: float | None = None
) -> None:
    """Training and validation loss per epoch (log scale), with the zero-action baseline."""
    fig, ax = plt.subplots(figsize=(6, 4))
    ep = [h["epoch"] for h in history]
    ax.plot(ep, [h["train_loss"] for h in history], "o-", label="train")
    ax.plot(ep, [h["val_loss"] for h in history], "s-", label="validation")
    if baseline is not None:
        ax.axhline(baseline, color="gray", ls="--", label="zero-action baseline")
    ax.set_xlabel("epoch")
    ax.set_ylabel("MSE (normalised action units)")
    ax.set_yscale("log")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_actions(
    path: str | os.PathLike, demonstrated: np.ndarray, predicted: np.ndarray, title: str = ""
) -> None:
    """Demonstrated vs predicted value over the samples of one episode, per action dimension."""
    fig, axes = plt.subplots(7, 1, figsize=(7, 12), sharex=True)
    t = np.arange(len(demonstrated))
    for j, ax in enumerate(axes):
        ax.plot(t, demonstrated[:, j], label="demonstrated")
        ax.plot(t, predicted[:, j], label="predicted")
        ax.set_ylabel(ACTION_NAMES[j])
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right")
    axes[0].set_title(title)
    axes[-1].set_xlabel("sample")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_confidence(
    path: str | os.PathLike, curves: dict[str, list[Sequence[float]]], title: str = ""
) -> None:
    """State quality q over the steps of scans, one colour per policy (thin: scans, thick: mean)."""
    fig, ax = plt.subplots(figsize=(7, 4))
    for i, (name, eps) in enumerate(curves.items()):
        color = f"C{i}"
        for q in eps:
            ax.plot(np.arange(len(q)), q, color=color, alpha=0.25, lw=0.8)
        if eps:
            n = max(len(q) for q in eps)
            padded = np.array([np.pad(q, (0, n - len(q)), mode="edge") for q in eps])
            ax.plot(np.arange(n), padded.mean(0), color=color, lw=2.2, label=f"{name} (mean)")
    ax.axhline(0.8, color="gray", ls=":", lw=0.8)
    ax.axhline(0.2, color="gray", ls=":", lw=0.8)
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("control step")
    ax.set_ylabel("confidence q(s)")
    ax.set_title(title)
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_tracking(
    path: str | os.PathLike,
    panels: dict[str, dict[str, tuple[float, list[Sequence[float]]]]],
    accept_m: float = 0.005,
) -> None:
    """Distance from the moving standard plane over time, one panel per breathing protocol and
    one colour per policy: median (line) and interquartile band over the scans. ``panels``:
    protocol -> policy -> (control period s, per-scan distance traces m)."""
    fig, axes = plt.subplots(1, len(panels), figsize=(6 * len(panels), 4), squeeze=False)
    for ax, (title, curves) in zip(axes[0], panels.items(), strict=True):
        for i, (name, (dt, traces)) in enumerate(curves.items()):
            if not traces:
                continue
            n = max(len(t) for t in traces)
            d = np.array([np.pad(t, (0, n - len(t)), mode="edge") for t in traces]) * 1e3
            t_s = (np.arange(n) + 1) * dt
            lo, med, hi = np.percentile(d, [25, 50, 75], axis=0)
            ax.fill_between(t_s, lo, hi, color=f"C{i}", alpha=0.2, lw=0)
            ax.plot(t_s, med, color=f"C{i}", lw=1.8, label=name)
        ax.axhline(accept_m * 1e3, color="gray", ls=":", lw=0.8)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("distance from the moving plane (mm)")
        ax.set_title(title)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _rates_with_intervals(
    ax, points: list[tuple[float, int, int]], color: str, label: str
) -> list[float]:
    """Plots (x, successes, scans) points as rates with their 95 % Wilson intervals; returns
    the rates."""
    from us_train.stats import wilson_interval

    xs = [x for x, _, _ in points]
    ys = [k / n for _, k, n in points]
    w = [wilson_interval(k, n) for _, k, n in points]
    # Wilson's bounds equal 0 or 1 only up to rounding (k = 0 or k = n).
    lo = [max(0.0, y - a) for y, (a, _) in zip(ys, w, strict=True)]
    hi = [max(0.0, b - y) for y, (_, b) in zip(ys, w, strict=True)]
    ax.errorbar(xs, ys, yerr=[lo, hi], color=color, marker="o", capsize=3, label=label)
    return ys


def plot_success_vs_start(
    path: str | os.PathLike, scans: dict[str, list[tuple[float, bool]]], bin_m: float = 0.005
) -> None:
    """Success rate with 95 % Wilson intervals per start-distance bin, one line per policy."""
    fig, ax = plt.subplots(figsize=(7, 4))
    for i, (name, pts) in enumerate(scans.items()):
        d = np.array([p[0] for p in pts])
        ok = np.array([p[1] for p in pts], bool)
        edges = np.arange(np.floor(d.min() / bin_m) * bin_m, d.max() + bin_m, bin_m)
        bins = []
        for a, b in zip(edges[:-1], edges[1:], strict=True):
            m = (d >= a) & (d < b)
            if m.sum() >= 3:
                bins.append((1e3 * (a + b) / 2, int(ok[m].sum()), int(m.sum())))
        _rates_with_intervals(ax, bins, f"C{i}", name)
    ax.axvspan(10, 30, color="gray", alpha=0.12, label="training starts")
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("start distance from the standard position (mm)")
    ax.set_ylabel("success rate")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_learning_curve(
    path: str | os.PathLike, curves: dict[str, list[tuple[int, int, int]]]
) -> None:
    """Held-out success with 95 % Wilson intervals against the number of demonstrations;
    ``curves`` maps a policy to its (demonstrations, successes, scans) points."""
    fig, ax = plt.subplots(figsize=(6, 4))
    for i, (name, pts) in enumerate(curves.items()):
        _rates_with_intervals(ax, sorted(pts), f"C{i}", name)
    ax.set_xscale("log")
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("demonstrations")
    ax.set_ylabel("held-out success rate")
    ax.legend()
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_dagger_rounds(
    path: str | os.PathLike,
    points: list[tuple[int, int, int]],
    selected: int | str,
    mean: tuple[int, int] | None = None,
) -> None:
    """Validation success with 95 % Wilson intervals of each DAgger policy, (round, successes,
    scans) with round 0 the start, and of the rounds' mean (successes, scans) as a line; the
    kept policy (``selected``: a round or ``"mean"``) is circled."""
    fig, ax = plt.subplots(figsize=(6, 4))
    xs = [r for r, _, _ in points]
    ys = _rates_with_intervals(ax, points, "C0", "validation")
    if mean is not None:
        rate = mean[0] / mean[1]
        style = {"lw": 2.5} if selected == "mean" else {"lw": 1.2}
        label = "mean of the rounds' weights" + (" (kept)" if selected == "mean" else "")
        ax.axhline(rate, color="C2", ls="--", label=label, **style)
    if selected in xs:
        i = xs.index(selected)
        ax.plot([selected], [ys[i]], "o", ms=14, mfc="none", mec="C3", label="kept")
    ax.set_xticks(xs)
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("DAgger round (0 = behaviour-cloned start)")
    ax.set_ylabel("validation success rate")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
