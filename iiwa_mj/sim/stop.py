"""When a run ends: converged, or stalled (and why), and when to try a recovery first.

A run converges when the true tip is within the tolerance and the arm at rest.
The stall rule, checked once every ``STALL_WINDOW_S`` (1 s) on runs without
noise or a push, ends a run whose error fell, over two windows in a row, by
less than ``STALL_PROGRESS_RATIO`` (10 %) of what the command law asks for:

    e0 - e < 0.1 * min(e0 (1 - exp(-gain W)), max_tip_speed W)

and names why (``unreachable``, ``blocked``, ``joint_limits``,
``local_minimum``). A shorter watch first tries a recovery
(:mod:`iiwa_mj.control.recovery`). While the goal moves (a trajectory
before its end, a marker being dragged) nothing converges or stalls, and no
recovery starts while the tip follows within ``FOLLOW_M``; once the goal
rests the rules start afresh and judge it as a fixed goal. The rules, and
why they are these: docs/controller.md, "Stop rules".
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.arm.sensor import Measurement
from iiwa_mj.control.blocks.pose import MAX_TOOL_RATE_RAD_S
from iiwa_mj.control.collision.guard import CollisionGuard
from iiwa_mj.control.fixture import CAPTURE_RADIUS_M
from iiwa_mj.control.recovery import MAX_RECOVERIES, RECOVERY_PROGRESS_RATIO, RECOVERY_WINDOW_S
from iiwa_mj.sim.config import RunConfig

STALL_WINDOW_S = 1.0
"""How often the stall rule is checked, and the window its progress is measured over [s]."""

STALL_PROGRESS_RATIO = 0.1
"""A window whose error fell by less than this fraction of the asked-for progress made no progress."""

STALL_WINDOWS = 2
"""Windows in a row without progress after which a run has stalled."""

REST_TIP_SPEED_M_S = 1e-3
"""The tip counts as at rest below this speed [m/s], and every joint below ``REST_JOINT_SPEED_RAD_S``."""

REST_JOINT_SPEED_RAD_S = 1e-2
"""Every joint counts as at rest below this speed [rad/s] (for convergence)."""

CONVERGED = "converged"

UNREACHABLE = "unreachable"
BLOCKED = "blocked"
JOINT_LIMITS = "joint_limits"
LOCAL_MINIMUM = "local_minimum"

FOLLOW_M = 0.05
"""A tip within this distance of a moving goal [m] is following it: no recovery is tried."""

MAX_RELIEFS = 2
"""Last-millimetre recoveries a run may make (:attr:`StopRules.last_millimetre`)."""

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
    """How a stalled run toward ``goal`` ends.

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
    """Applies the stall rule (module docstring) once every window of ticks: the run's, or the recovery's shorter one.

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


class StopRules:
    """The rules a stopping run applies every tick: converged, stalled, and when a recovery is due.

    Two :class:`StallWatch` es: the run's (``STALL_WINDOWS`` windows of
    ``STALL_WINDOW_S``) and the recovery's (one window of
    ``RECOVERY_WINDOW_S``), whose first window, the arm gathering speed from
    rest, is no evidence. The loop asks :meth:`end` and then
    :meth:`recovery_due`, in that order, at every tick.

    Args:
        arm: The arm (its reach and limits, for how a stall ends).
        config: The run's inputs (rate, tolerance, gain, tip speed cap).
        goal: The goal [m], (3,): the loop's own array, moved in place.
        first_error_m: The true tip error at the first tick [m].
        guard: The collision guard, or None with collisions off.
    """

    def __init__(
        self,
        arm: ArmModel,
        config: RunConfig,
        goal: np.ndarray,
        first_error_m: float,
        guard: CollisionGuard | None,
        first_orientation_rad: float = 0.0,
    ) -> None:
        self._arm, self._goal, self._guard = arm, goal, guard
        self._tolerance = config.tolerance_m
        oriented = config.has_orientation
        self._orientation_tol_deg = config.orientation_tolerance_deg if oriented else math.inf
        self.orientation_stall: StallWatch | None = None
        """The orientation's stall rule (a goal orientation): the run's watch on the angle [rad], or None."""
        if oriented:
            self.orientation_stall = StallWatch(
                config.rate_hz,
                math.radians(config.orientation_tolerance_deg),
                config.gain_per_s,
                MAX_TOOL_RATE_RAD_S,
                first_orientation_rad,
            )
        watch = (config.rate_hz, config.tolerance_m, config.gain_per_s, config.max_tip_speed, first_error_m)
        self.stall = StallWatch(*watch)
        """The run's stall rule."""
        self.recovery = StallWatch(
            *watch, window_s=RECOVERY_WINDOW_S, windows=1, progress_ratio=RECOVERY_PROGRESS_RATIO
        )
        """The recovery's watch: one short window without progress starts one."""
        self.recovery.defer(self.recovery.window_ticks)
        self.orientation_recovery: StallWatch | None = None
        """The recovery's watch on the orientation (a goal orientation), checked with :attr:`recovery`, or None."""
        if oriented:
            self.orientation_recovery = StallWatch(
                config.rate_hz,
                math.radians(config.orientation_tolerance_deg),
                config.gain_per_s,
                MAX_TOOL_RATE_RAD_S,
                first_orientation_rad,
                window_s=RECOVERY_WINDOW_S,
                windows=1,
                progress_ratio=RECOVERY_PROGRESS_RATIO,
            )
            self.orientation_recovery.defer(self.orientation_recovery.window_ticks)
        self.pose_exists: Callable[[np.ndarray], bool] | None = None
        """With a goal orientation, set by the loop: whether a pose search from the command finds a pose with the
        goal's position and orientation. A stall with the orientation off and no joint on a limit then ends
        ``'unreachable'`` where none is found, ``'local_minimum'`` where one is."""
        self.recovery_keeps_tip = False
        """Whether the recovery :meth:`recovery_due` asked for must keep the tip where it is: an orientation's,
        once the tip has been within the fixture's radius (it must not leave the sphere)."""
        self.recoveries = 0
        """Recoveries started so far (the loop counts them; the last millimetre's are counted here)."""
        self.last_millimetre: Callable[[int, bool], bool] | None = None
        """Set by the loop for a position goal: called with the tick when the stall rule would end a run whose
        tip has been within the fixture's radius (``CAPTURE_RADIUS_M``) but is short of the tolerance, and
        (with ``True``: only where the stall is the arm's structure, a joint on a limit and the others singular
        for the tip) when the recovery's watch sees no progress there; it returns whether it started a
        recovery, and the run then goes on (at most ``MAX_RELIEFS`` tries)."""
        self.reliefs = 0
        """Last-millimetre recoveries started so far."""
        self.best_error_m = math.inf
        """The smallest true tip error up to the last :meth:`end` [m]."""
        self.following = False
        """Whether the goal moves (:meth:`goal_moved`): nothing converges, stalls or recovers then."""
        self._tip_vel = np.zeros(3)

    def restart(self, tick: int, error_m: float) -> None:
        """A new goal: the stall rule counts progress from here."""
        self.stall.restart(tick, error_m)
        if self.orientation_stall is not None:
            self.orientation_stall.restart(tick, math.inf)

    def goal_moved(self, tick: int, error_m: float, settled: bool) -> None:
        """The goal moved this tick: a jump to rest (``settled``) or a step of a moving goal.

        A goal at rest after the move (a stepped goal's jump, a trajectory's
        last step) starts the rules afresh from here; a goal that moves on is
        followed, and judged once it rests.
        """
        if not settled:
            self.following = True
            return
        self.restart(tick, error_m)
        if self.following:  # a moving goal came to rest: the recovery's watch starts afresh too
            self.following = False
            self.recovery.restart(tick, error_m)
            if self.orientation_recovery is not None:
                self.orientation_recovery.restart(tick, math.inf)

    def resume(self, tick: int) -> None:
        """Starts every watch afresh from ``tick``, a transfer just over: each next checked a window on, that
        window counting as one with progress (as :meth:`defer` leaves them, but from when the transfer ended,
        which a guarded transfer slowed by the rows, or handed over early, does not know ahead)."""
        for watch in (self.stall, self.recovery, self.orientation_stall, self.orientation_recovery):
            if watch is not None:
                watch.next_check = tick + watch.window_ticks
                watch.defer(0)

    def defer(self, ticks: int) -> None:
        """Puts both watches off by ``ticks`` (a recovery's transfer)."""
        self.stall.defer(ticks)
        self.recovery.defer(ticks)
        for watch in (self.orientation_stall, self.orientation_recovery):
            if watch is not None:
                watch.defer(ticks)

    def end(
        self,
        tick: int,
        error_m: float,
        meas: Measurement,
        q_cmd: np.ndarray,
        transferring: bool,
        orientation_deg: float = 0.0,
    ) -> str | None:
        """How the run ends at this tick: ``'converged'``, a stall's status, or None to go on.

        With a goal orientation a run converges only with the orientation
        within its tolerance too, and stalls when neither the tip nor the
        orientation makes progress (one within its tolerance needs none).

        Args:
            tick: The tick index.
            error_m: The true tip error [m].
            meas: This tick's measurement (the tip speed ``Jp qdot`` and the joint speeds).
            q_cmd: The command now [rad] (joints on a limit name a stall ``joint_limits``).
            transferring: Whether a recovery's transfer is under way (no stall is judged then).
            orientation_deg: The orientation error [deg] (a goal orientation's).
        """
        if self.following:  # a moving goal: judged once it rests
            if error_m < self.best_error_m:
                self.best_error_m = error_m
            return None
        if error_m <= self._tolerance and orientation_deg <= self._orientation_tol_deg:  # tip speed asked only there
            np.matmul(meas.jac_pos, meas.qdot, out=self._tip_vel)
            if (
                np.linalg.norm(self._tip_vel) <= REST_TIP_SPEED_M_S
                and np.max(np.abs(meas.qdot)) <= REST_JOINT_SPEED_RAD_S
            ):
                return CONVERGED
        if error_m < self.best_error_m:
            self.best_error_m = error_m
        stall = self.stall
        if tick == stall.next_check and not transferring:
            watch = self.orientation_stall
            if watch is None:
                stalled = stall.stalled(error_m)
            else:  # both watches checked at once: neither error makes progress, or it is within its tolerance
                position_stalled = stall.stalled(error_m) or error_m <= self._tolerance
                orientation_stalled = watch.stalled(math.radians(orientation_deg))
                orientation_done = orientation_deg <= self._orientation_tol_deg
                stalled = (
                    position_stalled
                    and (orientation_stalled or orientation_done)
                    and not (error_m <= self._tolerance and orientation_done)  # both there: at rest soon
                )
            if stalled and self._relieved(tick):
                return None
            if stalled:
                blocked = self._guard is not None and self._guard.blocked
                status = stall_status(self._arm, self._goal, q_cmd, blocked=blocked)
                if (
                    status == LOCAL_MINIMUM
                    and orientation_deg > self._orientation_tol_deg
                    and self.pose_exists is not None
                    and not self.pose_exists(q_cmd)
                ):
                    status = UNREACHABLE  # no pose takes the goal's position and orientation at once
                return status
        return None

    def _relieved(self, tick: int, structural: bool = False) -> bool:
        """Whether a stall at ``tick`` started a last-millimetre recovery (:attr:`last_millimetre`)."""
        if self.last_millimetre is None or self.best_error_m > CAPTURE_RADIUS_M or self.reliefs >= MAX_RELIEFS:
            return False
        if not self.last_millimetre(tick, structural):
            return False
        self.reliefs += 1
        self.recoveries += 1
        return True

    def recovery_due(self, tick: int, error_m: float, transferring: bool, orientation_deg: float = 0.0) -> bool:
        """Whether to try a recovery now: a window without progress, one left, and the tip never within 3 mm.

        Not once the tip has been within the fixture's radius of the goal
        (``CAPTURE_RADIUS_M``, on the true tip): it must not leave the sphere.
        With a goal orientation (:meth:`_orientation_recovery_due`) a window
        in which the orientation made no progress, with the tip stalled or
        within 3 mm, is due too; once the tip has been within 3 mm it sets
        :attr:`recovery_keeps_tip`, and the loop takes only a transfer that
        keeps the tip in the sphere.
        """
        if self.orientation_recovery is not None:
            return self._orientation_recovery_due(tick, error_m, transferring, orientation_deg)
        watch = self.recovery
        if self.following and error_m <= FOLLOW_M:
            if tick >= watch.next_check:
                watch.restart(tick, error_m)  # following: a window counts from when the tip falls behind
            return False
        if tick == watch.next_check and not transferring:
            stalled = watch.stalled(error_m)
            if self.best_error_m <= CAPTURE_RADIUS_M:  # within the fixture: only a structural stall's remedy
                if stalled and error_m > self._tolerance:
                    self._relieved(tick, structural=True)
                return False
            return stalled and self.recoveries < MAX_RECOVERIES
        return False

    def _orientation_recovery_due(self, tick: int, error_m: float, transferring: bool, orientation_deg: float) -> bool:
        """:meth:`recovery_due` with a goal orientation: both watches are checked at the same ticks."""
        watch, orientation = self.recovery, self.orientation_recovery
        assert orientation is not None  # called only with a goal orientation
        angle = math.radians(orientation_deg)
        if self.following and error_m <= FOLLOW_M:
            if tick >= watch.next_check:
                watch.restart(tick, error_m)
                orientation.restart(tick, angle)
            return False
        if tick != watch.next_check or transferring:
            return False
        position_stalled = watch.stalled(error_m)
        orientation_stalled = orientation.stalled(angle)
        if self.recoveries >= MAX_RECOVERIES:
            return False
        if self.best_error_m > CAPTURE_RADIUS_M:  # the tip never within 3 mm: as for a position goal, or the turn
            self.recovery_keeps_tip = False
            return position_stalled or (orientation_stalled and error_m <= FOLLOW_M)
        # The tip has been captured: only the orientation may ask, and only for a transfer that keeps the tip.
        self.recovery_keeps_tip = True
        return orientation_stalled
