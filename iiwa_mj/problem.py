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

The virtual fixture (optional, :mod:`iiwa_mj.fixture`) adds one row per face
``u_k`` of a polytope inscribed in the sphere of radius ``eps``, on
``d = (t - p) + tau Jp qdot``, where the tip is headed: the measured offset
plus the way it will still coast. The position servos lag their command like a
first-order system of time constant ``tau = kv / kp`` (0.1 s here), so a tip
moving at ``Jp qdot`` has about ``tau Jp qdot`` still to go; at rest nothing is
owed, including the static sag under gravity, which the integrated command
holds and which never comes back. The rows differ before and after capture
(the first tick ``d`` lies inside the polytope):

    approach:  u_k . (d + Jp dq)  <=  max(b, u_k . d)
    captured:  u_k . (d + Jp dq)  <=  b + sigma,      sigma >= 0

On approach, ``dq = 0`` is feasible wherever the tip is: a face already
satisfied stays satisfied and a violated face may not be violated more, so the
tip may only approach (``sigma`` is held at 0). Once captured, every face must
hold: a disturbance that carries ``d`` out makes the increment pull it back in
the same tick, as far as the joint limits allow. The joint limits are hard;
where they do not allow it, the slack ``sigma`` [m] takes up the rest at the
cost ``W1 sigma + W2 sigma^2`` (large), ``dq = 0`` with ``sigma`` equal to the
violation being always feasible, and the tick is counted as one where the
fixture gave. In OSQP form the rows are ``(U Jp S / f) z - sigma / f <= (rhs -
U d) / f`` with ``f = sqrt(mean(s^2))`` metres, of order one like the rest.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.sparse as sp

from iiwa_mj.errors import InvalidInputError
from iiwa_mj.fixture import SphereFixture

DEFAULT_GAIN_PER_S = 2.5
"""Default position gain [1/s]: the per-tick gain is ``gain * dt``."""

DEFAULT_DAMPING = 1e-4
"""Default damping ``lambda`` [m^2/rad^2]."""

DEFAULT_MAX_TIP_SPEED = 0.5
"""Default cap on the tip speed one step asks for [m/s]."""

SLACK_WEIGHT_LINEAR = 0.0
SLACK_WEIGHT_QUADRATIC = 1e8
"""Costs of the fixture's slack, in the scaled objective where a residual of one
step (``f`` metres) costs about 1: the fixture gives only where it must."""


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
    """One tick's QP in OSQP form, in the scaled variable ``x = (dq / s, sigma / f)``.

    Copies, safe to keep: for inspection and tests.

    Attributes:
        P: Objective Hessian, upper triangle, (nx, nx) CSC; nx = 7, or 8 with
            the fixture's slack.
        c: Objective linear term, (nx,).
        A: Constraint matrix, (m, nx) CSC: nx box rows, then the fixture's.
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

    def objective(self, dq: np.ndarray, slack: float = 0.0) -> float:
        """The objective ``1/2 x'Px + c'x`` at increment ``dq`` [rad] (and fixture slack, scaled)."""
        x = np.zeros(self.P.shape[0])
        x[: len(dq)] = dq / self.scale
        if len(x) > len(dq):
            x[len(dq)] = slack
        P_full = self.P + sp.triu(self.P, k=1).T
        return float(0.5 * x @ (P_full @ x) + self.c @ x)


class IncrementProblem:
    """Builds the QP of a tick into fixed buffers, with a fixed sparsity pattern.

    Args:
        q_lower: Joint lower limits [rad], (n,).
        q_upper: Joint upper limits [rad], (n,).
        qdot_max: Joint speed limits [rad/s], (n,).
        dt: Control period [s].
        weights: Objective weights.
        fixture: The virtual fixture's polytope, or None for none.
        servo_lag_s: The servos' time constant ``tau`` [s], for the fixture.
    """

    def __init__(
        self,
        q_lower: np.ndarray,
        q_upper: np.ndarray,
        qdot_max: np.ndarray,
        dt: float,
        weights: ObjectiveWeights,
        fixture: SphereFixture | None = None,
        servo_lag_s: float = 0.0,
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
        self.fixture = fixture
        self.servo_lag_s = float(servo_lag_s)
        self.captured = False
        """Whether the fixture has captured the tip (see the module docstring)."""

        # Variables x = (z, [sigma]): with a fixture, one slack after the joints.
        has_slack = fixture is not None
        nx = n + int(has_slack)
        self.nx = nx
        k = 0 if fixture is None else fixture.rows
        self.m = nx + k

        # P: the dense upper triangle of the joints' block in CSC (column-major)
        # order, then the slack's diagonal entry.
        rows, cols = np.triu_indices(n)
        order = np.lexsort((rows, cols))
        triu_rows, triu_cols = rows[order], cols[order]
        self._triu_flat = triu_rows * n + triu_cols
        self.P_indices = np.concatenate([triu_rows, [n] * has_slack]).astype(np.int32)
        counts = np.bincount(triu_cols, minlength=n).tolist() + [1] * has_slack
        self.P_indptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
        self.P_data = np.zeros(len(self.P_indices))
        self._P_joints = self.P_data[: len(self._triu_flat)]

        # A: identity rows for every variable (their boxes), then one row per
        # fixture face. Column-major data of shape (nx, 1 + k): per column, its
        # identity entry then its k face entries, so A_data is the CSC data.
        self._A_cols = np.zeros((nx, 1 + k))
        self._A_cols[:, 0] = 1.0
        self.A_data = self._A_cols.reshape(-1)
        self.A_indices = np.tile(np.concatenate([[0], np.arange(nx, nx + k)]), nx).astype(np.int32)
        self.A_indices[:: 1 + k] = np.arange(nx)
        self.A_indptr = (np.arange(nx + 1) * (1 + k)).astype(np.int32)

        self.c = np.zeros(nx)
        self.lower = np.full(self.m, -np.inf)
        self.upper = np.zeros(self.m)
        self._box_lower = self.lower[:n]
        self._box_upper = self.upper[:n]

        self._fix_scale = float(np.sqrt(np.mean(self.scale**2)))
        if fixture is not None:
            self._A_cols[n, 1:] = -1.0  # - sigma / f in every face row
            self.P_data[-1] = SLACK_WEIGHT_QUADRATIC
            self.c[n] = SLACK_WEIGHT_LINEAR
            self.lower[n] = 0.0
            self._dirs = fixture.directions.copy()  # (k, 3)
            self._dirs_t_scaled = fixture.directions.T / self._fix_scale  # (3, k)
            self._fix_rows = np.zeros((n, k))
            self._fix_upper = self.upper[nx:]
            self._ahead = np.zeros(3)
            self._face_dist = np.zeros(k)

        self._H = np.zeros((n, n))
        self._H_tmp = np.zeros((n, n))
        self._jp_s = np.zeros((3, n))
        self._ja = np.zeros((3, n))
        self._neg_skew_a = np.zeros((3, 3))
        self._err = np.zeros(3)
        self._c_joints = self.c[:n]
        self._damp_diag = weights.damping * self.scale**2 * self._inv_s2
        self._diag = np.arange(n) * (n + 1)
        self._max_step = weights.max_tip_speed * self.dt

    def reset_capture(self) -> None:
        """Back to the approach rows (for a new goal)."""
        self.captured = False

    def build(
        self,
        tip: np.ndarray,
        tool_axis: np.ndarray,
        jac_pos: np.ndarray,
        jac_rot: np.ndarray,
        goal: np.ndarray,
        q_cmd: np.ndarray,
        qdot: np.ndarray | None = None,
    ) -> None:
        """Fills the buffers ``P_data``, ``c``, ``A_data``, ``lower``, ``upper`` for one tick.

        Args:
            tip: Measured tip position [m], (3,).
            tool_axis: Measured tool axis, unit, (3,).
            jac_pos: Tip linear Jacobian ``Jp`` [m/rad], (3, n).
            jac_rot: Tip angular Jacobian ``Jr`` [1], (3, n).
            goal: Goal position [m], (3,).
            q_cmd: Position commanded now [rad], (n,).
            qdot: Measured joint speeds [rad/s], (n,); needed with a fixture.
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
        np.take(flat, self._triu_flat, out=self._P_joints)

        np.subtract(tip, goal, out=self._err)
        step = self.gain * float(np.sqrt(self._err @ self._err))
        factor = self.gain if step <= self._max_step else self.gain * self._max_step / step
        self._err *= factor * inv_s2
        np.matmul(self._err, self._jp_s, out=self._c_joints)

        lo, hi = self._box_lower, self._box_upper
        np.subtract(self.q_lower, q_cmd, out=lo)
        lo *= self._inv_scale
        np.maximum(lo, -1.0, out=lo)
        np.subtract(self.q_upper, q_cmd, out=hi)
        hi *= self._inv_scale
        np.minimum(hi, 1.0, out=hi)

        if self.fixture is not None:
            if qdot is None:
                raise ValueError("qdot is needed to build the fixture rows")
            self._build_fixture(tip, jac_pos, goal, qdot)

    def _build_fixture(self, tip: np.ndarray, jac_pos: np.ndarray, goal: np.ndarray, qdot: np.ndarray) -> None:
        # d = (t - p) + tau Jp qdot: where the tip is headed.
        np.matmul(jac_pos, qdot, out=self._ahead)
        self._ahead *= self.servo_lag_s
        self._ahead += tip
        self._ahead -= goal
        # Rows (U Jp S / f), stored transposed as the CSC columns.
        np.matmul(self._jp_s.T, self._dirs_t_scaled, out=self._fix_rows)
        self._A_cols[: self.n, 1:] = self._fix_rows
        # Right-hand sides (rhs - U d) / f.
        np.matmul(self._dirs, self._ahead, out=self._face_dist)
        upper = self._fix_upper
        np.subtract(self.fixture.offset, self._face_dist, out=upper)  # type: ignore[union-attr]
        if not self.captured and upper.min() >= 0.0:
            self.captured = True
        if self.captured:
            self.upper[self.n] = np.inf  # the slack may take up what the joint limits refuse
        else:
            np.maximum(upper, 0.0, out=upper)
            self.upper[self.n] = 0.0
        upper *= 1.0 / self._fix_scale

    def P_matrix(self) -> sp.csc_matrix:
        """The current ``P`` (upper triangle) as a new CSC matrix."""
        return sp.csc_matrix((self.P_data.copy(), self.P_indices, self.P_indptr), shape=(self.nx, self.nx))

    def A_matrix(self) -> sp.csc_matrix:
        """The current constraint matrix ``A`` (m, nx) as a new CSC matrix."""
        return sp.csc_matrix((self.A_data.copy(), self.A_indices, self.A_indptr), shape=(self.m, self.nx))

    @property
    def fixture_scale(self) -> float:
        """Metres per unit of a fixture row, ``f``."""
        return self._fix_scale

    def face_rows(self) -> np.ndarray:
        """The fixture rows' joint block ``U Jp S / f``, (k, n), a view (transposed storage)."""
        return self._A_cols[: self.n, 1:].T

    def snapshot(self) -> QuadraticProgram:
        """A copy of the QP last built, for inspection."""
        return QuadraticProgram(
            P=self.P_matrix(),
            c=self.c.copy(),
            A=self.A_matrix(),
            lower=self.lower.copy(),
            upper=self.upper.copy(),
            scale=self.scale.copy(),
        )
