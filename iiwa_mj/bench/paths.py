"""Trajectory tracking, ours beside mink: named paths at a few speeds, both through the same position servos.

Our row is :func:`~iiwa_mj.sim.simulate.simulate` of a run on the path, its
tip starting at rest on the path's first point
(:func:`~iiwa_mj.sim.simulate.start_on_trajectory`). mink's row is
:func:`mink_on_path`: the same model, physics step, start state (the arm at
rest at the same ``q0``, its servos holding it: :func:`~iiwa_mj.sim.physics.holding_command`)
and goal clock, with mink's ``solve_ik`` (:class:`~iiwa_mj.bench.peer_mink.MinkPeer`,
its FrameTask's target the goal itself) in place of our controller, and the
law of mink's actuator example (``examples/arm_ur5e_actuators.py``): the
configuration integrates mink's velocity, ``data.ctrl = configuration.q``,
here plus a static gravity offset (``qfrc_bias / kp`` at the start pose,
computed once). Both errors are the true tip's distance to the goal at each
tick, summed up by one function (:func:`path_errors`) over the same window:
from ``track_from_s`` to the path's end. See docs/benchmark.md.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import warnings
from collections.abc import Callable, Sequence
from typing import TypedDict

import mujoco
import numpy as np

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.bench.peer_mink import LIMIT_TOLERANCE_RAD, MinkPeer
from iiwa_mj.control.collision.separation import run_pairs
from iiwa_mj.control.weights import ObjectiveWeights
from iiwa_mj.errors import IiwaMjError, InvalidInputError, SolverError
from iiwa_mj.sim.config import DEFAULT_FIXTURE, DEFAULT_RATE_HZ, RunConfig
from iiwa_mj.sim.goals import TrajectoryGoal
from iiwa_mj.sim.physics import PhysicsWatch, capture_mujoco_warnings, holding_command, physics_rate_for
from iiwa_mj.sim.simulate import simulate, start_on_trajectory
from iiwa_mj.sim.trajectory import TrajectorySpec

logger = logging.getLogger(__name__)

TABLE_PATHS: tuple[str, ...] = ("circle", "eight")
"""The paths of the benchmark's table (the named paths' defaults: size 0.1 m, centre (0.5, 0, 0.5), plane x = 0.5)."""

TABLE_SPEEDS_M_S: tuple[float, ...] = (0.05, 0.1, 0.2, 0.4)
"""The speeds of the table [m/s]."""

PATH_PEER_SOLVER = "daqp"
"""mink's backend in the table: its answer meets active bounds exactly and costs a tenth of OSQP's through qpsolvers."""

OUR_LIMIT_TOLERANCE_RAD = 1e-9
"""How far past a limit our command may lie and not count [rad]: the benchmark's tracking check's."""

MINK_TARGET_SPEED_M_S = 1e3
"""mink's sub-goal cap [m/s]: 2 m a tick at 500 Hz, never reached, so that its target is the goal itself."""


@dataclasses.dataclass(frozen=True)
class PathErrors:
    """The tip's distance to the goal over a run's tracking window, summed up.

    Attributes:
        ticks: Ticks in the window: the goal moving, from ``track_from_s`` on.
        rms_m: Their RMS error [m] (NaN with no tick).
        p95_m: Their 95th percentile [m].
        max_m: Their largest [m].
        lag_s: How far the tip trails the goal in time [s], ``-sum(e . v) / sum(|v|^2)``
            (``e`` tip minus goal, ``v`` the goal's velocity); negative: ahead.
    """

    ticks: int
    rms_m: float
    p95_m: float
    max_m: float
    lag_s: float


def path_errors(
    t: np.ndarray,
    error: np.ndarray,
    goal_moving: np.ndarray,
    track_from_s: float,
    tip: np.ndarray | None = None,
    goal_pos: np.ndarray | None = None,
    goal_vel: np.ndarray | None = None,
) -> PathErrors:
    """The error figures of the ticks where the goal moves and ``t >= track_from_s``, as a run's summary has them.

    The same window and figures as :class:`~iiwa_mj.sim.record.RunSummary`'s
    ``tracking_*`` (``tracking_rms_m`` and the rest).

    Args:
        t: Each tick's time [s], (N,).
        error: Each tick's true tip distance to the goal at that tick [m], (N,).
        goal_moving: Whether the goal moved at that tick, (N,).
        track_from_s: When the window opens [s].
        tip: The true tip [m], (N, 3), for the lag; with ``goal_pos`` and ``goal_vel``.
        goal_pos: The goal [m], (N, 3).
        goal_vel: The goal's velocity [m/s], (N, 3).

    Returns:
        The figures; the lag is 0 without the tip and goal rows.
    """
    window = np.asarray(goal_moving, dtype=bool) & (np.asarray(t) >= track_from_s)
    e = np.asarray(error, dtype=float)[window]
    if not e.size:
        return PathErrors(0, math.nan, math.nan, math.nan, 0.0)
    lag = 0.0
    if tip is not None and goal_pos is not None and goal_vel is not None:
        v = goal_vel[window]
        den = float(np.sum(v * v))
        lag = -float(np.sum((tip[window] - goal_pos[window]) * v)) / den if den > 0.0 else 0.0
    return PathErrors(
        ticks=int(e.size),
        rms_m=float(np.sqrt(np.mean(e * e))),
        p95_m=float(np.percentile(e, 95)),
        max_m=float(e.max()),
        lag_s=lag,
    )


def limit_violations(
    q_cmd: np.ndarray,
    dq: np.ndarray,
    q_lower: np.ndarray,
    q_upper: np.ndarray,
    step_max: np.ndarray,
    tolerance_rad: float,
) -> int:
    """Ticks whose command left the joint limits, or whose step exceeded ``qdot_max dt``, by more than the tolerance.

    Args:
        q_cmd: Each tick's command [rad], (N, n).
        dq: Each tick's step of the command [rad], (N, n).
        q_lower: Lower limits [rad], (n,).
        q_upper: Upper limits [rad], (n,).
        step_max: ``qdot_max dt`` [rad], (n,).
        tolerance_rad: How far past a bound does not count [rad].
    """
    outside = (
        (q_cmd < q_lower - tolerance_rad) | (q_cmd > q_upper + tolerance_rad) | (np.abs(dq) > step_max + tolerance_rad)
    )
    return int(np.count_nonzero(outside.any(axis=1)))


@dataclasses.dataclass(frozen=True)
class ServoRun:
    """mink through the position servos on a path, tick by tick (:func:`mink_on_path`).

    Attributes:
        t: Each tick's time [s], (N,).
        tip: The true tip [m], (N, 3).
        goal_pos: The goal at that tick [m], (N, 3).
        goal_vel: Its velocity [m/s], (N, 3).
        goal_moving: Whether it moved at that tick, (N,).
        error: ``|tip - goal|`` [m], (N,).
        q_cmd: mink's configuration after the tick: the position commanded,
            before the gravity offset [rad], (N, n).
        dq: Its step over the tick [rad], (N, n).
        gravity_offset: The static offset added to every command [rad], (n,).
        failures: Ticks where mink found no solution (the command held).
        limit_violations: Ticks whose command left the joint limits or whose
            step exceeded ``qdot_max dt``, beyond the backend's tolerance
            (:data:`~iiwa_mj.bench.peer_mink.LIMIT_TOLERANCE_RAD`).
        errors: The tracking window's figures (:func:`path_errors`).
    """

    t: np.ndarray
    tip: np.ndarray
    goal_pos: np.ndarray
    goal_vel: np.ndarray
    goal_moving: np.ndarray
    error: np.ndarray
    q_cmd: np.ndarray
    dq: np.ndarray
    gravity_offset: np.ndarray
    failures: int
    limit_violations: int
    errors: PathErrors


def _mink_peer(config: RunConfig, arm: ArmModel, solver: str) -> MinkPeer:
    """mink aiming at the goal itself each tick (gain 1, no cap), with our damping and, with the rows, our pairs."""
    pairs = run_pairs(arm, config.safety_distance_m)[0] if config.collisions else ()
    weights = ObjectiveWeights(
        gain_per_s=1.0 / config.dt, damping=config.weights().damping, max_tip_speed=MINK_TARGET_SPEED_M_S
    )
    return MinkPeer(
        arm,
        config.dt,
        solver,
        weights,
        collision_pairs=pairs,
        safety_m=config.safety_distance_m,
        detect_m=config.detect_distance_m,
    )


def mink_on_path(
    config: RunConfig,
    arm: ArmModel | None = None,
    solver: str = PATH_PEER_SOLVER,
    *,
    resync: bool = False,
    gravity_offset: bool = True,
) -> ServoRun:
    """mink's ``solve_ik`` driving the arm along ``config``'s trajectory through its position servos.

    The physics is our loop's (:class:`~iiwa_mj.sim.loop.ClosedLoop`): the
    same model at the same physics step, the same start state, ``mj_step1``
    before each tick's measurement and ``mj_step2`` plus the remaining physics
    steps after its command. Each tick: the goal moves on its clock (never
    slowed), mink solves from its configuration ``q`` toward it, the
    configuration integrates the answer (``q + v dt``: what
    ``configuration.integrate_inplace`` does for the arm's hinges), and the
    servos get ``q + gravity offset`` (clipped to the joint range, as the
    actuators' ``ctrlrange`` would). A tick mink cannot solve holds the
    command.

    Args:
        config: A run with a trajectory, its start pose on it (:func:`path_config`).
        arm: Its arm, loaded with its tip offset; loaded here if None.
        solver: mink's QP backend (:data:`~iiwa_mj.bench.peer_mink.PEER_SOLVERS`).
        resync: Solve from the measured ``q`` each tick (``configuration.update(data.qpos)``)
            rather than from the configuration's own: through lagging servos
            the speed limit then caps how far the command may lead the arm.
            mink's actuator example syncs once, at the start; so does the
            default.
        gravity_offset: Add ``qfrc_bias / kp`` at the start pose to every command.

    Raises:
        InvalidInputError: If ``config`` has no trajectory (field 'trajectory')
            or the solver is not one of mink's peers (field 'solver').
        PeerUnavailableError: If mink or the backend is not installed.
        SimulationError: If MuJoCo warned or the state was not finite.
    """
    if config.trajectory is None:
        raise InvalidInputError("trajectory", "none; accepted: a run with a trajectory to follow")
    arm = config.arm_limits(config.load_arm() if arm is None else arm)
    arm = arm.with_timestep(1.0 / physics_rate_for(config.rate_hz))
    peer = _mink_peer(config, arm, solver)
    model, data = arm.model, mujoco.MjData(arm.model)
    if arm.keyframe is not None:
        mujoco.mj_resetDataKeyframe(model, data, arm.keyframe)
    q = np.asarray(config.q0, dtype=float).copy()
    data.ctrl[arm.ctrl_adr] = holding_command(arm, data, q)  # our loop's start state
    offset = data.qfrc_bias[arm.dof_adr] / arm.kp if gravity_offset else np.zeros(arm.nq)
    goal = TrajectoryGoal(config.trajectory.trajectory())
    ticks = int(math.ceil((goal.end_s or 0.0) * config.rate_hz)) + 2
    rows = _ServoRows(ticks, arm.nq)
    substeps, site, failures = physics_rate_for(config.rate_hz) // config.rate_hz, arm.tip_site_id, 0
    with capture_mujoco_warnings() as texts, warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Converted matrix")  # qpsolvers, each OSQP call
        watch = PhysicsWatch(data, config.dt, texts)
        for k in range(ticks):
            mujoco.mj_step1(model, data)
            goal.update(k, data.time)
            error = rows.measure(k, data.time, data.site_xpos[site], goal)
            watch.check(error, k)
            start = data.qpos[arm.qpos_adr].copy() if resync else q
            try:
                step = peer.tick(start, goal.position)
            except SolverError:
                failures += 1
                step = np.zeros(arm.nq)
                start = q
            q_new = start + step
            rows.command(k, q_new, q_new - q)
            q = q_new
            data.ctrl[arm.ctrl_adr] = np.clip(q + offset, arm.q_lower, arm.q_upper)
            mujoco.mj_step2(model, data)
            for _ in range(substeps - 1):
                mujoco.mj_step(model, data)
            if goal.settled:
                break
    tolerance = LIMIT_TOLERANCE_RAD.get(solver, OUR_LIMIT_TOLERANCE_RAD)
    return rows.run(k + 1, config.track_from_s, offset, failures, arm, config.dt, tolerance)


class _ServoRows:
    """The rows :func:`mink_on_path` writes a tick at a time."""

    def __init__(self, ticks: int, n: int) -> None:
        self.t = np.zeros(ticks)
        self.tip = np.zeros((ticks, 3))
        self.goal_pos = np.zeros((ticks, 3))
        self.goal_vel = np.zeros((ticks, 3))
        self.goal_moving = np.zeros(ticks, dtype=bool)
        self.error = np.zeros(ticks)
        self.q_cmd = np.zeros((ticks, n))
        self.dq = np.zeros((ticks, n))

    def measure(self, k: int, t: float, tip: np.ndarray, goal: TrajectoryGoal) -> float:
        """Writes tick ``k``'s time, true tip and goal; returns the tip's distance to the goal."""
        self.t[k] = t
        self.tip[k] = tip
        self.goal_pos[k] = goal.position
        self.goal_vel[k] = goal.velocity
        self.goal_moving[k] = not goal.settled
        d = tip - goal.position
        self.error[k] = error = math.sqrt(d.dot(d))
        return error

    def command(self, k: int, q_cmd: np.ndarray, dq: np.ndarray) -> None:
        """Writes tick ``k``'s command and its step."""
        self.q_cmd[k] = q_cmd
        self.dq[k] = dq

    def run(
        self,
        m: int,
        track_from_s: float,
        offset: np.ndarray,
        failures: int,
        arm: ArmModel,
        dt: float,
        tolerance_rad: float,
    ) -> ServoRun:
        """The first ``m`` rows as a :class:`ServoRun`, with their figures."""
        t, tip, goal_pos, goal_vel = self.t[:m], self.tip[:m], self.goal_pos[:m], self.goal_vel[:m]
        moving, error, q_cmd, dq = self.goal_moving[:m], self.error[:m], self.q_cmd[:m], self.dq[:m]
        return ServoRun(
            t=t,
            tip=tip,
            goal_pos=goal_pos,
            goal_vel=goal_vel,
            goal_moving=moving,
            error=error,
            q_cmd=q_cmd,
            dq=dq,
            gravity_offset=np.array(offset),
            failures=failures,
            limit_violations=limit_violations(q_cmd, dq, arm.q_lower, arm.q_upper, arm.qdot_max * dt, tolerance_rad),
            errors=path_errors(t, error, moving, track_from_s, tip, goal_pos, goal_vel),
        )


def path_config(
    arm: ArmModel,
    name: str,
    speed: float,
    rate_hz: int = DEFAULT_RATE_HZ,
    fixture: str = DEFAULT_FIXTURE,
    fixture_grid: tuple[int, int] = (8, 8),
    collisions: bool = True,
) -> RunConfig:
    """A run of ``arm`` along the named path at ``speed``, its tip starting at rest on the path's first point.

    Raises:
        InvalidInputError: If the name is not one of :data:`~iiwa_mj.sim.trajectory.PATH_NAMES`
            (field 'path'), the speed is out of range (field 'path_speed') or another input is.
    """
    config = RunConfig(
        trajectory=TrajectorySpec.named(name, speed=speed),
        rate_hz=rate_hz,
        fixture=fixture,
        fixture_grid=fixture_grid,
        arm=arm.spec,
        tip_offset=tuple(arm.tip_offset.tolist()),
        collisions=collisions,
    )
    return start_on_trajectory(config, arm)


class PathFiguresJson(TypedDict):
    """One side's figures on one path, in the JSON.

    Attributes:
        ticks: Ticks in the tracking window.
        rms_m, p95_m, max_m: The tip's distance to the goal over them [m].
        lag_s: How far the tip trails the goal [s] (negative: ahead).
        limit_violations: Ticks whose command left the joint limits or broke a speed limit.
        failures: Ticks whose answer was refused (ours: held) or not found (mink).
    """

    ticks: int
    rms_m: float
    p95_m: float
    max_m: float
    lag_s: float
    limit_violations: int
    failures: int


class PathRowJson(TypedDict):
    """One path at one speed: ours, and mink's where it ran.

    Attributes:
        path: The path's name.
        speed_m_s: Its speed [m/s].
        ours: Our figures.
        time_scale_min: Our goal clock's slowest rate (1: never slowed).
        time_delay_s: How far our goal clock fell behind [s].
        mink: mink's figures, or None.
        mink_over_ours: mink's RMS over ours, or None.
    """

    path: str
    speed_m_s: float
    ours: PathFiguresJson
    time_scale_min: float
    time_delay_s: float
    mink: PathFiguresJson | None
    mink_over_ours: float | None


class PathsJson(TypedDict):
    """The path table in the benchmark's JSON (``paths``).

    Attributes:
        rate_hz: The control rate it ran at [Hz].
        track_from_s: When each window opens [s].
        collisions: Whether our collision rows (and mink's CollisionAvoidanceLimit) were on.
        peer: mink's name (``mink_daqp``), or None when it did not run.
        rows: One per path and speed.
    """

    rate_hz: int
    track_from_s: float
    collisions: bool
    peer: str | None
    rows: list[PathRowJson]


def _figures(errors: PathErrors, violations: int, failures: int) -> PathFiguresJson:
    return PathFiguresJson(
        ticks=errors.ticks,
        rms_m=errors.rms_m,
        p95_m=errors.p95_m,
        max_m=errors.max_m,
        lag_s=errors.lag_s,
        limit_violations=violations,
        failures=failures,
    )


def path_row(config: RunConfig, arm: ArmModel, peer: bool) -> PathRowJson:
    """Ours (``simulate``) and, with ``peer``, mink (:func:`mink_on_path`) on ``config``'s path.

    Raises:
        IiwaMjError: If our run kept no record or its goal never moved.
    """
    result = simulate(config, arm)
    rec, summary = result.record, result.summary
    if rec is None or summary.tracking_rms_m is None:
        raise IiwaMjError("a path run kept no record or its goal never moved")
    loaded = config.arm_limits(arm)
    ours = PathErrors(  # the run's own summary (path_errors of its record gives the same)
        ticks=int(summary.tracking_ticks or 0),
        rms_m=summary.tracking_rms_m,
        p95_m=float(summary.tracking_p95_m),  # type: ignore[arg-type]
        max_m=float(summary.tracking_max_m),  # type: ignore[arg-type]
        lag_s=float(summary.tracking_lag_s or 0.0),
    )
    violations = limit_violations(
        rec.q_cmd, rec.dq, loaded.q_lower, loaded.q_upper, rec.step_max, OUR_LIMIT_TOLERANCE_RAD
    )
    spec = config.trajectory
    assert spec is not None  # a path's config
    row = PathRowJson(
        path=spec.kind,
        speed_m_s=spec.speed,
        ours=_figures(ours, violations, summary.holds),
        time_scale_min=float(summary.time_scale_min if summary.time_scale_min is not None else 1.0),
        time_delay_s=float(summary.time_delay_s or 0.0),
        mink=None,
        mink_over_ours=None,
    )
    if peer:
        mink = mink_on_path(config, arm)
        row["mink"] = _figures(mink.errors, mink.limit_violations, mink.failures)
        row["mink_over_ours"] = mink.errors.rms_m / ours.rms_m
    return row


def path_table(
    arm: ArmModel,
    rate_hz: int = DEFAULT_RATE_HZ,
    fixture: str = DEFAULT_FIXTURE,
    fixture_grid: tuple[int, int] = (8, 8),
    collisions: bool = True,
    peer: bool = False,
    paths: Sequence[str] = TABLE_PATHS,
    speeds: Sequence[float] = TABLE_SPEEDS_M_S,
    progress: Callable[[str], None] | None = None,
) -> PathsJson:
    """Ours and, with ``peer``, mink on each path at each speed (:func:`path_row`), at r = 0.

    Args:
        arm: The arm (the built-in iiwa 14: the paths are placed for it).
        rate_hz: Control rate [Hz].
        fixture: Our fixture.
        fixture_grid: Its grid.
        collisions: Our collision rows, and mink's CollisionAvoidanceLimit on the same pairs.
        peer: Run mink beside ours.
        paths: Path names (:data:`~iiwa_mj.sim.trajectory.PATH_NAMES`).
        speeds: Speeds [m/s].
        progress: Called with a line of text after each row.

    Raises:
        InvalidInputError: If there is no path or speed, a name is not a path
            (field 'path') or an input is out of range.
        PeerUnavailableError: With ``peer``, if mink is not installed.
    """
    if not paths or not speeds:
        raise InvalidInputError("path", f"paths {list(paths)}, speeds {list(speeds)}; accepted: at least one of each")
    configs = [
        path_config(arm, name, speed, rate_hz, fixture, fixture_grid, collisions) for name in paths for speed in speeds
    ]  # every input checked before the first run
    rows = []
    for config in configs:
        row = path_row(config, arm, peer)
        rows.append(row)
        mink = row["mink"]
        line = f"path {row['path']} at {row['speed_m_s']:g} m/s: ours {1e3 * row['ours']['rms_m']:.3f} mm RMS"
        if mink is not None:
            line += f", mink {1e3 * mink['rms_m']:.3f} mm"
        logger.info(line)
        if progress is not None:
            progress(line)
    return PathsJson(
        rate_hz=rate_hz,
        track_from_s=configs[0].track_from_s,
        collisions=collisions,
        peer=f"mink_{PATH_PEER_SOLVER}" if peer else None,
        rows=rows,
    )
