"""The figures of groups of a sweep's rows (:class:`GroupStats`) and :func:`summary_table`, the markdown table a
report quotes.

Time to converge is ``sim_time_s`` of converged runs only; final tilt is
``tilt_deg`` of every run that did not raise. Percentiles are numpy's default
(linear between order statistics). A sweep of trajectories adds a table of
their tracking figures (:func:`tracking_table`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from iiwa_mj.sweep.plots.results import SweepResults, load_results, outcome_names
from iiwa_mj.sweep.spec import PARAMS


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
    counts = {name: int(np.count_nonzero(outcomes == name)) for name in outcome_names(results)}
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


def row_groups(results: SweepResults, names: Sequence[str]) -> list[tuple[tuple[object, ...], np.ndarray]]:
    """The rows of each combination of values of the columns ``names`` (one group of all rows for none)."""
    groups: list[tuple[tuple[object, ...], np.ndarray]] = [((), np.ones(len(results), dtype=bool))]
    for name in names:
        column = results[name]
        groups = [((*key, level), mask & (column == level)) for key, mask in groups for level in results.levels(name)]
    return [(key, mask) for key, mask in groups if mask.any()]


def _unit(name: str) -> str:
    unit = PARAMS.get(name, ("", ""))[1]
    return {"/s": "1/s"}.get(unit, unit).replace("^2", "²")


def axis_label(name: str) -> str:
    """A column's name with its unit, for an axis or a table header: ``r [m²/rad²]``."""
    unit = _unit(name)
    return f"{name} [{unit}]" if unit else name


def level_text(level: object) -> str:
    """A value of an axis as text: a float in its shortest form (``%g``)."""
    return f"{level:g}" if isinstance(level, float) else str(level)


def fixed_text(value: float, digits: int) -> str:
    """A number with ``digits`` decimals, or a dash where it is NaN (no runs to take it from)."""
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
    outcomes = outcome_names(results)
    lines = [
        f"Sweep {results.path.parent.name or results.path}: {len(results)} runs. Time to converge: sim_time_s of "
        "converged runs; tilt: tilt_deg at the end of runs that did not raise; p95: 95th percentile.",
    ]
    others = [name for name in results.swept if name != "r"]
    for axis in [None, *others]:
        names = ["r"] if axis is None else [axis, "r"] if "r" in results.swept else [axis]
        lines += ["", f"By {' and '.join(names)}:", ""]
        header = [
            *(axis_label(n) for n in names),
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
        for key, mask in row_groups(results, names):
            stats = group_stats(results, mask)
            cells = [
                *(level_text(v) for v in key),
                str(stats.runs),
                f"{100 * stats.share:.1f} % ({stats.converged}/{stats.runs})",
                fixed_text(stats.time_median_s, 2),
                fixed_text(stats.time_p95_s, 2),
                fixed_text(stats.tilt_median_deg, 1),
                fixed_text(stats.tilt_p95_deg, 1),
                *(str(stats.counts[o]) for o in outcomes),
            ]
            lines.append("| " + " | ".join(cells) + " |")
    if "tracking_rms_m" in results:
        lines += ["", *tracking_table(results)]
    return "\n".join(lines) + "\n"


TRACKING_HEADER = (
    "runs",
    "converged",
    "RMS median [mm]",
    "RMS max [mm]",
    "p95 max [mm]",
    "max [mm]",
    "ticks outside",
    "slowest clock",
    "delay max [s]",
)
"""The columns of :func:`tracking_table` after the group's values."""


def tracking_table(results: SweepResults) -> list[str]:
    """The tracking figures of a sweep of trajectories, per trajectory, path speed and (when swept) r.

    Over the runs of each group that did not raise: the median and the largest tracking RMS error, the
    largest 95th percentile and the largest error (``tracking_*_m``, in mm), the ticks outside the tube
    summed, the slowest time scale of the trajectory's clock and the longest delay it took.

    Returns:
        Markdown lines: a heading line and a table.
    """
    names = ["trajectory", "path_speed", *(["r"] if "r" in results.swept else [])]
    lines = [f"Tracking, by {' and '.join(names)}:", ""]
    lines.append("| " + " | ".join(["trajectory", "path_speed [m/s]", *names[2:], *TRACKING_HEADER]) + " |")
    lines.append("|" + "|".join("---:" for _ in range(len(names) + len(TRACKING_HEADER))) + "|")
    # Grouped by hand: a waypoint file's rows have no path speed (NaN), which row_groups' levels leave out.
    keys = [tuple(results[n][i].item() for n in names) for i in range(len(results))]
    keys = [tuple("" if isinstance(v, float) and math.isnan(v) else v for v in key) for key in keys]
    for key in sorted(set(keys), key=lambda k: tuple((isinstance(v, str), v) for v in k)):
        mask = np.array([k == key for k in keys], dtype=bool)
        ran = mask & (results.outcomes != "error")

        def figure(column: str, reduce: str, scale: float = 1.0, digits: int = 2, ran: np.ndarray = ran) -> str:
            values = results[column][ran]
            values = values[np.isfinite(values)]
            value = getattr(np, reduce)(values) * scale if len(values) else math.nan
            return fixed_text(float(value), digits)

        cells = [
            *(level_text(v) for v in key),
            str(int(np.count_nonzero(mask))),
            str(int(np.count_nonzero(results.outcomes[mask] == "converged"))),
            figure("tracking_rms_m", "median", 1000.0),
            figure("tracking_rms_m", "max", 1000.0),
            figure("tracking_p95_m", "max", 1000.0),
            figure("tracking_max_m", "max", 1000.0),
            figure("tracking_outside_ticks", "sum", digits=0),
            figure("time_scale_min", "min", digits=3),
            figure("time_delay_s", "max", digits=3),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return lines
