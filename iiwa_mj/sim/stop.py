"""Progress toward the goal: the arm's reach, and the stall rule that ends a run which no longer gets closer.

A goal the arm cannot reach (beyond its reach sphere), or one its joint limits
(or the floor) keep it from, would otherwise run to the time limit with the
arm long at rest at its closest point. The stall rule ends such a run early
and names why.

The rule, checked once every ``STALL_WINDOW_S`` (1 s) of simulated time on
runs without noise or a push (which go on to their time limit by design):
a window *made no progress* when the true tip error ``e`` at its end is above
the convergence tolerance and fell by less than ``STALL_PROGRESS_RATIO``
(10 %) of what the command law asks for over the window, starting from the
error ``e0`` at its start:

    e0 - e < 0.1 * min(e0 (1 - exp(-gain W)), max_tip_speed W)

and the run has *stalled* after ``STALL_WINDOWS`` (2) such windows in a row.

The asked-for progress is the error the loop's gain would remove in ``W``
(the tip moves at ``gain e``, at most ``max_tip_speed``), so the rule scales
with the gain and never fires while the tip converges as it should: at the
default gain (2.5 /s) a window makes no progress below 9.2 % of ``e`` per
second, where a converging run removes over 90 %. The rule asks nothing of
the joints' speeds: an arm held at its closest point may keep moving without
getting closer (stretched toward a goal beyond reach, the elbow keeps rocking
at a few hundredths of a rad/s; pinned at a limit, the free joints shuffle).
Two windows make a single flat second, while the arm swings its way round a
limit, no reason to stop.

Before a run ends on a stall, the loop tries a recovery (:mod:`iiwa_mj.control.recovery`)
after the first window without progress: a pose whose tip is on the goal,
found by kinematics alone, and a transfer to it in joint space. The watch is
then put off (:meth:`StallWatch.defer`) until the transfer is over and a
window has passed. A run that stalls with no recovery left (or none found, or
the fixture's capture forbidding the tip to leave) ends:

- ``unreachable`` when the goal lies beyond the reach sphere
  (``|goal - shoulder| > reach``, ``ArmModel.reach_m``);
- ``blocked`` when, inside it, a pair the collision rows keep apart is at
  the safety distance (:mod:`iiwa_mj.control.collision`: the goal lies under the
  floor, inside the arm or an obstacle, or behind one);
- ``joint_limits`` when, inside it, commanded joints are on their limits (the
  limits keep the tip away from this start; the summary names them, with the
  best error of the run);
- ``local_minimum`` otherwise (no joint on a limit: the free joints are
  singular in the direction the error needs, the floor holds a link, or the
  fixture's approach rows, which let the tip only approach, keep it away).

The cost is one comparison of a tick counter per tick, and a few scalar
operations once a window.
"""

from __future__ import annotations

import math

import numpy as np

from iiwa_mj.arm.model import ArmModel

STALL_WINDOW_S = 1.0
"""How often the stall rule is checked, and the window its progress is measured over [s]."""

STALL_PROGRESS_RATIO = 0.1
"""A window whose error fell by less than this fraction of the asked-for progress made no progress."""

STALL_WINDOWS = 2
"""Windows in a row without progress after which a run has stalled."""

REST_JOINT_SPEED_RAD_S = 1e-2
"""Every joint counts as at rest below this speed [rad/s] (for convergence)."""

UNREACHABLE = "unreachable"
BLOCKED = "blocked"
JOINT_LIMITS = "joint_limits"
LOCAL_MINIMUM = "local_minimum"

ON_LIMIT_RAD = 1e-3
"""A commanded joint this close to a limit [rad] is on it (for the ``joint_limits`` status)."""


def distance_beyond_reach(arm: ArmModel, goal: np.ndarray) -> float:
    """How far ``goal`` [m] lies outside the arm's reach sphere [m]; <= 0 inside it.

    The sphere is centred on the shoulder (joint 2's anchor) with radius
    ``arm.reach_m``; no pose puts the tip outside it.
    """
    return float(np.linalg.norm(np.asarray(goal, dtype=float) - arm.shoulder)) - arm.reach_m


def joints_on_limits(arm: ArmModel, q_cmd: np.ndarray) -> tuple[str, ...]:
    """The names of the joints whose command ``q_cmd`` [rad] is within ``ON_LIMIT_RAD`` of a limit."""
    q_cmd = np.asarray(q_cmd, dtype=float)
    near = np.minimum(q_cmd - arm.q_lower, arm.q_upper - q_cmd) <= ON_LIMIT_RAD
    return tuple(name for name, on in zip(arm.joint_names, near.tolist(), strict=True) if on)


def stall_status(arm: ArmModel, goal: np.ndarray, q_cmd: np.ndarray | None = None, blocked: bool = False) -> str:
    """How a stalled run toward ``goal`` ends (module docstring).

    ``'unreachable'`` beyond the reach sphere; inside it ``'blocked'`` when
    the collision rows hold a pair at the safety distance (``blocked``: the
    floor, the arm itself or an obstacle keeps the tip away), else
    ``'joint_limits'`` when a commanded joint of ``q_cmd`` is on a limit,
    else ``'local_minimum'`` (also when ``q_cmd`` is not given).
    """
    if distance_beyond_reach(arm, goal) > 0.0:
        return UNREACHABLE
    if blocked:
        return BLOCKED
    if q_cmd is not None and joints_on_limits(arm, q_cmd):
        return JOINT_LIMITS
    return LOCAL_MINIMUM


def asked_progress(error_m: float, gain_per_s: float, max_tip_speed: float, window_s: float) -> float:
    """The error [m] the command law asks to remove in ``window_s`` from ``error_m``.

    ``min(e (1 - exp(-gain W)), max_tip_speed W)``: exponential convergence at
    the loop's gain, no faster than the tip-speed cap.
    """
    return min(error_m * -math.expm1(-gain_per_s * window_s), max_tip_speed * window_s)


class StallWatch:
    """Applies the stall rule (module docstring) once every window of ticks.

    Args:
        rate_hz: Control rate [Hz].
        tolerance_m: Convergence radius [m]: a tip within it never stalls.
        gain_per_s: The position gain [1/s].
        max_tip_speed: The cap on the tip speed a step asks for [m/s].
        first_error_m: The tip error at the first tick [m].
        window_s: Window [s] (``STALL_WINDOW_S``).
        windows: Windows in a row without progress that make a stall (``STALL_WINDOWS``).
        progress_ratio: A window whose progress is below this share of the
            asked-for progress made none (``STALL_PROGRESS_RATIO``).
    """

    def __init__(
        self,
        rate_hz: int,
        tolerance_m: float,
        gain_per_s: float,
        max_tip_speed: float,
        first_error_m: float,
        window_s: float = STALL_WINDOW_S,
        windows: int = STALL_WINDOWS,
        progress_ratio: float = STALL_PROGRESS_RATIO,
    ) -> None:
        self._ratio = progress_ratio
        self.window_ticks = max(1, int(round(window_s * rate_hz)))
        self.next_check = self.window_ticks
        """The tick index of the next check: the loop compares its counter with it."""
        self._tolerance = tolerance_m
        self._gain = gain_per_s
        self._max_tip_speed = max_tip_speed
        self._window_s = window_s
        self._windows = windows
        self._last_error = first_error_m
        self.flat_windows = 0
        """Windows in a row, up to now, that made no progress."""
        self.last_progress_ratio = math.inf
        """Progress over the last window as a fraction of the asked-for progress."""

    def restart(self, tick: int, error_m: float) -> None:
        """Starts the rule afresh from ``tick`` (a new goal): no window counts before it."""
        self.next_check = tick + self.window_ticks
        self._last_error = error_m
        self.flat_windows = 0
        self.last_progress_ratio = math.inf

    def stalled(self, error_m: float) -> bool:
        """Checks the rule at a check tick (when the tick index equals ``next_check``) and moves on a window.

        Args:
            error_m: The true tip error now [m].

        Returns:
            True when the run has stalled.
        """
        self.next_check += self.window_ticks
        previous, self._last_error = self._last_error, error_m
        asked = asked_progress(previous, self._gain, self._max_tip_speed, self._window_s)
        self.last_progress_ratio = (previous - error_m) / asked if asked > 0.0 else math.inf
        if error_m > self._tolerance and self.last_progress_ratio < self._ratio:
            self.flat_windows += 1
        else:
            self.flat_windows = 0
        return self.flat_windows >= self._windows

    def defer(self, ticks: int) -> None:
        """Puts the next check off by ``ticks`` more ticks and starts afresh (after a recovery's transfer).

        The window that ends at the next check counts as one with progress;
        the rule then needs its windows in a row again.
        """
        self.next_check += max(0, int(ticks))
        self.flat_windows = 0
        self._last_error = math.inf
