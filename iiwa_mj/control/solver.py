"""OSQP for the increment problem's two stages: set up once, updated in place, every answer checked.

A tick solves stage 1 (the tip: the "free" QP, and the full QP with the
fixture's faces and the distance rows only when the free answer breaks one),
checks its answer, and then, where the problem asks for it (``r > 0``, or a
joint past the posture band), solves stage 2 with the tip step fixed to stage
1's answer and checks that answer too: solved, finite, inside the box, the
same tip step to ``TIP_STEP_TOLERANCE_M``, no fixture face or distance row
broken more than stage 1's. A stage-2 answer that fails a check is never
commanded: stage 1's is. A tick whose stage 1 needed the full QP skips stage
2, so that no tick solves more than two QPs; a goal orientation's stage 2
(:mod:`iiwa_mj.control.blocks.pose`) runs there too, the orientation driven
every tick.
"""

from __future__ import annotations

import functools
import logging
import math
from typing import Any, NamedTuple

import numpy as np
import osqp

from iiwa_mj.control.blocks.faces import OFF
from iiwa_mj.control.osqp_instance import OSQP_SETTINGS, OsqpInstance
from iiwa_mj.control.problem import IncrementProblem
from iiwa_mj.control.solution import (
    DISTANCE_TOLERANCE_M,
    FIXTURE_TOLERANCE_M,
    LIMIT_TOLERANCE_RAD,
    OSQP_STATUS_TEXT,
    TIP_STEP_TOLERANCE_M,
    AnswerFault,
    RawAnswer,
    Secondary,
    Solution,
    TickStatus,
)

logger = logging.getLogger(__name__)

POSE_STAGE_MAX_ITER = 500
"""OSQP's iteration limit for a goal orientation's stage 2 (:mod:`iiwa_mj.control.blocks.pose`): where the
orientation cannot be had (a joint on its limit, an orientation out of reach) its QP is degenerate and OSQP ran
to 4000 iterations, a millisecond, tick after tick; an answer not solved by 500 is refused (stage 1's is
commanded) and the next tick starts from its iterate. The median pose tick takes some 25."""

_SOLVED = osqp.SolverStatus.OSQP_SOLVED
_SOLVED_TICK = TickStatus.SOLVED
_SKIPPED, _COMMANDED, _REJECTED = Secondary.SKIPPED, Secondary.COMMANDED, Secondary.REJECTED
_SOLVED_CODE = int(_SOLVED)
# A Solution from all its fields at once: what NamedTuple's own __new__ does, without its Python frame (once a tick).
_new_solution = functools.partial(tuple.__new__, Solution)
_isfinite = math.isfinite


class _Answer(NamedTuple):
    """The last run's answer before its check: what :meth:`IncrementSolver.check` reads."""

    status_val: int
    x: np.ndarray
    z: np.ndarray  # x's joint step, a view
    iterations: int
    solve_time_s: float
    face_excess: float  # the free answer's worst face [units of f], where faces_checked
    faces_checked: bool
    dist_excess: float  # the free answer's worst distance row [units of f]; NaN: not measured on this answer
    full_ran: bool


_new_answer = functools.partial(tuple.__new__, _Answer)  # likewise, for the answer a run leaves to its check


class IncrementSolver:
    """The OSQP instances of a whole run, fed by an :class:`IncrementProblem`, and the checks of their answers.

    The problem must have been built once before construction: its first QP
    fixes the sparsity pattern that every later tick updates in place. Up to
    three instances: the free QP (solved every tick), the full QP (with a
    fixture or distance rows: solved only when the free answer breaks one of
    its rows; an answer that satisfies rows left out is also the answer with
    them in) and stage 2 (with the axis or posture term).

    A held answer (see :meth:`check`) also restarts OSQP: its warm start goes
    back to zero and its step size ``rho`` to the setting's, so that an answer
    full of NaN (from a NaN in the data, say) does not poison every later tick.

    Args:
        problem: The problem whose buffers are read at each solve.
        settings: Overrides of :data:`~iiwa_mj.control.osqp_instance.OSQP_SETTINGS`.
        fault: For tests: a replacement of each raw answer of stage 1
            (:data:`~iiwa_mj.control.solution.AnswerFault`), applied after OSQP
            runs and before the answer is checked. None (the default) leaves
            :meth:`run` exactly as it is.
        secondary_fault: For tests: the same for stage 2's raw answers.

    Raises:
        SolverError: If OSQP rejects the problem at setup.
    """

    def __init__(
        self,
        problem: IncrementProblem,
        settings: dict[str, object] | None = None,
        fault: AnswerFault | None = None,
        secondary_fault: AnswerFault | None = None,
    ) -> None:
        self.problem = p = problem
        self.settings = {**OSQP_SETTINGS, **(settings or {})}
        self._free = OsqpInstance(
            p.P_matrix(free=True), p.free_c, p.A_matrix(free=True), p.free_lower, p.free_upper, self.settings
        )
        self._full = (
            OsqpInstance(p.P_matrix(), p.c, p.A_matrix(), p.lower, p.upper, self.settings) if p.has_full else None
        )
        sec_settings = self.settings
        if p.stage2.has_orientation and settings is None:
            sec_settings = {**self.settings, "max_iter": POSE_STAGE_MAX_ITER}
        self._sec = (
            OsqpInstance(
                p.secondary_P_matrix(), p.sec_c, p.secondary_A_matrix(), p.sec_lower, p.sec_upper, sec_settings
            )
            if p.has_secondary
            else None
        )
        # Each instance's data, views made once: (P's data or None when P is constant, A's data, c, l, u).
        self._free_data = (None, p.free_A_data, p.free_c, p.free_lower, p.free_upper)
        self._full_data = (None, p.A_data, p.c, p.lower, p.upper)
        # P2 changes every tick (alpha's entry, the axis term, the posture weights); free and full P do not.
        self._sec_data = (p.sec_P_data, p.sec_A_data, p.sec_c, p.sec_lower, p.sec_upper)
        self._fault, self._secondary_fault = fault, secondary_fault
        self._init_checks(p)
        self._init_figures(p)
        if fault is not None:
            # An instance attribute: the default path keeps the plain method.
            self.run = self._run_with_fault  # type: ignore[method-assign]

    def _init_checks(self, p: IncrementProblem) -> None:
        """The tolerances in the units of ``z`` and ``f``, and the views the checks read."""
        n = self._n = p.n
        self._distance = p.distance
        self._box = p.box
        self._faces = p.faces
        self._stage2 = p.stage2
        self._f = p.fixture_scale
        # One tolerance in z for every joint: the strictest (fastest joint's).
        self._tol_z = float(np.min(LIMIT_TOLERANCE_RAD / p.scale))
        self._least_margin = -self._tol_z
        self._face_tol = FIXTURE_TOLERANCE_M / p.fixture_scale
        self._dist_tol = DISTANCE_TOLERANCE_M / p.fixture_scale
        self._step_tol = TIP_STEP_TOLERANCE_M / p.fixture_scale
        self._lower_z, self._upper_z = p.lower[:n], p.upper[:n]  # views: the joint box in z
        self._sec_lower_z, self._sec_upper_z = p.sec_lower[:n], p.sec_upper[:n]  # stage 2's (the same box)
        self._scale = p.scale
        self._step_z = np.zeros(3)
        self._tip_step = p.tip_step  # bound once: it runs every stage-2 tick
        self._zero = np.zeros(n)
        self._zero.setflags(write=False)

    def _init_figures(self, p: IncrementProblem) -> None:
        """The last run's state and the counters the benchmark and the summaries read."""
        x = np.zeros(p.nx)
        self._answer = _Answer(int(osqp.SolverStatus.OSQP_UNSOLVED), x, x[: p.n], 0, 0.0, 0.0, False, -math.inf, False)
        self._info_free: Any = None
        self._info_full: Any = None
        self._sec_dist_excess = -math.inf  # stage 2's (_rows_hold)
        self.osqp_time_s = 0.0
        """OSQP's own update + solve time of the last run, every instance that ran [s]."""
        self.solve_calls_ns = 0
        """Wall time of the OSQP calls of the last run but the free QP's update [ns]: its solve, and where they ran
        the full QP's and stage 2's update and solve."""
        self.full_solves = 0
        """Runs that needed the full QP (the free answer broke a face or a distance row)."""
        self.secondary_runs = 0
        """Ticks that solved stage 2."""
        self.secondary_rejected = 0
        """Ticks whose stage-2 answer failed a check (stage 1's was commanded)."""

    @property
    def last_info(self) -> Any:
        """OSQP's info of the last run, of the instance whose answer was taken (None before any run).

        A live view of the solver's own: valid until its next update or restart.
        """
        return self._info_full if self._info_full is not None else self._info_free

    @property
    def direct(self) -> bool:
        """Whether OSQP is driven through its compiled solver object rather than the Python wrapper."""
        return self._free.direct

    def update(self) -> None:
        """Pushes the problem's buffers into OSQP (same sparsity, values in place): the free QP's."""
        self._free.update(*self._free_data)

    @property
    def update_calls_ns(self) -> int:
        """Wall time of the OSQP calls of the last :meth:`update` [ns] (the free QP's)."""
        return self._free.update_ns

    def run(self) -> None:
        """Runs OSQP on the data last pushed (warm started from the last answer).

        When the free answer breaks a face or a distance row (or is not
        solved), the full QP is updated and solved too (:meth:`_run_full`).
        """
        info, x = self._free.solve()
        # OSQP's info is a live view of the solver's own (a restart adds to
        # its update_time): read what the figures need now.
        self._info_free = info
        status_val, solve_s = info.status_val, info.solve_time
        self.osqp_time_s = info.update_time + solve_s
        self.solve_calls_ns = self._free.calls_ns
        solved = status_val == _SOLVED
        z = x[: self._n]
        faces, face_excess, checked = self._faces, 0.0, False
        if faces is None:
            faces_hold = True
        elif not solved:
            faces_hold = False
        elif faces.state == OFF:  # no face acts this tick: the free QP is the whole of it
            face_excess, checked, faces_hold = -math.inf, True, True
        else:
            face_excess, checked = faces.excess(z), True
            faces_hold = face_excess <= self._face_tol
        # Distance rows, like the faces: the full QP only when the free answer breaks one.
        count = self._distance.count
        dist_excess = self._distance.excess(z) if solved and count else -math.inf
        rows_hold = count == 0 or (solved and dist_excess <= self._dist_tol)
        if self._full is not None and not (solved and faces_hold and rows_hold):
            self._run_full(info.iter, solve_s, dist_excess)
            return
        self._info_full = None
        self._answer = _new_answer((status_val, x, z, info.iter, solve_s, face_excess, checked, dist_excess, False))

    def _run_full(self, iterations: int, solve_s: float, dist_excess: float) -> None:
        """Solves the full QP, warm started from its last answer, after the free answer broke one of its rows."""
        self.problem.sync_full()
        full = self._full
        assert full is not None  # run() calls this only where there is a full QP
        full.update(*self._full_data)
        info, x = full.solve()
        self.solve_calls_ns += full.update_ns + full.calls_ns
        self._info_full = info
        full_solve_s = info.solve_time
        self.osqp_time_s += info.update_time + full_solve_s
        self.full_solves += 1
        # Both instances' iterations and solve times; check() measures the faces and rows on the full answer.
        self._answer = _Answer(
            info.status_val,
            x,
            x[: self._n],
            iterations + info.iter,
            solve_s + full_solve_s,
            0.0,
            False,
            dist_excess,
            True,
        )

    def _run_with_fault(self) -> None:
        IncrementSolver.run(self)
        fault = self._fault
        assert fault is not None  # run is this method only with a fault
        last = self._answer
        raw = fault(RawAnswer(int(last.status_val), last.x, last.iterations, last.solve_time_s))
        x = np.array(raw.x, dtype=float)
        # The faces and the distance rows were measured on OSQP's answer, not this one.
        self._answer = _Answer(
            raw.status_val, x, x[: self._n], raw.iterations, raw.solve_time_s, 0.0, False, math.nan, last.full_ran
        )

    def check(self) -> Solution:
        """Checks the last answer and turns it into what may be commanded.

        Returns:
            The checked solution. Anything but a solved, finite answer within
            ``LIMIT_TOLERANCE_RAD`` of every joint bound comes back with a hold
            status and a zero increment (every OSQP status other than solved,
            :data:`OSQP_STATUS_NAMES`, is ``NOT_SOLVED``); a valid answer is
            clipped onto the joint bounds, which are hard, and its fixture
            faces are measured.
        """
        status_val, _, z, iterations, solve_time, face_excess, faces_checked, dist_excess, full_ran = self._answer
        if status_val != _SOLVED:
            code = int(status_val)
            status_text = OSQP_STATUS_TEXT.get(code, f"status {code}")
            return self._hold(TickStatus.NOT_SOLVED, status_text, iterations, solve_time, f"osqp: {status_text}")
        box = self._box
        values = z.tolist()
        if box.speed:
            # The box [-1, 1]: min(z + 1, 1 - z) is 1 - |z| to the last bit, so the margin is 1 - max |z|, that is
            # the smaller of 1 - max z and 1 + min z; a NaN or an infinity makes the sum non-finite.
            top, bottom, least = max(values), min(values), self._least_margin
            if not (1.0 - top >= least and 1.0 + bottom >= least and _isfinite(sum(values))):
                return self._refused(z, iterations, solve_time)
            clipped = top > 1.0 or bottom < -1.0
        else:
            # z - l >= -tol and u - z >= -tol for every joint, in Python floats (the same subtractions); a NaN
            # fails both.
            clipped, tol = False, self._tol_z
            for value, low, high in zip(values, box.lower_floats, box.upper_floats, strict=False):  # n each
                below, above = value - low, high - value
                if not (below >= -tol and above >= -tol):
                    return self._refused(z, iterations, solve_time)
                if below < 0.0 or above < 0.0:
                    clipped = True
        if clipped:  # within tolerance, but outside: put it on the bounds
            np.minimum(z, self._upper_z, out=z)  # z is the solution's own copy
            np.maximum(z, self._lower_z, out=z)
        faces, f = self._faces, self._f
        if faces is None:
            excess = 0.0
        elif faces_checked and not clipped:
            excess = face_excess * f  # the answer run() measured, unchanged
        else:
            # The faces without the slack: how far the commanded increment breaks them.
            excess = faces.excess(z) * f
        stage2 = self._stage2
        if stage2.active and (not full_ran or stage2.after_full):
            return self._secondary(z, excess, iterations, solve_time)
        if not self._distance.count:
            distance = -math.inf
        elif clipped or full_ran or math.isnan(dist_excess):
            distance = self._distance.excess(z) * f
        else:
            distance = dist_excess * f  # the answer run() measured, unchanged
        z *= self._scale
        return _new_solution(
            (_SOLVED_TICK, z, "solved", iterations, solve_time, "", excess, _SOLVED_CODE, _SKIPPED, distance)
        )

    def _refused(self, z: np.ndarray, iterations: int, solve_time: float) -> Solution:
        """The hold of a solved answer that is not finite or breaks a bound beyond the tolerance."""
        if not np.all(np.isfinite(z)):
            return self._hold(TickStatus.NOT_FINITE, "solved", iterations, solve_time, "answer not finite")
        worst = float(np.max(np.maximum(self._lower_z - z, z - self._upper_z) * self._scale))
        return self._hold(
            TickStatus.OUT_OF_BOUNDS, "solved", iterations, solve_time, f"bound broken by {worst:.3g} rad"
        )

    def _secondary(self, z1: np.ndarray, excess1: float, iterations: int, solve_time: float) -> Solution:
        """Solves stage 2 for stage 1's checked answer ``z1`` and commands its answer if it passes every check.

        Its OSQP calls count in :attr:`solve_calls_ns` and :attr:`osqp_time_s`,
        its iterations and solve time in the solution's.
        """
        p = self.problem
        # A goal orientation's stage 2 runs after the full QP too: it may keep a distance row broken as far as
        # stage 1's answer broke it, never farther (its rows are relaxed to that answer).
        rows_allowed = self._dist_tol
        if self._stage2.after_full and self._distance.count:
            rows_allowed += max(0.0, self._distance.excess(z1))
        fixed = p.fix_tip_step(z1)
        sec = self._sec
        assert sec is not None  # stage 2 is active only where it exists
        sec.update(*self._sec_data)
        info, x = sec.solve()
        self.solve_calls_ns += sec.update_ns + sec.calls_ns
        sec_solve_s = info.solve_time
        self.osqp_time_s += info.update_time + sec_solve_s
        status_val, sec_iterations = info.status_val, info.iter
        if self._secondary_fault is not None:
            raw = self._secondary_fault(RawAnswer(int(status_val), x, sec_iterations, sec_solve_s))
            status_val, x = raw.status_val, np.array(raw.x, dtype=float)
            sec_iterations, sec_solve_s = raw.iterations, raw.solve_time_s
        self.secondary_runs += 1
        iterations += sec_iterations
        solve_time += sec_solve_s
        excess = self._checked_secondary(status_val, x, excess1, fixed, rows_allowed)
        if excess is None:
            self.secondary_rejected += 1
            logger.debug("stage 2 rejected: stage 1's answer commanded")
            sec.restart()
            distance = self._distance.excess(z1) * self._f if self._distance.count else -math.inf
            z1 *= self._scale
            return Solution(
                _SOLVED_TICK, z1, "solved", iterations, solve_time, "", excess1, int(_SOLVED), _REJECTED, distance
            )
        dq = x[: p.n]
        distance = self._sec_dist_excess * self._f  # measured by _rows_hold on this answer, as commanded
        dq *= self._scale
        return Solution(
            _SOLVED_TICK, dq, "solved", iterations, solve_time, "", excess, int(_SOLVED), _COMMANDED, distance
        )

    def _checked_secondary(
        self,
        status_val: int,
        z: np.ndarray,
        excess1: float,
        fixed: tuple[float, float, float, float],
        rows_allowed: float,
    ) -> float | None:
        """Stage 2's answer checked (clipped onto the box in place): its fixture excess [m], or None if refused.

        ``fixed`` is stage 1's tip step ``y1`` (units of ``f``) and alpha's lower bound; ``rows_allowed`` how
        far a distance row may be broken [units of f].
        """
        if status_val != _SOLVED:
            return None
        n = self._n
        dz = z[:n]
        lower, upper = self._sec_lower_z, self._sec_upper_z
        # Within tol of every bound (stage 2's box is stage 1's), in Python floats (cheaper than numpy's calls
        # for 7 numbers); a NaN fails every comparison and is refused.
        tol_z = self._tol_z
        clipped = False
        for value, low, high in zip(dz.tolist(), self._box.lower_floats, self._box.upper_floats, strict=False):
            if not (low - tol_z <= value <= high + tol_z):
                return None  # outside the box, or not finite
            if value < low or value > high:
                clipped = True
        alpha = float(z[n])
        if clipped:
            np.minimum(dz, upper, out=dz)
            np.maximum(dz, lower, out=dz)
        # The tip step: alpha times stage 1's (in units of f), coordinate by
        # coordinate, alpha within its bounds (then the increment is z alone).
        fx, fy, fz, lo = fixed
        tol = self._step_tol
        if not (lo - tol <= alpha <= 1.0 + tol):
            return None
        alpha = min(1.0, max(lo, alpha))
        sx, sy, sz = self._tip_step(dz, self._step_z).tolist()
        if not (abs(sx - alpha * fx) <= tol and abs(sy - alpha * fy) <= tol and abs(sz - alpha * fz) <= tol):
            return None
        if not self._rows_hold(dz, rows_allowed):
            return None  # stage 1's answer kept every distance row (else the full QP had run): stage 2's must too
        if self._faces is None:
            return 0.0
        excess = self._faces.excess(dz) * self._f
        return excess if excess <= max(excess1, 0.0) + FIXTURE_TOLERANCE_M else None

    def _rows_hold(self, z: np.ndarray, allowed: float) -> bool:
        """Whether the joint step ``z`` breaks no distance row set this tick by more than ``allowed`` [units of f]."""
        distance = self._distance
        self._sec_dist_excess = distance.excess(z) if distance.count else -math.inf
        return self._sec_dist_excess <= allowed

    def solve(self) -> Solution:
        """Updates OSQP from the problem's buffers, solves and checks the answer (see :meth:`check`)."""
        self.update()
        self.run()
        return self.check()

    def _hold(self, status: TickStatus, osqp_status: str, iterations: int, solve_time: float, reason: str) -> Solution:
        logger.debug("tick held: %s", reason)
        self._restart()
        code = int(self._answer.status_val)
        return Solution(status, self._zero, osqp_status, iterations, solve_time, reason, 0.0, code)

    def _restart(self) -> None:
        """Warm start every instance from zero and the configured rho: a failed run's iterate may be NaN or diverged."""
        for instance in (self._free, self._full, self._sec):
            if instance is not None:
                instance.restart()
