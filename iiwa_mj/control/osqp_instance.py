"""One OSQP problem for a whole run: set up once, updated in place, solved, warm started from its last answer.

OSQP's Python wrapper spends most of a 7-variable solve in Python (copies of
``l`` and ``u``, a namespace of 20 info fields per solve); its compiled solver
object takes the same calls directly. :class:`OsqpInstance` drives that object
where the installed osqp lays it out so, and the wrapper otherwise.
"""

from __future__ import annotations

import numbers
import time
from typing import Any

import numpy as np
import osqp
import scipy.sparse as sp

from iiwa_mj.errors import SolverError

_clock = time.perf_counter_ns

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


def _compiled(solver: osqp.OSQP) -> Any | None:
    core = getattr(solver, "_solver", None)
    return core if all(hasattr(core, a) for a in ("update_data_vec", "update_data_mat", "solve")) else None


class OsqpInstance:
    """One OSQP problem with a fixed sparsity pattern, its data updated in place each tick.

    Args:
        P: Objective Hessian, upper triangle, CSC.
        c: Objective linear term.
        A: Constraint matrix, CSC.
        lower: Constraint lower bounds.
        upper: Constraint upper bounds.
        settings: OSQP's settings (:data:`OSQP_SETTINGS` with any overrides).

    Raises:
        SolverError: If OSQP rejects the problem at setup.
    """

    def __init__(
        self,
        P: sp.csc_matrix,
        c: np.ndarray,
        A: sp.csc_matrix,
        lower: np.ndarray,
        upper: np.ndarray,
        settings: dict[str, object],
    ) -> None:
        self._osqp = osqp.OSQP()
        try:
            self._osqp.setup(P, c, A, lower, upper, **settings)
        except (ValueError, osqp.OSQPException) as err:
            raise SolverError(f"OSQP setup failed: {err}") from err
        self._core = _compiled(self._osqp)
        self.nx, self.m = int(A.shape[1]), int(A.shape[0])
        rho = settings.get("rho", 0.1)
        self._rho = float(rho) if isinstance(rho, numbers.Real) else 0.1  # numpy's scalars too; OSQP took it
        self.calls_ns = 0
        """Wall time of the last :meth:`solve`'s OSQP calls [ns] (the solve and the reading of its answer)."""
        self.update_ns = 0
        """Wall time of the last :meth:`update`'s OSQP calls [ns]."""

    @property
    def direct(self) -> bool:
        """Whether OSQP is driven through its compiled solver object rather than the Python wrapper."""
        return self._core is not None

    def update(
        self, P_x: np.ndarray | None, A_x: np.ndarray, q: np.ndarray, lower: np.ndarray, upper: np.ndarray
    ) -> None:
        """Pushes new values in the fixed pattern: ``P``'s data (None: unchanged), ``A``'s, ``c``, ``l`` and ``u``."""
        core = self._core
        start = _clock()
        if core is not None:
            core.update_data_vec(q=q, l=lower, u=upper)
            core.update_data_mat(P_x=P_x, P_i=None, A_x=A_x, A_i=None)
        elif P_x is not None:
            self._osqp.update(Px=P_x, Ax=A_x, q=q, l=lower, u=upper)
        else:
            self._osqp.update(Ax=A_x, q=q, l=lower, u=upper)
        self.update_ns = _clock() - start

    def solve(self) -> tuple[Any, np.ndarray]:
        """Solves from the last answer; returns OSQP's info (a live view, valid until the next update) and ``x``."""
        core = self._core
        start = _clock()
        if core is not None:
            core.solve()
            info, x = core.info, core.solution.x
        else:
            result = self._osqp.solve(raise_error=False)
            info, x = result.info, result.x
        self.calls_ns = _clock() - start
        return info, x

    def restart(self) -> None:
        """Warm start from zero and the configured ``rho``: a failed run's iterate may be NaN or diverged."""
        self._osqp.warm_start(x=np.zeros(self.nx), y=np.zeros(self.m))
        self._osqp.update_settings(rho=self._rho)
