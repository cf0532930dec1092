"""Goal sources: where the tip should be, read by the loop every tick."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from iiwa_mj.errors import InvalidInputError
from iiwa_mj.validation import finite_vector

MAX_GOAL_COORDINATE_M = 1e6
"""Largest goal coordinate a goal source takes [m]: far past any arm, and far from overflowing a distance."""


def _goal(value: object) -> np.ndarray:
    goal = finite_vector(value, "goal", 3, "m")
    if np.max(np.abs(goal)) > MAX_GOAL_COORDINATE_M:
        raise InvalidInputError(
            "goal",
            f"{goal.tolist()} is not a point an arm can mean; accepted: coordinates within {MAX_GOAL_COORDINATE_M:g} m",
        )
    return goal


class GoalSource:
    """Where the tip should be: read by the loop every tick.

    ``position`` and ``velocity`` are the goal [m] and its velocity [m/s] now,
    (3,) each. A source whose ``static`` is True never moves and is not asked
    again after the first tick; otherwise :meth:`update` is called every tick.

    This base class is a fixed goal (the one a run gets when it names none).

    Args:
        position: The goal [m], 3 finite numbers.

    Raises:
        InvalidInputError: If ``position`` is not 3 finite numbers within
            ``MAX_GOAL_COORDINATE_M`` (field 'goal').
    """

    static = True

    def __init__(self, position: object) -> None:
        self.position = _goal(position)
        self.velocity = np.zeros(3)

    def update(self, tick: int, t: float) -> bool:
        """Moves the goal to tick ``tick`` at time ``t`` [s]; returns True when it moved."""
        return False


class SteppedGoal(GoalSource):
    """A goal that jumps to a new point every ``period_ticks`` ticks (at rest in between).

    Args:
        first: The first goal [m].
        next_goal: Returns the next goal [m] each period.
        period_ticks: Ticks between jumps, >= 1.
    """

    static = False

    def __init__(self, first: object, next_goal: Callable[[], object], period_ticks: int) -> None:
        super().__init__(first)
        self._next = next_goal
        self._period = max(1, int(period_ticks))
        self.jumps = 0
        """Jumps so far."""

    def update(self, tick: int, t: float) -> bool:
        if tick and tick % self._period == 0:
            self.position = _goal(self._next())
            self.jumps += 1
            return True
        return False
