"""The per-tick increment problem: two QPs in the joint increment, built not solved.

The maths, once (SPEC "The control problem, per tick"; strict task priority).
Given the measured tip ``t`` [m], tool axis ``a`` (unit), tip Jacobians
``Jp``, ``Jr`` (3, 7), the goal ``p`` [m] and the position currently
commanded ``q_cmd`` [rad], the joint increment ``dq`` [rad] comes from two
stages, each a QP over the same joint box, for each joint i,

    q_L_i - q_cmd_i  <=  dq_i  <=  q_U_i - q_cmd_i        (position limits)
    -qdot_max_i dt   <=  dq_i  <=  qdot_max_i dt          (speed limits)

Stage 1, the tip (the primary task, with the fixture's rows below):

    dq1 = argmin  ||Jp dq + g (t - p)||^2  +  lambda ||dq||^2

Stage 2, the rest (the secondary tasks, among increments whose tip step is
stage 1's, or stage 1's shortened, never turned), over ``dq`` and a share
``alpha`` of stage 1's tip step:

    (dq, alpha) = argmin  r ||(Jr dq) x a||^2  +  ||alpha Jp dq1 + g (t - p)||^2
                          +  lambda ||dq||^2  +  sum_i w_i (dq_i - dq_post_i)^2
                  subject to  Jp dq = alpha Jp dq1,   alpha_min <= alpha <= 1,   the joint box

Here ``g = gain * dt`` is the per-tick gain (a fraction of the whole step, so
that the commanded motion is rate independent), ``r = eta / zeta`` the axis
weight and ``lambda`` the damping. ``(dq1, 1)`` is feasible in stage 2, so
stage 2 is always feasible. Its tip step points where stage 1's does and is
at least ``alpha_min`` of it (``TIP_STEP_MIN_SHARE``, 1/2, with the axis term;
``alpha = 1`` without it, and whenever the fixture's faces act, so that the
tip step that kept them is kept exactly): the tip keeps getting closer at half
of stage 1's pace at worst, while the axis term may take up to half of the
step's length where the joints' speed limits leave it no other way to hold
the tool (stage 2 is the report's Part B objective restricted to that ray of
tip steps). Stage 1 alone decides where the tip goes; the axis weight ``r``
shapes how the arm moves and how fast, not whether it arrives. The SPEC's
weighted sum in a single QP, where a tilt of 1 mrad costs as much as 1 mm of
tip error at ``r = 1``, let the axis term turn and shorten the tip's step
freely: on the any-start yardstick it held the tip away from, or slowed it
past the time limit of, 60 % of the goals the arm could reach. With
``alpha = 1`` fixed, stage 2 tilted the tool 32 degrees on the report's B-far
(more than half of A-far's 53: the fastest joints were at their speed limits
and left no null space to hold the axis); with ``alpha_min = 1/4`` it kept
the tool better but 19 % of the runs at r = 1 ran out of time.

The posture term (joint-limit avoidance in the null space of the tip task:
Liegeois' gradient of a limit distance, with a dead band). With each joint's
normalised offset ``rho_i = (q_cmd_i - mid_i) / half_i`` (``mid``, ``half``:
the centre and half-width of its range) and ``x_i = max(0, |rho_i| - beta)``
(``beta = POSTURE_BAND``), a joint past the band is asked to move back toward
it at the rate ``k = posture_gain_per_s``,

    dq_post_i = -sign(rho_i) k dt half_i x_i,     w_i = POSTURE_WEIGHT (x_i / (1 - beta))^2,

with a weight that grows from 0 at the band to ``POSTURE_WEIGHT`` at the
limit: a joint inside the band (``x_i = 0``) feels only the damping, so an arm
whose joints are all inside it comes to rest (no self-motion), and a joint
near its limit outweighs the axis term. ``-dq_post`` is, up to its weight, the
gradient step of ``sum_i half_i^2 x_i^2``. The request fades in proportion to
the tip error below ``POSTURE_FADE_M``. The posture term is off by default
(``DEFAULT_POSTURE_GAIN_PER_S``). Stage 2 runs when ``r > 0`` or when a joint
is past the band; otherwise its answer would be stage 1's (the damped
least-squares step is already the least-norm one), and it is skipped: at
``r = 0`` without posture a tick solves stage 1 alone, as before.

Units. The position residual is in metres, the axis residual ``(Jr dq) x a``
is the change of a unit vector (radians of tilt for small steps); ``r``,
``lambda`` and the posture weights are therefore in m^2/rad^2. In stage 1
``lambda`` competes with ``||Jp dq||^2`` and only matters where a direction
moves the tip by less than about ``sqrt(lambda)`` m/rad. In stage 2 ``r``
competes with ``lambda`` (1e-4: at ``r = 1`` the tool axis is held 10^4 times
more firmly than a joint is kept still) and with the posture weights (up to
``POSTURE_WEIGHT``, 1 m^2/rad^2, at a limit: there a joint's escape weighs as
much as the tilt it costs).

Scaling. OSQP works on ``z = dq / s`` with ``s_i = qdot_max_i dt``, so the
speed limits are ``|z_i| <= 1`` and every variable is of order one whatever the
rate; the objectives are divided by ``s2 = mean(s^2)`` so that their terms are
of order one too. In stage 1 the tip's step gets a variable of its own,
``y = Jp S z / f`` with ``f = sqrt(s2)`` metres, tied to ``z`` by three
equality rows; the per-tick Jacobian then sits in those 21 entries of ``A``
only, the position term has the constant Hessian ``I`` in ``y``, and the
fixture's faces (below) are constant rows in ``y``. In OSQP form (``min
1/2 x'Px + c'x  s.t.  l <= A x <= u``), stage 1 in ``x = (z, y[, sigma])``
(and the distance rows' slacks, below):

    P = blockdiag(D^2,  I  [, W])                 D = sqrt(lambda) S / f
    c = (0,  g' (t - p) / f  [, 0])               g' = g, or less: see max_tip_speed
    rows  z                 in [max(-1, (q_L - q_cmd)/s), min(1, (q_U - q_cmd)/s)]
          Jp S z / f - y    =  0

and stage 2 in ``x = (z, alpha)``, with ``z1`` stage 1's checked answer and
``y1 = Jp S z1 / f`` its tip step:

    P2 = blockdiag(Ga'Ga + D^2 + Wp,  |y1|^2)    Ga = sqrt(r) (-[a]x Jr) S / f
    c2 = (-Wp z_post,  y1 . c_y)                 Wp = diag(w) S^2 / f^2,  z_post = S^-1 dq_post
    rows  z                    in the same box
          Jp S z / f - alpha y1 = 0
          alpha                in [alpha_min, 1]

(``|y1|^2`` is floored at ``ALPHA_MIN_CURVATURE`` to keep ``P2`` positive
definite at rest.) Stage 1's ``P`` is constant (its diagonal); stage 2's ``z``
block is the dense upper triangle (28 entries) when ``r > 0`` and its
diagonal when ``r = 0``; stage 2's ``A`` is stage 1's ``z`` columns without
the ``y`` ones, and ``alpha``'s column ``(-y1, 1)``. Either way the sparsity
patterns never change and both solvers are updated in place.

The virtual fixture (optional, :mod:`iiwa_mj.control.fixture`) adds one row per face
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

Distance rows (optional, ``distance_rows`` slots, set each tick by
:class:`iiwa_mj.control.collision.CollisionGuard`): rows ``c_i . dq >= l_i`` that keep
a pair of geoms apart (the velocity damper of :mod:`iiwa_mj.control.collision`), in
the full QP only, each slot ``i`` with a slack ``tau_i`` [m] of its own
(``x`` holds ``tau_i / f``) at the cost ``V (tau_i / f)^2 / 2`` (``V =
DISTANCE_SLACK_WEIGHT``):

    x    = (z,  y  [, sigma],  tau_1 / f, ..., tau_K / f)        (K slots)
    P    = blockdiag(D^2,  I  [, W],  V I_K)
    c    = (0,  g' (t - p) / f  [, 0],  0)
    rows   (c_i S / f) z + tau_i / f  >=  l_i / f                (slot i)

``z = 0`` with each ``tau_i`` large enough is always feasible, so the joint
limits win and a row that cannot hold is relaxed, never a failed tick; and it
is relaxed alone: a slack shared by every row would, once one row needed it,
let every other row break by as much for nothing. The slacks have no bound
row: a negative ``tau_i`` only tightens its row and costs, so at the optimum
``tau_i >= 0`` without one. With one (``tau_i`` in ``[0, inf)``, as the shared
slack had), OSQP solved none of 100 random ticks where a row could not hold
within its iteration limit; without, it solved all 100, in some 200 iterations
from a cold start. On a row that binds and holds, ``tau_i = mu_i / V``
(``mu_i`` the row's multiplier): below 1e-10 ``f`` on random ticks, far inside
``DISTANCE_TOLERANCE_M``. The slots past this tick's rows have zero entries in
``z`` and no bound, their slack's weight holds it at 0, and the pattern never
changes. As for the faces, the free QP leaves them
out and the full QP runs only when the free answer breaks a row
(:meth:`distance_excess`); their entries and bounds are written into ``A``
and ``l`` then, in :meth:`sync_full`. The full QP exists with a fixture,
distance rows, or both.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import scipy.sparse as sp

from iiwa_mj.arm.spec import MAX_JOINT_SPEED, MIN_JOINT_SPEED
from iiwa_mj.control.fixture import SphereFixture
from iiwa_mj.errors import InvalidInputError
from iiwa_mj.validation import finite_number, joint_limits, positive_vector, whole_number

DEFAULT_GAIN_PER_S = 2.5
"""Default position gain [1/s]: the per-tick gain is ``gain * dt``."""

DEFAULT_DAMPING = 1e-4
"""Default damping ``lambda`` [m^2/rad^2]."""

DEFAULT_MAX_TIP_SPEED = 0.5
"""Default cap on the tip speed one step asks for [m/s]."""

DEFAULT_POSTURE_GAIN_PER_S = 0.0
"""Default rate [1/s] at which a joint past ``POSTURE_BAND`` is asked back toward it: 0, no posture term.

Measured on the SPEC's any-start yardstick (200 pairs, seed 1): with 2 /s the
posture term alone took r = 0 from 96 % to 97-98 % converged, but with the
stall recovery (:mod:`iiwa_mj.control.recovery`) it added nothing (99.5 % either way)
and at r = 1 it cost time and tool tilt (its null-space drift turns the
tool). It stays an option."""

MAX_POSTURE_GAIN_PER_S = 100.0
"""Largest accepted posture gain [1/s]."""

POSTURE_FADE_M = 0.05
"""Tip error [m] below which the posture request fades in proportion (``k`` times
``min(1, e / POSTURE_FADE_M)``), so that the arm comes to rest at the goal
rather than drift in its null space (which also turns the tool at r > 0)."""

POSTURE_BAND = 0.8
"""Fraction of each joint's half range, about its centre, inside which the
posture term leaves the joint alone (``beta`` in the module docstring)."""

TIP_STEP_MIN_SHARE = 0.5
"""With the axis term, the least share ``alpha_min`` of stage 1's tip step stage 2 keeps (module docstring)."""

ALPHA_MIN_CURVATURE = 1e-12
"""Floor on alpha's Hessian entry (``|y1|^2``, units of f^2), which is 0 at rest: keeps P2 positive definite."""

POSTURE_WEIGHT = 1.0
"""Weight [m^2/rad^2] of a joint's posture request at its limit (module docstring)."""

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

MAX_DISTANCE_ROWS = 32
"""Most distance-row slots a problem accepts (the full QP's extra rows)."""

DISTANCE_SLACK_WEIGHT = 1e8
"""Cost ``V`` of each distance row's slack ``tau_i`` (as ``SLACK_WEIGHT``): a
distance row gives only where the joint limits leave it no other way."""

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
        posture_gain_per_s: Rate [1/s] in ``[0, MAX_POSTURE_GAIN_PER_S]`` at
            which stage 2 moves a joint past ``POSTURE_BAND`` back toward it,
            in the null space of the tip step; 0 turns the posture term off.

    Raises:
        InvalidInputError: If a weight is not a finite number in its range
            (the message names it and gives the range).
    """

    r: float = 0.0
    gain_per_s: float = DEFAULT_GAIN_PER_S
    damping: float = DEFAULT_DAMPING
    max_tip_speed: float = DEFAULT_MAX_TIP_SPEED
    posture_gain_per_s: float = DEFAULT_POSTURE_GAIN_PER_S

    def __post_init__(self) -> None:
        checks = (
            ("r", {"minimum": 0.0, "maximum": MAX_R, "unit": "m^2/rad^2"}),
            ("gain_per_s", {"minimum": 0.0, "strict": True, "unit": "/s"}),
            ("damping", {"minimum": 0.0, "maximum": MAX_DAMPING, "unit": "m^2/rad^2"}),
            ("max_tip_speed", {"minimum": 0.0, "strict": True, "unit": "m/s"}),
            ("posture_gain_per_s", {"minimum": 0.0, "maximum": MAX_POSTURE_GAIN_PER_S, "unit": "/s"}),
        )
        for name, bounds in checks:
            object.__setattr__(self, name, finite_number(getattr(self, name), name, **bounds))  # type: ignore[arg-type]


@dataclasses.dataclass(frozen=True)
class QuadraticProgram:
    """One tick's QP in OSQP form: stage 1 in ``(dq / s, y[, sigma / f][, tau / f])``, stage 2 in ``(dq / s, alpha)``.

    :meth:`variables` and :meth:`objective` are stage 1's; their ``slack`` is
    ``x``'s first slack (the fixture's, or else the first distance slot's).

    Copies, safe to keep: for inspection and tests.

    Attributes:
        P: Objective Hessian, upper triangle, (nx, nx) CSC.
        c: Objective linear term, (nx,).
        A: Constraint matrix, (m, nx) CSC: the joint box, the tip-step rows,
            then (with a fixture) the slack's bound and the faces, then
            (with distance slots) one row a slot.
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
        """Stage 1's variables for increment ``dq`` [rad]: ``z``, the tip step ``y`` it makes, and the slack."""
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
        distance_rows: int = 0,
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
        slots = whole_number(distance_rows, "distance_rows", minimum=0, maximum=MAX_DISTANCE_ROWS)
        self.distance_slots = slots
        """Distance-row slots of the full QP (module docstring, "Distance rows"); 0: none."""
        self.has_full = has_slack or slots > 0
        """Whether there is a full QP beside the free one (a fixture, or distance rows)."""
        self.nx = n + 3 + int(has_slack) + slots
        self.slack_index = n + 3 if has_slack else -1
        """Index of the slack in ``x`` (-1 without a fixture)."""
        self.tau_index = n + 3 + int(has_slack) if slots else -1
        """Index in ``x`` of the first slot's slack; slot ``k``'s (from 0) is ``tau_index + k`` (-1 without slots)."""
        self.m = n + 3 + (1 + k if has_slack else 0) + slots
        self._face_row0 = n + 4  # first face row, with a fixture
        self._dist_row0 = n + 3 + (1 + k if has_slack else 0)  # first distance row

        # --- P: the z block's diagonal D^2 (constant), I for y, W for sigma.
        damping = weights.damping * self._col_scale**2  # diagonal of D^2
        self._damping_diag = damping
        self.P_indices = np.arange(self.nx, dtype=np.int32)
        self.P_indptr = np.arange(self.nx + 1, dtype=np.int32)
        self.P_data = np.zeros(len(self.P_indices))
        self.P_data[:n] = damping
        self.P_data[n : n + 3] = 1.0
        if has_slack:
            self.P_data[self.slack_index] = SLACK_WEIGHT
        if slots:
            self.P_data[self.tau_index :] = DISTANCE_SLACK_WEIGHT

        # --- A, column by column (CSC): z_j: box row j, tip-step rows n..n+2;
        # y_i: its tip-step row, the faces; sigma: its bound row, the faces.
        # z_j also has an entry in each distance row; tau_i: its distance row alone.
        face_rows = np.arange(self._face_row0, self._face_row0 + k)
        dist_rows = np.arange(self._dist_row0, self._dist_row0 + slots)
        indices = [np.concatenate([[j, n, n + 1, n + 2], dist_rows]) for j in range(n)]
        data = [np.concatenate([[1.0, 0.0, 0.0, 0.0], np.zeros(slots)]) for _ in range(n)]
        for i in range(3):
            indices.append(np.concatenate([[n + i], face_rows]))
            data.append(np.concatenate([[-1.0], fixture.directions[:, i] if fixture is not None else []]))
        if has_slack:
            indices.append(np.concatenate([[n + 3], face_rows]))
            data.append(np.concatenate([[1.0], -np.ones(k)]))
        for row in dist_rows:
            indices.append(np.array([row]))
            data.append(np.ones(1))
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
        self.free_A_data = (
            np.concatenate([np.tile([1.0, 0.0, 0.0, 0.0], n), -np.ones(3)]) if self.has_full else self.A_data
        )
        z_block = self.A_data[: (4 + slots) * n].reshape(n, 4 + slots)
        self._A_z_block = z_block[:, :4]  # the full A's box and tip-step entries of the z columns
        self._A_dist_t = z_block[:, 4:]  # its distance-row entries, (n, slots): (C S / f)'
        self._free_A_z_flat = self.free_A_data[: 4 * n]
        self._free_A_z_block = self._free_A_z_flat.reshape(n, 4)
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
        # Distance rows (a slot without a row: no bound), and their buffers in z.
        self.distance_count = 0
        """Distance rows set this tick (:meth:`set_distance_rows`); slots past it have no bound."""
        if slots:
            self.lower[self._dist_row0 :] = -INFINITY
            self.upper[self._dist_row0 :] = INFINITY
        self._dist_lower = self.lower[self._dist_row0 : self._dist_row0 + slots]
        self._dist_rows = np.zeros((slots, n))  # C S / f, row by row (a copy of A's entries, for the checks)
        self._dist_bound = np.zeros(slots)  # the rows' bounds / f, set rows first
        self._dist_value = np.zeros(slots)
        self._dist_stale = False  # the rows changed since they were last written into A and l
        self._dist_written = 0  # rows with a bound in l
        if has_slack:
            self.lower[self._face_row0 : self._face_row0 + k] = -INFINITY
            self._fix_upper = self.upper[self._face_row0 : self._face_row0 + k]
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

        # --- Stage 2, in z alone: P2's z block (dense triangle when r > 0, else
        # its diagonal), A2 the z columns of stage 1's A (the same data: a view),
        # rows the box and the fixed tip step.
        self._axis = weights.r > 0.0
        self._posture = weights.posture_gain_per_s > 0.0
        self.has_secondary = self._axis or self._posture
        """Whether stage 2 exists (``r > 0`` or a posture term)."""
        self.secondary_active = self._axis
        """Whether stage 2 is to run after this tick's stage 1 (module docstring)."""
        if self._axis:
            rows, cols = np.triu_indices(n)
            order = np.lexsort((rows, cols))
            s_rows, s_cols = rows[order], cols[order]
        else:
            s_rows = s_cols = np.arange(n)
        self._triu_flat = s_rows * n + s_cols
        self._sec_diag = np.flatnonzero(s_rows == s_cols)  # where the z diagonal sits in P2's data
        # x2 = (z, alpha): P2 is the z block and alpha's diagonal entry.
        self.sec_nx = n + 1
        self.sec_P_indices = np.concatenate([s_rows, [n]]).astype(np.int32)
        self.sec_P_indptr = np.concatenate([[0], np.cumsum(np.bincount(s_cols, minlength=n).tolist() + [1])]).astype(
            np.int32
        )
        self.sec_P_data = np.zeros(len(s_rows) + 1)
        self._sec_P_z = self.sec_P_data[: len(s_rows)]
        self._sec_P_z[self._sec_diag] = damping
        self.sec_P_data[-1] = 1.0
        # A2: z_j: box row j, tip-step rows n..n+2 (stage 1's z columns); alpha: the
        # tip-step rows (-y1) and its bound row n+3.
        self.sec_A_indices = np.concatenate([self.free_A_indices[: 4 * n], np.arange(n, n + 4)]).astype(np.int32)
        self.sec_A_indptr = np.concatenate([self.free_A_indptr[: n + 1], [4 * n + 4]]).astype(np.int32)
        self.sec_A_data = np.zeros(4 * n + 4)
        self.sec_A_data[-1] = 1.0
        self._sec_A_z = self.sec_A_data[: 4 * n]
        self._sec_A_alpha = self.sec_A_data[4 * n : 4 * n + 3]
        self.sec_c = np.zeros(n + 1)
        self._sec_c_z = self.sec_c[:n]
        self.sec_m = n + 4
        self.sec_lower = np.zeros(n + 4)
        self.sec_upper = np.zeros(n + 4)
        self.sec_upper[n + 3] = 1.0
        self._sec_box_lower = self.sec_lower[:n]
        self._sec_box_upper = self.sec_upper[:n]
        self.sec_P_changes = True
        """Whether P2 changes from tick to tick (alpha's entry, the axis term, the posture weights)."""
        self._sec_step = np.zeros(3)
        self._min_share = TIP_STEP_MIN_SHARE if self._axis else 1.0

        # Posture: the joints' centres and inverse half ranges, and what the
        # request of joint i costs: dq_post_i / s_i per unit of x_i.
        mid = 0.5 * (self.q_lower + self.q_upper)
        half = 0.5 * (self.q_upper - self.q_lower)
        self._mid = mid
        self._inv_half = 1.0 / half
        self._posture_was_on = False
        self._post_z_per_x = weights.posture_gain_per_s * self.dt * half * self._inv_scale
        self._post_w_per_x2 = POSTURE_WEIGHT / (1.0 - POSTURE_BAND) ** 2 * self._col_scale**2
        self._rho = np.zeros(n)
        self._x_post = np.zeros(n)
        self._w_post = np.zeros(n)

        # --- Work buffers.
        self._G_pos = self._A_step_t.T  # Jp S / f, (3, n), a view into A's data
        if self._axis:
            self._G_rest = np.zeros((3 + n, n))  # [Ga; D]
            self._G_rest[3:] = np.diag(np.sqrt(weights.damping) * self._col_scale)
            self._G_axis = self._G_rest[:3]
            self._axis_scale = np.tile(np.sqrt(weights.r) * self._col_scale, (3, 1))
            self._neg_skew_a = np.zeros((3, 3))
            self._H = np.zeros((n, n))
            self._H_flat = self._H.reshape(-1)
        self._max_step = weights.max_tip_speed * self.dt

    def forget_box(self) -> None:
        """Makes the next build fill the joint box afresh (after the command moved without builds)."""
        self._speed_box_builds = 0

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
                :class:`~iiwa_mj.control.controller.Controller`'s commands are. The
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
            # np.dot, a full-shape scale and the array's own take (its 'clip'
            # mode writes straight into out): each a fraction of the cost of
            # matmul, a broadcast and np.take's Python layer on arrays this small.
            np.dot(k, jac_rot, out=self._G_axis)
            np.multiply(self._G_axis, self._axis_scale, out=self._G_axis)
            np.dot(self._G_rest.T, self._G_rest, out=self._H)
            self._H_flat.take(self._triu_flat, out=self._sec_P_z, mode="clip")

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
        if self._posture:
            self._build_posture(q_cmd, math.sqrt(ex * ex + ey * ey + ez * ez))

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

    def _build_posture(self, q_cmd: np.ndarray, error_m: float) -> None:
        # rho = (q_cmd - mid) / half; x = max(0, |rho| - beta) (module docstring).
        rho, x = self._rho, self._x_post
        np.subtract(q_cmd, self._mid, out=rho)
        np.multiply(rho, self._inv_half, out=rho)
        np.abs(rho, out=x)
        x -= POSTURE_BAND
        past = float(_max(x)) > 0.0
        if past:
            np.maximum(x, 0.0, out=x)
            w = self._w_post
            np.multiply(x, x, out=w)
            w *= self._post_w_per_x2  # w S^2 / f^2: the diagonal of Wp
            # c2 = -Wp z_post with z_post = -sign(rho) k dt half x / s.
            c = self._sec_c_z
            fade = min(1.0, error_m / POSTURE_FADE_M)
            np.multiply(x, self._post_z_per_x * fade, out=c)
            np.copysign(c, rho, out=c)
            c *= w
        elif self._posture_was_on:
            self._w_post.fill(0.0)
            self._sec_c_z.fill(0.0)
        if past or self._posture_was_on:
            diag = self._sec_P_z[self._sec_diag] if self._axis else self._damping_diag
            self._sec_P_z[self._sec_diag] = diag + self._w_post
        self._posture_was_on = past
        self.secondary_active = self._axis or past

    def _fill_box(self, q_cmd: np.ndarray) -> None:
        # Joint box: [max(-1, q_L/s - q_cmd/s), min(1, q_U/s - q_cmd/s)] on
        # contiguous slices, with the limits pre-divided by s: stage 2's, then
        # copied into stage 1's.
        q_s = self._q_s
        np.multiply(q_cmd, self._inv_scale, out=q_s)
        lo, hi = self._sec_box_lower, self._sec_box_upper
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
        np.copyto(self._box_lower, lo)
        np.copyto(self._box_upper, hi)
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
        ``max |u|`` for the unit normals of :func:`iiwa_mj.control.fixture.sphere_fixture`), which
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

    def posture(self) -> tuple[np.ndarray, np.ndarray]:
        """This tick's posture term: the weights ``w`` [m^2/rad^2] and the request ``dq_post`` [rad], (n,) each.

        Zeros where a joint is inside the band, and everywhere without a posture term.
        """
        if not self._posture or not self._posture_was_on:
            return np.zeros(self.n), np.zeros(self.n)
        weights = self._w_post / self._col_scale**2
        request = -np.sign(self._rho) * self._x_post * self._post_z_per_x * self.scale
        return weights, request

    def fix_tip_step(self, z1: np.ndarray) -> tuple[float, float, float, float]:
        """Fills stage 2's tick data for stage 1's answer ``z1`` (scaled, (n,)): its tip step ``y1``, alpha's range.

        ``z1`` must lie in stage 1's box (the solver's checked answer, clipped
        onto it): then ``(z1, 1)`` is feasible in stage 2, which is therefore
        never infeasible.

        Returns:
            ``y1`` in units of ``f`` and alpha's lower bound, as floats (for the solver's check).
        """
        n = self.n
        y0, y1_, y2 = np.dot(self._G_pos, z1, out=self._sec_step).tolist()
        self._sec_A_z[:] = self._free_A_z_flat
        self._sec_A_alpha[:] = (-y0, -y1_, -y2)
        # alpha's cost: Part B's position term on the ray alpha y1, 1/2 ||alpha y1 + c_y||^2.
        cx, cy, cz = self._c_y.tolist()
        yy = y0 * y0 + y1_ * y1_ + y2 * y2
        self.sec_P_data[-1] = yy if yy > ALPHA_MIN_CURVATURE else ALPHA_MIN_CURVATURE
        self.sec_c[n] = y0 * cx + y1_ * cy + y2 * cz
        # The tip step may be shortened (never turned) only with the axis term and with the faces off.
        alpha_min = self._min_share if self.fixture is None or self._face_state == _OFF else 1.0
        self.sec_lower[n + 3] = alpha_min
        return y0, y1_, y2, alpha_min

    @property
    def fixed_tip_step(self) -> np.ndarray:
        """The tip step stage 2 is held to (:meth:`fix_tip_step`), in units of ``f``, (3,) (read-only view)."""
        view = self._sec_step.view()
        view.setflags(write=False)
        return view

    def tip_step(self, z: np.ndarray, out: np.ndarray) -> np.ndarray:
        """The tip step ``Jp S z / f`` that ``z`` makes (in units of ``f``), into ``out`` (3,)."""
        return np.dot(self._G_pos, z, out=out)

    @property
    def faces_on(self) -> bool:
        """Whether this tick's face rows act (approach or captured); False without a fixture."""
        return self.fixture is not None and self._face_state != _OFF

    def sync_full(self) -> None:
        """Completes the full QP of this tick: the tip-step entries of A and the face bounds (no-op without one)."""
        if self.has_full:
            np.copyto(self._A_z_block, self._free_A_z_block)
            if self.fixture is not None:
                self.face_bounds()
            if self._dist_stale:  # the distance rows, written into A and l only for the full QP
                count, before = self.distance_count, self._dist_written
                self._A_dist_t[:] = self._dist_rows.T
                self._dist_lower[:count] = self._dist_bound[:count]
                if before > count:
                    self._dist_lower[count:before] = -INFINITY
                self._dist_written = count
                self._dist_stale = False

    @property
    def distance_on(self) -> bool:
        """Whether distance rows are set this tick (:meth:`set_distance_rows`)."""
        return self.distance_count > 0

    def set_distance_rows(self, coeffs: np.ndarray, lower_m: np.ndarray) -> None:
        """Sets this tick's distance rows ``coeffs @ dq >= lower_m`` in the full QP's first slots.

        Args:
            coeffs: The rows ``n . (J_b - J_a)`` [m/rad], (count, n), count
                at most :attr:`distance_slots`.
            lower_m: Their bounds [m], (count,).

        The slots past ``count`` get no bound (and zero entries), so the full
        QP keeps its sparsity whichever rows act.
        """
        count, before = len(lower_m), self.distance_count
        if count > self.distance_slots:
            raise ValueError(f"{count} distance rows for {self.distance_slots} slots")
        if count == 0 and before == 0:
            return
        rows = self._dist_rows
        np.multiply(coeffs, self._col_scale, out=rows[:count])  # c S / f: per unit of z, in units of f
        np.multiply(lower_m, self._inv_f, out=self._dist_bound[:count])
        if before > count:
            rows[count:before] = 0.0
        self.distance_count = count
        self._dist_stale = True  # A's entries and the bounds follow in sync_full, if the full QP runs

    def distance_excess(self, z: np.ndarray) -> float:
        """How far the joint step ``z`` (scaled, (n,)) breaks the worst distance row, in units of ``f``.

        > 0: the worst row's shortfall; <= 0: every row holds (its margin);
        ``-inf`` with no rows set.
        """
        count = self.distance_count
        if count == 0:
            return -math.inf
        value = np.dot(self._dist_rows[:count], z, out=self._dist_value[:count])
        np.subtract(self._dist_bound[:count], value, out=value)
        return float(_max(value))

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

    def secondary_P_matrix(self) -> sp.csc_matrix:
        """Stage 2's current ``P2`` (upper triangle), (n + 1, n + 1), as a new CSC matrix."""
        nx = self.sec_nx
        return sp.csc_matrix((self.sec_P_data.copy(), self.sec_P_indices, self.sec_P_indptr), shape=(nx, nx))

    def secondary_A_matrix(self) -> sp.csc_matrix:
        """Stage 2's current constraint matrix ``A2`` (n + 4, n + 1): the box, the tip-step rows, alpha's bound."""
        return sp.csc_matrix(
            (self.sec_A_data.copy(), self.sec_A_indices, self.sec_A_indptr), shape=(self.sec_m, self.sec_nx)
        )

    def secondary_snapshot(self) -> QuadraticProgram:
        """A copy of stage 2's QP as last built and fixed (:meth:`fix_tip_step`), in ``x = z``, for inspection."""
        return QuadraticProgram(
            P=self.secondary_P_matrix(),
            c=self.sec_c.copy(),
            A=self.secondary_A_matrix(),
            lower=self.sec_lower.copy(),
            upper=self.sec_upper.copy(),
            scale=self.scale.copy(),
        )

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
