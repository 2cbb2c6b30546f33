"""The report's figures (matplotlib, off-screen Agg backend, PNG).

* :func:`box_plot` - one box per model, the paper's Fig. 5 / Fig. 6 style (median line, box from
  the first to the third quartile, whiskers at 1.5 IQR, outliers as points), optional log scale.
* :func:`learning_curves` - mean per talk with a shaded confidence band per method (Fig. 7),
  with the plateau talk marked.
* :func:`grouped_bars` - a metric per model and variant (Tables 2-5 at a glance).
* :func:`horizon_plot` - reward and decision time against the prediction horizon.
* :func:`paired_differences` - paired differences to a reference with CIs, per group (persona)
  and setting, with margin lines (the horizon study's verdicts at a glance).

Every function writes one PNG and returns its path; figures are closed after saving, so long
runs do not accumulate memory.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

_METADATA = {"Software": None}  # no version string: the same data gives the same bytes


def _save(fig: Figure, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110, metadata=_METADATA)
    plt.close(fig)
    return path


def box_plot(
    groups: Mapping[str, Sequence[float] | np.ndarray],
    path: Path,
    *,
    title: str,
    ylabel: str,
    log: bool = False,
    highlight: Sequence[str] = (),
) -> Path:
    """Box plots of each group, in the mapping's order (highlighted groups filled darker)."""
    names = list(groups)
    data = [np.asarray(groups[n], dtype=float) for n in names]
    fig, ax = plt.subplots(figsize=(max(5.0, 1.5 + 1.1 * len(names)), 4.4))
    bp = ax.boxplot(
        data,
        tick_labels=names,
        whis=1.5,
        patch_artist=True,
        showfliers=True,
        medianprops={"color": "black"},
        flierprops={"markersize": 2, "alpha": 0.5},
    )
    for name, box in zip(names, bp["boxes"], strict=True):
        box.set_facecolor("#4c72b0" if name in highlight else "#c6d4e8")
    ax.set_title(title)
    ax.set_ylabel(ylabel)
    if len(names) > 4:
        plt.setp(ax.get_xticklabels(), rotation=20, ha="right")
    if log:
        ax.set_yscale("log")
    ax.grid(axis="y", alpha=0.3)
    return _save(fig, path)


def learning_curves(
    curves: Mapping[str, tuple[Sequence[float], Sequence[float], Sequence[float]]],
    path: Path,
    *,
    title: str,
    xlabel: str = "talk",
    ylabel: str = "mean reward per decision",
    plateaus: Mapping[str, int | None] | None = None,
    fits: Mapping[str, tuple[int, float, float]] | None = None,
) -> Path:
    """One line per method (mean) with a shaded band (low, high); talks are numbered from 1.

    ``plateaus`` marks a talk per method with a dotted vertical line; ``fits`` draws a method's
    broken-stick fit ``(knee, level, slope)`` (:func:`framework.experiments.stats.knee`) dashed.
    """
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    for i, (name, (mean, low, high)) in enumerate(curves.items()):
        m = np.asarray(mean, dtype=float)
        x = np.arange(1, m.size + 1)
        color = f"C{i}"
        ax.plot(x, m, color=color, label=name, lw=1.6)
        ax.fill_between(
            x, np.asarray(low, dtype=float), np.asarray(high, dtype=float), color=color, alpha=0.18
        )
        t = (plateaus or {}).get(name)
        if t is not None:
            ax.axvline(t, color=color, ls=":", lw=1)
        fit = (fits or {}).get(name)
        if fit is not None:
            k, level, slope = fit
            ax.plot(
                x,
                level + slope * (np.minimum(x, k) - k),
                color=color,
                ls="--",
                lw=1.2,
                label=f"{name}: broken-stick fit, knee at talk {k}",
            )
    ax.set_title(title)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def grouped_bars(values: Mapping[str, Mapping[str, float]], path: Path, *, title: str, ylabel: str) -> Path:
    """``values[model][variant]`` as groups of bars (one group per model)."""
    models = list(values)
    variants: list[str] = []
    for m in models:
        for v in values[m]:
            if v not in variants:
                variants.append(v)
    width = 0.8 / max(1, len(variants))
    fig, ax = plt.subplots(figsize=(max(6.0, 1.2 * len(models)), 4.2))
    x = np.arange(len(models))
    for i, v in enumerate(variants):
        ys = [values[m].get(v, np.nan) for m in models]
        ax.bar(x + (i - (len(variants) - 1) / 2) * width, ys, width, label=v)
    ax.set_xticks(x, models)
    if len(models) > 4:
        plt.setp(ax.get_xticklabels(), rotation=20, ha="right")
    ax.set_title(title)
    ax.set_ylabel(ylabel)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8, title="outlier removal")
    return _save(fig, path)


def horizon_plot(
    horizons: Sequence[int],
    reward_mean: Sequence[float],
    reward_low: Sequence[float],
    reward_high: Sequence[float],
    time_median_ms: Sequence[float],
    time_p99_ms: Sequence[float],
    path: Path,
    *,
    title: str,
) -> Path:
    """Two panels: reward per experiment (mean with CI) and decision time (median, p99) per horizon."""
    h = np.asarray(horizons)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9.0, 3.8))
    m = np.asarray(reward_mean, dtype=float)
    err = np.vstack([m - np.asarray(reward_low, dtype=float), np.asarray(reward_high, dtype=float) - m])
    a1.errorbar(h, m, yerr=err, fmt="o-", capsize=4)
    a1.set_xlabel("prediction horizon H")
    a1.set_ylabel("reward per experiment (mean, 95% CI)")
    a1.set_xticks(h)
    a1.grid(alpha=0.3)
    a2.plot(h, time_median_ms, "o-", label="median")
    a2.plot(h, time_p99_ms, "s--", label="p99")
    a2.set_yscale("log")
    a2.set_xlabel("prediction horizon H")
    a2.set_ylabel("decision time (ms)")
    a2.set_xticks(h)
    a2.grid(alpha=0.3)
    a2.legend(fontsize=8)
    fig.suptitle(title)
    return _save(fig, path)


def paired_differences(
    diffs: Mapping[str, Mapping[str, tuple[float, float, float]]],
    path: Path,
    *,
    title: str,
    ylabel: str,
    lines: Sequence[float] = (0.0,),
) -> Path:
    """``diffs[group][setting] = (mean, low, high)``: one panel per group, one point with its CI
    per setting; horizontal reference ``lines`` (e.g. 0 and a non-inferiority margin)."""
    groups = list(diffs)
    fig, axes = plt.subplots(1, len(groups), figsize=(2.2 * len(groups) + 1.5, 3.8), squeeze=False)
    for ax, g in zip(axes[0], groups, strict=True):
        names = list(diffs[g])
        m = np.array([diffs[g][n][0] for n in names], dtype=float)
        lo = np.array([diffs[g][n][1] for n in names], dtype=float)
        hi = np.array([diffs[g][n][2] for n in names], dtype=float)
        x = np.arange(len(names))
        ax.errorbar(x, m, yerr=np.vstack([m - lo, hi - m]), fmt="o", capsize=3)
        for y in lines:
            ax.axhline(y, color="grey", lw=0.8, ls="--" if y else "-")
        ax.set_xticks(x)
        ax.set_xticklabels(names, rotation=60, ha="right", fontsize=7)
        ax.set_title(g, fontsize=9)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel(ylabel)
    fig.suptitle(title, fontsize=10)
    return _save(fig, path)
