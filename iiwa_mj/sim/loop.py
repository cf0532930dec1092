"""The closed loop, once: measure, solve, command, step the physics; observers plugged in.

Every caller runs this loop: :func:`iiwa_mj.sim.simulate.simulate` (with a
:class:`~iiwa_mj.sim.recorder.Recorder` and the stop rules), the benchmark (with a
phase timer), the soak and the command-law comparison (with their own
observers). A tick, after ``mj_step1`` has made the position-dependent
quantities current:

1. read the measurement (joint state, tip, tool axis, Jacobians), adding any
   noise to the tip the controller sees;
2. move the goal if its source says so (the fixture goes back to its
   approach rows, and the stall rule starts afresh, only when the goal moved);
3. check the physics (MuJoCo's warnings, a non-finite tip) and the stop rules
   (converged: within tolerance and at rest; stalled), trying a recovery
   (:mod:`iiwa_mj.control.recovery`) after the first window without progress;
4. build and solve the increment QP, integrate a valid answer into the
   command and write it to the arm's actuators, and only theirs;
5. hand the tick to the observers;
6. ``mj_step2``, then the remaining physics steps to the next tick.

The loop owns its ``MjData``. It never changes the model it was handed: a
run at another physics step gets the arm's copy at that step
(:meth:`~iiwa_mj.arm.model.ArmModel.with_timestep`).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Callable, Sequence
from typing import Protocol

import mujoco
import numpy as np

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.arm.sensor import Measurement, Sensor
from iiwa_mj.control.collision.guard import DISTANCE_SLOTS, CollisionGuard
from iiwa_mj.control.collision.separation import run_pairs
from iiwa_mj.control.controller import TRANSFER_RAMP_S, Controller
from iiwa_mj.control.fixture import CAPTURE_RADIUS_M
from iiwa_mj.control.recovery import MAX_RECOVERIES, RECOVERY_PROGRESS_RATIO, RECOVERY_WINDOW_S, GoalPoses
from iiwa_mj.control.solution import AnswerFault, Solution
from iiwa_mj.sim.config import RunConfig
from iiwa_mj.sim.goals import GoalSource
from iiwa_mj.sim.physics import PhysicsWatch, capture_mujoco_warnings, holding_command, physics_rate_for
from iiwa_mj.sim.stop import REST_JOINT_SPEED_RAD_S, StallWatch, distance_beyond_reach, joints_on_limits, stall_status
from iiwa_mj.validation import within_limits

logger = logging.getLogger(__name__)

REST_TIP_SPEED_M_S = 1e-3
"""The tip counts as at rest below this speed [m/s], and every joint below
``REST_JOINT_SPEED_RAD_S`` (:mod:`iiwa_mj.sim.stop`)."""


class Observer(Protocol):
    """What the loop tells an observer: the start, each tick after its command is written, the end."""

    def start(self, loop: ClosedLoop) -> None:
        """Called once the controller is set up, before the first tick."""

    def tick(self, loop: ClosedLoop, k: int, solution: Solution) -> None:
        """Called after tick ``k`` wrote its command, before the physics steps on."""

    def finish(self, loop: ClosedLoop) -> None:
        """Called after the last tick and the final measurement."""


@dataclasses.dataclass(frozen=True)
class LoopEnd:
    """How a loop ended.

    Attributes:
        status: 'converged', 'unreachable', 'joint_limits', 'local_minimum'
            or 'time_limit' (:mod:`iiwa_mj.sim.stop`).
        ticks: Control ticks run.
        recoveries: Recoveries started (transfers to a goal pose).
        limited_joints: The joints commanded on a limit at the end.
        best_error_m: The smallest true tip error of the run [m].
    """

    status: str
    ticks: int
    recoveries: int = 0
    limited_joints: tuple[str, ...] = ()
    best_error_m: float = math.inf


class PhaseClock:
    """Times the phases of every tick (for the benchmark): the loop's measure and control steps, timed.

    ``stamps`` holds, for the last tick, ``perf_counter_ns`` before the state
    read (0), after it (1), after the Jacobians (2), after the build (3), after
    OSQP's update (4), after its run (5), after the command was written (6),
    and before the build (7: the loop's own checks between 2 and 7 are not
    part of the controller's tick).
    """

    def __init__(self) -> None:
        self.stamps = np.zeros(8, dtype=np.int64)


class ClosedLoop:
    """One run of the closed loop (module docstring).

    Args:
        config: The run's inputs (rate, weights, fixture, noise, push, start,
            time limit, tolerance).
        arm: The arm, with the config's tip offset and software limits
            applied; run on its copy at the physics step the rate needs.
        goal: Where the tip should be; a fixed ``config.goal`` if None.
        observers: Told of every tick (a recorder, a timer, checks).
        stop: Whether the run ends when converged or stalled. A run with noise
            or a push never stops early: it records its recovery to the limit.
        ticks: Ticks to run at most; ``config.max_time_s`` of control if None.
        solver_fault: For fault-injection tests (:data:`iiwa_mj.control.solver.AnswerFault`).
        phase_clock: Times each phase of every tick (the benchmark's loop).

    Raises:
        InvalidInputError: If the start pose is outside the arm's joint limits.
    """

    def __init__(
        self,
        config: RunConfig,
        arm: ArmModel,
        goal: GoalSource | None = None,
        observers: Sequence[Observer] = (),
        *,
        stop: bool = True,
        ticks: int | None = None,
        solver_fault: AnswerFault | None = None,
        phase_clock: PhaseClock | None = None,
    ) -> None:
        self.config = config
        self.arm = arm = arm.with_timestep(1.0 / physics_rate_for(config.rate_hz))
        self.model = arm.model
        self.dt = config.dt
        self.substeps = physics_rate_for(config.rate_hz) // config.rate_hz
        self.goal = GoalSource(config.goal) if goal is None else goal
        self.observers = tuple(observers)
        self.stop = stop and not config.disturbed
        self.max_ticks = int(round(config.max_time_s * config.rate_hz)) if ticks is None else int(ticks)
        self.q0 = np.asarray(config.q0, dtype=float)
        within_limits(self.q0, arm.q_lower, arm.q_upper, names=arm.joint_names)
        self._solver_fault = solver_fault
        self.phase_clock = phase_clock
        self.data = mujoco.MjData(self.model)
        self.sensor = Sensor(arm)
        self.true_tip = np.zeros(3)
        """The true tip this tick [m] (the record's; the controller may see it with noise)."""
        self.error = math.inf
        """The true tip's distance to the goal this tick [m]."""
        self.meas: Measurement | None = None
        self.controller: Controller | None = None
        self.q_cmd0: np.ndarray | None = None
        self.stall: StallWatch | None = None
        self.recovery_watch: StallWatch | None = None
        self.guard: CollisionGuard | None = None
        """The run's collision rows (:mod:`iiwa_mj.control.collision`), once it runs with collisions on."""
        self.end: LoopEnd | None = None
        self._poses: GoalPoses | None = None
        # The arm's actuators in ctrl: a view when they are contiguous (one copy a tick), else indices.
        self._ctrl_slice = _as_slice(arm.ctrl_adr)

    # --- set-up -----------------------------------------------------------------------------------

    def _start_state(self) -> None:
        """Puts the model at rest at the start pose, its servos holding it against gravity."""
        arm, data = self.arm, self.data
        if arm.keyframe is not None:
            mujoco.mj_resetDataKeyframe(self.model, data, arm.keyframe)
        data.ctrl[arm.ctrl_adr] = holding_command(arm, data, self.q0)
        if arm.goal_mocap_id >= 0:
            data.mocap_pos[arm.goal_mocap_id] = self.goal.position

    # --- the loop ---------------------------------------------------------------------------------

    def run(self) -> LoopEnd:
        """Runs the loop to its end (converged, stalled or the tick limit) and returns how it ended.

        Raises:
            SimulationError: If MuJoCo warned or the state was not finite.
        """
        config, arm, data, model = self.config, self.arm, self.data, self.model
        self._start_state()
        sensor, goal_source = self.sensor, self.goal
        goal = goal_source.position
        noise = config.noise_m
        rng = np.random.default_rng(config.seed)
        true_tip = self.true_tip
        push = config.push
        push_body = arm.push_body_id
        push_wrench = np.zeros(6)
        if push is not None:
            push_wrench[:3] = push.force
        clock = self.phase_clock

        guard: CollisionGuard | None = None

        def measure() -> Measurement:
            # The controller sees the tip through the noise; the record keeps the truth.
            meas = sensor.read(data)
            if guard is not None:
                guard.update(data, meas.qdot)
            true_tip[:] = meas.tip
            if noise > 0.0:
                meas.tip[:] += rng.normal(scale=noise, size=3)
            return meas

        def physics_step(step: Callable[[mujoco.MjModel, mujoco.MjData], None]) -> None:
            if push is not None:
                data.xfrc_applied[push_body] = push_wrench if push.active(data.time) else 0.0
            step(model, data)

        max_ticks, substeps = self.max_ticks, self.substeps
        observers = self.observers
        status = "time_limit"
        ticks = 0
        recoveries = 0
        best_error = math.inf
        tip_vel = np.zeros(3)
        with capture_mujoco_warnings() as warning_texts:
            physics = PhysicsWatch(data, self.dt, warning_texts)
            mujoco.mj_step1(model, data)
            meas = measure()
            physics.check(_distance(true_tip, goal), 0)
            # The controller starts from the command the servos hold, as a real arm reports it.
            self.q_cmd0 = data.ctrl[arm.ctrl_adr].copy()
            controller = Controller(
                arm,
                self.dt,
                config.weights(),
                goal,
                self.q_cmd0,
                meas,
                config.fixture_polytope(),
                solver_fault=self._solver_fault,
                command_law=config.command_law,
                distance_rows=DISTANCE_SLOTS if config.collisions else 0,
            )
            self.controller, self.meas = controller, meas
            if config.collisions:
                pairs, separated = run_pairs(arm, config.safety_distance_m)
                guard = CollisionGuard(
                    arm,
                    pairs,
                    controller.problem,
                    self.dt,
                    safety_m=config.safety_distance_m,
                    detect_m=config.detect_distance_m,
                    separated=separated,
                )
                guard.update(data, meas.qdot)
            self.guard = guard
            goal = controller.goal  # the controller's copy: moved in place with the source
            # The arm's actuators in ctrl: a view when contiguous, else indices; views made once.
            ctrl_all, q_cmd = data.ctrl, controller.q_cmd
            ctrl_view = ctrl_all[self._ctrl_slice] if self._ctrl_slice is not None else None
            ctrl_adr = arm.ctrl_adr
            step = controller.step
            if clock is not None:  # the benchmark: the same calls, each phase timed
                measure, step = self._timed_phases(rng, ctrl_all, ctrl_view)
            stall = self.stall = StallWatch(
                config.rate_hz, config.tolerance_m, config.gain_per_s, config.max_tip_speed, _distance(true_tip, goal)
            )
            # The recovery's own watch: one short window without progress starts one.
            watch = self.recovery_watch = StallWatch(
                config.rate_hz,
                config.tolerance_m,
                config.gain_per_s,
                config.max_tip_speed,
                _distance(true_tip, goal),
                window_s=RECOVERY_WINDOW_S,
                windows=1,
                progress_ratio=RECOVERY_PROGRESS_RATIO,
            )
            watch.defer(watch.window_ticks)  # the first window, the arm gathering speed from rest, is no evidence
            stop = self.stop
            moving = not goal_source.static
            tolerance = config.tolerance_m
            for obs in observers:
                obs.start(self)
            for k in range(max_ticks):
                if k:
                    physics_step(mujoco.mj_step1)
                    meas = measure()
                    self.meas = meas
                if moving and goal_source.update(k, data.time):
                    controller.set_goal(goal_source.position)
                    if arm.goal_mocap_id >= 0:
                        data.mocap_pos[arm.goal_mocap_id] = goal
                    stall.restart(k, _distance(true_tip, goal))  # a new goal: progress is counted from it
                error = _distance(true_tip, goal)
                self.error = error
                physics.check(error, k)
                if stop:
                    np.matmul(meas.jac_pos, meas.qdot, out=tip_vel)
                    if (
                        error <= tolerance
                        and np.linalg.norm(tip_vel) <= REST_TIP_SPEED_M_S
                        and np.max(np.abs(meas.qdot)) <= REST_JOINT_SPEED_RAD_S
                    ):
                        status = "converged"
                        break
                    if error < best_error:
                        best_error = error
                    if k == stall.next_check and not controller.transferring and stall.stalled(error):
                        status = stall_status(arm, goal, controller.q_cmd, blocked=guard is not None and guard.blocked)
                        break
                    if k == watch.next_check and not controller.transferring and watch.stalled(error):
                        if recoveries < MAX_RECOVERIES and best_error > CAPTURE_RADIUS_M and self._recover(goal):
                            recoveries += 1
                solution = step(meas)
                if ctrl_view is not None:
                    ctrl_view[:] = q_cmd
                else:
                    ctrl_all[ctrl_adr] = q_cmd
                if guard is not None:
                    guard.count(solution.distance_relaxed)
                for obs in observers:
                    obs.tick(self, k, solution)
                ticks = k + 1
                mujoco.mj_step2(model, data)
                for _ in range(substeps - 1):
                    physics_step(mujoco.mj_step)
            else:
                physics_step(mujoco.mj_step1)
                meas = measure()
                self.meas = meas
                self.error = _distance(true_tip, goal)
                physics.check(self.error, max_ticks)
        best_error = min(best_error, self.error)
        limited = joints_on_limits(arm, self.controller.q_cmd) if self.controller is not None else ()
        self.end = LoopEnd(status, ticks, recoveries, limited, best_error)
        for obs in observers:
            obs.finish(self)
        return self.end

    def _recover(self, goal: np.ndarray) -> bool:
        """Starts a transfer to a goal pose after a window without progress (:mod:`iiwa_mj.control.recovery`).

        Not once the tip has been within the fixture's radius of the goal
        (``CAPTURE_RADIUS_M``, measured on the true tip, as the summary's
        ``max_error_after_capture_m`` is; the loop checks it) or the fixture has
        captured it: it must not leave the sphere. Nor toward a goal beyond the
        reach sphere. Returns whether a
        transfer started; the stall watch is then put off until it is over.
        """
        controller, stall = self.controller, self.stall
        assert controller is not None and stall is not None
        if controller.problem.captured or distance_beyond_reach(self.arm, goal) > 0.0:
            return False
        if self._poses is None:
            self._poses = GoalPoses(self.arm)
        pose = self._poses.search(goal, controller.q_cmd)
        if pose is None:
            return False
        controller.start_transfer(pose.q)
        ticks = int(math.ceil((pose.transfer_s + TRANSFER_RAMP_S) * self.config.rate_hz)) + 1
        stall.defer(ticks)
        self.recovery_watch.defer(ticks)  # type: ignore[union-attr]
        logger.debug("recovery: transfer of %.2f s to a goal pose", pose.transfer_s)
        return True

    def _timed_phases(
        self, rng: np.random.Generator, ctrl_all: np.ndarray, ctrl_view: np.ndarray | None
    ) -> tuple[Callable[[], Measurement], Callable[[Measurement], Solution]]:
        """The loop's measure and control steps with each phase timed into the phase clock.

        The same calls as the plain steps (:meth:`Sensor.read`, :meth:`Controller.step`),
        split at the phase boundaries; stamps go into a Python list and are
        copied to the clock's array after the command is written.
        """
        sensor, data, true_tip, noise = self.sensor, self.data, self.true_tip, self.config.noise_m
        controller = self.controller
        assert controller is not None
        solver = controller.solver
        build, apply, update, run, check = controller.build, controller.apply, solver.update, solver.run, solver.check
        q_cmd, ctrl_adr = controller.q_cmd, self.arm.ctrl_adr
        out = self.phase_clock.stamps  # type: ignore[union-attr]
        stamps = [0] * len(out)
        clock = time.perf_counter_ns

        guard = self.guard

        def measure() -> Measurement:
            t0 = clock()
            meas = sensor.read_state(data)
            t1 = clock()
            sensor.read_jacobians(data)
            if guard is not None:
                guard.update(data, meas.qdot)
            t2 = clock()
            stamps[0], stamps[1], stamps[2] = t0, t1, t2
            true_tip[:] = meas.tip
            if noise > 0.0:
                meas.tip[:] += rng.normal(scale=noise, size=3)
            return meas

        def step(meas: Measurement) -> Solution:
            t7 = clock()
            build(meas)
            t3 = clock()
            update()
            t4 = clock()
            run()
            t5 = clock()
            solution = apply(check())
            if ctrl_view is not None:
                ctrl_view[:] = q_cmd
            else:
                ctrl_all[ctrl_adr] = q_cmd
            t6 = clock()
            stamps[3:] = t3, t4, t5, t6, t7
            out[:] = stamps
            return solution

        return measure, step


def _distance(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b))


def _as_slice(index: np.ndarray) -> slice | None:
    lo = int(index[0])
    if np.array_equal(index, np.arange(lo, lo + len(index))):
        return slice(lo, lo + len(index))
    return None
