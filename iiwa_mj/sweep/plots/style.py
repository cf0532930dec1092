"""The look every sweep figure shares: fixed outcome colours, a bare Agg figure, the line naming runs that raised.

matplotlib is imported inside the functions that draw, so that reading a table
or its summary costs no matplotlib import; figures are bare ``Figure`` objects
on their own Agg canvas (no pyplot, no display).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from iiwa_mj.sweep.plots.results import SweepResults

if TYPE_CHECKING:
    from matplotlib.figure import Figure

DPI = 120

OUTCOME_COLORS: dict[str, str] = {
    "converged": "#1a9850",
    "time_limit": "#fdae61",
    "blocked": "#4575b4",
    "joint_limits": "#d73027",
    "local_minimum": "#fc8d59",
    "no_path": "#91bfdb",
    "unreachable": "#7b3294",
    "stopped": "#969696",
    "error": "#252525",
}
"""Fixed colours of the outcomes, the same in every figure."""

OTHER_OUTCOME_COLOR = "#80cdc1"
"""The colour of a status this module does not know (a status added later)."""

NO_VALUE_COLOR = "#d9d9d9"
"""Cells and points with runs but no value (no converged run for a time, only errors for a tilt)."""

MARKER_EDGE = "#606060"
"""Outline of scattered points: a pale colour of a map still shows on white."""

MEDIAN_COLOR = "#4c72b0"
P95_COLOR = "#dd8452"
"""The bars of medians and of 95th percentiles."""


def new_figure(width_in: float, height_in: float) -> Figure:
    """A bare figure of that size [in] on its own Agg canvas, laid out by constrained layout."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    # Constrained layout keeps titles, colour bars and legends apart whatever the panel count.
    figure = Figure(figsize=(width_in, height_in), dpi=DPI, layout="constrained")
    FigureCanvasAgg(figure)
    return figure


def outcome_color(name: str) -> str:
    """The fixed colour of an outcome (:data:`OUTCOME_COLORS`; :data:`OTHER_OUTCOME_COLOR` for another)."""
    return OUTCOME_COLORS.get(name, OTHER_OUTCOME_COLOR)


def raised_line(results: SweepResults) -> str:
    """What the error rows say: how many, and the first error (the journal and results.csv hold all)."""
    rows = np.flatnonzero(results.outcomes == "error")
    first = f"{results['error_kind'][rows[0]]}: {results['error'][rows[0]]}" if "error" in results else "no message"
    first = first if len(first) <= 70 else first[:67] + "..."
    if len(rows) == len(results):
        return f"every run raised ({len(rows)} error rows), e.g. {first}"
    return f"{len(rows)} runs raised (outcome 'error'), e.g. {first}"
