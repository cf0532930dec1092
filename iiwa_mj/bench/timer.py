"""The benchmark's observer of the closed loop: each tick's phases from the loop's stamps, and the floor timed beside.

:class:`TickTimer` rides a :class:`~iiwa_mj.sim.loop.ClosedLoop` as one of
its observers. After each tick it reads the loop's
phase stamps (``ClosedLoop.stamps``, :mod:`iiwa_mj.sim.phases`) into per-phase durations, times
what no tick can avoid (``mj_jacSite`` again into scratch buffers, the
collision rows' distance queries alone, forward kinematics for the peer's
like-for-like), and keeps the measured joint angles and goals that a peer
replays. Its own work falls between two ticks' phases, in none of them.
"""

from __future__ import annotations

import gc
import time
from collections.abc import Callable

import mujoco
import numpy as np

from iiwa_mj.control.solution import Solution, TickStatus
from iiwa_mj.sim.loop import ClosedLoop

PHASES: tuple[str, ...] = ("measure", "jacobian", "build", "solve", "check_command", "physics", "record")
TICK_PHASES: tuple[str, ...] = PHASES[:5]
PEER_STRETCH_TICKS = 250
"""With a peer, it replays each stretch of this many of our timed ticks right
after our loop ran it, so that the host's changes of speed (this project's VM
runs in fast and slow spells) meet both sides of the ratio alike."""

StretchFn = Callable[[np.ndarray, np.ndarray], None]
"""Called with the measured joint angles (k, n) and goals (k, 3) of a stretch of timed ticks."""


class TickTimer:
    """The benchmark's observer: reads the loop's phase stamps each tick and times the floor beside them.

    Its arrays hold one column (or row) per timed tick, in nanoseconds where
    they are integers: ``times`` (one row per :data:`PHASES` entry),
    ``jac_alone``, ``dist_alone``, ``osqp_calls`` (the wall time inside OSQP's
    update and solve calls), ``fk_alone``; OSQP's own timers [us] in
    ``osqp_internal``, its ``iterations``, the distance rows set
    (``rows_set``), and the measured ``q_rows`` and ``goal_rows`` a peer replays.

    Args:
        warmup: Untimed ticks first.
        ticks: Timed ticks after them.
        n: Arm joints.
        after_stretch: Called with each :data:`PEER_STRETCH_TICKS` timed ticks'
            rows as soon as they are timed, outside every timing; or None.
    """

    def __init__(
        self,
        warmup: int,
        ticks: int,
        n: int,
        after_stretch: StretchFn | None,
    ) -> None:
        self._stamps: list[int] = []  # the loop's (start)
        self._warmup = warmup
        self.ticks = ticks
        self.times = np.zeros((len(PHASES), ticks), dtype=np.int64)
        self.jac_alone = np.zeros(ticks, dtype=np.int64)
        self.dist_alone = np.zeros(ticks, dtype=np.int64)
        self.osqp_calls = np.zeros(ticks, dtype=np.int64)
        self.fk_alone = np.zeros(ticks, dtype=np.int64)
        self.osqp_internal = np.zeros(ticks)
        self.iterations = np.zeros(ticks)
        self.rows_set = np.zeros(ticks)
        self.q_rows = np.zeros((ticks, n))
        self.goal_rows = np.zeros((ticks, 3))
        self.holds = 0
        self.outside_ns = 0  # time spent in after_stretch
        self.wall_start = 0
        self.wall_end = 0
        self._after = after_stretch
        self._last_end = 0

    def start(self, loop: ClosedLoop) -> None:
        self._stamps = loop.stamps
        self._model = loop.model
        self._data = loop.data
        self._site = loop.arm.tip_site_id
        self._jacp = np.zeros((3, loop.model.nv))
        self._jacr = np.zeros((3, loop.model.nv))
        self._fk_data = mujoco.MjData(loop.model)
        controller = loop.controller
        if controller is None:
            raise RuntimeError("the loop started its observers before its controller")
        self._controller = controller
        self._solver = controller.solver
        self._goal = controller.goal
        self._rows = loop.guard.rows if loop.guard is not None else None
        gc.collect()

    def tick(self, loop: ClosedLoop, k: int, solution: Solution) -> None:
        clock = time.perf_counter_ns
        t_record = clock()
        s = self._stamps
        warmup = self._warmup
        if k == warmup:
            self.wall_start = int(s[0])
        elif k > warmup:  # the physics between the last tick's end and this tick's measurement
            self.times[5, k - warmup - 1] = s[0] - self._last_end
        if k >= warmup:
            i = k - warmup
            self.times[:5, i] = (s[1] - s[0], s[2] - s[1], s[4] - s[3], s[5] - s[4], s[6] - s[5])
            self.times[6, i] = t_record - s[6]  # the other observers: the record
            j0 = clock()
            mujoco.mj_jacSite(self._model, self._data, self._jacp, self._jacr, self._site)
            self.jac_alone[i] = clock() - j0
            if self._rows is not None:
                d0 = clock()
                self._rows.queries_alone(self._data)
                self.dist_alone[i] = clock() - d0
            self.osqp_calls[i] = self._solver.update_calls_ns + self._solver.solve_calls_ns
            self._fk_data.qpos[:] = self._data.qpos
            f0 = clock()
            mujoco.mj_kinematics(self._model, self._fk_data)
            mujoco.mj_comPos(self._model, self._fk_data)
            self.fk_alone[i] = clock() - f0
            self.osqp_internal[i] = self._solver.osqp_time_s * 1e6
            self.iterations[i] = solution.iterations
            if self._rows is not None:
                self.rows_set[i] = self._controller.problem.distance_count
            meas = loop.meas
            if meas is None:
                raise RuntimeError("the loop ran a tick without a measurement")
            self.q_rows[i] = meas.q
            self.goal_rows[i] = self._goal
            if self._after is not None and ((i + 1) % PEER_STRETCH_TICKS == 0 or i + 1 == self.ticks):
                h0 = clock()
                first = i - i % PEER_STRETCH_TICKS
                self._after(self.q_rows[first : i + 1], self.goal_rows[first : i + 1])
                self.outside_ns += clock() - h0
            self.holds += solution.status != TickStatus.SOLVED
        self._last_end = clock()

    def finish(self, loop: ClosedLoop) -> None:
        self.wall_end = time.perf_counter_ns()
        if self.ticks:  # the last tick's physics: its steps and the final measurement's mj_step1
            self.times[5, self.ticks - 1] = self.wall_end - self._last_end
