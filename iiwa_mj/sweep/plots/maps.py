"""The workspace maps of a sweep: its goals coloured by outcome, time to converge, final tilt and any isotropy or
condition column, one panel per slice of goal height (and per value of r).

A grid of goals is drawn as cells, each the most common outcome or the median
of the runs that share it; scattered goals are drawn as points.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator
from typing import TYPE_CHECKING

import numpy as np

from iiwa_mj.sweep.plots.layout import MAX_SLICES, GoalLayout, edges, goal_layout, rounded
from iiwa_mj.sweep.plots.results import SweepResults, outcome_names
from iiwa_mj.sweep.plots.style import MARKER_EDGE, NO_VALUE_COLOR, new_figure, outcome_color, raised_line

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Colormap, Normalize
    from matplotlib.figure import Figure


MAX_TICKS = 12
"""Grids of at most this many values a side tick every goal coordinate and print each cell's value."""

WRAP = 3
"""Panels a row when r has one value."""


@dataclasses.dataclass(frozen=True)
class _MapKind:
    name: str  # the PNG's name
    title: str  # what the map shows
    column: str | None  # the value; None for the outcome
    label: str  # colour bar label
    only_converged: bool = False
    cmap: str = "viridis"
    scale: str = "data"  # colour range: "data" (min to max), "zero" (0 to max), "auto" (log over 100x)


def _map_kinds(results: SweepResults) -> list[_MapKind]:
    kinds = [
        _MapKind("workspace_status", "Outcome", None, "outcome"),
        _MapKind(
            "workspace_time",
            "Time to converge",
            "sim_time_s",
            "time to converge [s] (grey: not converged)",
            only_converged=True,
        ),
        _MapKind(
            "workspace_tilt",
            "Final tool tilt",
            "tilt_deg",
            "final tilt [deg] (grey: run raised)",
            cmap="magma_r",
            scale="zero",
        ),
    ]
    for column in results.extra_map_columns:
        kinds.append(
            _MapKind(
                f"workspace_{column}", column.replace("_", " "), column, f"{column} (grey: no value)", scale="auto"
            )
        )
    return kinds


def _thin(levels: list[object], most: int) -> list[object]:
    if len(levels) <= most:
        return levels
    return [levels[i] for i in np.unique(np.round(np.linspace(0, len(levels) - 1, most)).astype(int))]


def workspace_figures(results: SweepResults) -> Iterator[tuple[str, Figure]]:
    """Maps of the goals, coloured by outcome, time to converge, final tilt (and isotropy/condition columns).

    Rows are goal heights (slices through the goal grid, or bands of heights for
    scattered goals), highest first, and columns the values of r; with one value
    of r the heights wrap into rows of :data:`WRAP` panels. Where several runs
    share a cell (other swept axes, several starts) the cell shows their most
    common outcome or their median, and the title says how many.

    Yields:
        ``(name, figure)`` in :func:`_map_kinds` order: ``workspace_status``,
        ``workspace_time``, ``workspace_tilt``, then one per extra column.
    """
    layout = goal_layout(results)
    r_all = results.levels("r")
    r_levels = _thin(r_all, MAX_SLICES) or [math.nan]
    r_swept = len(r_all) > 1
    panels = [(s, r, s.mask & (results["r"] == r) if r_swept else s.mask) for s in layout.slices for r in r_levels]
    if r_swept:
        nrows, ncols = len(layout.slices), len(r_levels)
    else:
        ncols = min(WRAP, len(panels))
        nrows = math.ceil(len(panels) / ncols)
    shown = sum(int(np.count_nonzero(mask)) for _, _, mask in panels)
    per_cell = _runs_per_cell(results)
    raised = int(np.count_nonzero(results.outcomes == "error"))
    for kind in _map_kinds(results):
        figure = new_figure(max(7.0, 2.0 + 3.1 * ncols), 1.4 + 2.9 * nrows)
        axes = figure.subplots(nrows, ncols, sharex=True, sharey=True, squeeze=False)
        values = None if kind.column is None else _map_values(results, kind.column, kind.only_converged)
        colours = None if values is None else (values, _norm(values, kind.scale))
        mappable = None
        for k, (goal_slice, r, mask) in enumerate(panels):
            i, j = divmod(k, ncols)
            ax = axes[i, j]
            head = f"{goal_slice.label}, r = {r:g}" if r_swept else goal_slice.label
            ax.set_title(f"{head} (n = {int(np.count_nonzero(mask))})", fontsize=9)
            if colours is None:
                _draw_outcomes(ax, results, layout, mask)
            else:
                mappable = _draw_values(ax, results, layout, mask, *colours, kind.cmap)
            _label_panel(ax, layout, bottom=k + ncols >= len(panels), left=j == 0)
        for k in range(len(panels), nrows * ncols):
            axes.flat[k].set_visible(False)
        for ax in axes.flat[: len(panels) - ncols]:
            ax.tick_params(labelbottom=False)
        lines = _map_title(results, layout, kind, r_swept, per_cell, shown, raised)
        if len(r_levels) < len(r_all):
            lines.append(f"{len(r_levels)} of {len(r_all)} values of r shown")
        if colours is None:
            _outcome_legend(axes[0, ncols - 1], results)
        elif not np.isfinite(colours[0]).any():
            lines.append(f"no run has a value here: {kind.label}")
        elif mappable is not None:
            bar = figure.colorbar(mappable, ax=axes.ravel().tolist(), aspect=15 * nrows, pad=0.02)
            bar.set_label(kind.label, fontsize=9)
            bar.ax.tick_params(labelsize=8)
        figure.suptitle("\n".join(lines), fontsize=11)
        yield kind.name, figure


def _label_panel(ax: Axes, layout: GoalLayout, bottom: bool, left: bool) -> None:
    """A panel's ticks (every grid coordinate, on a small grid) and axis labels (the lowest row, the first column)."""
    ax.set_aspect("equal")
    if layout.on_grid and len(layout.xs) <= MAX_TICKS:
        ax.set_xticks(layout.xs, [f"{v:g}" for v in layout.xs])
    if layout.on_grid and len(layout.ys) <= MAX_TICKS:
        ax.set_yticks(layout.ys, [f"{v:g}" for v in layout.ys])
    ax.tick_params(labelsize=7, labelbottom=True)
    if bottom:  # the lowest panel of its column
        ax.set_xlabel("goal x [m]", fontsize=9)
    if left:
        ax.set_ylabel("goal y [m]", fontsize=9)


def _map_title(
    results: SweepResults,
    layout: GoalLayout,
    kind: _MapKind,
    r_swept: bool,
    per_cell: int,
    shown: int,
    raised: int,
) -> list[str]:
    heights = "goal heights" if layout.on_grid else "bands of goal height"
    panels = f"rows: {heights}, columns: r [m²/rad²]" if r_swept else f"panels: {heights}, highest first"
    lines = [f"{kind.title} over the goals: {len(results)} runs", f"({panels})"]
    if layout.on_grid and layout.heights > len(layout.slices):
        lines.append(f"{len(layout.slices)} of {layout.heights} goal heights shown ({shown} runs)")
    if not layout.on_grid:
        lines.append("goals not on a grid: one point a run")
    elif per_cell > 1:
        what = "most common outcome" if kind.column is None else "median"
        lines.append(f"each cell: {what} of up to {per_cell} runs (other swept axes or starts)")
    if raised:
        lines.append(raised_line(results))
    return lines


def _runs_per_cell(results: SweepResults) -> int:
    """Most rows sharing one goal and one r."""
    keys = np.stack([rounded(results[c]) for c in ("goal_x", "goal_y", "goal_z", "r")], axis=1)
    if not len(keys):
        return 0
    _, counts = np.unique(keys, axis=0, return_counts=True)
    return int(counts.max())


def _map_values(results: SweepResults, column: str, only_converged: bool) -> np.ndarray:
    values = results[column].copy() if column in results else np.full(len(results), math.nan)
    outcomes = results.outcomes
    values[outcomes == "error"] = math.nan
    if only_converged:
        values[outcomes != "converged"] = math.nan
    return values


def _norm(values: np.ndarray, scale: str) -> Normalize:
    """The colour range of a map: its values' range, from 0 for a tilt, log for a column spanning decades."""
    from matplotlib.colors import LogNorm, Normalize

    finite = values[np.isfinite(values)]
    if not len(finite):
        return Normalize(0.0, 1.0)
    lo, hi = float(finite.min()), float(finite.max())
    if scale == "auto" and lo > 0 and hi / lo > 100:
        return LogNorm(lo, hi)  # a condition number spans decades
    if scale == "zero":
        lo = min(lo, 0.0)  # no tilt is the mark to read against
    return Normalize(lo, hi if hi > lo else lo + 1.0)


def _cells(results: SweepResults, layout: GoalLayout, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The grid cell (row iy, column ix) of each row of ``mask``, and those rows' indices."""
    rows = np.flatnonzero(mask)
    ix = np.searchsorted(layout.xs, rounded(results["goal_x"][rows]))
    iy = np.searchsorted(layout.ys, rounded(results["goal_y"][rows]))
    return rows, iy, ix


def _draw_outcomes(ax: Axes, results: SweepResults, layout: GoalLayout, mask: np.ndarray) -> None:
    from matplotlib.colors import BoundaryNorm, ListedColormap

    names = outcome_names(results)
    codes = np.array([names.index(o) for o in results.outcomes], dtype=int)
    cmap = ListedColormap([outcome_color(n) for n in names])
    norm = BoundaryNorm(np.arange(len(names) + 1) - 0.5, len(names))
    if not layout.on_grid:
        rows = np.flatnonzero(mask)
        ax.scatter(
            results["goal_x"][rows],
            results["goal_y"][rows],
            c=codes[rows],
            cmap=cmap,
            norm=norm,
            s=_marker_size(len(rows)),
            edgecolors=MARKER_EDGE,
            linewidths=0.4,
        )
        _scatter_limits(ax, results)
        return
    rows, iy, ix = _cells(results, layout, mask)
    counts = np.zeros((len(layout.ys), len(layout.xs), len(names)), dtype=int)
    np.add.at(counts, (iy, ix, codes[rows]), 1)
    grid = np.ma.masked_array(np.argmax(counts, axis=2).astype(float), mask=counts.sum(axis=2) == 0)
    ax.pcolormesh(edges(layout.xs), edges(layout.ys), grid, cmap=cmap, norm=norm, edgecolors="white", linewidth=0.3)


def _draw_values(
    ax: Axes,
    results: SweepResults,
    layout: GoalLayout,
    mask: np.ndarray,
    values: np.ndarray,
    norm: Normalize,
    cmap_name: str,
) -> ScalarMappable:
    """One panel of a map of ``values``: a point a run off a grid, else a cell a goal (the median of its runs)."""
    import matplotlib

    cmap = matplotlib.colormaps[cmap_name]
    if not layout.on_grid:
        rows = np.flatnonzero(mask)
        finite = np.isfinite(values[rows])
        size = _marker_size(len(rows))
        x, y = results["goal_x"][rows], results["goal_y"][rows]
        ax.scatter(x[~finite], y[~finite], color=NO_VALUE_COLOR, s=size, edgecolors=MARKER_EDGE, linewidths=0.4)
        mappable = ax.scatter(
            x[finite],
            y[finite],
            c=values[rows][finite],
            cmap=cmap,
            norm=norm,
            s=size,
            edgecolors=MARKER_EDGE,
            linewidths=0.4,
        )
        _scatter_limits(ax, results)
        return mappable
    has_run, grid = _cell_medians(results, layout, mask, values)
    x_edges, y_edges = edges(layout.xs), edges(layout.ys)
    background = np.ma.masked_array(np.zeros(has_run.shape), mask=~has_run)
    ax.pcolormesh(x_edges, y_edges, background, cmap=_flat_cmap(NO_VALUE_COLOR), edgecolors="white", linewidth=0.3)
    mesh = ax.pcolormesh(
        x_edges,
        y_edges,
        np.ma.masked_invalid(grid),
        cmap=cmap.with_extremes(bad=(0, 0, 0, 0)),
        norm=norm,
        edgecolors="white",
        linewidth=0.3,
    )
    if len(layout.xs) <= MAX_TICKS and len(layout.ys) <= MAX_TICKS:
        _label_cells(ax, layout, grid, cmap, norm)
    return mesh


def _cell_medians(
    results: SweepResults, layout: GoalLayout, mask: np.ndarray, values: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Which grid cells hold a run of ``mask``, and the median of their finite values (NaN where none)."""
    rows, iy, ix = _cells(results, layout, mask)
    has_run = np.zeros((len(layout.ys), len(layout.xs)), dtype=bool)
    has_run[iy, ix] = True
    cells: dict[tuple[int, int], list[float]] = {}
    for row, a, b in zip(rows.tolist(), iy.tolist(), ix.tolist(), strict=True):
        if math.isfinite(values[row]):
            cells.setdefault((a, b), []).append(float(values[row]))
    grid = np.full(has_run.shape, math.nan)
    for (a, b), cell_values in cells.items():
        grid[a, b] = float(np.median(cell_values))
    return has_run, grid


def _label_cells(ax: Axes, layout: GoalLayout, grid: np.ndarray, cmap: Colormap, norm: Normalize) -> None:
    """The value in each cell, white on a dark colour: a colour bar gives the range, the number the reading."""
    for (a, b), value in np.ndenumerate(grid):
        if math.isfinite(value):
            red, green, blue, _ = cmap(norm(value))
            dark = 0.299 * red + 0.587 * green + 0.114 * blue < 0.5
            ax.text(
                float(layout.xs[b]),
                float(layout.ys[a]),
                _short(value),
                ha="center",
                va="center",
                fontsize=6.5,
                color="white" if dark else "black",
            )


def _short(value: float) -> str:
    """A number in at most 4 characters or so, for a map cell."""
    size = abs(value)
    if size >= 1000:
        return f"{value:.0e}"
    if size >= 10:
        return f"{value:.0f}"
    return f"{value:.1f}" if size >= 1 else f"{value:.2f}"


def _flat_cmap(color: str) -> Colormap:
    from matplotlib.colors import ListedColormap

    return ListedColormap([color]).with_extremes(bad=(0, 0, 0, 0))


def _marker_size(points: int) -> float:
    return float(np.clip(3000.0 / max(points, 1), 6.0, 60.0))


def _scatter_limits(ax: Axes, results: SweepResults) -> None:
    for setter, values in ((ax.set_xlim, results["goal_x"]), (ax.set_ylim, results["goal_y"])):
        finite = values[np.isfinite(values)]
        if len(finite):
            lo, hi = float(finite.min()), float(finite.max())
            pad = max(0.05 * (hi - lo), 0.02)
            setter(lo - pad, hi + pad)


def _outcome_legend(ax: Axes, results: SweepResults) -> None:
    from matplotlib.patches import Patch

    outcomes = results.outcomes
    handles = [
        Patch(color=outcome_color(name), label=f"{name} ({int(np.count_nonzero(outcomes == name))} runs)")
        for name in outcome_names(results)
    ]
    ax.legend(
        handles=handles,
        title="outcome (all runs)",
        loc="upper left",
        bbox_to_anchor=(1.04, 1.0),
        fontsize=8,
        title_fontsize=9,
        frameon=False,
    )
