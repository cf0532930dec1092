"""``simulate``: one run of the closed loop with a recorder, turned into a ``RunResult``."""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Sequence

import numpy as np

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.control.solution import AnswerFault
from iiwa_mj.errors import InvalidInputError
from iiwa_mj.sim.config import RunConfig
from iiwa_mj.sim.goals import GoalSource, TrajectoryGoal
from iiwa_mj.sim.loop import ClosedLoop, Observer
from iiwa_mj.sim.realtime import Pacer
from iiwa_mj.sim.record import RunRecord, RunSummary
from iiwa_mj.sim.recorder import Recorder
from iiwa_mj.sim.stop import distance_beyond_reach

logger = logging.getLogger(__name__)


def _collision_figures(loop: ClosedLoop) -> dict[str, object] | None:
    """The run's collision figures for its summary (``RunSummary.min_distance_*``), or None with collisions off."""
    guard = loop.guard
    if guard is None:
        return None
    minima = guard.minima()
    return {
        "min_distance_floor_m": minima["floor"],
        "min_distance_self_m": minima["self"],
        "min_distance_obstacle_m": minima["obstacle"],
        "distance_active_ticks": guard.active_ticks,
        "distance_relaxed_ticks": guard.relaxed_ticks,
        "separated_pairs": len(guard.separated),
        "start_clearance_m": loop.start_clearance_m,
        **(loop.checked.figures() if loop.checked is not None else {}),
    }


def _time_scale_figures(loop: ClosedLoop) -> dict[str, object] | None:
    """A trajectory's slowest clock rate and its delay (``RunSummary.time_scale_min``), or None without one."""
    source = loop.goal
    if not isinstance(source, TrajectoryGoal):
        return None
    return {"time_scale_min": source.scale_min, "time_delay_s": source.delay_s}


@dataclasses.dataclass(frozen=True)
class RunResult:
    """A finished run.

    Attributes:
        config: Its inputs.
        record: The ticks its ``record_every`` kept (every tick by default),
            or None when it kept only the summary.
        summary: Its figures, over every tick.
    """

    config: RunConfig
    record: RunRecord | None
    summary: RunSummary


def start_on_trajectory(config: RunConfig, arm: ArmModel | None = None) -> RunConfig:
    """``config`` with its start pose moved so that the tip rests on its trajectory's first point.

    The pose is ``config``'s own start if its tip is within ``POSE_TOLERANCE_M`` (0.1 mm) of
    the point, else the recovery's goal-pose search's (:class:`~iiwa_mj.control.recovery.GoalPoses`):
    within that tolerance of the point, clear of the floor, the one reached soonest from
    ``config``'s own start.

    Args:
        config: A run with a trajectory.
        arm: Its arm, loaded with its tip offset; loaded here if None.

    Raises:
        InvalidInputError: If ``config`` has no trajectory (field 'trajectory') or no pose
            puts the tip on its first point (field 'q0').
    """
    from iiwa_mj.control.recovery import POSE_TOLERANCE_M, GoalPoses  # set-up work, not every run's

    if config.trajectory is None:
        raise InvalidInputError("trajectory", "none; accepted: a run with a trajectory to start on")
    arm = config.arm_limits(config.load_arm() if arm is None else arm)
    poses = GoalPoses(arm)
    if np.linalg.norm(poses.tip(np.asarray(config.q0)) - config.goal) <= POSE_TOLERANCE_M:
        return config  # its own start is on the point already
    pose = poses.search(np.asarray(config.goal), np.asarray(config.q0))
    if pose is None:
        raise InvalidInputError(
            "q0",
            f"no pose found with the tip on the trajectory's first point {list(config.goal)}; "
            "accepted: a first point the arm reaches, or a start pose given",
        )
    return dataclasses.replace(config, q0=tuple(float(x) for x in pose.q))


def simulate(
    config: RunConfig,
    arm: ArmModel | None = None,
    *,
    goal: GoalSource | None = None,
    solver_fault: AnswerFault | None = None,
    observers: Sequence[Observer] = (),
) -> RunResult:
    """Runs the closed loop until the tip is at the goal and at rest, it stalls, or the time limit.

    Each control tick reads the measured state (after ``mj_step1``), solves the
    increment QP, integrates a valid answer into the position command, and
    completes the physics step (``mj_step2``); the remaining physics steps to
    the next tick follow with ``mj_step`` (:mod:`iiwa_mj.sim.loop`). A run with
    measurement noise or a push does not stop at convergence (nor on a
    stall): it goes on to ``max_time_s`` so that the disturbance and the
    recovery are in the record. Errors are measured on the true tip, whatever
    the controller saw.

    How a run ends (``RunSummary.status``): ``converged`` (within
    ``tolerance_m`` and at rest), ``unreachable``, ``joint_limits`` or
    ``local_minimum`` (the stall rule of :mod:`iiwa_mj.sim.stop`: no longer
    getting closer, after the recovery of :mod:`iiwa_mj.control.recovery` was tried;
    beyond the reach sphere, with joints on their limits, or neither), or
    ``time_limit``.

    A tick whose answer is refused holds the last command (see
    :meth:`iiwa_mj.control.solver.IncrementSolver.check`); the record keeps its
    status and OSQP's, and the summary counts holds by reason.

    Args:
        config: The run's inputs.
        arm: The config's arm loaded with ``config.tip_offset``; loaded here
            if None. ``config``'s software joint limits, if any, are applied
            to it. Never changed: a run at another physics step uses a copy.
        goal: A goal source read every tick; a fixed ``config.goal`` if None.
        solver_fault: For fault-injection tests: a replacement of OSQP's raw
            answer each tick (:data:`iiwa_mj.control.solution.AnswerFault`).
        observers: Told of every tick after the run's recorder (:class:`~iiwa_mj.sim.loop.Observer`: an audit, a
            study's own figures).

    Returns:
        The run's config, record and summary.

    Raises:
        InvalidInputError: If the start pose is outside the arm's joint
            limits, or ``arm`` is another arm or has another tip offset than
            ``config``.
        SimulationError: If MuJoCo warned (its bad-state warnings come with a
            silent reset of the state, which this turns into an error) or the
            state was not finite; the message names the warning and the time.
    """
    if arm is None:
        arm = config.load_arm()
    elif arm.obstacles != config.obstacles:
        raise InvalidInputError(
            "arm", f"loaded with {len(arm.obstacles)} obstacles; accepted: the config's {len(config.obstacles)}"
        )
    elif arm.spec != config.arm:
        raise InvalidInputError("arm", f"loaded as {arm.spec.name!r}; accepted: the config's arm {config.arm.name!r}")
    elif not np.allclose(arm.tip_offset, config.tip_offset):
        raise InvalidInputError(
            "arm", f"loaded with tip_offset {arm.tip_offset.tolist()}; accepted: the config's {list(config.tip_offset)}"
        )
    arm = config.arm_limits(arm)
    pacer = Pacer(config.rate_hz) if config.realtime else None
    loop = ClosedLoop(config, arm, goal, solver_fault=solver_fault, pacer=pacer)
    beyond = distance_beyond_reach(arm, loop.goal.position)
    if beyond > 0.0:
        logger.info(
            "goal %s is %.3f m beyond the arm's reach (%.3f m from the shoulder)", config.goal, beyond, arm.reach_m
        )
    recorder = Recorder(
        config.record_every,
        loop.max_ticks,
        arm.nq,
        arm.qdot_max * config.dt,
        arm.q_lower,
        arm.q_upper,
        track_from_s=config.track_from_s,
        radius_m=config.fixture_radius,
        orientation=loop.orientation is not None,
    )
    loop.observers = (recorder, *observers)
    end = loop.run()
    meas = loop.meas
    assert meas is not None and loop.q_cmd0 is not None  # set by run()
    goal_now = np.array(loop.controller.goal)  # type: ignore[union-attr]
    record = recorder.record(
        q_cmd0=loop.q_cmd0,
        final_t=float(loop.data.time),
        final_q=meas.q.copy(),
        final_tip=loop.true_tip.copy(),
        final_tool_axis=meas.tool_axis.copy(),
        goal=goal_now,
        q_lower=np.array(arm.q_lower),
        q_upper=np.array(arm.q_upper),
        step_max=arm.qdot_max * config.dt,
    )
    summary = recorder.summary.summary(
        end.status,
        float(loop.data.time),
        float(np.linalg.norm(loop.true_tip - goal_now)),
        meas.tool_axis,
        goal_now,
        config.r,
        config.rate_hz,
        config.fixture_polytope(),
        end.limited_joints,
        end.recoveries,
        _collision_figures(loop),
        _time_scale_figures(loop),
        None if pacer is None else pacer.figures(),
        None
        if loop.orientation is None
        else recorder.summary.orientation_figures(
            loop.orientation,
            config.orientation_tolerance_deg,
            loop.orientation_error_deg,
            float(np.linalg.norm(loop.true_tip - goal_now)),
        ),
    )
    logger.info(
        "run %s after %d ticks, %.3f s: error %.3g m",
        end.status,
        summary.ticks,
        summary.sim_time_s,
        summary.final_error_m,
    )
    return RunResult(config=config, record=record, summary=summary)
