"""The objective's knobs: the axis weight, the gain, the damping, the tip speed cap and the posture gain."""

from __future__ import annotations

import dataclasses
import functools

from iiwa_mj.validation import finite_number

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


MAX_R = 100.0
"""Largest accepted axis weight [m^2/rad^2]: at 100 a tilt of 1 mrad already
costs as much as 10 mm of tip error, and beyond a few hundred OSQP's
iterations climb into the thousands and ticks start to be held."""


MAX_DAMPING = 1e-2
"""Largest accepted damping [m^2/rad^2]: at 1e-2 a joint direction moving the
tip by less than 0.1 m/rad is already held back; much more and the arm crawls."""


@dataclasses.dataclass(frozen=True)
class ObjectiveWeights:
    """The knobs of the objective.

    Attributes:
        r: Axis weight ``eta / zeta`` [m^2/rad^2] in ``[0, MAX_R]``; 0 is the
            report's Part A.
        gain_per_s: Position gain [1/s], > 0; the per-tick gain is
            ``gain_per_s * dt`` and must come out in (0, 1] (checked by
            :class:`~iiwa_mj.control.problem.IncrementProblem`, which knows ``dt``).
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
        put = functools.partial(object.__setattr__, self)
        put("r", finite_number(self.r, "r", minimum=0.0, maximum=MAX_R, unit="m^2/rad^2"))
        put("gain_per_s", finite_number(self.gain_per_s, "gain_per_s", minimum=0.0, strict=True, unit="/s"))
        put("damping", finite_number(self.damping, "damping", minimum=0.0, maximum=MAX_DAMPING, unit="m^2/rad^2"))
        put("max_tip_speed", finite_number(self.max_tip_speed, "max_tip_speed", minimum=0.0, strict=True, unit="m/s"))
        posture = self.posture_gain_per_s
        put(
            "posture_gain_per_s",
            finite_number(posture, "posture_gain_per_s", minimum=0.0, maximum=MAX_POSTURE_GAIN_PER_S, unit="/s"),
        )
