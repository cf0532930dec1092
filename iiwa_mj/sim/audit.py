"""An audit of a run's clearance, apart from the collision rows: every pair of the arm measured every tick.

The rows watch the pairs :func:`~iiwa_mj.control.collision.separation.run_pairs` keeps and measure them
only where the motion bound says they may be near; an audit that read them would check them against
themselves. :class:`ClearanceAudit` is a loop observer (``simulate(..., observers=[audit])``) that measures
every floor, self and obstacle pair (the ones proven apart too) with ``mj_geomDistance`` on the measured
state each tick: what the reach study (``scripts/studies/reach_study.py``) and its tests hold the run to.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import mujoco

from iiwa_mj.control.collision.pairs import default_pairs, obstacle_pairs
from iiwa_mj.control.solution import Solution

if TYPE_CHECKING:  # the loop's type only: the loop imports nothing from here
    from iiwa_mj.sim.loop import ClosedLoop

AUDIT_DISTMAX_M = 0.05
"""The audit's farthest distance measured [m]: a pair farther apart reads this."""


class ClearanceAudit:
    """Every floor, self and obstacle pair measured on the measured state each tick, apart from the rows.

    Keeps the nearest distance per kind (:data:`~iiwa_mj.control.collision.pairs.PAIR_KINDS`) and over all
    [m], with the tick and the pair's label, and the nearest at the first tick (:attr:`first_m`). A kind with
    no pair nearer than ``distmax_m`` reads it. Every pair of the arm (:func:`default_pairs` and
    :func:`obstacle_pairs`: those proven apart and not watched too) at every tick: a check of the rows, not a
    part of them; it costs about 35 us a tick.
    """

    def __init__(self, distmax_m: float = AUDIT_DISTMAX_M) -> None:
        self.distmax_m = distmax_m
        self.minima: dict[str, float] = {}
        self.ticks: dict[str, int] = {}
        self.labels: dict[str, str] = {}
        self.ticks_audited = 0
        self.first_m: float | None = None
        """The nearest pair at the first tick [m] (None before it)."""
        self._pairs: list[tuple[int, int, str, str]] = []

    def start(self, loop: ClosedLoop) -> None:
        arm = loop.arm
        pairs = default_pairs(arm) + obstacle_pairs(arm, arm.obstacle_geoms)
        self._pairs = [(p.geom1, p.geom2, p.kind, p.label(arm.model)) for p in pairs]
        kinds = dict.fromkeys(p.kind for p in pairs)
        self.minima = {kind: self.distmax_m for kind in (*kinds, "all")}
        self.ticks = dict.fromkeys(self.minima, -1)
        self.labels = dict.fromkeys(self.minima, "")

    def tick(self, loop: ClosedLoop, k: int, solution: Solution) -> None:
        model, data, distmax, minima = loop.model, loop.data, self.distmax_m, self.minima
        nearest = distmax
        for geom1, geom2, kind, label in self._pairs:
            d = mujoco.mj_geomDistance(model, data, geom1, geom2, distmax, None)
            nearest = min(nearest, d)
            if d < minima[kind]:
                minima[kind], self.ticks[kind], self.labels[kind] = d, k, label
                if d < minima["all"]:
                    minima["all"], self.ticks["all"], self.labels["all"] = d, k, label
        if self.first_m is None:
            self.first_m = nearest
        self.ticks_audited += 1

    def finish(self, loop: ClosedLoop) -> None:
        pass

    def to_dict(self) -> dict[str, object]:
        """The audit's figures: ``{kind: {"min_m", "tick", "pair"}}`` with ``all`` among the kinds, and ``ticks``."""
        out: dict[str, object] = {
            kind: {"min_m": m, "tick": self.ticks[kind], "pair": self.labels[kind]} for kind, m in self.minima.items()
        }
        out["ticks"] = self.ticks_audited
        return out
