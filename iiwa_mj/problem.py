"""The per-tick increment problem: a QP in the joint increment, built not solved.

The maths, once (SPEC "The control problem, per tick"). Given the measured
tip ``t`` [m], tool axis ``a`` (unit), tip Jacobians ``Jp``, ``Jr`` (3, 7),
the goal ``p`` [m] and the position currently commanded ``q_cmd`` [rad], find
the joint increment ``dq`` [rad] that minimises

    ||Jp dq + g (t - p)||^2  +  r ||(Jr dq) x a||^2  +  lambda ||dq||^2

subject to, for each joint i,

    q_L_i - q_cmd_i  <=  dq_i  <=  q_U_i - q_cmd_i        (position limits)
    -qdot_max_i dt   <=  dq_i  <=  qdot_max_i dt          (speed limits)

Here ``g = gain * dt`` is the per-tick gain (a fraction of the whole step, so
that the commanded motion is rate independent), ``r = eta / zeta`` the axis
weight and ``lambda`` the damping.

Units that make ``r`` meaningful: the position residual is in metres, the axis
residual ``(Jr dq) x a`` is the change of a unit vector (radians of tilt for
small steps). ``r`` is therefore in m^2/rad^2: with ``r = 1`` a tilt of 1 mrad
costs as much as 1 mm of tip error; ``r = 1e-4`` would make 1 mrad cost as
much as 10 um. ``lambda`` is in m^2/rad^2 too: it competes with ``||Jp dq||^2``
and only matters where a direction moves the tip by less than about
``sqrt(lambda)`` m/rad.

Scaling. OSQP works on ``z = dq / s`` with ``s_i = qdot_max_i dt``, so the
speed limits are ``|z_i| <= 1`` and every variable is of order one whatever the
rate; the objective is divided by ``mean(s^2)`` so that ``P`` is of order one
too. In OSQP form (``min 1/2 z'Pz + c'z  s.t.  l <= A z <= u``):

    P = S H S / s2,   H = Jp'Jp + r Ja'Ja + lambda I,   Ja = -[a]x Jr
    c = g S Jp'(t - p) / s2
    A = I (7 x 7),    l = max(-1, (q_L - q_cmd)/s),  u = min(1, (q_U - q_cmd)/s)

``P`` is stored as the dense upper triangle (28 entries, column-major), so the
sparsity pattern never changes and the solver is updated in place.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.sparse as sp

from iiwa_mj.errors import InvalidInputError

DEFAULT_GAIN_PER_S = 2.5
"""Default position gain [1/s]: the per-tick gain is ``gain * dt``."""

DEFAULT_DAMPING = 1e-4
"""Default damping ``lambda`` [m^2/rad^2]."""

DEFAULT_MAX_TIP_SPEED = 0.5
"""Default cap on the tip speed one step asks for [m/s]."""


@dataclasses.dataclass(frozen=True)
class ObjectiveWeights:
    """The knobs of the objective.

    Attributes:
        r: Axis weight ``eta / zeta`` [m^2/rad^2]; 0 is the report's Part A.
        gain_per_s: Position gain [1/s]; the per-tick gain is ``gain_per_s * dt``
            and must come out in (0, 1].
        damping: Damping ``lambda`` [m^2/rad^2].
        max_tip_speed: Cap on the tip speed a step asks for [m/s]: the step
            target ``g (t - p)`` is shortened to at most ``max_tip_speed * dt``.
    """

    r: float = 0.0
    gain_per_s: float = DEFAULT_GAIN_PER_S
    damping: float = DEFAULT_DAMPING
    max_tip_speed: float = DEFAULT_MAX_TIP_SPEED

    def __post_init__(self) -> None:
        for name in ("r", "gain_per_s", "damping", "max_tip_speed"):
            value = getattr(self, name)
            if not np.isfinite(value):
                raise InvalidInputError(name, f"must be a finite number, got {value}")
        if self.r < 0.0:
            raise InvalidInputError("r", f"must be >= 0 (0 = position only), got {self.r}")
        if self.gain_per_s <= 0.0:
            raise InvalidInputError("gain_per_s", f"must be > 0 [1/s], got {self.gain_per_s}")
        if self.damping < 0.0:
            raise InvalidInputError("damping", f"must be >= 0, got {self.damping}")
        if self.max_tip_speed <= 0.0:
            raise InvalidInputError("max_tip_speed", f"must be > 0 [m/s], got {self.max_tip_speed}")


@dataclasses.dataclass(frozen=True)
class QuadraticProgram:
    """One tick's QP in OSQP form, in the scaled variable ``z = dq / s``.

    Copies, safe to keep: for inspection and tests.

    Attributes:
        P: Objective Hessian, upper triangle, (7, 7) CSC.
        c: Objective linear term, (7,).
        A: Constraint matrix, (m, 7) CSC.
        lower: Constraint lower bounds, (m,).
        upper: Constraint upper bounds, (m,).
        scale: ``s``, the increment per unit of ``z`` [rad], (7,).
    """

    P: sp.csc_matrix
    c: np.ndarray
    A: sp.csc_matrix
    lower: np.ndarray
    upper: np.ndarray
    scale: np.ndarray

    def objective(self, dq: np.ndarray) -> float:
        """The objective ``1/2 z'Pz + c'z`` at increment ``dq`` [rad] (full P, not triangle)."""
        z = dq / self.scale
        P_full = self.P + sp.triu(self.P, k=1).T
        return float(0.5 * z @ (P_full @ z) + self.c @ z)


class IncrementProblem:
    """Builds the QP of a tick into fixed buffers, with a fixed sparsity pattern.

    Args:
        q_lower: Joint lower limits [rad], (n,).
        q_upper: Joint upper limits [rad], (n,).
        qdot_max: Joint speed limits [rad/s], (n,).
        dt: Control period [s].
        weights: Objective weights.
    """

    def __init__(
        self,
        q_lower: np.ndarray,
        q_upper: np.ndarray,
        qdot_max: np.ndarray,
        dt: float,
        weights: ObjectiveWeights,
    ) -> None:
        n = len(q_lower)
        self.n = n
        self.dt = float(dt)
        self.weights = weights
        self.gain = weights.gain_per_s * self.dt
        if not 0.0 < self.gain <= 1.0:
            raise InvalidInputError(
                "gain_per_s",
                f"gain_per_s * dt = {self.gain:g} must lie in (0, 1]; "
                f"accepted gain_per_s at this rate: (0, {1.0 / self.dt:g}]",
            )
        self.q_lower = np.asarray(q_lower, dtype=float)
        self.q_upper = np.asarray(q_upper, dtype=float)
        self.scale = np.asarray(qdot_max, dtype=float) * self.dt  # s [rad per unit z]
        self._inv_scale = 1.0 / self.scale
        self._inv_s2 = 1.0 / float(np.mean(self.scale**2))

        # Upper triangle of a dense n x n matrix in CSC (column-major) order.
        rows, cols = np.triu_indices(n)
        order = np.lexsort((rows, cols))
        self._triu_rows, self._triu_cols = rows[order], cols[order]
        self._triu_flat = self._triu_rows * n + self._triu_cols
        self.P_indices = self._triu_rows.astype(np.int32)
        self.P_indptr = np.concatenate([[0], np.cumsum(np.bincount(self._triu_cols, minlength=n))]).astype(np.int32)

        # Buffers, reused every tick.
        self.P_data = np.zeros(len(self._triu_flat))
        self.c = np.zeros(n)
        self.lower = np.zeros(n)
        self.upper = np.zeros(n)
        self.A = sp.identity(n, format="csc")
        self._H = np.zeros((n, n))
        self._H_tmp = np.zeros((n, n))
        self._jp_s = np.zeros((3, n))
        self._ja = np.zeros((3, n))
        self._neg_skew_a = np.zeros((3, 3))
        self._err = np.zeros(3)
        self._damp_diag = weights.damping * self.scale**2 * self._inv_s2
        self._diag = np.arange(n) * (n + 1)
        self._max_step = weights.max_tip_speed * self.dt

    def build(
        self,
        tip: np.ndarray,
        tool_axis: np.ndarray,
        jac_pos: np.ndarray,
        jac_rot: np.ndarray,
        goal: np.ndarray,
        q_cmd: np.ndarray,
    ) -> None:
        """Fills the buffers ``P_data``, ``c``, ``lower``, ``upper`` for one tick.

        Args:
            tip: Measured tip position [m], (3,).
            tool_axis: Measured tool axis, unit, (3,).
            jac_pos: Tip linear Jacobian ``Jp`` [m/rad], (3, n).
            jac_rot: Tip angular Jacobian ``Jr`` [1], (3, n).
            goal: Goal position [m], (3,).
            q_cmd: Position commanded now [rad], (n,).
        """
        inv_s2 = self._inv_s2
        # Position term, in scaled columns: Jp S.
        np.multiply(jac_pos, self.scale, out=self._jp_s)
        np.matmul(self._jp_s.T, self._jp_s, out=self._H)
        r = self.weights.r
        if r > 0.0:
            # (Jr dq) x a = -[a]x Jr dq
            a0, a1, a2 = tool_axis
            k = self._neg_skew_a
            k[0, 1], k[0, 2] = a2, -a1
            k[1, 0], k[1, 2] = -a2, a0
            k[2, 0], k[2, 1] = a1, -a0
            np.matmul(k, jac_rot, out=self._ja)
            np.multiply(self._ja, self.scale, out=self._ja)
            np.matmul(self._ja.T, self._ja, out=self._H_tmp)
            self._H_tmp *= r
            self._H += self._H_tmp
        self._H *= inv_s2
        flat = self._H.reshape(-1)
        flat[self._diag] += self._damp_diag
        np.take(flat, self._triu_flat, out=self.P_data)

        np.subtract(tip, goal, out=self._err)
        step = self.gain * float(np.sqrt(self._err @ self._err))
        factor = self.gain if step <= self._max_step else self.gain * self._max_step / step
        self._err *= factor * inv_s2
        np.matmul(self._err, self._jp_s, out=self.c)

        np.subtract(self.q_lower, q_cmd, out=self.lower)
        self.lower *= self._inv_scale
        np.maximum(self.lower, -1.0, out=self.lower)
        np.subtract(self.q_upper, q_cmd, out=self.upper)
        self.upper *= self._inv_scale
        np.minimum(self.upper, 1.0, out=self.upper)

    def P_matrix(self) -> sp.csc_matrix:
        """The current ``P`` (upper triangle) as a new CSC matrix."""
        n = self.n
        return sp.csc_matrix((self.P_data.copy(), self.P_indices, self.P_indptr), shape=(n, n))

    def snapshot(self) -> QuadraticProgram:
        """A copy of the QP last built, for inspection."""
        return QuadraticProgram(
            P=self.P_matrix(),
            c=self.c.copy(),
            A=self.A.copy(),
            lower=self.lower.copy(),
            upper=self.upper.copy(),
            scale=self.scale.copy(),
        )
