"""A run's summary folded from its ticks: :class:`SummaryAccumulator` (a block at a time) and :func:`summarize`."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from iiwa_mj.control.fixture import CAPTURE_RADIUS_M, SphereFixture
from iiwa_mj.control.orientation import CONE_RADIUS_DEG, OrientationGoal
from iiwa_mj.control.solution import FIXTURE_TOLERANCE_M, TickStatus, hold_reason
from iiwa_mj.sim.record import RUN_STATUSES, RunRecord, RunSummary


class SummaryAccumulator:
    """The figures of :class:`RunSummary`, folded in a block of ticks at a time.

    A run that keeps every tick folds its whole record once (:func:`summarize`);
    one that keeps fewer rows folds each block of ticks as it fills, so that
    its summary covers every tick while its memory holds only a block.

    Args:
        step_max: Largest allowed ``|dq|`` per tick [rad], (n,).
        q_lower: Joint lower limits [rad], (n,).
        q_upper: Joint upper limits [rad], (n,).
    """

    def __init__(
        self,
        step_max: np.ndarray,
        q_lower: np.ndarray,
        q_upper: np.ndarray,
        track_from_s: float = 0.0,
        radius_m: float | None = None,
    ) -> None:
        self._track_from = float(track_from_s)
        self._radius = CAPTURE_RADIUS_M if radius_m is None else float(radius_m)
        self._last_goal: np.ndarray | None = None
        self._moved = False
        self._track_errors: list[np.ndarray] = []
        self._lag_num = 0.0
        self._lag_den = 0.0
        self._outside = 0
        self._step_max = step_max
        self._q_lower = q_lower
        self._q_upper = q_upper
        self.ticks = 0
        self._first_axis: np.ndarray | None = None
        self._min_cosine = 1.0
        self._captured = False
        self._departing = False  # after a capture restart, until the tip has left the sphere
        self._after_capture = -math.inf
        self._margin = math.inf
        self._speed_ratio = 0.0
        self._iterations = 0
        self._holds: dict[str, int] = {}
        self._slack_ticks = 0
        self._best_error = math.inf
        self._orientation_captured = False
        self._orientation_after_capture = -math.inf
        self._pose_after_capture_m = -math.inf  # the tip's largest error after the pose was captured

    def fold(
        self,
        error: np.ndarray,
        tool_axis: np.ndarray,
        q_cmd: np.ndarray,
        dq: np.ndarray,
        status: np.ndarray,
        osqp_status: np.ndarray,
        iterations: np.ndarray,
        fixture_excess_m: np.ndarray,
        t: np.ndarray | None = None,
        tip: np.ndarray | None = None,
        goal_pos: np.ndarray | None = None,
        goal_vel: np.ndarray | None = None,
        goal_moving: np.ndarray | None = None,
        restarts: Sequence[int] = (),
    ) -> None:
        """Adds a block of consecutive ticks (rows of the record's arrays, in order).

        The goal's rows (with ``t`` and ``tip``) add the tracking figures of a goal that moves
        and the jumps that start the capture afresh; without them the goal is one point at rest.
        ``restarts``: the block's rows at which the capture starts afresh too (a last-millimetre
        recovery, :attr:`iiwa_mj.sim.loop.ClosedLoop.capture_restarts`).
        """
        if not len(error):
            return
        self.ticks += len(error)
        if goal_pos is not None and goal_moving is not None and t is not None and tip is not None:
            jumps = self._fold_goal(error, t, tip, goal_pos, goal_vel, goal_moving)
        else:
            jumps = ()
        if len(restarts):
            jumps = np.array(sorted({*np.asarray(jumps, dtype=int).tolist(), *restarts}), dtype=int)
        if len(jumps):
            start = 0
            for i in jumps.tolist():
                self._fold_errors(error[start:i])
                self._captured = False  # a jump: the capture starts afresh
                self._departing = i in restarts  # a restart: once the tip has left the sphere
                start = i
            self._fold_errors(error[start:])
        else:
            self._fold_errors(error)
        self._fold_axes(tool_axis)
        self._margin = min(self._margin, float(min((q_cmd - self._q_lower).min(), (self._q_upper - q_cmd).min())))
        self._speed_ratio = max(self._speed_ratio, float(np.max(np.abs(dq) / self._step_max)))
        self._iterations += int(iterations.sum(dtype=np.int64))
        held = np.flatnonzero(status != TickStatus.SOLVED)
        for code, osqp_code in zip(status[held].tolist(), osqp_status[held].tolist(), strict=True):
            reason = hold_reason(code, osqp_code)
            self._holds[reason] = self._holds.get(reason, 0) + 1
        self._slack_ticks += int(np.count_nonzero(fixture_excess_m > FIXTURE_TOLERANCE_M))

    def _fold_goal(
        self,
        error: np.ndarray,
        t: np.ndarray,
        tip: np.ndarray,
        goal_pos: np.ndarray,
        goal_vel: np.ndarray | None,
        goal_moving: np.ndarray,
    ) -> np.ndarray:
        """The tracking figures of a block; returns the indices of its ticks where the goal jumped."""
        previous = goal_pos[:1] if self._last_goal is None else self._last_goal[None, :]
        steps = np.linalg.norm(np.diff(np.concatenate([previous, goal_pos]), axis=0), axis=1)
        jumps = np.flatnonzero(steps > self._radius)
        self._last_goal = np.array(goal_pos[-1])
        if not goal_moving.any() and not self._moved:
            return jumps
        self._moved = True
        window = goal_moving & (t >= self._track_from)
        if not window.any():
            return jumps
        e = error[window]
        self._track_errors.append(e.copy())
        if goal_vel is not None:
            v = goal_vel[window]
            self._lag_num -= float(np.sum((tip[window] - goal_pos[window]) * v))
            self._lag_den += float(np.sum(v * v))
        # Outside the tube: after the tip was first within the radius since the last jump.
        inside = error <= self._radius
        captured = np.zeros(len(error), dtype=bool)
        state, start = self._captured, 0
        for i in [*jumps.tolist(), len(error)]:
            segment = inside[start:i]
            if state:
                captured[start:i] = True
            elif segment.any():
                first = start + int(np.argmax(segment))
                captured[first:i] = True
            state = False  # after a jump
            start = i
        self._outside += int(np.count_nonzero(window & captured & ~inside))
        return jumps

    def tracking(self) -> dict[str, object] | None:
        """The tracking figures of :class:`RunSummary` folded so far, or None when the goal never moved."""
        if not self._moved:
            return None
        errors = np.concatenate(self._track_errors) if self._track_errors else np.zeros(0)
        if not errors.size:
            return {"tracking_ticks": 0, "tracking_outside_ticks": 0}
        return {
            "tracking_ticks": int(errors.size),
            "tracking_rms_m": float(np.sqrt(np.mean(errors * errors))),
            "tracking_p95_m": float(np.percentile(errors, 95)),
            "tracking_max_m": float(errors.max()),
            "tracking_lag_s": self._lag_num / self._lag_den if self._lag_den > 0.0 else 0.0,
            "tracking_outside_ticks": self._outside,
        }

    def _fold_errors(self, errors: np.ndarray) -> None:
        if not len(errors):
            return
        self._best_error = min(self._best_error, float(errors.min()))
        if self._departing:  # after a restart the tip is still inside until it leaves: no capture before
            left = np.flatnonzero(errors > CAPTURE_RADIUS_M)
            if not left.size:
                return
            self._departing = False
            errors = errors[left[0] :]
        if self._captured:
            self._after_capture = max(self._after_capture, float(errors.max()))
            return
        inside = np.flatnonzero(errors <= CAPTURE_RADIUS_M)
        if inside.size:
            self._captured = True
            self._after_capture = float(errors[inside[0] :].max())

    def fold_orientation(self, errors_deg: np.ndarray, errors_m: np.ndarray, jumps: np.ndarray | None = None) -> None:
        """Adds a block of consecutive ticks' orientation errors [deg] and tip errors [m] (a goal orientation).

        The orientation is captured from the first tick both the tip is within the fixture's radius and the
        orientation within the cone (``CONE_RADIUS_DEG``): the pose fixture, sphere and cone, holds from there.
        ``jumps``: the ticks at which the goal orientation jumped (bool, one a tick): the capture starts afresh.
        """
        if not len(errors_deg):
            return
        if jumps is not None and jumps.any():
            start = 0
            for i in np.flatnonzero(jumps).tolist():
                self.fold_orientation(errors_deg[start:i], errors_m[start:i])
                self._orientation_captured = False
                start = i
            self.fold_orientation(errors_deg[start:], errors_m[start:])
            return
        if self._orientation_captured:
            self._orientation_after_capture = max(self._orientation_after_capture, float(errors_deg.max()))
            self._pose_after_capture_m = max(self._pose_after_capture_m, float(errors_m.max()))
            return
        inside = np.flatnonzero((errors_deg <= CONE_RADIUS_DEG) & (errors_m <= self._radius))
        if inside.size:
            self._orientation_captured = True
            # max: a capture after a jump keeps what the capture before it saw
            self._orientation_after_capture = max(self._orientation_after_capture, float(errors_deg[inside[0] :].max()))
            self._pose_after_capture_m = max(self._pose_after_capture_m, float(errors_m[inside[0] :].max()))

    def orientation_figures(
        self, goal: OrientationGoal, tolerance_deg: float, final_error_deg: float, final_error_m: float
    ) -> dict[str, object]:
        """The summary's orientation keys (:data:`ORIENTATION_KEYS`), with the errors after the last tick."""
        self.fold_orientation(np.array([final_error_deg]), np.array([final_error_m]))
        return {
            "orientation_goal": {**goal.to_dict(), "tolerance_deg": float(tolerance_deg)},
            "final_orientation_error_deg": float(final_error_deg),
            "max_orientation_error_after_capture_deg": (
                self._orientation_after_capture if self._orientation_captured else None
            ),
            # A goal with an orientation is captured as a pose, sphere and cone: a tip that passed through the
            # sphere on a transfer with the tool still to turn was not held there (no fixture acts on a transfer).
            "max_error_after_capture_m": self._pose_after_capture_m if self._orientation_captured else None,
        }

    def _fold_axes(self, axes: np.ndarray) -> None:
        if self._first_axis is None:
            self._first_axis = np.array(axes[0], dtype=float)
        cosines = axes @ self._first_axis
        self._min_cosine = min(self._min_cosine, float(cosines.min()))

    def summary(
        self,
        status: str,
        final_t: float,
        final_error_m: float,
        final_tool_axis: np.ndarray,
        goal: np.ndarray,
        r: float,
        rate_hz: float,
        fixture: SphereFixture | None = None,
        limited_joints: tuple[str, ...] = (),
        recoveries: int = 0,
        collisions: dict[str, object] | None = None,
        time_scale: dict[str, object] | None = None,
        realtime: dict[str, object] | None = None,
        orientation: dict[str, object] | None = None,
    ) -> RunSummary:
        """The summary of the ticks folded so far and the state after the last.

        ``collisions``: the collision figures, ``RunSummary``'s ``min_distance_*``
        and ``distance_*_ticks`` keys (none with collisions off). ``time_scale``:
        ``time_scale_min`` and ``time_delay_s`` of a trajectory known ahead.

        Raises:
            ValueError: If ``status`` is not one of :data:`RUN_STATUSES`.
        """
        if status not in RUN_STATUSES:
            raise ValueError(f"run status {status!r}; accepted: {list(RUN_STATUSES)}")
        self._fold_errors(np.array([final_error_m]))
        self._fold_axes(np.asarray(final_tool_axis, dtype=float)[None, :])
        first = self._first_axis if self._first_axis is not None else np.asarray(final_tool_axis)
        final_cosine = float(np.clip(np.asarray(final_tool_axis) @ first, -1.0, 1.0))
        ticks = self.ticks
        orientation = dict(orientation or {})
        after_capture = orientation.pop("max_error_after_capture_m", self._after_capture if self._captured else None)
        return RunSummary(
            status=status,
            converged=status == "converged",
            ticks=ticks,
            sim_time_s=float(final_t),
            final_error_m=float(final_error_m),
            max_error_after_capture_m=after_capture,
            tilt_deg=float(np.degrees(np.arccos(final_cosine))),
            max_tilt_deg=float(np.degrees(np.arccos(np.clip(self._min_cosine, -1.0, 1.0)))),
            min_limit_margin_rad=self._margin if ticks else math.inf,
            max_speed_ratio=self._speed_ratio if ticks else 0.0,
            holds=sum(self._holds.values()),
            holds_by_reason=dict(sorted(self._holds.items())),
            fixture=None if fixture is None else fixture.describe(),
            fixture_slack_ticks=self._slack_ticks,
            mean_iterations=self._iterations / ticks if ticks else 0.0,
            goal=tuple(float(x) for x in goal),  # type: ignore[arg-type]
            r=float(r),
            rate_hz=float(rate_hz),
            best_error_m=min(self._best_error, float(final_error_m)),
            limited_joints=tuple(limited_joints),
            recoveries=int(recoveries),
            **(collisions or {}),  # type: ignore[arg-type]
            **self._tracking_figures(time_scale),  # type: ignore[arg-type]
            realtime=realtime,
            **orientation,  # type: ignore[arg-type]
        )

    def _tracking_figures(self, time_scale: dict[str, object] | None) -> dict[str, object]:
        tracking = self.tracking()
        if tracking is None:
            return {}
        return {**tracking, **(time_scale or {})}


def summarize(
    record: RunRecord,
    status: str,
    r: float,
    rate_hz: float,
    fixture: SphereFixture | None = None,
    restarts: Sequence[int] = (),
) -> RunSummary:
    """Computes a run's summary from its record (every tick of it).

    Args:
        record: The run's record.
        status: How the run ended.
        r: Axis weight used.
        rate_hz: Control rate used [Hz].
        fixture: The fixture used, if any.
        restarts: The ticks at which a last-millimetre recovery restarted the capture (the loop's
            ``capture_restarts``; the record does not keep them).

    Returns:
        The summary.

    Raises:
        ValueError: If ``status`` is not one of :data:`RUN_STATUSES`.
    """
    acc = SummaryAccumulator(record.step_max, record.q_lower, record.q_upper)
    acc.fold(
        record.error,
        record.tool_axis,
        record.q_cmd,
        record.dq,
        record.status,
        record.osqp_status,
        record.iterations,
        record.fixture_excess_m,
        record.t,
        record.tip,
        record.goal_pos,
        record.goal_vel,
        record.goal_moving,
        restarts=restarts,
    )
    return acc.summary(
        status, record.final_t, record.final_error, record.final_tool_axis, record.goal, r, rate_hz, fixture
    )
