"""What a tick's solve gives back: OSQP's statuses, the tick's status, the checked solution, and the fault seam."""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
import osqp

_SOLVED = osqp.SolverStatus.OSQP_SOLVED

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
    """What became of a tick's stage 2 (:mod:`iiwa_mj.control.solver`)."""

    SKIPPED = 0
    """Not run: not asked for this tick, stage 1 held, or stage 1 needed the full QP."""
    COMMANDED = 1
    """Run, checked, and its answer commanded."""
    REJECTED = 2
    """Run, but its answer failed a check: stage 1's answer was commanded."""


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
