"""The tick's phase stamps: when each part of the last tick began and ended, taken by the loop and the controller.

Every tick takes seven ``perf_counter_ns`` stamps where its parts meet, in
the loop (:class:`~iiwa_mj.sim.loop.ClosedLoop`) and the controller
(:meth:`~iiwa_mj.control.controller.Controller.step`), with or without a
benchmark watching: the calls a run makes are the calls a benchmark times, and
a stamp costs a clock read. They go to the loop's list ``ClosedLoop.stamps``
(a list: a stamp is one store), rewritten in place each tick, which an
observer reads after each tick (the benchmark's ``TickTimer``, the soak's
checks):

0. before the state read;
1. after it;
2. after the Jacobians and the collision rows;
3. before the build (the loop's own checks between 2 and 3 are not part of
   the controller's tick);
4. after it;
5. after OSQP's update and run (on a transfer's tick, with no QP, 3 to 5
   are one stamp);
6. after the command was written.

OSQP's own calls time themselves (``IncrementSolver.update_calls_ns`` and
``solve_calls_ns``).
"""

from __future__ import annotations

STAMPS = 7
"""Stamps a tick takes (module docstring)."""
