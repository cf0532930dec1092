"""The charts of a sweep: converged share against each swept axis (:func:`success_rate_figure`) and the whole
workspace by r (:func:`summary_figure`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from iiwa_mj.sweep.plots.results import SweepResults
from iiwa_mj.sweep.plots.stats import axis_label, fixed_text, group_stats, level_text, row_groups
from iiwa_mj.sweep.plots.style import MEDIAN_COLOR, OUTCOME_COLORS, P95_COLOR, new_figure, raised_line

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure


def _wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The Wilson score interval of a share of ``k`` in ``n`` (95 % for z = 1.96)."""
    if n == 0:
        return math.nan, math.nan
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return centre - half, centre + half


def success_rate_figure(results: SweepResults, axis: str) -> Figure:
    """Converged share against one swept axis, one line per value of r when r is swept and ``axis`` is not.

    Each point is labelled ``converged/runs``; its bars are the 95 % Wilson
    interval. Runs of other swept axes are pooled (the title names them).

    Args:
        results: The table.
        axis: A column of :data:`AXES` (``results.swept``).

    Returns:
        The figure.
    """
    levels = results.levels(axis)
    numeric = results[axis].dtype.kind == "f"
    positions, scale = _positions(levels) if numeric else (list(range(len(levels))), "categorical")
    by_r = axis != "r" and "r" in results.swept
    lines = row_groups(results, ["r"]) if by_r else [((), np.ones(len(results), dtype=bool))]
    figure = new_figure(7.5, 4.8)
    ax = figure.subplots()
    colors = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#8c564b", "#e377c2"]
    for i, (key, line_mask) in enumerate(lines):
        shares, lows, highs, labels = _shares(results, axis, levels, line_mask)
        color = colors[i % len(colors)]
        name = f"r = {key[0]:g}" if by_r else "all runs"
        n_line = int(np.count_nonzero(line_mask))
        shift = (i - (len(lines) - 1) / 2) * 0.012  # lines side by side, so that their bars do not hide each other
        if scale == "log":
            xs = [p * 10 ** (shift * math.log10(max(positions) / min(positions))) for p in positions]
        else:
            xs = [p + shift * ((max(positions) - min(positions)) or 1.0) for p in positions]
        ax.errorbar(
            xs,
            shares,
            yerr=[lows, highs],
            color=color,
            marker="o",
            lw=1.5,
            capsize=3,
            label=f"{name} ({n_line} runs)",
        )
        for x, share, text in zip(xs, shares, labels, strict=True):
            ax.annotate(
                text,
                (x, share),
                xytext=(6, 6 + 11 * i),
                textcoords="offset points",
                fontsize=8,
                color=color,
            )
    _share_axes(ax, axis, levels, positions, scale)
    pooled = [name for name in results.swept if name not in (axis, "r" if by_r else axis)]
    title = f"Converged share against {axis}: {len(results)} runs"
    detail = "labels: converged/runs; bars: 95 % Wilson interval"
    if pooled:
        detail += f"; pooled over {', '.join(pooled)}"
    if (results.outcomes == "error").any():
        detail += f"\n{raised_line(results)}"
    figure.suptitle(f"{title}\n{detail}", fontsize=10)
    return figure


def _shares(
    results: SweepResults, axis: str, levels: list[object], mask: np.ndarray
) -> tuple[list[float], list[float], list[float], list[str]]:
    """The converged share [%] of the rows of ``mask`` at each level, the distances to its Wilson interval's
    ends below and above, and its ``converged/runs`` label."""
    shares, lows, highs, labels = [], [], [], []
    for level in levels:
        stats = group_stats(results, mask & (results[axis] == level))
        lo, hi = _wilson(stats.converged, stats.runs)
        shares.append(100 * stats.share)
        lows.append(100 * (stats.share - lo))
        highs.append(100 * (hi - stats.share))
        labels.append(f"{stats.converged}/{stats.runs}")
    return shares, lows, highs, labels


def _share_axes(ax: Axes, axis: str, levels: list[object], positions: Sequence[float], scale: str) -> None:
    """The axes of a share chart: a tick a level (on a log scale where the levels span decades), 0 to 100 %."""
    ax.set_xticks(positions)
    ax.set_xticklabels([level_text(v) for v in levels])
    if scale == "log":
        ax.set_xscale("log")
        ax.set_xticks(positions)
        ax.set_xticklabels([level_text(v) for v in levels])
        ax.minorticks_off()
    span = (max(positions) - min(positions)) or 1.0
    if scale != "log":
        ax.set_xlim(min(positions) - 0.08 * span, max(positions) + 0.18 * span)
    ax.set_ylim(-5, 118)
    ax.set_yticks(range(0, 101, 20))
    label = axis_label(axis) + (" (equally spaced)" if scale == "ordinal" else "")
    ax.set_xlabel(label, fontsize=10)
    ax.set_ylabel("converged share [%]", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="lower left")


def _positions(levels: list[object]) -> tuple[list[float], str]:
    """Where numeric levels go on the x axis: linear, log (all positive over 20x), or equally spaced."""
    values = [float(v) for v in levels]  # type: ignore[arg-type]
    positive = [v for v in values if v > 0]
    wide = len(positive) >= 2 and max(positive) / min(positive) >= 20
    if wide and len(positive) == len(values):
        return values, "log"
    if wide:
        return [float(i) for i in range(len(values))], "ordinal"  # a zero next to decades: no axis shows both
    return values, "linear"


def summary_figure(results: SweepResults) -> Figure:
    """The whole workspace by r: converged share, median and p95 time to converge and final tilt, as bars.

    Args:
        results: The table.

    Returns:
        The figure; each bar carries its number, each group its run count.
    """
    groups = row_groups(results, ["r"])
    stats = [group_stats(results, mask) for _, mask in groups]
    names = [f"r = {key[0]:g}\n(n = {s.runs})" for (key, _), s in zip(groups, stats, strict=True)]
    figure = new_figure(12.0, 4.6)
    ax_share, ax_time, ax_tilt = figure.subplots(1, 3)
    x = np.arange(len(groups), dtype=float)
    shares = [100 * s.share for s in stats]
    bars = ax_share.bar(x, shares, width=0.6, color=OUTCOME_COLORS["converged"])
    ax_share.bar_label(
        bars, labels=[f"{v:.1f} %\n{s.converged}/{s.runs}" for v, s in zip(shares, stats, strict=True)], fontsize=8
    )
    ax_share.set_ylim(0, 120)
    ax_share.set_yticks(range(0, 101, 20))
    ax_share.set_ylabel("converged share [%]")
    ax_share.set_title("converged share", fontsize=10)
    times = [s.time_median_s for s in stats], [s.time_p95_s for s in stats]
    tilts = [s.tilt_median_deg for s in stats], [s.tilt_p95_deg for s in stats]
    _percentile_bars(ax_time, x, *times, "s", "time to converge (converged runs)", 2, "converged runs")
    _percentile_bars(ax_tilt, x, *tilts, "deg", "final tilt (runs without error)", 1, "runs without error")
    for ax in (ax_share, ax_time, ax_tilt):
        ax.set_xticks(x)
        ax.set_xticklabels(names, fontsize=9)
        ax.set_xlim(-0.6, len(groups) - 0.4)
        ax.grid(True, axis="y", alpha=0.3)
    figure.suptitle(_summary_title(results), fontsize=11)
    return figure


def _summary_title(results: SweepResults) -> str:
    """The summary figure's title: which values of r, how many runs, what is pooled, and what raised."""
    levels = results.levels("r")
    if len(levels) == 2 and levels == [0.0, 1.0]:
        what = "r = 0 against r = 1"
    elif len(levels) > 1:
        what = "by r"
    else:
        what = f"r = {levels[0]:g}" if levels else "no r"
    title = f"Whole workspace, {what}: {len(results)} runs"
    others = [name for name in results.swept if name != "r"]
    if others:
        title += f", pooled over {', '.join(others)}"
    if (results.outcomes == "error").any():
        title += f"\n{raised_line(results)}; a run that raised counts as not converged"
    return title


def _percentile_bars(
    ax: Axes,
    x: np.ndarray,
    medians: list[float],
    p95s: list[float],
    unit: str,
    title: str,
    digits: int,
    what: str,
) -> None:
    """The median and 95th percentile bars of each group, each with its number (none where NaN)."""
    width = 0.38
    top = 0.0
    for offset, values, label, color in (
        (-width / 2, medians, "median", MEDIAN_COLOR),
        (width / 2, p95s, "95th percentile", P95_COLOR),
    ):
        heights = [v if math.isfinite(v) else 0.0 for v in values]
        container = ax.bar(x + offset, heights, width=width, color=color, label=label)
        texts = [fixed_text(v, digits) if math.isfinite(v) else "" for v in values]
        ax.bar_label(container, labels=texts, fontsize=8, padding=2)
        top = max(top, *heights)
    if any(math.isfinite(v) for v in medians):
        ax.legend(fontsize=8, loc="upper left")
    else:
        ax.text(0.5, 0.5, f"no {what}", transform=ax.transAxes, ha="center", va="center", fontsize=10)
    ax.set_ylim(0, 1.2 * top if top > 0 else 1.0)
    ax.set_ylabel(f"{title.split(' (')[0]} [{unit}]")
    ax.set_title(title, fontsize=10)
