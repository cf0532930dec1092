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

    def limit(self, jac_pos: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray) -> float:
        """The largest scale this tick's step fits the box at, before the rise limit (module docstring).

        Args:
            jac_pos: ``Jp`` [m/rad], (3, n).
            velocity: The trajectory's own velocity [m/s], (3,).
            acceleration: Its own acceleration [m/s^2], (3,).
        """
        w = self._w
        js = jac_pos * w  # Jp W: the tip step per unit of z
        gram = js @ js.T
        gram.flat[::4] += DAMPING
        steps = np.stack([velocity * self._dt, acceleration * (self._tau * self._dt)], axis=1)  # (3, 2)
        z = js.T @ np.linalg.solve(gram, steps)  # (n, 2): the z of each part
        worst = float(np.max(np.abs(z).sum(axis=1))) / self._share  # |dq_i| / (share w_i) at s = 1
        scale = 1.0 if worst <= 1.0 else 1.0 / worst
        speed = float(np.linalg.norm(velocity))
        if speed * scale > self._max_tip_speed:
            scale = self._max_tip_speed / speed
        return max(SCALE_MIN, scale)

    def step(self, jac_pos: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray) -> float:
        """This tick's scale: :meth:`limit`, reached at once when lower, at most a rise a tick when higher."""
        target = self.limit(jac_pos, velocity, acceleration)
        self.scale = min(target, self.scale + self._rise)
        return self.scale
