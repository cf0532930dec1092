"""OSQP for the increment problem: set up once, updated in place, every answer checked."""

from __future__ import annotations

import dataclasses
import enum
import logging

import numpy as np
import osqp

from iiwa_mj.errors import SolverError
from iiwa_mj.problem import IncrementProblem

logger = logging.getLogger(__name__)

LIMIT_TOLERANCE_RAD = 1e-6
"""Largest bound violation [rad] an answer may show and still be commanded
(after which it is clipped onto the bounds exactly)."""

FIXTURE_TOLERANCE_M = 1e-8
"""A commanded answer that breaks a fixture face by more than this [m] counts as
a tick where the fixture gave way to the joint limits."""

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


class TickStatus(enum.IntEnum):
    """What a tick did with its answer. Zero is the only commanded outcome."""

    SOLVED = 0
    """Solved, finite, within bounds: commanded."""
    NOT_SOLVED = 1
    """OSQP returned another status (infeasible, max iterations, inaccurate...): held."""
    NOT_FINITE = 2
    """The answer held a NaN or infinity: held."""
    OUT_OF_BOUNDS = 3
    """The answer broke a limit by more than LIMIT_TOLERANCE_RAD: held."""


@dataclasses.dataclass(frozen=True)
class Solution:
    """One tick's answer.

    Attributes:
        status: What was done with it; only ``TickStatus.SOLVED`` may be commanded.
        dq: The increment to command [rad], (n,); zeros unless solved.
        osqp_status: OSQP's own status string ('solved', 'maximum iterations reached', ...).
        iterations: ADMM iterations taken.
        solve_time_s: OSQP's internal solve time [s].
        reason: Why it was held, empty when solved.
        fixture_excess_m: How far the commanded answer breaks the worst
            fixture face [m] (<= 0: none broken; 0 without a fixture).
    """

    status: TickStatus
    dq: np.ndarray
    osqp_status: str
    iterations: int
    solve_time_s: float
    reason: str = ""
    fixture_excess_m: float = 0.0

    @property
    def fixture_gave(self) -> bool:
        """True when a commanded answer broke a fixture face beyond FIXTURE_TOLERANCE_M."""
        return self.fixture_excess_m > FIXTURE_TOLERANCE_M

    @property
    def ok(self) -> bool:
        """True when the increment may be commanded."""
        return self.status is TickStatus.SOLVED


class IncrementSolver:
    """One OSQP instance for a whole run, fed by an :class:`IncrementProblem`.

    The problem must have been built once before construction: its first QP
    fixes the sparsity pattern that every later tick updates in place.

    Args:
        problem: The problem whose buffers are read at each solve.
        settings: Overrides of :data:`OSQP_SETTINGS`.

    Raises:
        SolverError: If OSQP rejects the problem at setup.
    """

    def __init__(self, problem: IncrementProblem, settings: dict[str, object] | None = None) -> None:
        self.problem = problem
        self.settings = {**OSQP_SETTINGS, **(settings or {})}
        self._osqp = osqp.OSQP()
        try:
            self._osqp.setup(
                problem.P_matrix(), problem.c, problem.A_matrix(), problem.lower, problem.upper, **self.settings
            )
        except (ValueError, osqp.OSQPException) as err:
            raise SolverError(f"OSQP setup failed: {err}") from err
        n = problem.n
        self._n = n
        self._has_fixture = problem.fixture is not None
        self._tol_z = LIMIT_TOLERANCE_RAD / problem.scale
        self._z = np.zeros(n)
        self._rows = np.zeros(problem.m - problem.nx)
        self._zero = np.zeros(n)
        self._zero.setflags(write=False)

    def solve(self) -> Solution:
        """Updates OSQP from the problem's buffers, solves and checks the answer.

        Returns:
            The checked solution. Anything but a solved, finite answer within
            ``LIMIT_TOLERANCE_RAD`` of every bound comes back with a hold status
            and a zero increment; a valid answer is clipped onto the bounds.
        """
        p = self.problem
        if self._has_fixture:
            self._osqp.update(Px=p.P_data, Ax=p.A_data, q=p.c, l=p.lower, u=p.upper)
        else:
            self._osqp.update(Px=p.P_data, q=p.c, l=p.lower, u=p.upper)
        result = self._osqp.solve(raise_error=False)
        info = result.info
        status_text = str(info.status)
        iterations = int(info.iter)
        solve_time = float(info.solve_time)

        if info.status_val != osqp.SolverStatus.OSQP_SOLVED:
            return self._hold(TickStatus.NOT_SOLVED, status_text, iterations, solve_time, f"osqp: {status_text}")
        z = self._z
        z[:] = result.x[: self._n]
        if not np.all(np.isfinite(z)):
            return self._hold(TickStatus.NOT_FINITE, status_text, iterations, solve_time, "answer not finite")
        n = self._n
        lower, upper = p.lower[:n], p.upper[:n]
        over = np.max(np.maximum(lower - z, z - upper) - self._tol_z)
        if over > 0.0:
            worst = float(np.max(np.maximum(lower - z, z - upper) * p.scale))
            return self._hold(
                TickStatus.OUT_OF_BOUNDS, status_text, iterations, solve_time, f"bound broken by {worst:.3g} rad"
            )
        # The joint bounds are hard: the answer is put exactly on them. The
        # fixture is checked after, on what will be commanded.
        np.clip(z, lower, upper, out=z)
        excess = 0.0
        if self._has_fixture:
            # The faces without the slack: how far the commanded increment breaks them.
            np.matmul(p.face_rows(), z, out=self._rows)
            self._rows -= p.upper[p.nx :]
            excess = float(self._rows.max()) * p.fixture_scale
        return Solution(TickStatus.SOLVED, z * p.scale, status_text, iterations, solve_time, "", excess)

    def _hold(self, status: TickStatus, osqp_status: str, iterations: int, solve_time: float, reason: str) -> Solution:
        logger.debug("tick held: %s", reason)
        return Solution(status, self._zero, osqp_status, iterations, solve_time, reason)
