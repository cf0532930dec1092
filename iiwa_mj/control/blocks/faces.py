"""The 3 mm fixture's rows in stage 1: one a face of the inscribed polytope, with the slack that gives last."""

from __future__ import annotations

import math

import numpy as np

from iiwa_mj.control.fixture import SphereFixture
from iiwa_mj.control.layout import INFINITY, Scaling

_sqrt = math.sqrt

APPROACH_ZONE = 5.0
"""The fixture's faces act within this many sphere radii of the goal (15 mm for
3 mm): from there in, the tip may only approach. From farther, rows that let
no face's violation grow would allow only straight-line tip motion, and the
arm often cannot move its tip straight at a distant goal (measured: the
reachable goal (1.0, 0, 0.36) from q0 stuck 1.1 m away)."""

LAPSE_ZONE = 2.0
"""A moving goal's tube lapses when the tip is headed beyond this many sphere radii of it (6 mm for 3 mm)."""

OFF, APPROACH, CAPTURED = 0, 1, 2
"""The faces' state in a tick: off (beyond the approach zone), on approach, captured."""

_max = np.maximum.reduce


class FixtureFaces:
    """The fixture's face rows on where the tip is headed relative to the goal (docs/controller.md).

    ``d = (t - p) + tau Jp qdot``; for a moving goal (velocity ``v``, its
    step with feedforward ``w = (v + tau a) dt``) ``d = (t - p) + tau (Jp qdot
    - v) - w``: the sphere moves with the goal, a tube, and the tip step that
    keeps pace with the goal keeps ``d``. A moving goal's tube lapses once the
    tip is headed beyond ``LAPSE_ZONE`` radii of it (it cannot follow: the
    floor, an obstacle or a limit in the way) and forms again when the tip is
    back.

    On approach ``u_k . (d + Jp dq) <= max(b, u_k . d)``: the tip may only
    approach. Captured (from the first tick ``d`` lies inside the polytope)
    ``u_k . (d + Jp dq) <= b + sigma``, the slack ``sigma >= 0`` costly. In
    OSQP form the rows are ``U y - sigma / f <= (rhs - U d) / f``, constant in
    their entries. Their bounds are written only when the full QP runs
    (:meth:`bounds`); :meth:`excess` measures an answer against them.

    Args:
        fixture: The polytope.
        scaling: The variables' scaling.
        servo_lag_s: ``tau`` [s].
        tip_jacobian: The tip step's ``Jp S / f`` rows, (3, n) (:class:`~iiwa_mj.control.blocks.tip.TipStep`).
        face_upper: The face rows' upper bounds, a (k,) view of ``u``.
        slack_upper: ``u`` itself, whose ``slack_index`` entry bounds ``sigma``.
        slack_index: Where ``sigma``'s bound row sits in ``u``.
    """

    def __init__(
        self,
        fixture: SphereFixture,
        scaling: Scaling,
        servo_lag_s: float,
        tip_jacobian: np.ndarray,
        face_upper: np.ndarray,
        slack_upper: np.ndarray,
        slack_index: int,
    ) -> None:
        k = fixture.rows
        self.radius = fixture.radius
        """The sphere's radius [m]."""
        self.captured = False
        """Whether the fixture has captured the tip (class docstring)."""
        self.state = OFF
        """This tick's rows: ``OFF``, ``APPROACH`` or ``CAPTURED``."""
        self.servo_lag_s = servo_lag_s
        self.goal_motion: tuple[float, float, float] | None = None
        """``tau v + w`` [m] (class docstring), or None for a goal at rest."""
        self._G_pos = tip_jacobian
        self._inv_f = scaling.inv_f
        self._fix_upper = face_upper
        self._upper = slack_upper
        self._slack_index = slack_index
        self._dirs = fixture.directions.copy()  # (k, 3)
        self._approach_radius_sq = (APPROACH_ZONE * fixture.radius) ** 2
        self._lapse_radius_sq = (LAPSE_ZONE * fixture.radius) ** 2
        # d / f, where the tip is headed in units of f, as floats; the array is
        # scratch for Jp qdot, and holds d / f only where a face product needs it.
        self._ahead = np.zeros(3)
        self._ahead_f = (0.0, 0.0, 0.0)
        self._face_dist_f = np.zeros(k)  # u . d / f
        self._approach_rhs = np.zeros(k)
        self._face_rows_value = np.zeros(k)
        self._point = np.zeros(3)
        self._step = np.zeros(3)
        self._offset_f = fixture.offset / scaling.f
        # Radius of a ball inside every face (u . p <= |u| |p| <= b): b itself
        # for unit normals, as sphere_fixture makes them.
        self._normal_max = float(np.max(np.linalg.norm(self._dirs, axis=1)))
        self._ball_f_sq = (self._offset_f / self._normal_max) ** 2
        self._bounds_fresh = False

    @property
    def on(self) -> bool:
        """Whether this tick's face rows act (approach or captured)."""
        return self.state != OFF

    def fill(self, jac_pos: np.ndarray, qdot: np.ndarray, ex: float, ey: float, ez: float) -> None:
        """Decides this tick's rows from where the tip is headed.

        Args:
            jac_pos: ``Jp`` [m/rad], (3, n).
            qdot: The measured joint speeds [rad/s], (n,).
            ex, ey, ez: The tip error ``t - p`` [m].
        """
        ahead = self._ahead
        vx, vy, vz = jac_pos.dot(qdot, out=ahead).tolist()
        tau = self.servo_lag_s
        dx, dy, dz = ex + tau * vx, ey + tau * vy, ez + tau * vz
        motion = self.goal_motion
        if motion is not None:
            dx, dy, dz = dx - motion[0], dy - motion[1], dz - motion[2]
        inv_f = self._inv_f
        self._ahead_f = (dx * inv_f, dy * inv_f, dz * inv_f)
        self._bounds_fresh = False
        headed_sq = dx * dx + dy * dy + dz * dz
        if self.captured:
            if motion is None or headed_sq <= self._lapse_radius_sq:
                self.state = CAPTURED
                return
            # A moving goal the tip cannot follow (the floor, an obstacle or a limit in the way): the tube
            # lapses, as a slack that grows with the goal's lead only stalls the QP (OSQP at its iteration
            # limit, every tick held), and forms again when the tip is back.
            self.captured = False
        if headed_sq > self._approach_radius_sq:
            # Beyond the approach zone the faces are off: the arm may take any path toward the goal.
            self.state = OFF
            return
        ahead[:] = self._ahead_f
        self._dirs.dot(ahead, out=self._face_dist_f)
        if _max(self._face_dist_f) <= self._offset_f:
            self.captured = True
            self.state = CAPTURED
            return
        self.state = APPROACH
        np.maximum(self._face_dist_f, self._offset_f, out=self._approach_rhs)  # max(u . d, b) / f

    def excess(self, z: np.ndarray) -> float:
        """How far the joint step ``z`` (scaled, (n,)) breaks the worst face of this tick, in units of ``f``.

        > 0: the worst face's excess. <= 0: every face holds; then the value is
        a bound, not always the worst face's own margin: while the faces are
        off it is ``-inf``, and where the tip is headed inside the ball of
        radius ``b / max |u|`` (``b`` the faces' offset), which lies inside
        every face since ``u . p <= |u| |p| <= b``, it is ``max |u| |p| - b``,
        with no face product.
        """
        state = self.state
        if state == OFF:
            return -math.inf
        sx, sy, sz = self._G_pos.dot(z, out=self._step).tolist()
        ax, ay, az = self._ahead_f
        px, py, pz = ax + sx, ay + sy, az + sz
        r_sq = px * px + py * py + pz * pz
        if r_sq <= self._ball_f_sq:
            # Every row's bound is at least b: offset b once captured, max(b, u . d) on approach.
            return self._normal_max * _sqrt(r_sq) - self._offset_f
        point = self._point
        point[:] = (px, py, pz)
        rows = self._face_rows_value
        self._dirs.dot(point, out=rows)
        if state == CAPTURED:
            return float(_max(rows)) - self._offset_f
        rows -= self._approach_rhs
        return float(_max(rows))

    def bounds(self) -> None:
        """Writes the face rows' right-hand sides and the slack's bound for this tick (for the full QP).

        Only when needed: most ticks never solve the full QP.
        """
        if self._bounds_fresh:
            return
        upper = self._fix_upper
        state = self.state
        if state == OFF:
            upper.fill(INFINITY)
            self._upper[self._slack_index] = 0.0
        elif state == APPROACH:
            # (max(b, u . d) - u . d) / f = max(b - u . d, 0) / f
            np.subtract(self._approach_rhs, self._face_dist_f, out=upper)
            self._upper[self._slack_index] = 0.0
        else:
            self._ahead[:] = self._ahead_f
            np.dot(self._dirs, self._ahead, out=self._face_dist_f)
            np.subtract(self._offset_f, self._face_dist_f, out=upper)
            self._upper[self._slack_index] = INFINITY  # the slack may take up what the joint limits refuse
        self._bounds_fresh = True
