"""Figures and a table of a sweep's results.csv: where in the workspace runs converge, success by axis, r = 0 vs 1.

:func:`load_results` reads ``DIR/results.csv`` (:mod:`iiwa_mj.sweep`'s rows) into
columns; :func:`plot_sweep` writes the PNGs of :func:`sweep_figures` into
``DIR/plots/``; :func:`summary_table` is the markdown table a report quotes.

The outcome of a run is its ``status``, or ``error`` for a row whose run raised
(``error_kind`` set). Time to converge is ``sim_time_s`` of converged runs
only; final tilt is ``tilt_deg`` of every run that did not raise. Percentiles
are numpy's default (linear between order statistics).

matplotlib is imported inside the functions that draw, so that reading a table
or its summary costs no matplotlib import; figures are bare ``Figure`` objects
on their own Agg canvas (no pyplot, no display).
"""

from __future__ import annotations

import csv
import dataclasses
import logging
import math
import os
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from iiwa_mj.errors import InvalidInputError
from iiwa_mj.sweep.core import PARAMS, RESULTS_FILE

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

logger = logging.getLogger(__name__)

PLOTS_DIR = "plots"
"""Where :func:`plot_sweep` writes, inside the sweep's folder, unless told otherwise."""

DPI = 120

OUTCOMES: tuple[str, ...] = (
    "converged",
    "time_limit",
    "blocked",
    "joint_limits",
    "local_minimum",
    "unreachable",
    "error",
)
"""How a row can end, best first: a run's status, or 'error' for a run that raised."""

OUTCOME_COLORS: dict[str, str] = {
    "converged": "#1a9850",
    "time_limit": "#fdae61",
    "blocked": "#4575b4",
    "joint_limits": "#d73027",
    "local_minimum": "#fc8d59",
    "unreachable": "#7b3294",
    "error": "#252525",
}
"""Fixed colours of the outcomes, the same in every figure."""

OTHER_OUTCOME_COLOR = "#80cdc1"
"""The colour of a status this module does not know (a status added later)."""

NO_VALUE_COLOR = "#d9d9d9"

MARKER_EDGE = "#606060"
"""Outline of scattered points: a pale colour of a map still shows on white."""
"""Cells and points with runs but no value (no converged run for a time, only errors for a tilt)."""

AXES: tuple[str, ...] = (*PARAMS, "arm")
"""Columns that can be a sweep's axis, in the order figures and tables take them."""

MAX_SLICES = 6
"""Most goal heights (or values of r) drawn as map rows (columns); more are thinned evenly."""

MAX_TICKS = 12
"""Grids of at most this many values a side tick every goal coordinate and print each cell's value."""

WRAP = 3
"""Panels a row when r has one value."""

SCATTER_SLICES = 3
"""Height bands (equal counts of goals) of goals that are not on a grid."""

EXTRA_MAP_WORDS = ("isotropy", "condition")
"""Numeric columns whose name holds one of these get a workspace map too (manipulability at the goal)."""

TEXT_COLUMNS = frozenset(
    {"id", "arm", "fixture", "status", "converged", "holds_by_reason", "fixture_polytope", "error_kind", "error"}
)
"""Columns read as text even where every cell looks like a number (an id of digits)."""

REQUIRED_COLUMNS = ("id", "goal_x", "goal_y", "goal_z", "r", "status", "error_kind")

_ACCEPTED = "accepted: a sweep folder holding results.csv (iiwa-mj sweep --out DIR)"

MEDIAN_COLOR = "#4c72b0"
P95_COLOR = "#dd8452"


# --- the table --------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class SweepResults:
    """The columns of a sweep's results.csv.

    Attributes:
        path: The file read.
        columns: Column name -> array, one entry per row, in the file's order:
            float64 where every non-empty cell is a number (empty cells NaN),
            else text (empty cells ``""``).
    """

    path: Path
    columns: Mapping[str, np.ndarray]

    def __len__(self) -> int:
        return len(self.columns["id"])

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]

    def __contains__(self, name: object) -> bool:
        return name in self.columns

    @property
    def outcomes(self) -> np.ndarray:
        """Each row's outcome (:data:`OUTCOMES`): its status, or 'error' where its run raised."""
        status = self["status"]
        raised = (self["error_kind"] != "") | (status == "")
        return np.where(raised, "error", status)

    def levels(self, name: str) -> list[object]:
        """The distinct values of a column, sorted (numbers as floats, NaN left out)."""
        values = self[name]
        if values.dtype.kind == "f":
            return [float(v) for v in np.unique(values[np.isfinite(values)])]
        return sorted({str(v) for v in values if v != ""})

    @property
    def swept(self) -> tuple[str, ...]:
        """The columns of :data:`AXES` that take more than one value here, in that order."""
        return tuple(name for name in AXES if name in self and len(self.levels(name)) > 1)

    @property
    def extra_map_columns(self) -> tuple[str, ...]:
        """Numeric columns of manipulability at the goal (:data:`EXTRA_MAP_WORDS`), in the file's order."""
        return tuple(
            name
            for name, values in self.columns.items()
            if values.dtype.kind == "f" and any(word in name.lower() for word in EXTRA_MAP_WORDS)
        )


def load_results(path: str | Path) -> SweepResults:
    """Reads a sweep's results.csv into columns.

    Args:
        path: The sweep's folder, or its results.csv.

    Returns:
        The columns (see :class:`SweepResults`).

    Raises:
        InvalidInputError: Naming 'sweep_dir' when the file is missing, unreadable,
            ragged or lacks a column every sweep writes.
    """
    path = Path(path)
    csv_path = path / RESULTS_FILE if path.is_dir() else path
    if not csv_path.exists():
        where = f"{path} does not exist" if not path.exists() else f"{path} holds no {RESULTS_FILE}"
        raise InvalidInputError("sweep_dir", f"{where}; {_ACCEPTED}")
    try:
        with csv_path.open(newline="", encoding="utf-8") as f:
            reader = csv.reader(f)
            header = next(reader, None)
            rows = list(reader)
    except OSError as err:
        raise InvalidInputError("sweep_dir", f"{csv_path}: cannot read it ({err.strerror}); {_ACCEPTED}") from err
    except (UnicodeDecodeError, csv.Error) as err:
        raise InvalidInputError("sweep_dir", f"{csv_path}: not a results table ({err}); {_ACCEPTED}") from err
    if not header:
        raise InvalidInputError("sweep_dir", f"{csv_path} is empty; {_ACCEPTED}")
    missing = [name for name in REQUIRED_COLUMNS if name not in header]
    if missing:
        raise InvalidInputError("sweep_dir", f"{csv_path} has no column {', '.join(missing)}; {_ACCEPTED}")
    for line, row in enumerate(rows, start=2):
        if len(row) != len(header):
            raise InvalidInputError(
                "sweep_dir", f"{csv_path}, line {line}: {len(row)} cells for {len(header)} columns; {_ACCEPTED}"
            )
    columns = {name: _column(name, [row[j] for row in rows]) for j, name in enumerate(header)}
    logger.debug("read %d rows of %d columns from %s", len(rows), len(header), csv_path)
    return SweepResults(csv_path, columns)


def _column(name: str, cells: list[str]) -> np.ndarray:
    if name not in TEXT_COLUMNS:
        try:
            return np.array([float(c) if c != "" else math.nan for c in cells], dtype=float)
        except ValueError:
            pass
    return np.array(cells, dtype=str) if cells else np.array([], dtype=str)


# --- the numbers ------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class GroupStats:
    """The figures of a group of rows.

    Attributes:
        runs: Rows in the group.
        counts: Rows by outcome (:data:`OUTCOMES` first, then any other status).
        time_median_s: Median time to converge of its converged runs [s]; NaN if none.
        time_p95_s: Their 95th percentile [s].
        tilt_median_deg: Median final tilt of its runs that did not raise [deg]; NaN if none.
        tilt_p95_deg: Their 95th percentile [deg].
    """

    runs: int
    counts: dict[str, int]
    time_median_s: float
    time_p95_s: float
    tilt_median_deg: float
    tilt_p95_deg: float

    @property
    def converged(self) -> int:
        """Converged runs."""
        return self.counts.get("converged", 0)

    @property
    def share(self) -> float:
        """Converged share (0 to 1); NaN for no runs."""
        return self.converged / self.runs if self.runs else math.nan


def group_stats(results: SweepResults, mask: np.ndarray | None = None) -> GroupStats:
    """The figures of the rows ``mask`` selects (every row if None)."""
    mask = np.ones(len(results), dtype=bool) if mask is None else mask
    outcomes = results.outcomes[mask]
    counts = {name: int(np.count_nonzero(outcomes == name)) for name in _outcome_names(results)}
    times = results["sim_time_s"][mask][outcomes == "converged"] if "sim_time_s" in results else np.array([])
    tilts = results["tilt_deg"][mask][outcomes != "error"] if "tilt_deg" in results else np.array([])
    times, tilts = times[np.isfinite(times)], tilts[np.isfinite(tilts)]
    return GroupStats(
        runs=int(np.count_nonzero(mask)),
        counts=counts,
        time_median_s=_percentile(times, 50),
        time_p95_s=_percentile(times, 95),
        tilt_median_deg=_percentile(tilts, 50),
        tilt_p95_deg=_percentile(tilts, 95),
    )


def _percentile(values: np.ndarray, q: float) -> float:
    return float(np.percentile(values, q)) if len(values) else math.nan


def _outcome_names(results: SweepResults) -> list[str]:
    """:data:`OUTCOMES`, then any other status the table holds (one added after this module)."""
    others = sorted(set(results.outcomes.tolist()) - set(OUTCOMES))
    return [*OUTCOMES, *others]


def _outcome_color(name: str) -> str:
    return OUTCOME_COLORS.get(name, OTHER_OUTCOME_COLOR)


def _groups(results: SweepResults, names: Sequence[str]) -> list[tuple[tuple[object, ...], np.ndarray]]:
    """The rows of each combination of values of the columns ``names`` (one group of all rows for none)."""
    groups: list[tuple[tuple[object, ...], np.ndarray]] = [((), np.ones(len(results), dtype=bool))]
    for name in names:
        column = results[name]
        groups = [((*key, level), mask & (column == level)) for key, mask in groups for level in results.levels(name)]
    return [(key, mask) for key, mask in groups if mask.any()]


def _unit(name: str) -> str:
    unit = PARAMS.get(name, ("", ""))[1]
    return {"/s": "1/s"}.get(unit, unit).replace("^2", "²")


def _axis_label(name: str) -> str:
    unit = _unit(name)
    return f"{name} [{unit}]" if unit else name


def _value(level: object) -> str:
    return f"{level:g}" if isinstance(level, float) else str(level)


def _fmt(value: float, digits: int) -> str:
    return "–" if not math.isfinite(value) else f"{value:.{digits}f}"


def summary_table(results: SweepResults | str | Path) -> str:
    """The sweep in markdown: per value of r, then per value of each other swept axis and r.

    Each row: runs, converged share (with the count), median and 95th
    percentile of the time to converge (converged runs) and of the final tilt
    (runs that did not raise), and the rows of each outcome.

    Args:
        results: The table (:func:`load_results`), or a sweep folder / its results.csv.

    Returns:
        Markdown text: a heading line and a table for r, one more per other swept axis.

    Raises:
        InvalidInputError: Naming 'sweep_dir' when a path is given and cannot be read.
    """
    if not isinstance(results, SweepResults):
        results = load_results(results)
    outcomes = _outcome_names(results)
    lines = [
        f"Sweep {results.path.parent.name or results.path}: {len(results)} runs. Time to converge: sim_time_s of "
        "converged runs; tilt: tilt_deg at the end of runs that did not raise; p95: 95th percentile.",
    ]
    others = [name for name in results.swept if name != "r"]
    for axis in [None, *others]:
        names = ["r"] if axis is None else [axis, "r"] if "r" in results.swept else [axis]
        lines += ["", f"By {' and '.join(names)}:", ""]
        header = [
            *(_axis_label(n) for n in names),
            "runs",
            "converged share",
            "time median [s]",
            "time p95 [s]",
            "tilt median [deg]",
            "tilt p95 [deg]",
            *outcomes,
        ]
        lines.append("| " + " | ".join(header) + " |")
        lines.append("|" + "|".join("---:" for _ in header) + "|")
        for key, mask in _groups(results, names):
            stats = group_stats(results, mask)
            cells = [
                *(_value(v) for v in key),
                str(stats.runs),
                f"{100 * stats.share:.1f} % ({stats.converged}/{stats.runs})",
                _fmt(stats.time_median_s, 2),
                _fmt(stats.time_p95_s, 2),
                _fmt(stats.tilt_median_deg, 1),
                _fmt(stats.tilt_p95_deg, 1),
                *(str(stats.counts[o]) for o in outcomes),
            ]
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


# --- where the goals are ----------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class GoalSlice:
    """The rows of one map row: goals at one height (a grid) or in a band of heights (scattered goals).

    Attributes:
        label: Its height for a title, e.g. ``goal z = 0.3 m``.
        mask: Its rows.
    """

    label: str
    mask: np.ndarray


@dataclasses.dataclass(frozen=True)
class GoalLayout:
    """How the goals lie.

    Attributes:
        on_grid: Every ``(x, y, z)`` of the product of the distinct x, y and z is a goal.
        xs: The grid's distinct x [m] (sorted; every distinct x when off a grid).
        ys: Its distinct y [m].
        slices: The map rows: one per height on a grid (at most :data:`MAX_SLICES`,
            thinned evenly), else up to :data:`SCATTER_SLICES` bands of heights.
        heights: Distinct goal heights in the table.
    """

    on_grid: bool
    xs: np.ndarray
    ys: np.ndarray
    slices: tuple[GoalSlice, ...]
    heights: int


def _rounded(values: np.ndarray) -> np.ndarray:
    return np.round(values, 9)  # grid points are linspace floats: equal goals are equal to the last bits


def goal_layout(results: SweepResults) -> GoalLayout:
    """Whether the goals form a grid, and the slices through it that the maps draw."""
    x, y, z = (_rounded(results[f"goal_{a}"]) for a in "xyz")
    xs, ys, zs = (np.unique(v[np.isfinite(v)]) for v in (x, y, z))
    goals = {(a, b, c) for a, b, c in zip(x.tolist(), y.tolist(), z.tolist(), strict=True)}
    on_grid = len(goals) == len(xs) * len(ys) * len(zs) and len(goals) > 0
    if on_grid:
        keep = np.unique(np.round(np.linspace(0, len(zs) - 1, min(len(zs), MAX_SLICES))).astype(int))
        slices = tuple(GoalSlice(f"goal z = {zs[i]:g} m", z == zs[i]) for i in keep[::-1])
    else:
        bands = min(SCATTER_SLICES, len(zs))
        edges = np.quantile(zs, np.linspace(0, 1, bands + 1)) if bands else np.array([])
        slices_list = []
        for i in range(bands):
            lo, hi = edges[i], edges[i + 1]
            mask = (z >= lo) & ((z <= hi) if i == bands - 1 else (z < hi))
            if mask.any():
                lo, hi = float(z[mask].min()), float(z[mask].max())  # the heights the band holds
                label = f"goal z = {lo:g} m" if lo == hi else f"goal z {lo:.2f} to {hi:.2f} m"
                slices_list.append(GoalSlice(label, mask))
        slices = tuple(slices_list[::-1])
    return GoalLayout(on_grid, xs, ys, slices, len(zs))


def _edges(values: np.ndarray) -> np.ndarray:
    """Cell edges around sorted grid values: halfway between neighbours, half a step beyond the ends."""
    if len(values) == 1:
        return np.array([values[0] - 0.05, values[0] + 0.05])
    mids = (values[1:] + values[:-1]) / 2
    return np.concatenate([[2 * values[0] - mids[0]], mids, [2 * values[-1] - mids[-1]]])


# --- figures ----------------------------------------------------------------------------------------


def _new_figure(width_in: float, height_in: float) -> Figure:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    # Constrained layout keeps titles, colour bars and legends apart whatever the panel count.
    figure = Figure(figsize=(width_in, height_in), dpi=DPI, layout="constrained")
    FigureCanvasAgg(figure)
    return figure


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
        figure = _new_figure(max(7.0, 2.0 + 3.1 * ncols), 1.4 + 2.9 * nrows)
        axes = figure.subplots(nrows, ncols, sharex=True, sharey=True, squeeze=False)
        values = None if kind.column is None else _map_values(results, kind)
        norm = None if values is None else _norm(values, kind.scale)
        mappable = None
        for k, (goal_slice, r, mask) in enumerate(panels):
            i, j = divmod(k, ncols)
            ax = axes[i, j]
            head = f"{goal_slice.label}, r = {r:g}" if r_swept else goal_slice.label
            ax.set_title(f"{head} (n = {int(np.count_nonzero(mask))})", fontsize=9)
            if values is None:
                _draw_outcomes(ax, results, layout, mask)
            else:
                mappable = _draw_values(ax, results, layout, mask, values, norm, kind.cmap)
            ax.set_aspect("equal")
            if layout.on_grid and len(layout.xs) <= MAX_TICKS:
                ax.set_xticks(layout.xs, [f"{v:g}" for v in layout.xs])
            if layout.on_grid and len(layout.ys) <= MAX_TICKS:
                ax.set_yticks(layout.ys, [f"{v:g}" for v in layout.ys])
            ax.tick_params(labelsize=7, labelbottom=True)
            if k + ncols >= len(panels):  # the lowest panel of its column
                ax.set_xlabel("goal x [m]", fontsize=9)
            if j == 0:
                ax.set_ylabel("goal y [m]", fontsize=9)
        for k in range(len(panels), nrows * ncols):
            axes.flat[k].set_visible(False)
        for ax in axes.flat[: len(panels) - ncols]:
            ax.tick_params(labelbottom=False)
        lines = _map_title(results, layout, kind, r_swept, per_cell, shown, raised)
        if len(r_levels) < len(r_all):
            lines.append(f"{len(r_levels)} of {len(r_all)} values of r shown")
        if values is None:
            _outcome_legend(axes[0, ncols - 1], results)
        elif not np.isfinite(values).any():
            lines.append(f"no run has a value here: {kind.label}")
        elif mappable is not None:
            bar = figure.colorbar(mappable, ax=axes.ravel().tolist(), aspect=15 * nrows, pad=0.02)
            bar.set_label(kind.label, fontsize=9)
            bar.ax.tick_params(labelsize=8)
        figure.suptitle("\n".join(lines), fontsize=11)
        yield kind.name, figure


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
        lines.append(_raised_line(results))
    return lines


def _raised_line(results: SweepResults) -> str:
    """What the error rows say: how many, and the first error (the journal and results.csv hold all)."""
    rows = np.flatnonzero(results.outcomes == "error")
    first = f"{results['error_kind'][rows[0]]}: {results['error'][rows[0]]}" if "error" in results else "no message"
    first = first if len(first) <= 70 else first[:67] + "..."
    if len(rows) == len(results):
        return f"every run raised ({len(rows)} error rows), e.g. {first}"
    return f"{len(rows)} runs raised (outcome 'error'), e.g. {first}"


def _runs_per_cell(results: SweepResults) -> int:
    """Most rows sharing one goal and one r."""
    keys = np.stack([_rounded(results[c]) for c in ("goal_x", "goal_y", "goal_z", "r")], axis=1)
    if not len(keys):
        return 0
    _, counts = np.unique(keys, axis=0, return_counts=True)
    return int(counts.max())


def _map_values(results: SweepResults, kind: _MapKind) -> np.ndarray:
    values = results[kind.column].copy() if kind.column in results else np.full(len(results), math.nan)
    outcomes = results.outcomes
    values[outcomes == "error"] = math.nan
    if kind.only_converged:
        values[outcomes != "converged"] = math.nan
    return values


def _norm(values: np.ndarray, scale: str) -> object:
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
    ix = np.searchsorted(layout.xs, _rounded(results["goal_x"][rows]))
    iy = np.searchsorted(layout.ys, _rounded(results["goal_y"][rows]))
    return rows, iy, ix


def _draw_outcomes(ax: Axes, results: SweepResults, layout: GoalLayout, mask: np.ndarray) -> None:
    from matplotlib.colors import BoundaryNorm, ListedColormap

    names = _outcome_names(results)
    codes = np.array([names.index(o) for o in results.outcomes], dtype=int)
    cmap = ListedColormap([_outcome_color(n) for n in names])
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
    ax.pcolormesh(_edges(layout.xs), _edges(layout.ys), grid, cmap=cmap, norm=norm, edgecolors="white", linewidth=0.3)


def _draw_values(
    ax: Axes,
    results: SweepResults,
    layout: GoalLayout,
    mask: np.ndarray,
    values: np.ndarray,
    norm: object,
    cmap_name: str,
) -> object:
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
    x_edges, y_edges = _edges(layout.xs), _edges(layout.ys)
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
        # The value in each cell: a colour bar gives the range, the number the reading.
        for (a, b), value in np.ndenumerate(grid):
            if math.isfinite(value):
                red, green, blue, _ = cmap(norm(value))  # type: ignore[operator]
                dark = 0.299 * red + 0.587 * green + 0.114 * blue < 0.5
                ax.text(
                    layout.xs[b],
                    layout.ys[a],
                    _short(value),
                    ha="center",
                    va="center",
                    fontsize=6.5,
                    color="white" if dark else "black",
                )
    return mesh


def _short(value: float) -> str:
    """A number in at most 4 characters or so, for a map cell."""
    size = abs(value)
    if size >= 1000:
        return f"{value:.0e}"
    if size >= 10:
        return f"{value:.0f}"
    return f"{value:.1f}" if size >= 1 else f"{value:.2f}"


def _flat_cmap(color: str) -> object:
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
        Patch(color=_outcome_color(name), label=f"{name} ({int(np.count_nonzero(outcomes == name))} runs)")
        for name in _outcome_names(results)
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
    lines = _groups(results, ["r"]) if by_r else [((), np.ones(len(results), dtype=bool))]
    figure = _new_figure(7.5, 4.8)
    ax = figure.subplots()
    colors = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#8c564b", "#e377c2"]
    for i, (key, line_mask) in enumerate(lines):
        shares, lows, highs, labels = [], [], [], []
        for level in levels:
            stats = group_stats(results, line_mask & (results[axis] == level))
            lo, hi = _wilson(stats.converged, stats.runs)
            shares.append(100 * stats.share)
            lows.append(100 * (stats.share - lo))
            highs.append(100 * (hi - stats.share))
            labels.append(f"{stats.converged}/{stats.runs}")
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
    ax.set_xticks(positions)
    ax.set_xticklabels([_value(v) for v in levels])
    if scale == "log":
        ax.set_xscale("log")
        ax.set_xticks(positions)
        ax.set_xticklabels([_value(v) for v in levels])
        ax.minorticks_off()
    span = (max(positions) - min(positions)) or 1.0
    if scale != "log":
        ax.set_xlim(min(positions) - 0.08 * span, max(positions) + 0.18 * span)
    ax.set_ylim(-5, 118)
    ax.set_yticks(range(0, 101, 20))
    label = _axis_label(axis) + (" (equally spaced)" if scale == "ordinal" else "")
    ax.set_xlabel(label, fontsize=10)
    ax.set_ylabel("converged share [%]", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="lower left")
    pooled = [name for name in results.swept if name not in (axis, "r" if by_r else axis)]
    title = f"Converged share against {axis}: {len(results)} runs"
    detail = "labels: converged/runs; bars: 95 % Wilson interval"
    if pooled:
        detail += f"; pooled over {', '.join(pooled)}"
    if (results.outcomes == "error").any():
        detail += f"\n{_raised_line(results)}"
    figure.suptitle(f"{title}\n{detail}", fontsize=10)
    return figure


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
    groups = _groups(results, ["r"])
    stats = [group_stats(results, mask) for _, mask in groups]
    names = [f"r = {key[0]:g}\n(n = {s.runs})" for (key, _), s in zip(groups, stats, strict=True)]
    figure = _new_figure(12.0, 4.6)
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
    for ax, (median, p95), unit, title, digits, what in (
        (ax_time, ("time_median_s", "time_p95_s"), "s", "time to converge (converged runs)", 2, "converged runs"),
        (
            ax_tilt,
            ("tilt_median_deg", "tilt_p95_deg"),
            "deg",
            "final tilt (runs without error)",
            1,
            "runs without error",
        ),
    ):
        medians = [getattr(s, median) for s in stats]
        p95s = [getattr(s, p95) for s in stats]
        width = 0.38
        top = 0.0
        for offset, values, label, color in (
            (-width / 2, medians, "median", MEDIAN_COLOR),
            (width / 2, p95s, "95th percentile", P95_COLOR),
        ):
            heights = [v if math.isfinite(v) else 0.0 for v in values]
            container = ax.bar(x + offset, heights, width=width, color=color, label=label)
            texts = [_fmt(v, digits) if math.isfinite(v) else "" for v in values]
            ax.bar_label(container, labels=texts, fontsize=8, padding=2)
            top = max(top, *heights)
        if any(math.isfinite(v) for v in medians):
            ax.legend(fontsize=8, loc="upper left")
        else:
            ax.text(0.5, 0.5, f"no {what}", transform=ax.transAxes, ha="center", va="center", fontsize=10)
        ax.set_ylim(0, 1.2 * top if top > 0 else 1.0)
        ax.set_ylabel(f"{title.split(' (')[0]} [{unit}]")
        ax.set_title(title, fontsize=10)
    for ax in (ax_share, ax_time, ax_tilt):
        ax.set_xticks(x)
        ax.set_xticklabels(names, fontsize=9)
        ax.set_xlim(-0.6, len(groups) - 0.4)
        ax.grid(True, axis="y", alpha=0.3)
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
        title += f"\n{_raised_line(results)}; a run that raised counts as not converged"
    figure.suptitle(title, fontsize=11)
    return figure


def sweep_figures(results: SweepResults) -> Iterator[tuple[str, Figure]]:
    """Every figure of a sweep, in a fixed order: the workspace maps, success against each swept axis, the summary.

    Yields:
        ``(name, figure)``: ``workspace_status``, ``workspace_time``, ``workspace_tilt``,
        ``workspace_<column>`` per isotropy/condition column, ``success_<axis>`` per
        swept axis (:data:`AXES` order), then ``summary``.
    """
    yield from workspace_figures(results)
    for axis in results.swept:
        yield f"success_{axis}", success_rate_figure(results, axis)
    yield "summary", summary_figure(results)


def save_png(figure: Figure, path: Path) -> Path:
    """Writes ``figure`` as a PNG: to a temporary name first, then renamed, so no half-written file is ever seen."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.partial")
    try:
        figure.savefig(tmp, format="png", dpi=DPI)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    logger.debug("wrote %s", path)
    return path


def plot_sweep(sweep_dir: Path, out_dir: Path | None = None) -> list[Path]:
    """Writes the figures of a sweep's results.csv as PNGs.

    Args:
        sweep_dir: The sweep's folder (``iiwa-mj sweep --out DIR``), or its results.csv.
        out_dir: Where the PNGs go; ``sweep_dir/plots`` if None (created).

    Returns:
        The PNGs written, in :func:`sweep_figures` order.

    Raises:
        InvalidInputError: Naming 'sweep_dir' when results.csv is missing,
            unreadable or holds no rows; naming 'out' when ``out_dir`` cannot be a folder.
    """
    results = load_results(sweep_dir)
    if not len(results):
        raise InvalidInputError("sweep_dir", f"{results.path} holds no rows; {_ACCEPTED} after at least one run")
    out_dir = Path(out_dir) if out_dir is not None else results.path.parent / PLOTS_DIR
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise InvalidInputError(
            "out", f"{out_dir}: cannot make the folder ({err.strerror}); accepted: a folder"
        ) from err
    raised = int(np.count_nonzero(results.outcomes == "error"))
    if raised == len(results):
        logger.warning("every run of %s raised (%d error rows): the figures show errors only", results.path, raised)
    elif raised:
        logger.info("%d of %d runs of %s raised", raised, len(results), results.path)
    written = []
    for name, figure in sweep_figures(results):
        written.append(save_png(figure, out_dir / f"{name}.png"))
    logger.info("wrote %d figures of %s into %s", len(written), results.path, out_dir)
    return written
