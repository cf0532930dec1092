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
rate; the objective is divided by ``s2 = mean(s^2)`` so that its terms are of
order one too. The tip's step gets a variable of its own, ``y = Jp S z / f``
with ``f = sqrt(s2)`` metres, tied to ``z`` by three equality rows; the
per-tick Jacobian then sits in those 21 entries of ``A`` only, the position
term has the constant Hessian ``I`` in ``y``, and the fixture's faces (below)
are constant rows in ``y``. In OSQP form (``min 1/2 x'Px + c'x  s.t.
l <= A x <= u``, ``x = (z, y[, sigma])``):

    P = blockdiag(Ga'Ga + D^2,  I  [, W])       Ga = sqrt(r) (-[a]x Jr) S / f
                                                D = sqrt(lambda) S / f
    c = (0,  g' (t - p) / f  [, 0])              g' = g, or less: see max_tip_speed
    rows  z                 in [max(-1, (q_L - q_cmd)/s), min(1, (q_U - q_cmd)/s)]
          Jp S z / f - y    =  0

The ``z`` block of ``P`` is the dense upper triangle (28 entries) when
``r > 0`` and its diagonal (constant) when ``r = 0``; either way the sparsity
pattern never changes and the solver is updated in place.

The virtual fixture (optional, :mod:`iiwa_mj.fixture`) adds one row per face
``u_k`` of a polytope inscribed in the sphere of radius ``eps``, on
``d = (t - p) + tau Jp qdot``, where the tip is headed: the measured offset
plus the way it will still coast. The position servos lag their command like a
first-order system of time constant ``tau = kv / kp`` (0.1 s here), so a tip
moving at ``Jp qdot`` has about ``tau Jp qdot`` still to go; at rest nothing is
owed, including the static sag under gravity, which the integrated command
holds and which never comes back. The rows act once ``d`` is within
``APPROACH_ZONE`` sphere radii of the goal (15 mm), and differ before and
after capture (the first tick ``d`` lies inside the polytope):

    approach:  u_k . (d + Jp dq)  <=  max(b, u_k . d)
    captured:  u_k . (d + Jp dq)  <=  b + sigma,      sigma >= 0

On approach, ``dq = 0`` is feasible wherever the tip is: a face already
satisfied stays satisfied and a violated face may not be violated more, so the
tip may only approach (``sigma`` is held at 0). Once captured, every face must
hold: a disturbance that carries ``d`` out makes the increment pull it back in
the same tick, as far as the joint limits allow. The joint limits are hard;
where they do not allow it, the slack ``sigma`` [m] takes up the rest at the
cost ``W sigma^2`` (large), ``dq = 0`` with ``sigma`` equal to the
violation being always feasible, and the tick is counted as one where the
fixture gave. In OSQP form the rows are ``U y - sigma / f <= (rhs - U d) / f``:
constant in their entries, with the slack in units of ``f``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import scipy.sparse as sp

from iiwa_mj.errors import InvalidInputError
from iiwa_mj.fixture import SphereFixture
from iiwa_mj.model import MAX_JOINT_SPEED, MIN_JOINT_SPEED
from iiwa_mj.validation import finite_number, joint_limits, positive_vector

DEFAULT_GAIN_PER_S = 2.5
"""Default position gain [1/s]: the per-tick gain is ``gain * dt``."""

DEFAULT_DAMPING = 1e-4
"""Default damping ``lambda`` [m^2/rad^2]."""

DEFAULT_MAX_TIP_SPEED = 0.5
"""Default cap on the tip speed one step asks for [m/s]."""

MAX_R = 100.0
"""Largest accepted axis weight [m^2/rad^2]: at 100 a tilt of 1 mrad already
costs as much as 10 mm of tip error, and beyond a few hundred OSQP's
iterations climb into the thousands and ticks start to be held."""

MAX_DAMPING = 1e-2
"""Largest accepted damping [m^2/rad^2]: at 1e-2 a joint direction moving the
tip by less than 0.1 m/rad is already held back; much more and the arm crawls."""

APPROACH_ZONE = 5.0
"""The fixture's faces act within this many sphere radii of the goal (15 mm for
3 mm): from there in, the tip may only approach. From farther, rows that let
no face's violation grow would allow only straight-line tip motion, and the
arm often cannot move its tip straight at a distant goal (measured: the
reachable goal (1.0, 0, 0.36) from q0 stuck 1.1 m away)."""

INFINITY = 1e30
"""OSQP's infinity (OSQP_INFTY): an absent bound."""

BOX_ROOM_SLACK = 1e-6
"""Steps of room to a limit left unused when counting builds that keep the speed
box (rounding in ``q / s`` is some 1e-13 steps)."""

_OFF, _APPROACH, _CAPTURED = 0, 1, 2  # the fixture's rows this tick
_max = np.maximum.reduce

SLACK_WEIGHT = 1e8
"""Cost ``W`` of the fixture's slack (``W sigma^2 / 2`` in the scaled objective,
where a residual of one step, ``f`` metres, costs about 1): the fixture gives
only where it must. No linear term: it would set the scale of OSQP's relative
dual tolerance far above the joints' terms and stop it early."""


@dataclasses.dataclass(frozen=True)
class ObjectiveWeights:
    """The knobs of the objective.

    Attributes:
        r: Axis weight ``eta / zeta`` [m^2/rad^2] in ``[0, MAX_R]``; 0 is the
            report's Part A.
        gain_per_s: Position gain [1/s], > 0; the per-tick gain is
            ``gain_per_s * dt`` and must come out in (0, 1] (checked by
            :class:`IncrementProblem`, which knows ``dt``).
        damping: Damping ``lambda`` [m^2/rad^2] in ``[0, MAX_DAMPING]``.
        max_tip_speed: Cap on the tip speed a step asks for [m/s], > 0: the
            step target ``g (t - p)`` is shortened to at most ``max_tip_speed * dt``.

    Raises:
        InvalidInputError: If a weight is not a finite number in its range
            (the message names it and gives the range).
    """

    r: float = 0.0
    gain_per_s: float = DEFAULT_GAIN_PER_S
    damping: float = DEFAULT_DAMPING
    max_tip_speed: float = DEFAULT_MAX_TIP_SPEED

    def __post_init__(self) -> None:
        checks = (
            ("r", {"minimum": 0.0, "maximum": MAX_R, "unit": "m^2/rad^2"}),
            ("gain_per_s", {"minimum": 0.0, "strict": True, "unit": "/s"}),
            ("damping", {"minimum": 0.0, "maximum": MAX_DAMPING, "unit": "m^2/rad^2"}),
            ("max_tip_speed", {"minimum": 0.0, "strict": True, "unit": "m/s"}),
        )
        for name, bounds in checks:
            object.__setattr__(self, name, finite_number(getattr(self, name), name, **bounds))  # type: ignore[arg-type]


@dataclasses.dataclass(frozen=True)
class QuadraticProgram:
    """One tick's QP in OSQP form, in ``x = (dq / s, y[, sigma / f])`` (module docstring).

    Copies, safe to keep: for inspection and tests.

    Attributes:
        P: Objective Hessian, upper triangle, (nx, nx) CSC.
        c: Objective linear term, (nx,).
        A: Constraint matrix, (m, nx) CSC: the joint box, the tip-step rows,
            then (with a fixture) the slack's bound and the faces.
        lower: Constraint lower bounds, (m,).
        upper: Constraint upper bounds, (m,).
        scale: ``s``, the increment per unit of ``z`` [rad], (n,).
    """

    P: sp.csc_matrix
    c: np.ndarray
    A: sp.csc_matrix
    lower: np.ndarray
    upper: np.ndarray
    scale: np.ndarray

    def variables(self, dq: np.ndarray, slack: float = 0.0) -> np.ndarray:
        """The QP's variables for increment ``dq`` [rad]: ``z``, the tip step ``y`` it makes, and the slack."""
        n = len(dq)
        x = np.zeros(self.P.shape[0])
        x[:n] = dq / self.scale
        x[n : n + 3] = self.A[n : n + 3, :n] @ x[:n]
        if len(x) > n + 3:
            x[n + 3] = slack
        return x

    def objective(self, dq: np.ndarray, slack: float = 0.0) -> float:
        """The objective ``1/2 x'Px + c'x`` at increment ``dq`` [rad] (full P, not the triangle)."""
        x = self.variables(dq, slack)
        P_full = self.P + sp.triu(self.P, k=1).T
        return float(0.5 * x @ (P_full @ x) + self.c @ x)

    def feasible(self, x: np.ndarray, tol: float = 1e-12) -> bool:
        """Whether ``x`` satisfies every row to ``tol``."""
        rows = self.A @ x
        return bool(np.all(rows >= self.lower - tol) and np.all(rows <= self.upper + tol))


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

    Raises:
        InvalidInputError: If the limits are not ``n`` finite numbers each, a
            lower limit is not below its upper limit, a speed limit is not
            positive, ``dt`` is not a positive finite period, or the per-tick
            gain ``gain_per_s * dt`` leaves (0, 1].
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
        n = int(np.size(q_lower))
        if n < 1:
            raise InvalidInputError("q_lower", "no joints; accepted: one finite number [rad] per joint")
        self.n = n
        self.dt = finite_number(dt, "dt", minimum=0.0, strict=True, maximum=1.0, unit="s")
        self.weights = weights
        self.gain = weights.gain_per_s * self.dt
        if not 0.0 < self.gain <= 1.0:
            raise InvalidInputError(
                "gain_per_s",
                f"gain_per_s * dt = {self.gain:g} must lie in (0, 1]; "
                f"accepted gain_per_s at this rate: (0, {1.0 / self.dt:g}]",
            )
        self.q_lower, self.q_upper = joint_limits(q_lower, q_upper, n)
        qdot_max = positive_vector(qdot_max, "qdot_max", n, "rad/s", MAX_JOINT_SPEED, MIN_JOINT_SPEED)
        servo_lag_s = finite_number(servo_lag_s, "servo_lag_s", minimum=0.0, unit="s")
        self.scale = qdot_max * self.dt  # s [rad per unit z]
        self._inv_scale = 1.0 / self.scale
        self._f = float(np.sqrt(np.mean(self.scale**2)))  # metres per unit of y (and of sigma)
        self._col_scale = self.scale / self._f
        self.fixture = fixture
        self.servo_lag_s = float(servo_lag_s)
        self.captured = False
        """Whether the fixture has captured the tip (see the module docstring)."""

        has_slack = fixture is not None
        k = 0 if fixture is None else fixture.rows
        self.nx = n + 3 + int(has_slack)
        self.slack_index = n + 3 if has_slack else -1
        """Index of the slack in ``x`` (-1 without a fixture)."""
        self.m = n + 3 + (1 + k if has_slack else 0)
        self._face_row0 = n + 4  # first face row, with a fixture

        # --- P: the z block (dense triangle when r > 0, else its diagonal), I for y, W for sigma.
        self._axis = weights.r > 0.0
        damping = weights.damping * self._col_scale**2  # diagonal of D^2
        if self._axis:
            rows, cols = np.triu_indices(n)
            order = np.lexsort((rows, cols))
            z_rows, z_cols = rows[order], cols[order]
        else:
            z_rows = z_cols = np.arange(n)
        self._triu_flat = z_rows * n + z_cols
        extra = np.arange(n, self.nx)
        self.P_indices = np.concatenate([z_rows, extra]).astype(np.int32)
        counts = np.bincount(z_cols, minlength=n).tolist() + [1] * len(extra)
        self.P_indptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
        self.P_data = np.zeros(len(self.P_indices))
        self._P_z = self.P_data[: len(self._triu_flat)]
        self._P_z[z_rows == z_cols] = damping
        self.P_data[len(self._triu_flat) : len(self._triu_flat) + 3] = 1.0
        if has_slack:
            self.P_data[-1] = SLACK_WEIGHT
        self.P_changes = self._axis
        """Whether P changes from tick to tick (only the axis term makes it)."""

        # --- A, column by column (CSC): z_j: box row j, tip-step rows n..n+2;
        # y_i: its tip-step row, the faces; sigma: its bound row, the faces.
        face_rows = np.arange(self._face_row0, self._face_row0 + k)
        indices = [np.array([j, n, n + 1, n + 2]) for j in range(n)]
        data = [np.array([1.0, 0.0, 0.0, 0.0]) for _ in range(n)]
        for i in range(3):
            indices.append(np.concatenate([[n + i], face_rows]))
            data.append(np.concatenate([[-1.0], fixture.directions[:, i] if fixture is not None else []]))
        if has_slack:
            indices.append(np.concatenate([[n + 3], face_rows]))
            data.append(np.concatenate([[1.0], -np.ones(k)]))
        self.A_indices = np.concatenate(indices).astype(np.int32)
        self.A_indptr = np.concatenate([[0], np.cumsum([len(i) for i in indices])]).astype(np.int32)
        self.A_data = np.concatenate(data)
        # The same QP without the fixture's faces and slack ("free"): its rows,
        # bounds, c and P are prefixes of the full ones (views); its A is its
        # own, and holds the per-tick tip-step entries Jp S / f, which
        # sync_full() copies into the full A when the full QP is needed.
        self.free_nx = n + 3
        free_cols = [np.array([j, n, n + 1, n + 2]) for j in range(n)] + [np.array([n + i]) for i in range(3)]
        self.free_A_indices = np.concatenate(free_cols).astype(np.int32)
        self.free_A_indptr = np.concatenate([[0], np.cumsum([len(c) for c in free_cols])]).astype(np.int32)
        self.free_A_data = self.A_data if fixture is None else np.concatenate([self.A_data[: 4 * n], -np.ones(3)])
        self._A_z_block = self.A_data[: 4 * n]
        self._free_A_z_block = self.free_A_data[: 4 * n]
        # The tip-step entries Jp S / f of the z columns, as a (n, 3) view: G'.
        self._A_step_t = self.free_A_data[: 4 * n].reshape(n, 4)[:, 1:]

        # --- c and bounds.
        self.c = np.zeros(self.nx)
        self._c_y = self.c[n : n + 3]
        self.lower = np.zeros(self.m)
        self.upper = np.zeros(self.m)
        self._box_lower = self.lower[:n]
        self._box_upper = self.upper[:n]
        self._lower_s = self.q_lower * self._inv_scale
        self._upper_s = self.q_upper * self._inv_scale
        self._q_s = np.zeros(n)
        self._speed_box_builds = 0  # builds within a step that may keep the box [-1, 1] (_fill_box)
        self._ones = np.ones(n)
        self._minus_ones = -self._ones
        # The free QP's vectors: views, made once (OSQP reads them every tick).
        self.free_P_data = self.P_data[: len(self.P_data) - (self.nx - self.free_nx)]
        """``P``'s data without the slack's entry (a view)."""
        self.free_c = self.c[: self.free_nx]
        """``c`` without the slack (a view)."""
        self.free_lower = self.lower[: self.free_nx]
        """Lower bounds of the joint box and tip-step rows (a view)."""
        self.free_upper = self.upper[: self.free_nx]
        """Upper bounds of the joint box and tip-step rows (a view)."""
        self._inv_f = 1.0 / self._f
        if has_slack:
            self.lower[self._face_row0 :] = -INFINITY
            self._fix_upper = self.upper[self._face_row0 :]
            self._dirs = fixture.directions.copy()  # (k, 3)
            self._approach_radius_sq = (APPROACH_ZONE * fixture.radius) ** 2
            # d / f, where the tip is headed in units of f, as floats; the
            # array is scratch for Jp qdot, and holds d / f only where a face
            # product needs it.
            self._ahead = np.zeros(3)
            self._ahead_f = (0.0, 0.0, 0.0)
            self._face_dist_f = np.zeros(k)  # u . d / f
            self._approach_rhs = np.zeros(k)
            self._face_rows_value = np.zeros(k)
            self._point = np.zeros(3)
            self._step = np.zeros(3)
            self._offset_f = fixture.offset / self._f
            # Radius of a ball inside every face (u . p <= |u| |p| <= b): b
            # itself for unit normals, as sphere_fixture makes them.
            self._normal_max = float(np.max(np.linalg.norm(self._dirs, axis=1)))
            self._ball_f_sq = (self._offset_f / self._normal_max) ** 2
            self._face_state = _OFF
            self._bounds_fresh = False

        # --- Work buffers.
        self._G_pos = self._A_step_t.T  # Jp S / f, (3, n), a view into A's data
        if self._axis:
            self._G_rest = np.zeros((3 + n, n))  # [Ga; D]
            self._G_rest[3:] = np.diag(np.sqrt(weights.damping) * self._col_scale)
            self._G_axis = self._G_rest[:3]
            self._axis_scale = np.sqrt(weights.r) * self._col_scale
            self._neg_skew_a = np.zeros((3, 3))
            self._H = np.zeros((n, n))
            self._H_flat = self._H.reshape(-1)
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
        within_a_step: bool = False,
    ) -> None:
        """Fills the buffers ``P_data``, ``c``, ``A_data``, ``lower``, ``upper`` for one tick.

        Every array is float64 numpy (the sensor's buffers, say): for speed,
        nothing is converted.

        Args:
            tip: Measured tip position [m], (3,).
            tool_axis: Measured tool axis, unit, (3,).
            jac_pos: Tip linear Jacobian ``Jp`` [m/rad], (3, n).
            jac_rot: Tip angular Jacobian ``Jr`` [1], (3, n).
            goal: Goal position [m], (3,).
            q_cmd: Position commanded now [rad], (n,).
            qdot: Measured joint speeds [rad/s], (n,); needed with a fixture.
            within_a_step: The caller's promise that ``q_cmd`` is within one
                step (``qdot_max dt`` a joint) of the last build's, as a
                :class:`~iiwa_mj.controller.Controller`'s commands are. The
                joint box is then filled only when a joint may have come
                within a step of a limit; elsewhere it is the speed box
                [-1, 1] already in the buffer.
        """
        # Tip-step rows: Jp S / f, written straight into A's data (G_pos is a view of them).
        np.multiply(jac_pos, self._col_scale, out=self._G_pos)
        if self._axis:
            # Ga = sqrt(r) (-[a]x Jr) S / f, since (Jr dq) x a = -[a]x Jr dq.
            a0, a1, a2 = tool_axis.tolist()
            k = self._neg_skew_a
            k[0, 1], k[0, 2] = a2, -a1
            k[1, 0], k[1, 2] = -a2, a0
            k[2, 0], k[2, 1] = a1, -a0
            np.matmul(k, jac_rot, out=self._G_axis)
            np.multiply(self._G_axis, self._axis_scale, out=self._G_axis)
            np.matmul(self._G_rest.T, self._G_rest, out=self._H)
            np.take(self._H_flat, self._triu_flat, out=self._P_z)

        # c_y = g' (t - p) / f, the step target shortened to max_tip_speed dt.
        # Three-vectors in Python floats: a numpy call costs more than its arithmetic.
        ex, ey, ez = tip.tolist()
        gx, gy, gz = goal.tolist()
        ex -= gx
        ey -= gy
        ez -= gz
        gain = self.gain
        step = gain * math.sqrt(ex * ex + ey * ey + ez * ez)
        factor = (gain if step <= self._max_step else gain * self._max_step / step) * self._inv_f
        self._c_y[:] = (ex * factor, ey * factor, ez * factor)

        if within_a_step and self._speed_box_builds > 0:
            # At the last fill every joint had room for this build's step and
            # more, and each build since moved it at most a step: the box is
            # still the speed box [-1, 1] (see _fill_box).
            self._speed_box_builds -= 1
        else:
            self._fill_box(q_cmd)

        if self.fixture is not None:
            if qdot is None:
                raise ValueError("qdot is needed to build the fixture rows")
            self._build_fixture(jac_pos, qdot, ex, ey, ez)

    def _fill_box(self, q_cmd: np.ndarray) -> None:
        # Joint box: [max(-1, q_L/s - q_cmd/s), min(1, q_U/s - q_cmd/s)] on
        # contiguous slices, with the limits pre-divided by s.
        q_s = self._q_s
        np.multiply(q_cmd, self._inv_scale, out=q_s)
        lo, hi = self._box_lower, self._box_upper
        np.subtract(self._lower_s, q_s, out=lo)
        np.subtract(self._upper_s, q_s, out=hi)
        # The room to the nearest limit, in steps of qdot_max dt, before the
        # speed box cuts it: with room m, k builds later (each moving a joint
        # at most a step) every joint still has m - k >= 1 for k <= m - 1, so
        # the box stays [-1, 1] for floor(m - 1) builds.
        below, above = lo.tolist(), hi.tolist()
        room = min(-max(below), min(above))
        np.maximum(lo, self._minus_ones, out=lo)
        np.minimum(hi, self._ones, out=hi)
        # Python's max and min may step over a NaN; the sum does not: no room then.
        finite = math.isfinite(room + sum(below) + sum(above))
        self._speed_box_builds = max(0, math.floor(room - 1.0 - BOX_ROOM_SLACK)) if finite else 0

    def _build_fixture(self, jac_pos: np.ndarray, qdot: np.ndarray, ex: float, ey: float, ez: float) -> None:
        # d = (t - p) + tau Jp qdot: where the tip is headed.
        ahead = self._ahead
        vx, vy, vz = np.dot(jac_pos, qdot, out=ahead).tolist()
        tau = self.servo_lag_s
        dx, dy, dz = ex + tau * vx, ey + tau * vy, ez + tau * vz
        inv_f = self._inv_f
        self._ahead_f = (dx * inv_f, dy * inv_f, dz * inv_f)
        self._bounds_fresh = False
        if self.captured:
            self._face_state = _CAPTURED
            return
        if dx * dx + dy * dy + dz * dz > self._approach_radius_sq:
            # Beyond the approach zone the faces are off: the arm may take any
            # path toward the goal (module docstring).
            self._face_state = _OFF
            return
        ahead[:] = self._ahead_f
        np.dot(self._dirs, ahead, out=self._face_dist_f)
        if _max(self._face_dist_f) <= self._offset_f:
            self.captured = True
            self._face_state = _CAPTURED
            return
        self._face_state = _APPROACH
        np.maximum(self._face_dist_f, self._offset_f, out=self._approach_rhs)  # max(u . d, b) / f

    def face_excess(self, z: np.ndarray) -> float:
        """How far the joint step ``z`` (scaled, (n,)) breaks the worst face of this tick, in units of ``f``.

        The faces are those of the rows this tick: on approach, a face
        violated at ``d`` may not be violated more; once captured, every face
        must hold. > 0: the worst face's excess. <= 0: every face holds; then
        the value is a bound, not always the worst face's own margin: while
        the faces are off it is ``-inf``, and where the tip is headed inside
        the ball of radius ``b / max |u|`` (``b`` the faces' offset; 1 is
        ``max |u|`` for the unit normals of :func:`iiwa_mj.fixture.sphere_fixture`), which
        lies inside every face since ``u . p <= |u| |p| <= b``, it is
        ``max |u| |p| - b``, with no face product.
        """
        state = self._face_state
        if state == _OFF:
            return -math.inf
        sx, sy, sz = np.dot(self._G_pos, z, out=self._step).tolist()
        ax, ay, az = self._ahead_f
        px, py, pz = ax + sx, ay + sy, az + sz
        r_sq = px * px + py * py + pz * pz
        if r_sq <= self._ball_f_sq:
            # Every row's bound is at least b: offset b once captured, max(b, u . d) on approach.
            return self._normal_max * math.sqrt(r_sq) - self._offset_f
        point = self._point
        point[:] = (px, py, pz)
        rows = self._face_rows_value
        np.dot(self._dirs, point, out=rows)
        if state == _CAPTURED:
            return float(_max(rows)) - self._offset_f
        rows -= self._approach_rhs
        return float(_max(rows))

    def face_bounds(self) -> None:
        """Fills the face rows' right-hand sides and the slack's bound for this tick (for the full QP).

        Built only when needed: most ticks never solve the full QP.
        """
        if self._bounds_fresh or self.fixture is None:
            return
        upper = self._fix_upper
        state = self._face_state
        if state == _OFF:
            upper.fill(INFINITY)
            self.upper[self.slack_index] = 0.0
        elif state == _APPROACH:
            # (max(b, u . d) - u . d) / f = max(b - u . d, 0) / f
            np.subtract(self._approach_rhs, self._face_dist_f, out=upper)
            self.upper[self.slack_index] = 0.0
        else:
            self._ahead[:] = self._ahead_f
            np.dot(self._dirs, self._ahead, out=self._face_dist_f)
            np.subtract(self._offset_f, self._face_dist_f, out=upper)
            self.upper[self.slack_index] = INFINITY  # the slack may take up what the joint limits refuse
        self._bounds_fresh = True

    def tip_step(self, z: np.ndarray, out: np.ndarray) -> np.ndarray:
        """The tip step ``Jp S z / f`` that ``z`` makes (in units of ``f``), into ``out`` (3,)."""
        return np.dot(self._G_pos, z, out=out)

    @property
    def faces_on(self) -> bool:
        """Whether this tick's face rows act (approach or captured); False without a fixture."""
        return self.fixture is not None and self._face_state != _OFF

    def sync_full(self) -> None:
        """Completes the full QP of this tick: the tip-step entries of A and the face bounds (no-op without fixture)."""
        if self.fixture is not None:
            np.copyto(self._A_z_block, self._free_A_z_block)
            self.face_bounds()

    def P_matrix(self, free: bool = False) -> sp.csc_matrix:
        """The current ``P`` (upper triangle) as a new CSC matrix; ``free``: without the slack."""
        if free:
            nx = self.free_nx
            return sp.csc_matrix(
                (self.free_P_data.copy(), self.P_indices[: len(self.free_P_data)], self.P_indptr[: nx + 1]),
                shape=(nx, nx),
            )
        return sp.csc_matrix((self.P_data.copy(), self.P_indices, self.P_indptr), shape=(self.nx, self.nx))

    def A_matrix(self, free: bool = False) -> sp.csc_matrix:
        """The current constraint matrix ``A`` (m, nx) as a new CSC matrix; ``free``: without the fixture."""
        if free:
            nx = self.free_nx
            return sp.csc_matrix((self.free_A_data.copy(), self.free_A_indices, self.free_A_indptr), shape=(nx, nx))
        self.sync_full()
        return sp.csc_matrix((self.A_data.copy(), self.A_indices, self.A_indptr), shape=(self.m, self.nx))

    @property
    def fixture_scale(self) -> float:
        """Metres per unit of the tip step, a fixture row and the slack: ``f``."""
        return self._f

    def snapshot(self) -> QuadraticProgram:
        """A copy of the QP last built, for inspection."""
        self.sync_full()
        return QuadraticProgram(
            P=self.P_matrix(),
            c=self.c.copy(),
            A=self.A_matrix(),
            lower=self.lower.copy(),
            upper=self.upper.copy(),
            scale=self.scale.copy(),
        )
