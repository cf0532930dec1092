"""A run's per-tick record, its summary, and saving both (npz + JSON)."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np

from iiwa_mj.control.solution import (
    OSQP_STATUS_NAMES,
    UNKNOWN_OSQP_STATUS,
    TickStatus,
    hold_reason,
)

RUN_STATUSES = (
    "converged",
    "unreachable",
    "blocked",
    "joint_limits",
    "local_minimum",
    "no_path",
    "time_limit",
    "stopped",
)
"""How a run can end (``RunSummary.status``); only 'converged' is converged."""

_OSQP_SOLVED = next(code for code, name in OSQP_STATUS_NAMES.items() if name == "solved")

RECORD_FILE = "record.npz"
SUMMARY_FILE = "summary.json"


@dataclasses.dataclass(frozen=True)
class RunRecord:
    """Every control tick of a run, one row per tick, plus the state after the last.

    Row k holds the measurement that tick k read and what it commanded.

    Attributes:
        t: Tick time [s], (N,).
        q: Measured joint angles [rad], (N, 7).
        qdot: Measured joint speeds [rad/s], (N, 7).
        q_cmd: Command after the tick [rad], (N, 7).
        dq: Increment added to the command [rad], (N, 7); zero on a hold.
        tip: True tip [m], (N, 3).
        tip_measured: Tip as the controller saw it (with any noise) [m], (N, 3).
        error: True tip distance to the goal [m], (N,).
        tool_axis: Measured tool axis, unit, (N, 3).
        jac_pos: Tip linear Jacobian ``Jp`` the tick used [m/rad], (N, 3, 7).
        jac_rot: Tip angular Jacobian ``Jr`` the tick used, (N, 3, 7).
        status: :class:`TickStatus` code, (N,): 0 commanded, else held.
        osqp_status: OSQP's status value, (N,) (``control.solution.OSQP_STATUS_NAMES``; 1 is solved).
        iterations: OSQP iterations, (N,).
        solve_time_s: OSQP's internal solve time [s], (N,).
        fixture_excess_m: How far the commanded answer broke the worst fixture
            face [m], (N,); <= 0 where none was broken (then only a bound:
            -inf while the faces were off), 0 without a fixture.
        q_cmd0: The command the servos held at the start [rad], (7,): the start
            pose plus its static sag under gravity.
        final_t: Time of the final measurement [s].
        final_q: Joint angles at the end [rad], (7,).
        final_tip: Tip at the end [m], (3,).
        final_tool_axis: Tool axis at the end, (3,).
        goal: The goal [m], (3,).
        q_lower: Joint lower limits [rad], (7,).
        q_upper: Joint upper limits [rad], (7,).
        step_max: Largest allowed ``|dq|`` per tick, ``qdot_max dt`` [rad], (7,).
        goal_pos: The goal at each tick [m], (N, 3) (``goal`` is the last).
        goal_vel: The goal's velocity at each tick [m/s], (N, 3); 0 for a goal at rest.
        goal_moving: Whether the goal moved at each tick (a trajectory before
            its end, a dragged marker), (N,) bool: the stop rules judged nothing then.
        orientation_error_deg: The tip frame's orientation error at each tick
            [deg], (N,), for a goal with an orientation; None (and not saved) for a position goal.
    """

    t: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    q_cmd: np.ndarray
    dq: np.ndarray
    tip: np.ndarray
    tip_measured: np.ndarray
    error: np.ndarray
    tool_axis: np.ndarray
    jac_pos: np.ndarray
    jac_rot: np.ndarray
    status: np.ndarray
    osqp_status: np.ndarray
    iterations: np.ndarray
    solve_time_s: np.ndarray
    fixture_excess_m: np.ndarray
    q_cmd0: np.ndarray
    final_t: float
    final_q: np.ndarray
    final_tip: np.ndarray
    final_tool_axis: np.ndarray
    goal: np.ndarray
    q_lower: np.ndarray
    q_upper: np.ndarray
    step_max: np.ndarray
    goal_pos: np.ndarray
    goal_vel: np.ndarray
    goal_moving: np.ndarray
    orientation_error_deg: np.ndarray | None = None

    @property
    def ticks(self) -> int:
        """Number of control ticks."""
        return len(self.t)

    @property
    def final_error(self) -> float:
        """Tip distance to the goal at the end [m]."""
        return float(np.linalg.norm(self.final_tip - self.goal))

    def active_bounds(self, tol_rad: float = 1e-9) -> np.ndarray:
        """Which joint bound each tick's answer sat on, (N, 7) int8.

        -1: at its lower bound, +1: at its upper bound, 0: free, where the
        bound is the nearer of the speed limit and the position limit.
        """
        q_prev = self.q_cmd - self.dq
        upper = np.minimum(self.step_max, self.q_upper - q_prev)
        lower = np.maximum(-self.step_max, self.q_lower - q_prev)
        active = np.zeros(self.dq.shape, dtype=np.int8)
        active[self.dq >= upper - tol_rad] = 1
        active[self.dq <= lower + tol_rad] = -1
        return active

    def errors_with_final(self) -> np.ndarray:
        """Tip error at every tick and at the end [m], (N + 1,)."""
        return np.append(self.error, self.final_error)

    def save_npz(self, path: Path) -> None:
        """Writes every field to ``path`` (numpy ``.npz``)."""
        fields = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        np.savez_compressed(path, **{name: value for name, value in fields.items() if value is not None})

    @classmethod
    def load_npz(cls, path: Path) -> RunRecord:
        """Reads a record written by :meth:`save_npz`.

        A record saved before ``osqp_status`` was kept gets it from ``status``:
        solved where commanded, ``UNKNOWN_OSQP_STATUS`` (counted as 'unknown') where held.
        """
        with np.load(path) as npz:
            values = {f.name: npz[f.name] for f in dataclasses.fields(cls) if f.name in npz.files}
        ticks = len(values["t"])
        if "goal_pos" not in values:  # saved before goals moved: the one goal, at rest
            values["goal_pos"] = np.tile(values["goal"], (ticks, 1))
            values["goal_vel"] = np.zeros((ticks, 3))
            values["goal_moving"] = np.zeros(ticks, dtype=bool)
        if "osqp_status" not in values:
            solved = values["status"] == TickStatus.SOLVED
            values["osqp_status"] = np.where(solved, _OSQP_SOLVED, UNKNOWN_OSQP_STATUS).astype(np.int8)
        for name in ("final_t",):
            values[name] = float(values[name])
        return cls(**values)

    def holds_by_reason(self) -> dict[str, int]:
        """Held ticks counted by why (``control.solution.hold_reason``: OSQP's status name, 'not_finite',
        'out_of_bounds')."""
        held = np.flatnonzero(self.status != TickStatus.SOLVED)
        counts: dict[str, int] = {}
        for status, code in zip(self.status[held].tolist(), self.osqp_status[held].tolist(), strict=True):
            reason = hold_reason(status, code)
            counts[reason] = counts.get(reason, 0) + 1
        return dict(sorted(counts.items()))


@dataclasses.dataclass(frozen=True)
class RunSummary:
    """The figures of a run that scripts rely on (``to_dict`` keys are stable).

    Attributes:
        status: How the run ended, one of :data:`RUN_STATUSES`: 'converged'
            (tip within tolerance and at rest), 'unreachable' (stalled with the
            goal beyond the arm's reach sphere), 'joint_limits' (stalled inside
            it with joints on their limits: see ``limited_joints``),
            'local_minimum' (stalled inside it with no joint on a limit),
            'no_path' (a position goal's recovery found clear goal poses but its
            planner no collision-free path to any, :mod:`iiwa_mj.sim.transfers`),
            'time_limit', 'stopped' (halted from outside: a closed viewer, EOF,
            SIGINT). The stall rule, and the recovery tried before a
            stall ends a run, are :mod:`iiwa_mj.sim.stop`'s and
            :mod:`iiwa_mj.control.recovery`'s.
        converged: ``status == 'converged'``.
        ticks: Control ticks run.
        sim_time_s: Simulated time at the end [s].
        final_error_m: Tip distance to the goal at the end [m].
        max_error_after_capture_m: Largest distance after the tip first came
            within 3 mm of the goal [m] (a goal that jumps further than that in
            one tick starts the capture afresh; one that moves on keeps it);
            None if it never did. For a goal with an orientation, after the
            pose was first captured (``max_orientation_error_after_capture_deg``).
        tilt_deg: Angle between the tool axis at the end and at the start [deg].
        max_tilt_deg: Largest such angle over the run [deg].
        min_limit_margin_rad: Smallest distance of any commanded joint angle
            to its limit over the run [rad]; negative would be a violation.
        max_speed_ratio: Largest ``|dq_i| / (qdot_max_i dt)`` over the run.
        holds: Ticks whose answer was rejected and the command held.
        holds_by_reason: ``holds`` split by reason (:meth:`RunRecord.holds_by_reason`);
            its counts add up to ``holds``.
        fixture: The fixture's description (radius, grid, rows, offset, inner
            radius), or None when it was off.
        fixture_slack_ticks: Ticks whose commanded answer broke a fixture face
            by more than ``FIXTURE_TOLERANCE_M`` (the fixture gave way).
        mean_iterations: Mean OSQP iterations per tick.
        goal: The goal [m].
        r: Axis weight.
        rate_hz: Control rate [Hz].
        best_error_m: Smallest tip distance to the goal over the run [m].
        limited_joints: The joints commanded on a limit (within
            ``sim.stop.ON_LIMIT_RAD``) at the end.
        recoveries: Recoveries started (transfers to a goal pose after a stall).
        min_distance_floor_m: Smallest distance of a floor pair over the run
            [m] (:mod:`iiwa_mj.control.collision`; the detection distance where none
            came nearer); None with collisions off or no such pair.
        min_distance_self_m: The same for the arm's own pairs.
        min_distance_obstacle_m: The same for the obstacles' pairs.
        distance_active_ticks: Ticks at which a distance row acted.
        distance_relaxed_ticks: Ticks whose commanded answer broke a distance
            row (its slack gave way to the joint limits).
        separated_pairs: Pairs left unwatched because they are proven to stay
            at least the safety distance apart anywhere in the joint ranges
            (:mod:`iiwa_mj.control.collision.separation`); the minima above are over the others.
        start_clearance_m: The nearest watched pair at the start [m] (measured to 1 m; a start inside the
            safety distance is warned of); None with collisions off.
        lines: A position goal's recoveries on a certified straight joint line (:mod:`iiwa_mj.sim.transfers`).
        plans: Its plans (RRT-Connect, :mod:`iiwa_mj.control.planner`), solved or not.
        plan_time_total_s: Their wall time [s], together.
        plan_time_max_s: The longest one's [s] (0 without plans).
        path_length_rad: Joint-space length of the planned paths taken [rad].
        tracking_ticks: For a goal that moves: the ticks the tracking figures
            cover, from ``track_from_s`` to the end of the goal's motion.
            The tracking keys are in :meth:`to_dict` only for such a run.
        tracking_rms_m: RMS tip error over those ticks [m].
        tracking_p95_m: Its 95th percentile [m].
        tracking_max_m: Its largest [m].
        tracking_lag_s: How far the tip trails the goal in time [s], the least
            squares ``-sum(e . v) / sum(|v|^2)`` (``e`` tip minus goal, ``v`` the
            goal's velocity); negative: ahead.
        tracking_outside_ticks: Ticks of those outside the 3 mm tube after the
            tip was captured in it.
        time_scale_min: The slowest rate of a trajectory's clock (1: never slowed,
            :mod:`iiwa_mj.control.time_scale`); None without a trajectory known ahead.
        time_delay_s: How far the trajectory's clock fell behind [s].
        orientation_goal: The goal orientation (:meth:`~iiwa_mj.control.orientation.OrientationGoal.to_dict`:
            its kind and quaternion or axis) with its tolerance [deg]; None for a position goal, and then this
            key and the next two are not in :meth:`to_dict`.
        final_orientation_error_deg: The orientation error at the end [deg].
        max_orientation_error_after_capture_deg: Largest orientation error after the pose was first captured,
            the orientation within the orientation fixture's cone (1 deg) with the tip within the sphere
            [deg]; None if it never was.
        realtime: A run paced to the wall clock: its pacer's figures
            (:meth:`iiwa_mj.sim.realtime.Pacer.figures`: ticks, lateness p50,
            p99 and max, deadline misses, wall time); None, and not in
            :meth:`to_dict`, for a run as fast as the CPU allows.
    """

    status: str
    converged: bool
    ticks: int
    sim_time_s: float
    final_error_m: float
    max_error_after_capture_m: float | None
    tilt_deg: float
    max_tilt_deg: float
    min_limit_margin_rad: float
    max_speed_ratio: float
    holds: int
    holds_by_reason: dict[str, int]
    fixture: dict[str, object] | None
    fixture_slack_ticks: int
    mean_iterations: float
    goal: tuple[float, float, float]
    r: float
    rate_hz: float
    best_error_m: float = math.inf
    limited_joints: tuple[str, ...] = ()
    recoveries: int = 0
    min_distance_floor_m: float | None = None
    min_distance_self_m: float | None = None
    min_distance_obstacle_m: float | None = None
    distance_active_ticks: int = 0
    distance_relaxed_ticks: int = 0
    separated_pairs: int = 0
    start_clearance_m: float | None = None
    lines: int = 0
    plans: int = 0
    plan_time_total_s: float = 0.0
    plan_time_max_s: float = 0.0
    path_length_rad: float = 0.0
    tracking_ticks: int | None = None
    tracking_rms_m: float | None = None
    tracking_p95_m: float | None = None
    tracking_max_m: float | None = None
    tracking_lag_s: float | None = None
    tracking_outside_ticks: int | None = None
    time_scale_min: float | None = None
    time_delay_s: float | None = None
    realtime: dict[str, object] | None = None
    orientation_goal: dict[str, object] | None = None
    final_orientation_error_deg: float | None = None
    max_orientation_error_after_capture_deg: float | None = None

    def to_dict(self) -> dict[str, object]:
        """The summary as JSON-ready builtins (the tracking keys only for a goal that moved, ``realtime``
        only for a paced run, the orientation keys only for a goal with an orientation)."""
        out = dataclasses.asdict(self)
        if self.orientation_goal is None:
            for key in ORIENTATION_KEYS:
                del out[key]
        if self.tracking_ticks is None:
            for key in TRACKING_KEYS:
                del out[key]
        if self.realtime is None:
            del out["realtime"]
        return out


TRACKING_KEYS = (
    "tracking_ticks",
    "tracking_rms_m",
    "tracking_p95_m",
    "tracking_max_m",
    "tracking_lag_s",
    "tracking_outside_ticks",
    "time_scale_min",
    "time_delay_s",
)
"""The summary's keys for a goal that moves."""

ORIENTATION_KEYS = ("orientation_goal", "final_orientation_error_deg", "max_orientation_error_after_capture_deg")
"""The summary's keys for a goal with an orientation."""


def save_run(out_dir: Path, record: RunRecord, summary: RunSummary, config: dict[str, object]) -> None:
    """Writes ``record.npz`` and ``summary.json`` (summary plus config) into ``out_dir``.

    Both files are written to temporary names first and renamed, so a failure
    leaves no half-written run behind.

    Args:
        out_dir: Folder to write into; created if missing.
        record: The run's record.
        summary: The run's summary.
        config: The inputs of the run, stored beside the summary.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    payload = json.dumps({"summary": summary.to_dict(), "config": config}, indent=2) + "\n"
    tmp_npz = _temp_path(out_dir, ".npz")
    tmp_json = _temp_path(out_dir, ".json")
    try:
        record.save_npz(tmp_npz)
        tmp_json.write_text(payload)
        os.replace(tmp_npz, out_dir / RECORD_FILE)
        os.replace(tmp_json, out_dir / SUMMARY_FILE)
    finally:
        for tmp in (tmp_npz, tmp_json):
            tmp.unlink(missing_ok=True)


def _temp_path(folder: Path, suffix: str) -> Path:
    fd, name = tempfile.mkstemp(dir=folder, prefix=".partial-", suffix=suffix)
    os.close(fd)
    # mkstemp makes the file private (0600); the renamed result should have
    # the mode any other file the user writes gets.
    mask = os.umask(0)
    os.umask(mask)
    os.chmod(name, 0o666 & ~mask)
    return Path(name)
