"""The recorder: the loop's observer that writes each tick's row and folds the summary."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from iiwa_mj.control.solution import Solution
from iiwa_mj.sim.record import RunRecord
from iiwa_mj.sim.summary import SummaryAccumulator

if TYPE_CHECKING:
    from iiwa_mj.sim.loop import ClosedLoop


RECORD_ROWS: tuple[str, ...] = (
    "t",
    "q",
    "qdot",
    "q_cmd",
    "dq",
    "tip",
    "tip_measured",
    "error",
    "tool_axis",
    "jac_pos",
    "jac_rot",
    "status",
    "osqp_status",
    "iterations",
    "solve_time_s",
    "fixture_excess_m",
    "goal_pos",
    "goal_vel",
    "goal_moving",
)
"""The per-tick fields of :class:`RunRecord`, in its order."""

ORIENTATION_ROW = "orientation_error_deg"
"""The per-tick field a goal with an orientation adds (:attr:`RunRecord.orientation_error_deg`)."""

BLOCK_TICKS = 1024
"""Rows a run that keeps fewer than every tick buffers before folding them into its summary."""

SUMMARY_ONLY = 0
"""``record_every`` of a run that keeps no rows, only its summary."""


class Recorder:
    """Writes each tick's row, keeps the rows its policy asks for, and sums every tick up.

    The policy is ``every``: 1 keeps every tick (the run's whole record, as
    :class:`RunRecord`); k > 1 keeps ticks 0, k, 2k, ...; 0 keeps none, only
    the summary. The rows go into a preallocated block: with every tick kept,
    the block is the whole run; otherwise it is :data:`BLOCK_TICKS` rows, folded
    into the summary as it fills, so memory is bounded by the policy (the rows
    kept) and not by the run's time limit.

    Args:
        every: The policy (above).
        max_ticks: The run's most ticks.
        n: Arm joints.
        step_max: Largest allowed ``|dq|`` per tick [rad], (n,).
        q_lower: Joint lower limits [rad], (n,).
        q_upper: Joint upper limits [rad], (n,).
        block_ticks: Block size when not every tick is kept.
        track_from_s: When the tracking figures of a moving goal start [s].
        radius_m: The fixture's radius [m]: a goal move larger than it in one tick is a jump.
    """

    def __init__(
        self,
        every: int,
        max_ticks: int,
        n: int,
        step_max: np.ndarray,
        q_lower: np.ndarray,
        q_upper: np.ndarray,
        block_ticks: int = BLOCK_TICKS,
        track_from_s: float = 0.0,
        radius_m: float | None = None,
        orientation: bool = False,
    ) -> None:
        self.every = every
        # A goal orientation adds its error's row (and its summary figures); a position goal's rows are as before.
        self._names = (*RECORD_ROWS, ORIENTATION_ROW) if orientation else RECORD_ROWS
        self._size = max_ticks if every == 1 else max(1, min(max_ticks, block_ticks))
        size = self._size
        shapes: dict[str, tuple[tuple[int, ...], type]] = {
            "t": ((size,), float),
            "q": ((size, n), float),
            "qdot": ((size, n), float),
            "q_cmd": ((size, n), float),
            "dq": ((size, n), float),
            "tip": ((size, 3), float),
            "tip_measured": ((size, 3), float),
            "error": ((size,), float),
            "tool_axis": ((size, 3), float),
            "jac_pos": ((size, 3, n), float),
            "jac_rot": ((size, 3, n), float),
            "status": ((size,), np.int8),
            "osqp_status": ((size,), np.int8),
            "iterations": ((size,), np.int32),
            "solve_time_s": ((size,), float),
            "fixture_excess_m": ((size,), float),
            "goal_pos": ((size, 3), float),
            "goal_vel": ((size, 3), float),
            "goal_moving": ((size,), bool),
        }
        if orientation:
            shapes[ORIENTATION_ROW] = ((size,), float)
        self.rows = {name: np.zeros(shape, dtype=dtype) for name, (shape, dtype) in shapes.items()}
        self._turned = np.zeros(size if orientation else 0, dtype=bool)  # the goal orientation jumped (summary only)
        self._bind()
        self._i = 0  # next row of the block
        self._block_start = 0  # tick index of the block's first row
        self._kept: dict[str, list[np.ndarray]] = {name: [] for name in self._names}
        self._restarts: list[int] = []  # the loop's capture restarts (ticks), once it starts
        self.summary = SummaryAccumulator(step_max, q_lower, q_upper, track_from_s, radius_m)

    def start(self, loop: ClosedLoop) -> None:
        """Keeps the loop's list of capture restarts (the loop's observer protocol): read at each fold."""
        self._restarts = loop.capture_restarts

    def tick(self, loop: ClosedLoop, k: int, solution: Solution) -> None:
        """Writes tick ``k``'s row: the measurement it read and what it commanded."""
        meas = loop.meas
        i = self._i
        self._t[i] = loop.data.time
        self._q[i] = meas.q
        self._qdot[i] = meas.qdot
        self._q_cmd[i] = loop.controller.q_cmd
        self._dq[i] = solution.dq
        self._tip[i] = loop.true_tip
        self._tip_measured[i] = meas.tip
        self._error[i] = loop.error
        self._tool_axis[i] = meas.tool_axis
        self._jac_pos[i] = meas.jac_pos
        self._jac_rot[i] = meas.jac_rot
        self._status[i] = solution.status
        self._osqp_status[i] = solution.osqp_code
        self._iterations[i] = solution.iterations
        self._solve_time[i] = solution.solve_time_s
        self._excess[i] = solution.fixture_excess_m
        source = loop.goal
        self._goal_pos[i] = loop.controller.goal
        self._goal_vel[i] = source.velocity
        self._goal_moving[i] = not source.settled
        if self._orientation is not None:
            self._orientation[i] = loop.orientation_error_deg
            self._turned[i] = loop.orientation_jumped
        i += 1
        if i == self._size:
            if self.every != 1:
                self._flush(i)
                i = 0
            else:  # every tick kept, and the run outlasts its first limit (a slowed trajectory): room for more
                self._grow()
        self._i = i

    def _bind(self) -> None:
        """The rows as attributes, for the tick's writes (after they are made or grown)."""
        (
            self._t,
            self._q,
            self._qdot,
            self._q_cmd,
            self._dq,
            self._tip,
            self._tip_measured,
            self._error,
            self._tool_axis,
            self._jac_pos,
            self._jac_rot,
            self._status,
            self._osqp_status,
            self._iterations,
            self._solve_time,
            self._excess,
            self._goal_pos,
            self._goal_vel,
            self._goal_moving,
        ) = (self.rows[name] for name in RECORD_ROWS)
        self._orientation = self.rows.get(ORIENTATION_ROW)

    def _grow(self) -> None:
        """Doubles the rows of a recorder that keeps every tick (a run longer than its first tick limit)."""
        self._size *= 2
        for name in self._names:
            old = self.rows[name]
            grown = np.zeros((self._size, *old.shape[1:]), dtype=old.dtype)
            grown[: len(old)] = old
            self.rows[name] = grown
        if len(self._turned):
            turned = np.zeros(self._size, dtype=bool)
            turned[: len(self._turned)] = self._turned
            self._turned = turned
        self._bind()

    def finish(self, loop: object) -> None:
        """Nothing to do at the end: :meth:`record` is called by the run's owner."""

    def _flush(self, m: int) -> None:
        """Folds the block's first ``m`` rows into the summary and keeps the policy's rows of them."""
        rows = self.rows
        self.summary.fold(*(rows[name][:m] for name in _SUMMARY_ROWS), restarts=self._block_restarts(m))
        if self._orientation is not None:
            self.summary.fold_orientation(self._orientation[:m], rows["error"][:m], self._turned[:m])
        if self.every > 1:
            first = (-self._block_start) % self.every
            for name in self._names:
                self._kept[name].append(rows[name][first : m : self.every].copy())
        self._block_start += m

    def _block_restarts(self, m: int) -> list[int]:
        """The capture restarts among the block's first ``m`` rows, as row indices of the block."""
        start = self._block_start
        return [k - start for k in self._restarts if start <= k < start + m]

    def record(self, **state: object) -> RunRecord | None:
        """The rows kept, with the state after the last tick (``RunRecord``'s other fields); None when none are.

        Folds what is left of the block into the summary: call once, at the end.
        """
        m = self._i
        if self.every == 1:
            rows = {name: self.rows[name][:m].copy() for name in self._names}
            self.summary.fold(*(rows[name] for name in _SUMMARY_ROWS), restarts=self._block_restarts(m))
            if ORIENTATION_ROW in rows:
                self.summary.fold_orientation(rows[ORIENTATION_ROW], rows["error"], self._turned[:m])
            self._i = 0
            return RunRecord(**rows, **state)  # type: ignore[arg-type]
        self._flush(m)
        self._i = 0
        if self.every == SUMMARY_ONLY:
            return None
        kept = {
            name: np.concatenate(self._kept[name]) if self._kept[name] else self.rows[name][:0].copy()
            for name in self._names
        }
        return RunRecord(**kept, **state)  # type: ignore[arg-type]


_SUMMARY_ROWS = (
    "error",
    "tool_axis",
    "q_cmd",
    "dq",
    "status",
    "osqp_status",
    "iterations",
    "fixture_excess_m",
    "t",
    "tip",
    "goal_pos",
    "goal_vel",
    "goal_moving",
)
"""The rows :meth:`SummaryAccumulator.fold` takes, in its order."""
