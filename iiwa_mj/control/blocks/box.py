"""The joint box: position and speed limits on ``z = dq / s``, in both stages."""

from __future__ import annotations

import math

import numpy as np

from iiwa_mj.control.layout import Scaling

BOX_ROOM_SLACK = 1e-6
"""Steps of room to a limit left unused when counting builds that keep the speed
box (rounding in ``q / s`` is some 1e-13 steps)."""


class JointBox:
    """Rows ``max(-1, (q_L - q_cmd) / s) <= z <= min(1, (q_U - q_cmd) / s)``, one a joint.

    The same box bounds stage 1 and stage 2. Near no limit it is the speed box
    ``[-1, 1]``; a build whose command moved at most a step since the last
    (``within_a_step``) refills it only once a joint may have come within a
    step of a limit.

    Args:
        q_lower: Joint lower limits [rad], (n,).
        q_upper: Joint upper limits [rad], (n,).
        scaling: The variables' scaling.
        lower, upper: Stage 1's box bounds, (n,) views of its ``l`` and ``u``.
        sec_lower, sec_upper: Stage 2's, likewise.
    """

    def __init__(
        self,
        q_lower: np.ndarray,
        q_upper: np.ndarray,
        scaling: Scaling,
        lower: np.ndarray,
        upper: np.ndarray,
        sec_lower: np.ndarray,
        sec_upper: np.ndarray,
    ) -> None:
        n = len(q_lower)
        self.lower, self.upper = lower, upper
        self.sec_lower, self.sec_upper = sec_lower, sec_upper
        self._inv_scale = scaling.inv_scale
        self._lower_s = q_lower * scaling.inv_scale
        self._upper_s = q_upper * scaling.inv_scale
        self._q_s = np.zeros(n)
        self._ones = np.ones(n)
        self._minus_ones = -self._ones
        self.builds_left = 0
        """Builds within a step of the last that may keep the box as it is, the speed box [-1, 1] (:meth:`fill`)."""
        self.lower_floats = [0.0] * n
        """The box's lower bounds as Python floats (the solver's checks read them a joint at a time)."""
        self.upper_floats = [0.0] * n
        """The box's upper bounds as Python floats."""
        self.speed = False
        """Whether the box is the speed box ``[-1, 1]`` exactly (no joint within a step of a limit)."""
        self.roomy = False
        """Whether every joint has more than a step of room to its limits this tick: a command moved by an
        increment inside the box then stays inside the limits, and needs no clip."""

    def forget(self) -> None:
        """Makes the next fill write the box afresh (after the command moved without builds)."""
        self.builds_left = 0

    def fill(self, q_cmd: np.ndarray) -> None:
        """Writes the box for the command ``q_cmd`` [rad], (n,), and how many builds may keep it (:attr:`builds_left`).

        The build skips the call while :attr:`builds_left` lasts (:meth:`IncrementProblem.build`).
        """
        # Stage 2's box first, on contiguous slices, with the limits pre-divided by s; then copied into stage 1's.
        q_s = self._q_s
        np.multiply(q_cmd, self._inv_scale, out=q_s)
        lo, hi = self.sec_lower, self.sec_upper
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
        np.copyto(self.lower, lo)
        np.copyto(self.upper, hi)
        self.lower_floats, self.upper_floats = lo.tolist(), hi.tolist()
        # Python's max and min may step over a NaN; the sum does not: no room then.
        finite = math.isfinite(room + sum(below) + sum(above))
        self.builds_left = max(0, math.floor(room - 1.0 - BOX_ROOM_SLACK)) if finite else 0
        self.speed = finite and room >= 1.0
        self.roomy = finite and room >= 1.0 + BOX_ROOM_SLACK
