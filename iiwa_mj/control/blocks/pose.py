"""Stage 2 of a goal with an orientation: its error driven to zero among the increments that keep stage 1's tip step.

The position stays first (stage 1, with the 3 mm fixture); the orientation
comes second, in strict priority below it (docs/pose-goals.md). Over
``x2 = (z, alpha, sigma / f)``:

    min  1/2 |Go z - w_o / f|^2 + 1/2 z' D^2 z + 1/2 |alpha y1 + c_y|^2 + limit term + W/2 (sigma / f)^2
    s.t. the joint box,   Jp S z / f - alpha y1 = 0,   alpha_min <= alpha <= 1,
         the cone (once captured):  u_k . (e' - M S z) / f - sigma / f <= b_k / f,
         the distance rows:         (C S / f) z >= min(l / f, (C S / f) z1)

with ``M = Jr`` for the full pose and ``M = (I - a a') Jr`` for the tool
axis (its roll left free), ``Go = sqrt(ORIENTATION_WEIGHT) M S / f``, ``e``
the orientation error (:mod:`iiwa_mj.control.orientation`), ``w_o`` the
rotation asked for this tick, ``g e`` shortened to at most
``MAX_TOOL_RATE_RAD_S dt``, and ``e' = e - tau M qdot`` where the orientation
is headed (the servos' lag, as the position fixture judges the tip). The tip
step keeps its direction, and its length down to ``alpha_min``: half of it
while the fixture's faces are off, all of it while they act (as the axis
stage's; with ``alpha = 1`` fixed a tip step that needs joints on their
bounds leaves stage 2 a degenerate feasible set, on which OSQP ran to its
iteration limit on one tick in three, measured). The cone, the
orientation fixture, is the position fixture's inscribed polytope scaled to
``CONE_RADIUS_DEG``; it acts from the first tick the orientation is headed
inside it with the tip inside the sphere (a cone captured while the tip was
still far left OSQP at its iteration limit tick after tick, the long tip
steps and the cone's slack together), its slack ``sigma`` giving only where
the joint limits leave no other way. The distance rows are the tick's own, relaxed to where stage 1's
answer lies when stage 1 needed its slack: stage 2 never goes nearer a pair
than stage 1 did.

What redundancy the pose leaves (one degree of freedom on a 7-joint arm) is
spent keeping the joints off their limits until the pose is captured: the
posture term of the axis stage, always on here at a hundredth of its weight
(:meth:`PoseStage._fill_limits`), without which the last joint ran onto its
limit with the goal's roll still to turn.

Unlike the position-only stage 2 (:mod:`iiwa_mj.control.blocks.stage2`),
this stage also runs after a tick whose stage 1 needed the full QP
(:attr:`PoseStage.after_full`): the orientation is driven every tick.
"""

from __future__ import annotations

import math

import numpy as np

from iiwa_mj.control.blocks.distance import DistanceSlots
from iiwa_mj.control.blocks.faces import FixtureFaces
from iiwa_mj.control.blocks.stage2 import POSTURE_BAND, POSTURE_FADE_M, TIP_STEP_MIN_SHARE, tip_ray
from iiwa_mj.control.blocks.tip import TipStep
from iiwa_mj.control.fixture import CAPTURE_RADIUS_M, SphereFixture
from iiwa_mj.control.layout import INFINITY, SLACK_WEIGHT, CscPattern, Scaling
from iiwa_mj.control.orientation import CONE_RADIUS_DEG, OrientationGoal, axis_error, rotation_log
from iiwa_mj.control.weights import ObjectiveWeights

ORIENTATION_WEIGHT = 1.0
"""Weight [m^2/rad^2] of the orientation term: an error of 1 rad costs as much as 1 m of tip error. It trades
against the damping, the limit term and the shortening of the tip step (alpha's cost)."""

MAX_TOOL_RATE_RAD_S = 1.5
"""Cap on the tool's turning rate a step asks for [rad/s] (86 deg/s): ``g e`` is shortened to this times ``dt``,
as the tip step is to ``max_tip_speed dt``."""

LIMIT_WEIGHT = 0.01
"""Weight [m^2/rad^2] of a joint's limit request at its limit: a hundredth of the orientation's, so that it
spends the redundancy and pulls little on the pose where there is none."""

LIMIT_FADE_RAD = math.radians(5.0)
"""Orientation error [rad] below which the limit request fades in proportion (with the tip's, ``POSTURE_FADE_M``):
the arm comes to rest at the goal rather than drift in its null space."""

LIMIT_GAIN_PER_S = 1.0
"""Rate [1/s] at which the limit term asks a joint past ``POSTURE_BAND`` back (:meth:`PoseStage._fill_limits`)."""

_sqrt = math.sqrt


class PoseStage:
    """Stage 2's QP for a goal with an orientation (module docstring), in its own fixed buffers.

    It offers the interface of :class:`~iiwa_mj.control.blocks.stage2.SecondaryStage`
    that the problem and the solver read (``P``, ``A``, ``c``, ``lower``,
    ``upper``, ``fix_tip_step``, ...), with :meth:`fill_orientation` in place
    of the axis term; there is no posture term.

    Args:
        orientation: The goal orientation.
        weights: The objective's weights (the gain and the damping).
        dt: The control period [s].
        q_lower, q_upper: The joint limits [rad], (n,).
        scaling: The variables' scaling.
        damping_diag: ``D^2``'s diagonal, (n,).
        free_A: Stage 1's free ``A`` data's first ``4 n`` entries are the ``z`` columns' box and tip-step entries.
        tip: Stage 1's tip step (its ``Jp S / f`` and ``c_y``).
        faces: The fixture's faces, or None: with faces acting the tip step is kept whole.
        distance: Stage 1's distance slots (their rows, copied each tick).
        cone: The orientation fixture's polytope (radius in rad).
        servo_lag_s: ``tau`` [s].
    """

    has_axis = False
    has_posture = False
    has_orientation = True
    exists = True
    active = True
    after_full = True
    """Whether stage 2 runs after a stage 1 that needed the full QP (module docstring)."""

    def __init__(
        self,
        orientation: OrientationGoal,
        weights: ObjectiveWeights,
        dt: float,
        q_lower: np.ndarray,
        q_upper: np.ndarray,
        scaling: Scaling,
        damping_diag: np.ndarray,
        free_A: CscPattern,
        tip: TipStep,
        faces: FixtureFaces | None,
        distance: DistanceSlots,
        cone: SphereFixture,
        servo_lag_s: float,
    ) -> None:
        n = len(damping_diag)
        k, slots = cone.rows, distance.slots
        self._n, self._k, self._slots = n, k, slots
        self.orientation = orientation
        self._full = orientation.full
        self._goal_matrix = orientation.matrix
        self._goal_axis = np.asarray(orientation.axis, dtype=float)
        self._tip, self._faces, self._distance = tip, faces, distance
        self._free_A_z = free_A.data[: 4 * n].reshape(n, 4)
        self._gain = weights.gain_per_s * dt
        self._max_rot = MAX_TOOL_RATE_RAD_S * dt
        self._tau = servo_lag_s
        self._inv_f = scaling.inv_f
        self._weight_sqrt = _sqrt(ORIENTATION_WEIGHT)
        self._col_scale = np.tile(scaling.col_scale, (3, 1))
        self._dirs = cone.directions.copy()  # (k, 3)
        self._offset_f = cone.offset * scaling.inv_f
        self.cone_radius_rad = cone.radius
        self.captured = False
        """Whether the cone holds the orientation (from the first tick it is headed inside the cone)."""
        self.error = np.zeros(3)
        """This tick's orientation error [rad], a world rotation vector (:mod:`iiwa_mj.control.orientation`)."""
        self._error_fresh = False  # measure() ran since the last fill: its error is this tick's
        self._tip_radius = CAPTURE_RADIUS_M if faces is None else faces.radius
        self._init_P(n, damping_diag)
        self._init_A(n, k, slots)
        self._init_scratch(n, k)
        self._init_limits(n, q_lower, q_upper, dt, scaling)

    def _init_P(self, n: int, damping_diag: np.ndarray) -> None:
        rows, cols = np.triu_indices(n)
        order = np.lexsort((rows, cols))
        rows, cols = rows[order], cols[order]
        self._triu_flat = rows * n + cols
        self._diag = np.flatnonzero(rows == cols)  # where the z diagonal sits in P2's data
        counts = np.bincount(cols, minlength=n).tolist() + [1, 1]
        self.P = CscPattern(
            np.concatenate([rows, [n, n + 1]]).astype(np.int32),
            np.concatenate([[0], np.cumsum(counts)]).astype(np.int32),
            np.zeros(len(rows) + 2),
        )
        """``P2``: the dense ``z`` block's upper triangle, alpha's entry, the slack's."""
        self._P_z = self.P.data[: len(rows)]
        self.P.data[-2] = 1.0
        self.P.data[-1] = SLACK_WEIGHT
        self._G_rest = np.zeros((3 + n, n))  # [Go; D]
        self._G_rest[3:] = np.diag(np.sqrt(damping_diag))
        self._Go = self._G_rest[:3]
        self._H = np.zeros((n, n))
        self._H_flat = self._H.reshape(-1)
        self._P_z[:] = self._H_flat.take(self._triu_flat)

    def _init_A(self, n: int, k: int, slots: int) -> None:
        # Rows: the box (n), the tip step (3), alpha's bound, sigma's bound, the cone (k), the distance rows.
        tip0, alpha_row, sigma_row = n, n + 3, n + 4
        cone0 = n + 5
        dist0 = cone0 + k
        cone_rows, dist_rows = cone0 + np.arange(k), dist0 + np.arange(slots)
        z_rows = [np.concatenate([[j, tip0, tip0 + 1, tip0 + 2], cone_rows, dist_rows]) for j in range(n)]
        columns = [*z_rows, np.array([tip0, tip0 + 1, tip0 + 2, alpha_row]), np.concatenate([[sigma_row], cone_rows])]
        self.A = CscPattern(
            np.concatenate(columns).astype(np.int32),
            np.concatenate([[0], np.cumsum([len(c) for c in columns])]).astype(np.int32),
            np.zeros(sum(len(c) for c in columns)),
        )
        """``A2``: the box, the tip-step rows, alpha's and the slack's bounds, the cone, the distance rows."""
        per_z = 4 + k + slots
        block = self.A.data[: n * per_z].reshape(n, per_z)
        block[:, 0] = 1.0
        self._A_z_head = block[:, :4]
        self._A_cone_t = block[:, 4 : 4 + k]  # (n, k): -(U M S / f)'
        self._A_dist_t = block[:, 4 + k :]  # (n, slots): (C S / f)'
        alpha0 = n * per_z
        self._A_alpha = self.A.data[alpha0 : alpha0 + 3]
        self.A.data[alpha0 + 3] = 1.0
        sigma0 = alpha0 + 4
        self.A.data[sigma0] = 1.0
        self.A.data[sigma0 + 1 : sigma0 + 1 + k] = -1.0
        self.nx, self.m = n + 2, dist0 + slots
        self.c = np.zeros(n + 2)
        """``c2``."""
        self._c_z = self.c[:n]
        self.lower = np.zeros(self.m)
        """Stage 2's lower bounds: the box, the tip step, alpha, sigma, the cone, the distance rows."""
        self.upper = np.zeros(self.m)
        """Stage 2's upper bounds."""
        self.lower[alpha_row] = self.upper[alpha_row] = 1.0
        self.upper[sigma_row] = 0.0
        self._sigma_row = sigma_row
        self.lower[cone0:dist0] = -INFINITY
        self.upper[cone0:dist0] = INFINITY
        self._cone_upper = self.upper[cone0:dist0]
        self.lower[dist0:] = -INFINITY
        self.upper[dist0:] = INFINITY
        self._dist_lower = self.lower[dist0:]
        self._dist_written = 0

    def _init_limits(self, n: int, q_lower: np.ndarray, q_upper: np.ndarray, dt: float, scaling: Scaling) -> None:
        half = 0.5 * (q_upper - q_lower)
        self._mid = 0.5 * (q_lower + q_upper)
        self._inv_half = 1.0 / half
        self._post_z_per_x = LIMIT_GAIN_PER_S * dt * half * scaling.inv_scale
        self._post_w_per_x2 = LIMIT_WEIGHT / (1.0 - POSTURE_BAND) ** 2 * scaling.col_scale**2
        self._rho = np.zeros(n)
        self._x_post = np.zeros(n)
        self._w_post = np.zeros(n)
        self._request = np.zeros(n)

    def _init_scratch(self, n: int, k: int) -> None:
        self._M = np.zeros((3, n))
        self._ahead = np.zeros(3)
        self._cone_dist = np.zeros(k)
        self._UM = np.zeros((k, n))
        self._step = np.zeros(3)
        self._dist_z1 = np.zeros(self._slots)
        self._a = np.zeros(3)

    # --- per tick ---------------------------------------------------------------------------------

    def fill_orientation(
        self,
        tip_matrix: np.ndarray,
        jac_rot: np.ndarray,
        qdot: np.ndarray | None,
        q_cmd: np.ndarray,
        tip_error_m: float,
    ) -> None:
        """Writes the orientation term, the joints' limit term, the cone's entries and bounds for this tick.

        Args:
            tip_matrix: The tip frame's rotation in the world, MuJoCo's row-major (9,) or (3, 3).
            jac_rot: ``Jr`` [1], (3, n).
            qdot: The measured joint speeds [rad/s], (n,), or None (no lag correction).
            q_cmd: The command now [rad], (n,) (for the limit term).
            tip_error_m: The tip's distance to the goal [m]: the cone captures only a tip inside the sphere.
        """
        if not self._error_fresh:
            self.measure(tip_matrix)
        self._error_fresh = False
        e = self.error
        M = self._M
        if self._full:
            M[:] = jac_rot
        else:
            a = self._a
            # (I - a a') Jr: the turn about the axis itself is free.
            np.subtract(jac_rot, np.outer(a, a @ jac_rot), out=M)
        # The rotation asked for this tick: g e, at most the tool rate cap.
        ex, ey, ez = e.tolist()
        norm = _sqrt(ex * ex + ey * ey + ez * ez)
        gain = self._gain
        if gain * norm > self._max_rot:
            gain = self._max_rot / norm
        inv_f = self._inv_f
        Go = self._Go
        np.multiply(M, self._col_scale, out=Go)  # M S / f
        # Where the orientation is headed: e - tau M qdot.
        ahead = self._ahead
        if qdot is not None and self._tau > 0.0:
            M.dot(qdot, out=ahead)
            ahead *= -self._tau
            ahead += e
        else:
            ahead[:] = e
        # The cone: -(U M S / f) z - sigma / f <= (b - U e') / f once captured.
        self._dirs.dot(ahead, out=self._cone_dist)
        self._cone_dist *= inv_f
        if not self.captured and tip_error_m <= self._tip_radius and float(np.max(self._cone_dist)) <= self._offset_f:
            self.captured = True
        if self.captured:
            np.dot(self._dirs, Go, out=self._UM)
            self._A_cone_t[:] = self._UM.T
            self._A_cone_t *= -1.0
            np.subtract(self._offset_f, self._cone_dist, out=self._cone_upper)
            self.upper[self._sigma_row] = INFINITY
        # The objective: 1/2 |sqrt(W) (M S / f) z - sqrt(W) g e / f|^2 + 1/2 z' D^2 z.
        ws = self._weight_sqrt
        if ws != 1.0:
            Go *= ws
        np.dot(self._G_rest.T, self._G_rest, out=self._H)
        self._H_flat.take(self._triu_flat, out=self._P_z, mode="clip")
        target = e * (gain * inv_f * ws)
        np.dot(target, Go, out=self._c_z)
        self._c_z *= -1.0
        if not self.captured:  # once the pose is captured the arm comes to rest there: no self-motion
            self._fill_limits(q_cmd, min(1.0, max(tip_error_m / POSTURE_FADE_M, norm / LIMIT_FADE_RAD)))

    def _fill_limits(self, q_cmd: np.ndarray, fade: float) -> None:
        """The joints' limit term: a joint past ``POSTURE_BAND`` of its half range is asked back at
        ``LIMIT_GAIN_PER_S``, its weight growing from 0 at the band to ``LIMIT_WEIGHT`` at the limit, its request
        fading near the goal (the posture term of :mod:`~iiwa_mj.control.blocks.stage2`, always on here): what
        the redundancy left after the pose is spent on, until the pose is captured (then a joint's slow way
        back, 0.02 rad/s with the request faded, kept the arm from ever coming to rest). Added to this tick's
        ``P2`` diagonal and ``c2``."""
        rho, x = self._rho, self._x_post
        np.subtract(q_cmd, self._mid, out=rho)
        np.multiply(rho, self._inv_half, out=rho)
        np.abs(rho, out=x)
        x -= POSTURE_BAND
        if float(np.max(x)) <= 0.0:
            return
        np.maximum(x, 0.0, out=x)
        w = self._w_post
        np.multiply(x, x, out=w)
        w *= self._post_w_per_x2  # w S^2 / f^2
        self._P_z[self._diag] += w
        request = self._request
        np.multiply(x, self._post_z_per_x * fade, out=request)  # |z_post|, toward the band
        np.copysign(request, rho, out=request)  # c2 = -W z_post, z_post = -sign(rho) |z_post|
        request *= w
        self._c_z += request

    def set_goal(self, orientation: OrientationGoal) -> bool:
        """Turns the goal orientation (a goal that moves, or a new one): of the same kind, checked by the caller.

        A turn of more than the cone's radius in one call is a jump: the cone starts afresh, as the sphere does.

        Returns:
            Whether it was a jump.
        """
        # The turn from the old goal to the new (for an axis, the old goal frame's z to the new axis).
        jump = orientation.error_deg(self._goal_matrix) > CONE_RADIUS_DEG
        self.orientation = orientation
        self._goal_matrix = orientation.matrix
        self._goal_axis = np.asarray(orientation.axis, dtype=float)
        if jump:
            self.reset_capture()
        return jump

    def reset_capture(self) -> None:
        """Back to no cone (a new goal orientation)."""
        self.captured = False
        self._cone_upper.fill(INFINITY)
        self.upper[self._sigma_row] = 0.0

    def posture(self) -> tuple[np.ndarray, np.ndarray]:
        """No posture term in this stage: zeros."""
        return np.zeros(self._n), np.zeros(self._n)

    def fix_tip_step(self, z1: np.ndarray) -> tuple[float, float, float, float]:
        """Fills stage 2's tick data for stage 1's answer ``z1`` (scaled, (n,), inside the box): ``y1``, the rows.

        ``(z1, 1, 0)`` is feasible in stage 2: the cone has its slack and the
        distance rows are relaxed to ``z1``'s values where it breaks them.

        Returns:
            ``y1`` in units of ``f`` and alpha's lower bound, as floats (for the solver's check).
        """
        n = self._n
        y0, y1_, y2, curvature, linear, alpha_min = tip_ray(
            self._tip, z1, self._step, self._faces, TIP_STEP_MIN_SHARE
        )  # as the axis stage's: the position term on the ray, half the step at least while the faces are off
        self._A_z_head[:] = self._free_A_z
        self._A_alpha[:] = (-y0, -y1_, -y2)
        self.P.data[-2] = curvature
        self.c[n] = linear
        self.lower[n + 3] = alpha_min
        distance = self._distance
        count, before = distance.count, self._dist_written
        if count or before:
            rows = distance.rows
            self._A_dist_t[:] = rows.T
            values = rows[:count].dot(z1, out=self._dist_z1[:count]).tolist()
            lower = self._dist_lower
            for j, (bound, value) in enumerate(zip(distance.bounds, values, strict=False)):
                lower[j] = bound if value >= bound else value
            if before > count:
                lower[count:before] = -INFINITY
            self._dist_written = count
        return y0, y1_, y2, alpha_min

    @property
    def fixed_tip_step(self) -> np.ndarray:
        """The tip step stage 2 is held to (:meth:`fix_tip_step`), in units of ``f``, (3,) (read-only view)."""
        view = self._step.view()
        view.setflags(write=False)
        return view

    def measure(self, tip_matrix: np.ndarray) -> float:
        """This tick's orientation error of the tip frame ``tip_matrix`` (row-major (9,) or (3, 3)) into
        :attr:`error`, and its angle [deg]: the loop's stop rules read the angle, and the tick's
        :meth:`fill_orientation` takes the error from here rather than work it out again."""
        R = tip_matrix.reshape(3, 3)
        if self._full:
            self.error[:] = rotation_log(self._goal_matrix @ R.T)
        else:
            a = self._a
            a[:] = R[:, 2]
            self.error[:] = axis_error(a, self._goal_axis)
        self._error_fresh = True
        return math.degrees(float(np.linalg.norm(self.error)))
