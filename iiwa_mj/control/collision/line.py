"""Certified joint lines: a straight joint-space line on which no watched pair comes nearer than a clearance.

Along the line ``q(s) = q0 + s (q1 - q0)``, ``s`` in [0, 1], a pair's distance
changes at most ``sum_j L_j |q1_j - q0_j|`` per unit of ``s``
(:class:`~iiwa_mj.control.collision.pairs.PairMotion`'s Lipschitz bound). So
from a point where the pair is ``d`` apart, a step of ``(d - c) / rate`` in
``s`` cannot bring it nearer than ``c``. :func:`certify_line` walks the line
by the smallest such step over the pairs, measuring them afresh
(``mj_geomDistance``) at every point it stops: a line it certifies is clear by
``c`` everywhere on it, not only where it looked. A pair already nearer than
``c``, or one whose steps shrink below ``MIN_STEP`` (the line grazes it),
fails the line.
"""

from __future__ import annotations

import mujoco
import numpy as np

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.control.collision.pairs import CollisionPair, pair_motion

MIN_STEP = 1e-4
"""Smallest step in ``s`` the walk takes: a line whose certified steps shrink below it is refused."""

MAX_STEPS = 2000
"""Most points the walk measures before it refuses the line."""


class LineCertifier:
    """Certifies straight joint lines of ``arm`` against ``pairs`` (module docstring), on its own ``MjData``.

    Pairs the arm's hinges do not move alone (no Lipschitz bound: a mocap body's, say) are left out.

    Args:
        arm: The arm (its model is only read).
        pairs: The watched pairs.
    """

    def __init__(self, arm: ArmModel, pairs: tuple[CollisionPair, ...]) -> None:
        self._arm = arm
        self._data = mujoco.MjData(arm.model)
        self._pairs: list[tuple[CollisionPair, np.ndarray, np.ndarray]] = []
        for pair in pairs:
            motion = pair_motion(arm, pair)
            if motion.reason:
                continue
            self._pairs.append((pair, np.array(motion.joints, dtype=int), np.array(motion.lipschitz)))
        self.checks = 0
        """Lines checked so far."""

    def certify(self, q0: np.ndarray, q1: np.ndarray, clearance_m: float) -> bool:
        """Whether every pair stays at least ``clearance_m`` [m] apart on the line from ``q0`` to ``q1`` [rad]."""
        self.checks += 1
        arm, model, data = self._arm, self._arm.model, self._data
        q0 = np.asarray(q0, dtype=float)
        dq = np.asarray(q1, dtype=float) - q0
        span = np.abs(dq)
        rates = [float(lip @ span[joints]) for _, joints, lip in self._pairs]
        distmax = clearance_m + 1.0
        s = 0.0
        for _ in range(MAX_STEPS):
            data.qpos[arm.qpos_adr] = q0 + s * dq
            mujoco.mj_kinematics(model, data)
            step = 1.0
            for (pair, _, _), rate in zip(self._pairs, rates, strict=True):
                d = mujoco.mj_geomDistance(model, data, pair.geom1, pair.geom2, distmax, None)
                if d < clearance_m:
                    return False
                if rate > 0.0:
                    step = min(step, (d - clearance_m) / rate)
            if s >= 1.0:
                return True
            if step < MIN_STEP:
                return False
            s = min(1.0, s + step)
        return False
