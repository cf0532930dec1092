"""OSQP for the increment problem's two stages: set up once, updated in place, every answer checked.

A tick solves stage 1 (the tip: the "free" QP, and the full QP with the
fixture's faces only when the free answer breaks one), checks its answer, and
then, where the problem asks for it (``r > 0``, or a joint past the posture
band), solves stage 2 with the tip step fixed to stage 1's answer and checks
that answer too: solved, finite, inside the box, the same tip step to
``TIP_STEP_TOLERANCE_M``, no fixture face broken more than stage 1's. A stage-2
answer that fails a check is never commanded: stage 1's is. A tick whose
stage 1 needed the full QP skips stage 2, so that no tick solves more than two
QPs.
"""

from __future__ import annotations

import enum
import logging
import math
import time
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
import osqp

from iiwa_mj.control.problem import IncrementProblem
from iiwa_mj.errors import SolverError

logger = logging.getLogger(__name__)

_SOLVED = osqp.SolverStatus.OSQP_SOLVED
_clock = time.perf_counter_ns
_isfinite = math.isfinite

LIMIT_TOLERANCE_RAD = 1e-6
"""Largest bound violation [rad] an answer may show and still be commanded
(after which it is clipped onto the bounds exactly)."""

FIXTURE_TOLERANCE_M = 1e-7
"""A commanded answer that breaks a fixture face by more than this [m] counts as
a tick where the fixture gave way. OSQP holds a face to about its tolerance
times a face row's unit ``f`` (1e-6 * 1.8e-2 m at 100 Hz, plus the relative
term): breaches up to a few 1e-8 m are the solver's accuracy, not the fixture
yielding; 0.1 um is still 30000 times inside the 3 mm."""

DISTANCE_TOLERANCE_M = 1e-7
"""A commanded answer that breaks a distance row by more than this [m] counts as
a tick where the row was relaxed (its slack took it up), as for the fixture."""

TIP_STEP_TOLERANCE_M = 1e-7
"""Largest difference [m] (in any coordinate) between the tip steps of stage 2's
answer and stage 1's for stage 2's to be commanded. OSQP holds the equality
rows to about its tolerance times ``f`` (some 4e-9 m at 500 Hz, 2e-8 m at
100 Hz); 0.1 um a tick is far below anything the tip can show."""

OSQP_SETTINGS: dict[str, object] = {
    "verbose": False,
    # The variables are scaled to order one (|z| <= 1 is the speed limit), so
    # 1e-6 in z is at most 1e-6 * qdot_max dt < 2.5e-8 rad (at 100 Hz): far
    # inside the 1e-6 rad the limits must hold to, and about 1 % of the
    # whole step near the goal (0.1 mm away a step is ~1e-4 in z). A fixture
    # row's unit is f ~ 3.6e-3 m at 500 Hz, so it holds to ~4 nm.
    "eps_abs": 1e-6,
    "eps_rel": 1e-6,
    "max_iter": 4000,
    "polishing": False,
    "warm_starting": True,
    "adaptive_rho": True,
    "check_termination": 5,
}
"""OSQP settings used for every tick."""


_STATUSES: tuple[tuple[osqp.SolverStatus, str, str], ...] = (
    (osqp.SolverStatus.OSQP_SOLVED, "solved", "solved"),
    (osqp.SolverStatus.OSQP_SOLVED_INACCURATE, "solved_inaccurate", "solved inaccurate"),
    (osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE, "primal_infeasible", "primal infeasible"),
    (
        osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE_INACCURATE,
        "primal_infeasible_inaccurate",
        "primal infeasible inaccurate",
    ),
    (osqp.SolverStatus.OSQP_DUAL_INFEASIBLE, "dual_infeasible", "dual infeasible"),
    (osqp.SolverStatus.OSQP_DUAL_INFEASIBLE_INACCURATE, "dual_infeasible_inaccurate", "dual infeasible inaccurate"),
    (osqp.SolverStatus.OSQP_MAX_ITER_REACHED, "max_iter", "maximum iterations reached"),
    (osqp.SolverStatus.OSQP_TIME_LIMIT_REACHED, "time_limit", "run time limit reached"),
    (osqp.SolverStatus.OSQP_NON_CVX, "non_convex", "problem non convex"),
    (osqp.SolverStatus.OSQP_SIGINT, "interrupted", "interrupted"),
    (osqp.SolverStatus.OSQP_UNSOLVED, "unsolved", "unsolved"),
)

OSQP_STATUS_NAMES: dict[int, str] = {int(status): name for status, name, _ in _STATUSES}
"""Every OSQP status, by its value, as the short name holds are counted under.
Only ``solved`` may be commanded; every other status is a hold. A value OSQP
adds later is held too, named ``osqp_status_<value>``."""

OSQP_STATUS_TEXT: dict[int, str] = {int(status): text for status, _, text in _STATUSES}
"""OSQP's own words for each status value (its ``info.status``)."""


UNKNOWN_OSQP_STATUS = 0
"""Stands for OSQP's status where it was not kept (records saved before it was); OSQP has no status 0."""


def osqp_status_name(status_val: int) -> str:
    """The short name of an OSQP status value (:data:`OSQP_STATUS_NAMES`), for any value ('unknown' for 0)."""
    if int(status_val) == UNKNOWN_OSQP_STATUS:
        return "unknown"
    return OSQP_STATUS_NAMES.get(int(status_val), f"osqp_status_{int(status_val)}")


class TickStatus(enum.IntEnum):
    """What a tick did with its answer. Zero is the only commanded outcome."""

    SOLVED = 0
    """Solved, finite, within bounds: commanded."""
    NOT_SOLVED = 1
    """OSQP returned another status (infeasible, max iterations, inaccurate...): held.
    Which one is in ``Solution.osqp_code`` and the record's ``osqp_status``."""
    NOT_FINITE = 2
    """OSQP said solved but the answer held a NaN or infinity: held."""
    OUT_OF_BOUNDS = 3
    """OSQP said solved but the answer broke a limit by more than LIMIT_TOLERANCE_RAD: held."""


def hold_reason(status: int, osqp_code: int) -> str:
    """The name a held tick is counted under in a summary's ``holds_by_reason``.

    Args:
        status: The tick's :class:`TickStatus` value (not ``SOLVED``).
        osqp_code: OSQP's status value for the tick.

    Returns:
        OSQP's status name (:func:`osqp_status_name`) for ``NOT_SOLVED``;
        'not_finite' or 'out_of_bounds' for an answer OSQP called solved.
    """
    if status == TickStatus.NOT_SOLVED:
        return osqp_status_name(osqp_code)
    return TickStatus(status).name.lower()


class RawAnswer(NamedTuple):
    """What one OSQP run returned, before any check (the fault-injection seam's currency).

    Attributes:
        status_val: OSQP's status value (``osqp.SolverStatus``).
        x: The primal answer, ``(z, y[, sigma][, tau])``, (nx,).
        iterations: ADMM iterations taken.
        solve_time_s: OSQP's internal solve time [s].
    """

    status_val: int
    x: np.ndarray
    iterations: int
    solve_time_s: float


AnswerFault = Callable[[RawAnswer], RawAnswer]
"""A replacement of OSQP's answer, for tests: given what OSQP returned, what
:meth:`IncrementSolver.check` is to see instead (a NaN, an infeasible status,
an answer past a bound...)."""


_SOLVED_TICK = TickStatus.SOLVED


class Secondary(enum.IntEnum):
    """What became of a tick's stage 2 (module docstring)."""

    SKIPPED = 0
    """Not run: not asked for this tick, stage 1 held, or stage 1 needed the full QP."""
    COMMANDED = 1
    """Run, checked, and its answer commanded."""
    REJECTED = 2
    """Run, but its answer failed a check: stage 1's answer was commanded."""


_SKIPPED, _COMMANDED, _REJECTED = Secondary.SKIPPED, Secondary.COMMANDED, Secondary.REJECTED


class Solution(NamedTuple):
    """One tick's answer (a NamedTuple: one is made every tick, and it is cheap).

    Attributes:
        status: What was done with it; only ``TickStatus.SOLVED`` may be commanded.
        dq: The increment to command [rad], (n,); zeros unless solved.
        osqp_status: OSQP's own status string ('solved', 'maximum iterations reached', ...).
        iterations: ADMM iterations taken.
        solve_time_s: OSQP's internal solve time [s].
        reason: Why it was held, empty when solved.
        fixture_excess_m: How far the commanded answer breaks the worst
            fixture face [m]; <= 0 when none is broken, and then only a bound
            (see :meth:`IncrementProblem.face_excess`); 0 without a fixture.
        osqp_code: OSQP's status value (``osqp.SolverStatus``; 1 is solved),
            stage 1's.
        secondary: What became of stage 2 this tick.

    ``iterations`` and ``solve_time_s`` count every QP the tick solved.
    """

    status: TickStatus
    dq: np.ndarray
    osqp_status: str
    iterations: int
    solve_time_s: float
    reason: str = ""
    fixture_excess_m: float = 0.0
    osqp_code: int = int(_SOLVED)
    secondary: Secondary = Secondary.SKIPPED
    distance_excess_m: float = -math.inf

    @property
    def distance_relaxed(self) -> bool:
        """True when a commanded answer broke a distance row beyond DISTANCE_TOLERANCE_M (its slack gave)."""
        return self.distance_excess_m > DISTANCE_TOLERANCE_M

    @property
    def fixture_gave(self) -> bool:
        """True when a commanded answer broke a fixture face beyond FIXTURE_TOLERANCE_M."""
        return self.fixture_excess_m > FIXTURE_TOLERANCE_M

    @property
    def ok(self) -> bool:
        """True when the increment may be commanded."""
        return self.status == _SOLVED_TICK


class IncrementSolver:
    """One OSQP instance for a whole run, fed by an :class:`IncrementProblem`.

    The problem must have been built once before construction: its first QP
    fixes the sparsity pattern that every later tick updates in place.

    A held answer (see :meth:`check`) also restarts OSQP: its warm start goes
    back to zero and its step size ``rho`` to the setting's, so that an answer
    full of NaN (from a NaN in the data, say) does not poison every later tick.

    Args:
        problem: The problem whose buffers are read at each solve.
        settings: Overrides of :data:`OSQP_SETTINGS`.
        fault: For tests: a replacement of each raw answer of stage 1
            (:data:`AnswerFault`), applied after OSQP runs and before the answer
            is checked. None (the default) leaves :meth:`run` exactly as it is.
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
        self.problem = problem
        self.settings = {**OSQP_SETTINGS, **(settings or {})}
        self._has_fixture = problem.fixture is not None
        # With a fixture, two instances: the QP without its faces ("free"),
        # solved every tick, and the full QP, solved only when the free answer
        # breaks a face. An answer that satisfies constraints left out is also
        # the answer with them in, so the result is the full QP's either way;
        # the faces only cost their solve on the ticks they matter.
        self._osqp = self._setup(
            problem.P_matrix(free=True),
            problem.free_c,
            problem.A_matrix(free=True),
            problem.free_lower,
            problem.free_upper,
        )
        self._osqp_full = (
            self._setup(problem.P_matrix(), problem.c, problem.A_matrix(), problem.lower, problem.upper)
            if problem.has_full
            else None
        )
        # The wrapper's update() and solve() spend most of a 7-variable solve in
        # Python (copies of l and u, a namespace of 20 info fields per solve).
        # Its compiled solver object takes the same calls directly; fall back to
        # the wrapper if a future osqp lays it out otherwise.
        # Stage 2: its own instance, in z alone (the box and the fixed tip step).
        self._osqp_sec = (
            self._setup(
                problem.secondary_P_matrix(),
                problem.sec_c,
                problem.secondary_A_matrix(),
                problem.sec_lower,
                problem.sec_upper,
            )
            if problem.has_secondary
            else None
        )
        self._core = _compiled(self._osqp)
        self._core_full = _compiled(self._osqp_full) if self._osqp_full is not None else None
        self._core_sec = _compiled(self._osqp_sec) if self._osqp_sec is not None else None
        self._sec_data = (
            problem.sec_P_data if problem.sec_P_changes else None,
            problem.sec_A_data,
            problem.sec_c,
            problem.sec_lower,
            problem.sec_upper,
        )
        self._step_tol = TIP_STEP_TOLERANCE_M / problem.fixture_scale
        self._step_z = np.zeros(3)
        self._tip_step = problem.tip_step  # bound once: it runs every stage-2 tick
        self._secondary_fault = secondary_fault
        self.secondary_runs = 0
        """Ticks that solved stage 2."""
        self.secondary_rejected = 0
        """Ticks whose stage-2 answer failed a check (stage 1's was commanded)."""
        n = problem.n
        self._n = n
        # One tolerance in z for every joint: the strictest (fastest joint's).
        self._tol_z = float(np.min(LIMIT_TOLERANCE_RAD / problem.scale))
        self._lower_z = problem.lower[:n]  # views: the joint box in z
        self._upper_z = problem.upper[:n]
        self._sec_lower_z = problem.sec_lower[:n]  # stage 2's box (the same as stage 1's)
        self._sec_upper_z = problem.sec_upper[:n]
        self._scale = problem.scale
        self._slack = np.zeros(n)
        self._other = np.zeros(n)
        if self._has_fixture:
            self._face_tol = FIXTURE_TOLERANCE_M / problem.fixture_scale
        self._dist_tol = DISTANCE_TOLERANCE_M / problem.fixture_scale
        self._f = problem.fixture_scale
        # The free QP's data, views made once: (P's data or None when P is constant, A's data, c, l, u).
        self._free_data = (
            None,  # stage 1's P is constant
            problem.free_A_data,
            problem.free_c,
            problem.free_lower,
            problem.free_upper,
        )
        self._zero = np.zeros(n)
        self._zero.setflags(write=False)
        self._x: np.ndarray = np.zeros(problem.nx)
        self._status_val = osqp.SolverStatus.OSQP_UNSOLVED
        self._iterations = 0
        self._solve_time = 0.0
        self._info_free: object = None
        self._info_full: object = None
        self.osqp_time_s = 0.0
        """OSQP's own update + solve time of the last run, both instances when the full QP ran [s]."""
        self.full_solves = 0
        """Runs that needed the full QP (the free answer broke a face)."""
        self.solve_calls_ns = 0
        """Wall time of the OSQP solve (and, when needed, full update + solve) calls of the last run [ns]."""
        self._faces_checked = False
        self._full_ran = False
        self._dist_excess = -math.inf  # the free answer's worst distance row, in units of f (run)
        self._sec_dist_excess = -math.inf  # stage 2's (_rows_hold)
        self._face_excess = 0.0
        self._rho = float(self.settings.get("rho", 0.1))  # type: ignore[arg-type]
        self._fault = fault
        if fault is not None:
            # An instance attribute: the default path keeps the plain method.
            self.run = self._run_with_fault  # type: ignore[method-assign]

    def _setup(self, P: object, c: np.ndarray, A: object, lower: np.ndarray, upper: np.ndarray) -> osqp.OSQP:
        solver = osqp.OSQP()
        try:
            solver.setup(P, c, A, lower, upper, **self.settings)
        except (ValueError, osqp.OSQPException) as err:
            raise SolverError(f"OSQP setup failed: {err}") from err
        return solver

    @property
    def last_info(self) -> object:
        """OSQP's info of the last run, of the instance whose answer was taken (None before any run).

        A live view of the solver's own: valid until its next update or restart.
        """
        return self._info_full if self._info_full is not None else self._info_free

    @property
    def direct(self) -> bool:
        """Whether OSQP is driven through its compiled solver object rather than the Python wrapper."""
        return self._core is not None

    def update(self) -> None:
        """Pushes the problem's buffers into OSQP (same sparsity, values in place): the free QP's."""
        _update(self._osqp, self._core, *self._free_data)

    def run(self) -> None:
        """Runs OSQP on the data last pushed (warm started from the last answer).

        With a fixture, when the free answer breaks a face (or is not solved),
        the full QP is updated and solved too, warm started from it.
        """
        core = self._core
        start = _clock()
        if core is not None:
            core.solve()  # type: ignore[attr-defined]
            info, x = core.info, core.solution.x  # type: ignore[attr-defined]
        else:
            info, x = _solve(self._osqp, None)
        calls_ns = _clock() - start
        # OSQP's info is a live view of the solver's own (a restart adds to
        # its update_time): read what the figures need now.
        self._info_free, self._info_full = info, None
        solve_s = info.solve_time
        time_s = info.update_time + solve_s
        iterations = info.iter
        status_val = info.status_val
        self._faces_checked = False
        self._full_ran = False
        p = self.problem
        solved = status_val == _SOLVED
        if self._has_fixture and solved and not p.faces_on:
            # No face acts this tick: the free QP is the whole of it.
            self._face_excess, self._faces_checked = -math.inf, True
            faces_hold = True
        else:
            faces_hold = not self._has_fixture or (solved and self._faces_hold(x))
        # Distance rows, like the faces: the full QP only when the free answer breaks one.
        self._dist_excess = p.distance_excess(x[: self._n]) if solved and p.distance_count else -math.inf
        rows_hold = p.distance_count == 0 or (solved and self._dist_excess <= self._dist_tol)
        if p.has_full and not (solved and faces_hold and rows_hold):
            p.sync_full()
            full, core = self._osqp_full, self._core_full
            start = _clock()
            _update(full, core, None, p.A_data, p.c, p.lower, p.upper)
            info, x = _solve(full, core)
            calls_ns += _clock() - start
            self._info_full = info
            full_solve_s = info.solve_time
            solve_s += full_solve_s
            time_s += info.update_time + full_solve_s
            iterations += info.iter
            status_val = info.status_val
            self.full_solves += 1
            self._faces_checked = False
            self._full_ran = True
        self.solve_calls_ns = calls_ns
        self.osqp_time_s = time_s
        self._status_val = status_val
        self._iterations = iterations
        self._solve_time = solve_s  # both instances' when the full QP was solved too
        self._x = x

    def _faces_hold(self, x: np.ndarray) -> bool:
        """Whether the free answer ``x`` keeps every face (to FIXTURE_TOLERANCE_M)."""
        self._face_excess = self.problem.face_excess(x[: self._n])
        self._faces_checked = True
        return self._face_excess <= self._face_tol

    def _run_with_fault(self) -> None:
        IncrementSolver.run(self)
        raw = self._fault(RawAnswer(int(self._status_val), self._x, self._iterations, self._solve_time))  # type: ignore[misc]
        self._status_val = raw.status_val
        self._x = np.array(raw.x, dtype=float)
        self._faces_checked = False  # the faces were measured on OSQP's answer, not this one
        self._dist_excess = math.nan  # and so were the distance rows
        self._iterations = raw.iterations
        self._solve_time = raw.solve_time_s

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
        iterations, solve_time = self._iterations, self._solve_time
        if self._status_val != _SOLVED:
            code = int(self._status_val)
            status_text = OSQP_STATUS_TEXT.get(code, f"status {code}")
            return self._hold(TickStatus.NOT_SOLVED, status_text, iterations, solve_time, f"osqp: {status_text}")
        status_text = "solved"
        p = self.problem
        z = self._x[: self._n]
        lower, upper = self._lower_z, self._upper_z
        # min(z - l, u - z) >= -tol for every joint. Python's min of the list
        # is cheaper than numpy's reduction for 7 numbers, but may step over a
        # NaN: the sum catches any NaN (the bounds are finite, within [-1, 1]).
        slack, other = self._slack, self._other
        np.subtract(z, lower, out=slack)
        np.subtract(upper, z, out=other)
        np.minimum(slack, other, out=slack)
        margins = slack.tolist()
        margin = min(margins)
        if not (margin >= -self._tol_z and _isfinite(sum(margins))):
            if not np.all(np.isfinite(z)):
                return self._hold(TickStatus.NOT_FINITE, status_text, iterations, solve_time, "answer not finite")
            worst = float(np.max(np.maximum(lower - z, z - upper) * p.scale))
            return self._hold(
                TickStatus.OUT_OF_BOUNDS, status_text, iterations, solve_time, f"bound broken by {worst:.3g} rad"
            )
        clipped = margin < 0.0
        if clipped:  # within tolerance, but outside: put it on the bounds
            np.minimum(z, upper, out=z)  # z is the solution's own copy
            np.maximum(z, lower, out=z)
        excess = 0.0
        if self._has_fixture and self._faces_checked and not clipped:
            excess = self._face_excess * self._f  # the answer run() measured, unchanged
        elif self._has_fixture:
            # The faces without the slack: how far the commanded increment breaks them.
            excess = p.face_excess(z) * self._f
        if p.secondary_active and not self._full_ran:
            return self._secondary(z, excess, iterations, solve_time)
        if not p.distance_count:
            distance = -math.inf
        elif clipped or self._full_ran or math.isnan(self._dist_excess):
            distance = p.distance_excess(z) * self._f
        else:
            distance = self._dist_excess * self._f  # the answer run() measured, unchanged
        z *= self._scale
        if distance == -math.inf:
            return Solution(_SOLVED_TICK, z, status_text, iterations, solve_time, "", excess)
        return Solution(
            _SOLVED_TICK, z, status_text, iterations, solve_time, "", excess, int(_SOLVED), _SKIPPED, distance
        )

    def _secondary(self, z1: np.ndarray, excess1: float, iterations: int, solve_time: float) -> Solution:
        """Solves stage 2 for stage 1's checked answer ``z1`` and commands its answer if it passes every check.

        Its OSQP calls count in :attr:`solve_calls_ns` and :attr:`osqp_time_s`,
        its iterations and solve time in the solution's.
        """
        p = self.problem
        fixed = p.fix_tip_step(z1)
        sec, core = self._osqp_sec, self._core_sec
        start = _clock()
        _update(sec, core, *self._sec_data)
        info, x = _solve(sec, core)
        self.solve_calls_ns += _clock() - start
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
        excess = self._checked_secondary(status_val, x, excess1, fixed)
        if excess is None:
            self.secondary_rejected += 1
            logger.debug("stage 2 rejected: stage 1's answer commanded")
            sec.warm_start(x=np.zeros(p.sec_nx), y=np.zeros(p.sec_m))
            sec.update_settings(rho=self._rho)
            distance = p.distance_excess(z1) * self._f if p.distance_count else -math.inf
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
        self, status_val: int, z: np.ndarray, excess1: float, fixed: tuple[float, float, float, float]
    ) -> float | None:
        """Stage 2's answer checked (clipped onto the box in place): its fixture excess [m], or None if refused.

        ``fixed`` is stage 1's tip step ``y1`` (units of ``f``) and alpha's lower bound.
        """
        if status_val != _SOLVED:
            return None
        p = self.problem
        n = self._n
        dz = z[:n]
        lower, upper = self._sec_lower_z, self._sec_upper_z
        # Within tol of every bound, in Python floats (cheaper than numpy's
        # calls for 7 numbers); a NaN fails every comparison and is refused.
        tol_z = self._tol_z
        clipped = False
        for value, low, high in zip(dz.tolist(), lower.tolist(), upper.tolist(), strict=True):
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
        if not self._rows_hold(dz):
            return None  # stage 1's answer kept every distance row (else the full QP had run): stage 2's must too
        if not self._has_fixture:
            return 0.0
        excess = p.face_excess(dz) * self._f
        return excess if excess <= max(excess1, 0.0) + FIXTURE_TOLERANCE_M else None

    def _rows_hold(self, z: np.ndarray) -> bool:
        """Whether the joint step ``z`` keeps every distance row set this tick (to DISTANCE_TOLERANCE_M)."""
        p = self.problem
        self._sec_dist_excess = p.distance_excess(z) if p.distance_count else -math.inf
        return self._sec_dist_excess <= self._dist_tol

    def solve(self) -> Solution:
        """Updates OSQP from the problem's buffers, solves and checks the answer (see :meth:`check`)."""
        self.update()
        self.run()
        return self.check()

    def _hold(self, status: TickStatus, osqp_status: str, iterations: int, solve_time: float, reason: str) -> Solution:
        logger.debug("tick held: %s", reason)
        self._restart()
        return Solution(status, self._zero, osqp_status, iterations, solve_time, reason, 0.0, int(self._status_val))

    def _restart(self) -> None:
        """Warm start from zero and the configured rho: a failed run's iterate may be NaN or diverged."""
        p = self.problem
        self._osqp.warm_start(x=np.zeros(p.free_nx), y=np.zeros(p.free_nx))
        self._osqp.update_settings(rho=self._rho)
        if self._osqp_full is not None:
            self._osqp_full.warm_start(x=np.zeros(p.nx), y=np.zeros(p.m))
            self._osqp_full.update_settings(rho=self._rho)
        if self._osqp_sec is not None:
            self._osqp_sec.warm_start(x=np.zeros(p.sec_nx), y=np.zeros(p.sec_m))
            self._osqp_sec.update_settings(rho=self._rho)


def _compiled(solver: osqp.OSQP) -> object | None:
    core = getattr(solver, "_solver", None)
    return core if all(hasattr(core, a) for a in ("update_data_vec", "update_data_mat", "solve")) else None


def _update(
    solver: osqp.OSQP,
    core: object | None,
    P_x: np.ndarray | None,
    A_x: np.ndarray,
    q: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
) -> None:
    if core is not None:
        core.update_data_vec(q=q, l=lower, u=upper)  # type: ignore[attr-defined]
        core.update_data_mat(P_x=P_x, P_i=None, A_x=A_x, A_i=None)  # type: ignore[attr-defined]
    elif P_x is not None:
        solver.update(Px=P_x, Ax=A_x, q=q, l=lower, u=upper)
    else:
        solver.update(Ax=A_x, q=q, l=lower, u=upper)


def _solve(solver: osqp.OSQP, core: object | None) -> tuple[object, np.ndarray]:
    if core is not None:
        core.solve()  # type: ignore[attr-defined]
        return core.info, core.solution.x  # type: ignore[attr-defined]
    result = solver.solve(raise_error=False)
    return result.info, result.x
