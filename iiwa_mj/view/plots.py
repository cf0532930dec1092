"""Figures of a run (matplotlib, Agg, no display): errors and manipulability over ticks, final ellipsoids."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter
from mpl_toolkits.mplot3d import Axes3D

from iiwa_mj.control.fixture import CAPTURE_RADIUS_M
from iiwa_mj.control.orientation import CONE_RADIUS_DEG, DEFAULT_ORIENTATION_TOLERANCE_DEG
from iiwa_mj.sim.record import RunRecord
from iiwa_mj.view.metrics import Manipulability, RunMetrics

logger = logging.getLogger(__name__)

LINEAR_COLOR = "#2660f2"
ANGULAR_COLOR = "#f28c1a"
GOAL_COLOR = "#d91a1a"
DPI = 100


def _new_figure(width_in: float, height_in: float) -> Figure:
    # A bare Figure with its own Agg canvas: no pyplot, so no global backend
    # switch and no figure left open in a registry. Fixed margins rather than
    # constrained layout, which costs a third of the figure's time.
    figure = Figure(figsize=(width_in, height_in), dpi=DPI)
    FigureCanvasAgg(figure)
    return figure


# Labels are plain text: mathtext would parse each one with pyparsing, which
# cost a quarter of a second a figure.


def _plain(value: float, _position: object = None) -> str:
    return f"{value:g}"


def minor_log_label(ax: Axes, value: float) -> str:
    """The label of a minor tick at ``value`` on the log y axis ``ax``: its value within a decade, else none."""
    low, high = ax.get_ylim()
    return _plain(value) if high < 10.0 * low else ""


def goal_motion(record: RunRecord) -> tuple[list[tuple[int, int]], np.ndarray]:
    """When the goal moved: the spans of ticks it moved over and the ticks it jumped at.

    Returns:
        ``(first, last)`` of each run of ticks whose ``goal_moving`` is set,
        and the ticks, outside them, at which ``goal_pos`` differs from the
        tick before (a live goal set anew), (k,). Both empty for a fixed goal.
    """
    moving = np.asarray(record.goal_moving, dtype=bool)
    edges = np.flatnonzero(np.diff(np.concatenate([[False], moving, [False]]).astype(np.int8)))
    spans = [(int(start), int(stop) - 1) for start, stop in zip(edges[::2], edges[1::2], strict=True)]
    changed = np.flatnonzero(np.any(record.goal_pos[1:] != record.goal_pos[:-1], axis=1)) + 1
    return spans, changed[~moving[changed] & ~moving[changed - 1]]


def _mark_goal_motion(axes: Sequence[Axes], spans: list[tuple[int, int]], jumps: np.ndarray) -> None:
    """Shades the ticks the goal moved over and marks its jumps on every axis, labelled on the first."""
    for i, ax in enumerate(axes):
        for k, (first, last) in enumerate(spans):
            label = "goal moving" if i == 0 and k == 0 else None
            ax.axvspan(first, last, color=GOAL_COLOR, alpha=0.08, lw=0, label=label)
        for k, tick in enumerate(jumps):
            ax.axvline(tick, color=GOAL_COLOR, ls=":", lw=1, label="goal set" if i == 0 and k == 0 else None)


def orientation_errors_deg(record: RunRecord) -> np.ndarray | None:
    """The record's orientation error at each tick [deg], (N,), or None for a run with no orientation goal."""
    values = getattr(record, "orientation_error_deg", None)
    return None if values is None else np.asarray(values, dtype=float)


def metrics_figure(
    record: RunRecord,
    metrics: RunMetrics,
    title: str = "",
    orientation_tolerance_deg: float = DEFAULT_ORIENTATION_TOLERANCE_DEG,
) -> Figure:
    """Distance error (log axis), isotropy and condition number against tick, linear and angular.

    The error is the tip's distance to the goal of each tick. A run with an
    orientation goal (a record with ``orientation_error_deg``) has a second
    panel under it: the orientation error [deg] (log axis), with the
    tolerance and the orientation fixture's 1 degree cone. Where the goal
    moved (:func:`goal_motion`) the ticks it moved over are shaded on every
    axis and the ticks it was set anew marked; a fixed goal's figure has neither.

    Args:
        record: The run.
        metrics: Its per-tick metrics (:func:`iiwa_mj.view.metrics.run_metrics`).
        title: Figure title (the scenario's name, say).
        orientation_tolerance_deg: The run's orientation tolerance [deg], drawn
            on the orientation panel (none for a position goal).

    Returns:
        The figure (save it with ``savefig``).
    """
    orientation_deg = orientation_errors_deg(record)
    if orientation_deg is None:
        figure = _new_figure(7.0, 7.5)
        figure.subplots_adjust(left=0.12, right=0.97, top=0.94, bottom=0.07, hspace=0.1)
        ax_err, ax_iso, ax_cond = figure.subplots(3, 1, sharex=True)
        panels = (ax_err, ax_iso, ax_cond)
    else:
        # The same margins in inches as the three panels' figure, 2 in more for the fourth.
        figure = _new_figure(7.0, 9.5)
        figure.subplots_adjust(left=0.12, right=0.97, top=1.0 - 0.45 / 9.5, bottom=0.525 / 9.5, hspace=0.1)
        ax_err, ax_rot, ax_iso, ax_cond = figure.subplots(4, 1, sharex=True)
        panels = (ax_err, ax_rot, ax_iso, ax_cond)
    ticks = np.arange(record.ticks + 1)
    errors_mm = np.maximum(record.errors_with_final() * 1e3, 1e-6)
    spans, jumps = goal_motion(record)
    moved = bool(spans) or jumps.size > 0
    ax_err.semilogy(ticks, errors_mm, color="k", lw=1.2, label="tip error to the moving goal" if moved else "tip error")
    ax_err.axhline(CAPTURE_RADIUS_M * 1e3, color="tab:green", ls="--", lw=1, label="3 mm")
    if moved:
        _mark_goal_motion(panels, spans, jumps)
    _plain_log_axis(ax_err)
    ax_err.set_ylabel("distance error [mm]")
    ax_err.legend(loc="upper right", fontsize=8)
    ax_err.grid(True, which="both", alpha=0.3)
    if orientation_deg is not None:
        _draw_orientation_error(ax_rot, orientation_deg, orientation_tolerance_deg)

    tick_rows = np.arange(record.ticks)
    for ax, field, label in (
        (ax_iso, "isotropy", "isotropy √(λmax/λmin)"),
        (ax_cond, "condition_number", "condition number λmax/λmin"),
    ):
        ax.plot(tick_rows, getattr(metrics.linear, field), color=LINEAR_COLOR, lw=1.2, label="linear (Jp)")
        ax.plot(tick_rows, getattr(metrics.angular, field), color=ANGULAR_COLOR, lw=1.2, label="angular (Jr)")
        ax.set_ylabel(label)
        ax.legend(loc="upper right", fontsize=8)
        ax.grid(True, alpha=0.3)
    ax_cond.set_xlabel("control tick")
    if title:
        figure.suptitle(title)
    return figure


def _plain_log_axis(ax: Axes) -> None:
    """Labels the log y axis ``ax`` with decades as plain numbers (0.1, 1, 10), minor ticks only within a decade.

    The log axis's default labels are mathtext, which cost a fifth of the figure.
    """
    ax.yaxis.set_major_formatter(FuncFormatter(_plain))
    ax.yaxis.set_minor_formatter(FuncFormatter(lambda value, _: minor_log_label(ax, value)))


def _draw_orientation_error(ax: Axes, errors_deg: np.ndarray, tolerance_deg: float) -> None:
    """The orientation error [deg] of each tick on the log axis ``ax``, with the tolerance and the 1 degree cone."""
    ax.semilogy(np.arange(len(errors_deg)), np.maximum(errors_deg, 1e-6), color="k", lw=1.2, label="orientation error")
    ax.axhline(CONE_RADIUS_DEG, color="tab:green", ls="--", lw=1, label=f"{CONE_RADIUS_DEG:g}° cone")
    ax.axhline(tolerance_deg, color="tab:purple", ls=":", lw=1.2, label=f"{tolerance_deg:g}° tolerance")
    _plain_log_axis(ax)
    ax.set_ylabel("orientation error [deg]")
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(True, which="both", alpha=0.3)


def _ellipsoid_surface(m: Manipulability, resolution: int = 20) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    u = np.linspace(0.0, 2.0 * np.pi, resolution)
    v = np.linspace(0.0, np.pi, resolution // 2)
    sphere = np.stack(
        [np.outer(np.cos(u), np.sin(v)), np.outer(np.sin(u), np.sin(v)), np.outer(np.ones_like(u), np.cos(v))]
    )
    # Point on the unit sphere -> axes @ diag(semi_axes) @ point.
    points = np.einsum("ij,j,jkl->ikl", m.axes, m.semi_axes, sphere)
    return points[0], points[1], points[2]


def _draw_ellipsoid(ax: Axes3D, m: Manipulability, color: str, name: str, unit: str) -> None:
    x, y, z = _ellipsoid_surface(m)
    ax.plot_surface(x, y, z, color=color, alpha=0.35, linewidth=0.3, edgecolor=color, shade=True)
    for k in range(3):
        tip = m.axes[:, k] * m.semi_axes[k]
        ax.plot(*np.stack([-tip, tip], axis=1), color="k", lw=1.2)
    reach = max(float(m.semi_axes[0]), 1e-9) * 1.1
    for setter in (ax.set_xlim, ax.set_ylim, ax.set_zlim):
        setter(-reach, reach)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel(f"x [{unit}]")
    ax.set_ylabel(f"y [{unit}]")
    ax.set_zlabel(f"z [{unit}]")
    lengths = ", ".join(f"{s:.3g}" for s in m.semi_axes)
    cond = "inf" if not np.isfinite(m.condition_number) else f"{m.condition_number:.3g}"
    ax.set_title(f"{name}\nsemi-axes {lengths} {unit}\ncondition {cond}, volume {m.volume:.3g}", fontsize=9)


def ellipsoids_figure(linear: Manipulability, angular: Manipulability, title: str = "") -> Figure:
    """The angular and linear manipulability ellipsoids as 3-D surfaces, world axes, centred at 0.

    Each ellipsoid is ``{J dq : |dq| <= 1 rad}``: axes the eigenvectors of
    ``J J^T``, semi-axes the square roots of its eigenvalues, with its axes
    drawn as black lines.

    Args:
        linear: Manipulability of ``Jp`` [m/rad].
        angular: Manipulability of ``Jr`` [rad/rad].
        title: Figure title.

    Returns:
        The figure.
    """
    figure = _new_figure(10.0, 5.0)
    figure.subplots_adjust(left=0.0, right=0.95, top=0.82, bottom=0.04, wspace=0.15)
    ax_ang = figure.add_subplot(1, 2, 1, projection="3d")
    ax_lin = figure.add_subplot(1, 2, 2, projection="3d")
    _draw_ellipsoid(ax_ang, angular, ANGULAR_COLOR, "angular ellipsoid (Jr)", "rad/rad")
    _draw_ellipsoid(ax_lin, linear, LINEAR_COLOR, "linear ellipsoid (Jp)", "m/rad")
    if title:
        figure.suptitle(title)
    return figure


def save_figure(figure: Figure, path: Path) -> Path:
    """Writes ``figure`` as a PNG to ``path`` and returns the path."""
    path = Path(path)
    figure.savefig(path, dpi=DPI)
    logger.debug("wrote %s", path)
    return path


def save_metrics_png(
    path: Path,
    record: RunRecord,
    metrics: RunMetrics,
    title: str = "",
    orientation_tolerance_deg: float = DEFAULT_ORIENTATION_TOLERANCE_DEG,
) -> Path:
    """Writes :func:`metrics_figure` to ``path`` (``metrics.png``)."""
    return save_figure(metrics_figure(record, metrics, title, orientation_tolerance_deg), path)


def save_ellipsoids_png(path: Path, linear: Manipulability, angular: Manipulability, title: str = "") -> Path:
    """Writes :func:`ellipsoids_figure` to ``path`` (``ellipsoids_final.png``)."""
    return save_figure(ellipsoids_figure(linear, angular, title), path)
