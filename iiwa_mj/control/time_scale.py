"""Time scaling of a trajectory known ahead: its clock slowed so that the step it asks for fits the joint box.

A trajectory whose clock runs at rate ``s`` asks the tip for the step
``w(s) = (s v + tau s^2 a) dt`` a tick (the feedforward of
:mod:`iiwa_mj.control.blocks.tip`, ``v`` and ``a`` the trajectory's own). The
joint step that makes it, least squares in the QP's scaled variables, is

    dq(s) = s dq_v + s^2 dq_a,   dq_v = W^2 Jp^T (Jp W^2 Jp^T + lambda I)^-1 v dt,   dq_a likewise for tau a dt

with ``W = diag(qdot_max dt)``. The scale is the largest ``s`` in
``[SCALE_MIN, 1]`` with ``|dq_i(s)| <= share qdot_max_i dt`` for every joint
(``s |dq_v| + s |dq_a|`` bounds it, as ``s^2 <= s``), and with ``s |v|`` at
most the tip-speed cap; the rest of the box is left to the feedback. It
falls at once and rises at most ``SCALE_RISE_PER_S`` a second, so the goal's
clock does not jerk. This is Drake's ``DifferentialInverseKinematics``
velocity scaling (its ``alpha``), taken on the trajectory's clock instead of
on the step: the goal slows down and the tip stays on the path instead of
falling behind it.
"""

from __future__ import annotations

import numpy as np

from iiwa_mj.validation import finite_number

SCALE_MIN = 0.01
"""The slowest the clock runs: the goal never stops on its path for a speed limit."""

SCALE_SHARE = 0.7
"""The share of each joint's speed limit the trajectory's own step may take; the rest is the feedback's."""

SCALE_RISE_PER_S = 2.0
"""How fast the scale may rise [1/s]: from 0.5 back to 1 in a quarter of a second."""

DAMPING = 1e-6
"""``lambda`` of the least-squares step [m^2], in the scaled variables: keeps it finite at a singularity."""


class TimeScaler:
    """Chooses each tick's clock rate ``s`` for a trajectory (module docstring).

    Args:
        qdot_max: Joint speed limits [rad/s], (n,).
        dt: Control period [s].
        servo_lag_s: ``tau`` [s].
        max_tip_speed: The tip-speed cap [m/s].
        share: :data:`SCALE_SHARE`.
    """

    def __init__(
        self, qdot_max: np.ndarray, dt: float, servo_lag_s: float, max_tip_speed: float, share: float = SCALE_SHARE
    ) -> None:
        self._w = np.asarray(qdot_max, dtype=float) * dt  # the box per unit of z
        self._dt = float(dt)
        self._tau = float(servo_lag_s)
        self._max_tip_speed = float(max_tip_speed)
        self._share = finite_number(share, "share", minimum=0.0, strict=True, maximum=1.0)
        self._rise = SCALE_RISE_PER_S * self._dt
        self.scale = 1.0
        """The last scale chosen."""
        n = len(self._w)
        # Scratch, so that a tick allocates nothing: Jp W (3, n), its Gram matrix, the two parts' z (n, 2).
        self._js = np.zeros((3, n))
        self._gram = np.zeros((3, 3))
        self._rhs = np.zeros((3, 2))
        self._z = np.zeros((n, 2))
        self._zsum = np.zeros(n)

    def limit(self, jac_pos: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray) -> float:
        """The largest scale this tick's step fits the box at, before the rise limit (module docstring).

        Args:
            jac_pos: ``Jp`` [m/rad], (3, n).
            velocity: The trajectory's own velocity [m/s], (3,).
            acceleration: Its own acceleration [m/s^2], (3,).
        """
        js, gram = self._js, self._gram
        np.multiply(jac_pos, self._w, out=js)  # Jp W: the tip step per unit of z
        np.dot(js, js.T, out=gram)
        # (Jp W^2 Jp^T + lambda I)^-1 by its adjugate, in Python floats: a 3 x 3 solve costs less so than numpy's.
        (a, b, c), (_, e, f), (_, _, i) = gram.tolist()
        a, e, i = a + DAMPING, e + DAMPING, i + DAMPING
        ca, cb, cc = e * i - f * f, c * f - b * i, b * f - c * e
        ce, cf, ci = a * i - c * c, b * c - a * f, a * e - b * b
        inv_det = 1.0 / (a * ca + b * cb + c * cc)
        dt, tau_dt = self._dt, self._tau * self._dt
        vx, vy, vz = velocity.tolist()
        ax, ay, az = acceleration.tolist()
        rhs = self._rhs
        for col, (x, y, z) in enumerate(((vx * dt, vy * dt, vz * dt), (ax * tau_dt, ay * tau_dt, az * tau_dt))):
            rhs[0, col] = (ca * x + cb * y + cc * z) * inv_det
            rhs[1, col] = (cb * x + ce * y + cf * z) * inv_det
            rhs[2, col] = (cc * x + cf * y + ci * z) * inv_det
        np.dot(js.T, rhs, out=self._z)  # (n, 2): the z of each part
        np.abs(self._z, out=self._z)
        np.add(self._z[:, 0], self._z[:, 1], out=self._zsum)
        worst = float(self._zsum.max()) / self._share  # |dq_i| / (share w_i) at s = 1
        scale = 1.0 if worst <= 1.0 else 1.0 / worst
        speed = (vx * vx + vy * vy + vz * vz) ** 0.5
        if speed * scale > self._max_tip_speed:
            scale = self._max_tip_speed / speed
        return max(SCALE_MIN, scale)

    def step(self, jac_pos: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray) -> float:
        """This tick's scale: :meth:`limit`, reached at once when lower, at most a rise a tick when higher."""
        target = self.limit(jac_pos, velocity, acceleration)
        self.scale = min(target, self.scale + self._rise)
        return self.scale
