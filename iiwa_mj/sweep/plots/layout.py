"""Where a sweep's goals lie (:class:`GoalLayout`): on a grid or scattered, and the slices of goal height that
the workspace maps draw as their rows.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from iiwa_mj.sweep.plots.results import SweepResults

MAX_SLICES = 6
"""Most goal heights (or values of r) drawn as map rows (columns); more are thinned evenly."""

SCATTER_SLICES = 3
"""Height bands (equal counts of goals) of goals that are not on a grid."""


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


def rounded(values: np.ndarray) -> np.ndarray:
    """Goal coordinates rounded to 1e-9 m, so that equal grid points compare equal."""
    return np.round(values, 9)  # grid points are linspace floats: equal goals are equal to the last bits


def goal_layout(results: SweepResults) -> GoalLayout:
    """Whether the goals form a grid, and the slices through it that the maps draw."""
    x, y, z = (rounded(results[f"goal_{a}"]) for a in "xyz")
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


def edges(values: np.ndarray) -> np.ndarray:
    """Cell edges around sorted grid values: halfway between neighbours, half a step beyond the ends."""
    if len(values) == 1:
        return np.array([values[0] - 0.05, values[0] + 0.05])
    mids = (values[1:] + values[:-1]) / 2
    return np.concatenate([[2 * values[0] - mids[0]], mids, [2 * values[-1] - mids[-1]]])
