"""The benchmark's view into the loop: every phase of a tick timed by wrapping the calls a run makes.

The loop's tick is the same with or without timing: :meth:`PhaseClock.instrument`
replaces, on the run's own objects, the sensor's reads, the guard's update,
the controller's build, the solver's update and run and the loop's command
write by wrappers that call the same method and take a ``perf_counter_ns``
stamp beside it.
"""

from __future__ import annotations

import time
from typing import Any, Protocol

import numpy as np

from iiwa_mj.arm.sensor import Sensor
from iiwa_mj.control.collision.guard import CollisionGuard
from iiwa_mj.control.controller import Controller

STAMPS = 8
"""Stamps a tick takes (:class:`PhaseClock`)."""


class Timed(Protocol):
    """What :meth:`PhaseClock.instrument` wraps: a set-up loop's parts (:class:`~iiwa_mj.sim.loop.ClosedLoop`)."""

    sensor: Sensor
    guard: CollisionGuard | None
    controller: Controller | None

    def write_command(self) -> None:
        """Writes the command to the arm's actuators."""


class PhaseClock:
    """Times the phases of every tick (for the benchmark).

    ``stamps`` holds, for the last tick, ``perf_counter_ns`` before the state
    read (0), after it (1), after the Jacobians and the collision rows (2),
    after the build (3), after OSQP's update (4), after its run (5), after the
    command was written (6), and before the build (7: the loop's own checks
    between 2 and 7 are not part of the controller's tick). They gather in a
    list and reach the array once the command is written, outside the times.
    """

    def __init__(self) -> None:
        self.stamps = np.zeros(STAMPS, dtype=np.int64)

    def instrument(self, loop: Timed) -> None:
        """Wraps the loop's per-tick calls with stamps (once the loop is set up, before its first tick)."""
        controller, guard, sensor = loop.controller, loop.guard, loop.sensor
        assert controller is not None, "instrument a loop once it is set up"
        solver = controller.solver
        out = self.stamps
        s = [0] * STAMPS
        clock = time.perf_counter_ns

        # One wrapper a call, of the call's own arity: the stamps are the only work added to the tick.
        read_state, read_jacobians = sensor.read_state, sensor.read_jacobians
        build, update, run, write = controller.build, solver.update, solver.run, loop.write_command

        def timed_read_state(data: Any) -> Any:
            s[0] = clock()
            meas = read_state(data)
            s[1] = clock()
            return meas

        def timed_read_jacobians(data: Any) -> Any:
            meas = read_jacobians(data)
            s[2] = clock()
            return meas

        def timed_build(meas: Any) -> None:
            s[7] = clock()
            build(meas)
            s[3] = clock()

        def timed_update() -> None:
            update()
            s[4] = clock()

        def timed_run() -> None:
            run()
            s[5] = clock()

        def timed_write() -> None:
            write()
            s[6] = clock()
            out[:] = s

        sensor.read_state = timed_read_state  # type: ignore[method-assign]
        if guard is not None:
            update_rows = guard.update

            def timed_update_rows(data: Any, qdot: Any) -> int:
                count = update_rows(data, qdot)
                s[2] = clock()
                return count

            guard.update = timed_update_rows  # type: ignore[method-assign]
        else:
            sensor.read_jacobians = timed_read_jacobians  # type: ignore[method-assign]
        controller.build = timed_build  # type: ignore[method-assign]
        solver.update = timed_update  # type: ignore[method-assign]
        solver.run = timed_run  # type: ignore[method-assign]
        loop.write_command = timed_write  # type: ignore[method-assign]
