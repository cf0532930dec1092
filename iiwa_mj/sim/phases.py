"""The tick's phase stamps: when each part of the last tick began and ended, taken by the loop and the controller.

Every tick takes seven ``perf_counter_ns`` stamps where its parts meet, in
the loop (:class:`~iiwa_mj.sim.loop.ClosedLoop`) and the controller
(:meth:`~iiwa_mj.control.controller.Controller.step`), with or without a
benchmark watching: the calls a run makes are the calls a benchmark times, and
a stamp costs a clock read. A :class:`PhaseClock` handed to the loop is where
it writes them.
"""

from __future__ import annotations

STAMPS = 7
"""Stamps a tick takes (:class:`PhaseClock`)."""


class PhaseClock:
    """The stamps of the last tick (for the benchmark and the soak).

    ``stamps`` holds ``perf_counter_ns`` before the state read (0), after it
    (1), after the Jacobians and the collision rows (2), before the build (3:
    the loop's own checks between 2 and 3 are not part of the controller's
    tick), after it (4), after OSQP's update and run (5) and after the
    command was written (6). OSQP's own calls time themselves
    (``IncrementSolver.update_calls_ns`` and ``solve_calls_ns``).
    """

    def __init__(self) -> None:
        self.stamps = [0] * STAMPS
        """The stamps [ns], written in place each tick (a list: a stamp is one store)."""
