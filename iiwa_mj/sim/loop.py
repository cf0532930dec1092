"""The closed loop, once: measure, solve, command, step the physics; observers plugged in.

Every caller runs this loop: :func:`iiwa_mj.sim.simulate.simulate` (with a
:class:`~iiwa_mj.sim.recorder.Recorder` and the stop rules), the benchmark (with a
phase timer), the soak and the command-law comparison (with their own
observers). A tick, after ``mj_step1`` has made the position-dependent
quantities current:

1. read the measurement (joint state, tip, tool axis, Jacobians), adding any
   noise to the tip the controller sees;
2. move the goal if its source says so, with its velocity and acceleration
   (:mod:`iiwa_mj.sim.goals`; a trajectory known ahead has its clock slowed
   to fit the joint speed limits, :mod:`iiwa_mj.control.time_scale`): the
   fixture goes back to its approach rows only on a jump, and the stop rules
   judge nothing while the goal moves and start afresh once it rests;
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

from iiwa_mj.arm.model import ArmModel, contiguous_slice
from iiwa_mj.arm.sensor import Measurement, Sensor
from iiwa_mj.control.collision.guard import DISTANCE_SLOTS, CollisionGuard
from iiwa_mj.control.collision.line import LineCertifier
from iiwa_mj.control.collision.pairs import CollisionPair
from iiwa_mj.control.collision.separation import run_pairs
from iiwa_mj.control.controller import TRANSFER_RAMP_S, Controller
from iiwa_mj.control.orientation import CONE_RADIUS_DEG, OrientationGoal
from iiwa_mj.control.recovery import GoalPoses
from iiwa_mj.control.solution import AnswerFault, Solution
from iiwa_mj.control.time_scale import TimeScaler
from iiwa_mj.errors import InvalidInputError
from iiwa_mj.sim.config import RunConfig
from iiwa_mj.sim.goals import GoalSource, TrajectoryGoal
from iiwa_mj.sim.phases import STAMPS
from iiwa_mj.sim.physics import PhysicsWatch, capture_mujoco_warnings, holding_command, physics_rate_for
from iiwa_mj.sim.realtime import Pacer
from iiwa_mj.sim.stop import StopRules, distance_beyond_reach, joints_on_limits
from iiwa_mj.sim.transfers import LINE_MARGIN_M, NO_PATH, CheckedRecovery, Route
from iiwa_mj.validation import within_limits

logger = logging.getLogger(__name__)

KEEP_CONE_SHARE = 0.5
"""A recovery once the orientation has been inside its cone takes only a pose whose straight joint line keeps it
within this share of the cone's radius (the rest for the servos' lag)."""


KEEP_TIP_M = 1e-3
"""A goal orientation's recovery after the tip was captured takes only a pose whose straight joint line keeps
the tip within this distance of the goal [m]: a third of the fixture's radius, the rest for the servos' lag."""

MAX_RELIEF_ROUTES = 4
"""Route searches (a pose search and up to two plans) the last millimetre's recovery may make in a run, found or
not: a joint kept on its limit inside the sphere would ask one at every check of the recovery's watch."""

START_DISTMAX_M = 1.0
"""How far the start's pairs are measured [m] (``start_clearance_m``; a start with none nearer reads this)."""

STOPPED = "stopped"
"""How a run ends that was halted from outside (its pacer's ``halt``: a closed viewer, EOF, SIGINT)."""

_clock = time.perf_counter_ns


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
            (:mod:`iiwa_mj.sim.stop`), 'no_path' (:mod:`iiwa_mj.sim.transfers`), 'time_limit', or 'stopped'
            (halted from outside).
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


class ClosedLoop:
    """One run of the closed loop (module docstring).

    Args:
        config: The run's inputs (rate, weights, fixture, noise, push, start,
            time limit, tolerance).
        arm: The arm, with the config's tip offset and software limits
            applied; run on its copy at the physics step the rate needs.
        goal: Where the tip should be; ``config``'s trajectory if it has one, else a fixed ``config.goal``, if None.
        observers: Told of every tick (a recorder, a timer, checks).
        stop: Whether the run ends when converged or stalled. A run with noise
            or a push never stops early: it records its recovery to the limit.
        ticks: Ticks to run at most; ``config.max_time_s`` of control if None (after the end of a
            trajectory known ahead, ``GoalSource.end_s``, or its real end if its clock was slowed:
            ``max_ticks`` then grows).
        solver_fault: For fault-injection tests (:data:`iiwa_mj.control.solution.AnswerFault`).
        pacer: Paces the ticks to the wall clock and times them (:mod:`iiwa_mj.sim.realtime`), or None:
            as fast as the CPU allows. Setting its ``halt`` ends the run before the next tick ('stopped').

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
        pacer: Pacer | None = None,
    ) -> None:
        self.config = config
        self.pacer = pacer
        self.arm = arm = arm.with_timestep(1.0 / physics_rate_for(config.rate_hz))
        self.model = arm.model
        self.dt = config.dt
        self.substeps = physics_rate_for(config.rate_hz) // config.rate_hz
        self.goal = config.goal_source() if goal is None else goal
        self.observers = tuple(observers)
        self.stop = stop and not config.disturbed
        run_s = config.max_time_s + (self.goal.end_s or 0.0)
        self.max_ticks = int(round(run_s * config.rate_hz)) if ticks is None else int(ticks)
        self._extend_limit = ticks is None  # a slowed trajectory's run lasts max_time_s past its real end
        self.q0 = np.asarray(config.q0, dtype=float)
        within_limits(self.q0, arm.q_lower, arm.q_upper, names=arm.joint_names)
        self._solver_fault = solver_fault
        self.data = mujoco.MjData(self.model)
        # Without noise the controller sees the tip as the simulation holds it: no copy to add noise to.
        self.sensor = Sensor(arm, copy_tip=config.noise_m > 0.0)
        self.true_tip = np.zeros(3)
        """The true tip this tick [m] (the record's; the controller may see it with noise)."""
        self.error = math.inf
        """The true tip's distance to the goal this tick [m]."""
        self.meas: Measurement | None = None
        self.controller: Controller | None = None
        self.q_cmd0: np.ndarray | None = None
        self.rules: StopRules | None = None
        """The run's stop rules (:mod:`iiwa_mj.sim.stop`), once it runs."""
        self.guard: CollisionGuard | None = None
        """The run's collision rows (:mod:`iiwa_mj.control.collision`), once it runs with collisions on."""
        self.end: LoopEnd | None = None
        self._poses: GoalPoses | None = None
        self._certifier: LineCertifier | None = None
        self._line_clearance_m = config.safety_distance_m + LINE_MARGIN_M
        self._rng = np.random.default_rng(config.seed)
        self._push_wrench = np.zeros(6)
        if config.push is not None:
            self._push_wrench[:3] = config.push.force
        # The arm's actuators in ctrl: a view when they are contiguous (one copy a tick), else indices.
        self._ctrl_slice = contiguous_slice(arm.ctrl_adr)
        self.stamps = [0] * STAMPS
        """The last tick's phase stamps [ns] (:mod:`iiwa_mj.sim.phases`), rewritten in place every tick."""
        self.scaler: TimeScaler | None = None
        """The time scaling of a trajectory known ahead (:mod:`iiwa_mj.control.time_scale`), once it runs."""
        self.orientation: OrientationGoal | None = config.orientation_goal()
        """The goal orientation (:mod:`iiwa_mj.control.orientation`), or None for a position goal."""
        self.orientation_error_deg = 0.0
        """The tip frame's orientation error this tick [deg]; 0 for a position goal."""
        self._orientation_captured = False  # the pose captured: the tip in the sphere, the orientation in its cone
        self.orientation_jumped = False
        """Whether the goal orientation jumped (turned past the cone's radius) this tick: the capture restarts."""
        self._capture_m = config.fixture_radius
        self.checked: CheckedRecovery | None = None
        """A position goal's checked recovery with collisions on (:mod:`iiwa_mj.sim.transfers`), once it runs."""
        self.start_clearance_m: float | None = None
        """The nearest pair at the start [m] (``d_i`` where none is nearer); None with collisions off."""
        self.capture_restarts: list[int] = []
        """Ticks at which a last-millimetre recovery sent the fixture back to its approach rows: the capture
        figures start afresh there (:class:`~iiwa_mj.sim.recorder.Recorder`)."""
        self._no_path = False  # a checked recovery found poses but no path: the run ends NO_PATH
        self._awaiting_transfer = False  # a checked transfer runs: the stop rules resume when it ends
        self._relief_routes = 0  # the last millimetre's route searches so far

    # --- set-up -----------------------------------------------------------------------------------

    def _start_state(self) -> None:
        """Puts the model at rest at the start pose, its servos holding it against gravity."""
        arm, data = self.arm, self.data
        if arm.keyframe is not None:
            mujoco.mj_resetDataKeyframe(self.model, data, arm.keyframe)
        data.ctrl[arm.ctrl_adr] = holding_command(arm, data, self.q0)
        if arm.goal_mocap_id >= 0:  # where a source that follows the marker starts
            data.mocap_pos[arm.goal_mocap_id] = self.config.goal
        if self.goal.orientation is None:
            self.goal.orientation = self.orientation
        elif self.orientation is None:
            raise InvalidInputError(
                "goal_quat",
                "none, with a goal source that carries an orientation; accepted: a run given goal_quat or goal_axis",
            )
        else:
            self.orientation = self.goal.orientation
        self.goal.start(self.model, data)
        if arm.goal_mocap_id >= 0:
            data.mocap_pos[arm.goal_mocap_id] = self.goal.position

    def _set_up(self, meas: Measurement) -> None:
        """The controller from the first measurement, the collision guard, the stop rules and the command's view."""
        config, arm, data = self.config, self.arm, self.data
        # The controller starts from the command the servos hold, as a real arm reports it.
        self.q_cmd0 = data.ctrl[arm.ctrl_adr].copy()
        # Where the actuators' inputs are contiguous the command is integrated in them: nothing to copy a tick.
        ctrl_view = data.ctrl[self._ctrl_slice] if self._ctrl_slice is not None else None
        controller = Controller(
            arm,
            self.dt,
            config.weights(),
            self.goal.position,
            self.q_cmd0,
            meas,
            config.fixture_polytope(),
            solver_fault=self._solver_fault,
            command_law=config.command_law,
            distance_rows=DISTANCE_SLOTS if config.collisions else 0,
            command=ctrl_view,
            orientation=self.orientation,
        )
        self.controller, self.meas = controller, meas
        if config.collisions:
            pairs, separated = run_pairs(arm, config.safety_distance_m)
            self.guard = CollisionGuard(
                arm,
                pairs,
                controller.problem.distance,
                self.dt,
                safety_m=config.safety_distance_m,
                detect_m=config.detect_distance_m,
                separated=separated,
            )
            self.guard.update(data, meas.qdot)
            self._check_the_start(pairs)
        goal = controller.goal  # the controller's copy: moved in place with the source
        self.rules = StopRules(
            arm, config, goal, _distance(self.true_tip, goal), self.guard, math.radians(self.orientation_error_deg)
        )
        if self.checked is not None or (self.orientation is None and not config.collisions):
            self.rules.last_millimetre = self._relieve
        self.rules.following = not self.goal.settled
        if isinstance(self.goal, TrajectoryGoal):
            self.scaler = TimeScaler(arm.qdot_max, self.dt, arm.servo_lag_s, config.max_tip_speed)
        controller.stamps = self.stamps  # the controller stamps its build and solve there

    def _check_the_start(self, pairs: tuple[CollisionPair, ...]) -> None:
        """The start's clearance (a warning inside ``d_s``) and, for a position goal, the checked recovery."""
        config, model, data = self.config, self.model, self.data
        self.start_clearance_m = min(
            (mujoco.mj_geomDistance(model, data, p.geom1, p.geom2, START_DISTMAX_M, None) for p in pairs),
            default=START_DISTMAX_M,
        )
        if self.start_clearance_m < config.safety_distance_m:
            logger.warning(
                "the start is inside the safety distance: its nearest pair is %.2f mm apart (d_s %.1f mm); the "
                "collision rows move it out first and never let it closer",
                1e3 * self.start_clearance_m,
                1e3 * config.safety_distance_m,
            )
        if self.orientation is None:
            self.checked = CheckedRecovery(self.arm, pairs, config.safety_distance_m, config.seed)

    # --- a tick's parts ---------------------------------------------------------------------------

    def _measure(self) -> Measurement:
        """Reads the measurement and the collision pairs; the controller sees the tip through the noise."""
        stamps, sensor, data = self.stamps, self.sensor, self.data
        stamps[0] = _clock()
        meas = sensor.read_state(data)
        stamps[1] = _clock()
        sensor.read_jacobians(data)
        guard = self.guard
        if guard is not None:
            guard.update(data, meas.qdot)
        stamps[2] = _clock()
        self.true_tip[:] = meas.tip  # the record keeps the truth
        noise = self.config.noise_m
        if noise > 0.0:
            meas.tip[:] += self._rng.normal(scale=noise, size=3)
        return meas

    def _physics_step(self, step: Callable[[mujoco.MjModel, mujoco.MjData], None]) -> None:
        push, data = self.config.push, self.data
        if push is not None:
            data.xfrc_applied[self.arm.push_body_id] = self._push_wrench if push.active(data.time) else 0.0
        step(self.model, data)

    # --- the loop ---------------------------------------------------------------------------------

    def run(self) -> LoopEnd:
        """Runs the loop to its end (converged, stalled or the tick limit) and returns how it ended.

        Raises:
            SimulationError: If MuJoCo warned or the state was not finite.
        """
        self._start_state()
        with capture_mujoco_warnings() as warning_texts:
            physics = PhysicsWatch(self.data, self.dt, warning_texts)
            mujoco.mj_step1(self.model, self.data)
            meas = self._measure()
            physics.check(_distance(self.true_tip, self.goal.position), 0)
            if self.orientation is not None:
                self.orientation_error_deg = self.orientation.error_deg(meas.tip_matrix)  # type: ignore[arg-type]
            self._set_up(meas)
            if self.stop and self.orientation is not None:
                self._check_the_way()
            for obs in self.observers:
                obs.start(self)
            status, ticks = self._ticks(physics)
        if self.pacer is not None:
            self.pacer.finish()
        rules, controller = self.rules, self.controller
        assert rules is not None and controller is not None  # set up above
        best_error = min(rules.best_error_m, self.error)
        limited = joints_on_limits(self.arm, controller.q_cmd)
        self.end = LoopEnd(status, ticks, rules.recoveries, limited, best_error)
        for obs in self.observers:
            obs.finish(self)
        return self.end

    def _ticks(self, physics: PhysicsWatch) -> tuple[str, int]:
        """The ticks, to a stop rule's end or the tick limit; then (at the limit) the final measurement.

        Returns:
            How the run ended and the ticks it ran.
        """
        controller, rules, guard = self.controller, self.rules, self.guard
        assert controller is not None and rules is not None  # set up by run()
        arm, data, model, meas = self.arm, self.data, self.model, self.meas
        goal_source, goal, true_tip = self.goal, controller.goal, self.true_tip
        measure, physics_step, step, stamps = self._measure, self._physics_step, controller.step, self.stamps
        # Where the arm's actuators are contiguous in ctrl the controller integrates the command there; else it
        # is copied to them (and only them) each tick.
        ctrl_adr = None if self._ctrl_slice is not None else arm.ctrl_adr
        q_cmd = controller.q_cmd
        observers, stop, moving, substeps = self.observers, self.stop, not goal_source.static, self.substeps
        pacer, end_status, orientation = self.pacer, "time_limit", self.orientation
        measure_orientation = controller.problem.stage2.measure if orientation is not None else None  # type: ignore[union-attr]
        k = 0
        while k < self.max_ticks:  # a slowed trajectory's end moves the limit on (_goal_moved)
            if pacer is not None and not pacer.wait(k):
                end_status = STOPPED  # halted: the state after the last tick is measured below
                break
            if k:
                physics_step(mujoco.mj_step1)
                meas = self.meas = measure()
            if moving:
                self.orientation_jumped = False
                if goal_source.update(k, data.time):
                    self._goal_moved(k, meas)  # type: ignore[arg-type]
                    orientation = self.orientation
            error = self.error = _distance(true_tip, goal)
            physics.check(error, k)
            if orientation is not None:
                # Through the pose stage: its build this tick takes the error from there, not afresh.
                self.orientation_error_deg = measure_orientation(meas.tip_matrix)  # type: ignore[union-attr,misc]
                if self.orientation_error_deg <= CONE_RADIUS_DEG and error <= self._capture_m:
                    self._orientation_captured = True  # the pose captured: sphere and cone
            if stop:
                end = rules.end(
                    k,
                    error,
                    meas,  # type: ignore[arg-type]
                    controller.q_cmd,
                    controller.transferring,
                    self.orientation_error_deg,
                )
                if end is not None:
                    return end, k
                if rules.recovery_due(k, error, controller.transferring, self.orientation_error_deg):
                    if self._recover(goal, rules.recovery_keeps_tip):
                        rules.recoveries += 1
                    elif self._no_path:  # goal poses, but no path to any (only a recovery's plan says so)
                        return NO_PATH, k
                if self._awaiting_transfer and not controller.transferring:
                    self._awaiting_transfer = False
                    rules.resume(k)
            if (
                orientation is not None
                and guard is not None
                and controller.certified_transfer
                and guard.nearest_now_m < self._line_clearance_m
            ):
                # A goal orientation's transfer left its certificate (the servos sag below the commanded line):
                # the rows take over. A position goal's guarded transfer keeps its rows on all along.
                controller.drop_certificate()
            solution = step(meas)  # type: ignore[arg-type]
            if ctrl_adr is not None:
                data.ctrl[ctrl_adr] = q_cmd
            stamps[6] = _clock()
            if guard is not None:
                guard.count(solution.distance_relaxed)
            for obs in observers:
                obs.tick(self, k, solution)
            mujoco.mj_step2(model, data)
            for _ in range(substeps - 1):
                physics_step(mujoco.mj_step)
            k += 1
        physics_step(mujoco.mj_step1)
        self.meas = measure()
        self.error = _distance(true_tip, goal)
        physics.check(self.error, k)
        if orientation is not None:
            self.orientation_error_deg = orientation.error_deg(self.meas.tip_matrix)  # type: ignore[arg-type]
        return end_status, k

    def _goal_moved(self, k: int, meas: Measurement) -> None:
        """Hands the goal's new position, velocity and acceleration to the controller, the marker and the rules.

        A trajectory known ahead first has its clock's rate for this tick chosen (:attr:`scaler`).
        """
        source, controller, rules = self.goal, self.controller, self.rules
        assert controller is not None and rules is not None  # set up by run()
        scaler = self.scaler
        if scaler is not None and not source.settled:
            source.set_scale(  # type: ignore[attr-defined]
                scaler.step(meas.jac_pos, source.nominal_velocity, source.nominal_acceleration)  # type: ignore[attr-defined]
            )
        controller.follow(source.position, source.velocity, source.acceleration)
        turned = source.orientation
        if turned is not None and turned is not controller.orientation:  # the goal orientation turned
            self.orientation_jumped = controller.set_orientation(turned)
            if self.orientation_jumped:
                self._orientation_captured = False
            self.orientation = turned
            if self._poses is not None:
                self._poses.orientation = turned
            self.orientation_error_deg = turned.error_deg(meas.tip_matrix)  # type: ignore[arg-type]
        goal = controller.goal
        if self.arm.goal_mocap_id >= 0:
            self.data.mocap_pos[self.arm.goal_mocap_id] = goal
        rules.goal_moved(k, _distance(self.true_tip, goal), source.settled)
        if scaler is not None and self._extend_limit:
            # A trajectory known ahead whose clock was slowed ends later than its own duration: the run lasts to
            # its real end and then max_time_s, as it would from an end on time (its clock gains at least
            # SCALE_MIN dt a tick, so it ends).
            if not source.settled:
                self.max_ticks = max(self.max_ticks, k + 2)
            else:
                self._extend_limit = False
                self.max_ticks = max(self.max_ticks, k + int(round(self.config.max_time_s * self.config.rate_hz)))

    def _check_the_way(self) -> None:
        """A goal orientation's first recovery, before the first tick, where the local way would not get there.

        The QP drives the tip first and the orientation in what is left
        (strict priority): from some starts the tip arrives with the
        orientation still to turn and a joint on its limit in the way (the
        iiwa's last joint, the roll the other way round), and once the tip is
        in the sphere it must stay there. So where the least-squares descent on
        the whole pose from the start pose itself finds no goal pose, the run
        starts with a transfer to the pose the search finds (it counts as a recovery).
        """
        controller, rules = self.controller, self.rules
        assert controller is not None and rules is not None
        goal = controller.goal
        if distance_beyond_reach(self.arm, goal) > 0.0:
            return
        self._poses = poses = GoalPoses(self.arm, orientation=self.orientation)
        rules.pose_exists = lambda q: poses.search(goal, q) is not None
        if poses.reaches_from(goal, controller.q_cmd):
            return
        if self._recover(goal):
            rules.recoveries += 1

    def _line_certifier(self) -> LineCertifier | None:
        """The certifier of a goal orientation's transfer lines, with collisions on (made once); else None."""
        if self.orientation is None or self.guard is None:
            return None
        if self._certifier is None:
            pairs, _ = run_pairs(self.arm, self.config.safety_distance_m)
            self._certifier = LineCertifier(self.arm, pairs)
        return self._certifier

    def _recover(self, goal: np.ndarray, keep_tip: bool = False) -> bool:
        """Starts a transfer to a goal pose after a window without progress (:mod:`iiwa_mj.control.recovery`).

        Not once the fixture has captured the tip (it must not leave the
        sphere; the stop rules keep it from a tip once within 3 mm), nor
        toward a goal beyond the reach sphere, but for a goal orientation's
        transfer that keeps the tip (``keep_tip``): a pose whose straight
        joint line keeps the tip within ``KEEP_TIP_M`` of the goal (the iiwa's
        last joint turned the other way round, its axis through the tip), or,
        where there is none and the pose was never captured, any pose for the
        whole goal, the fixture back on its approach rows as after a jump.
        Returns whether a transfer started; the stop rules are then put off
        until it is over.
        """
        controller, rules = self.controller, self.rules
        assert controller is not None and rules is not None
        if distance_beyond_reach(self.arm, goal) > 0.0:
            return False
        if controller.problem.captured and not keep_tip:
            return False
        if self.checked is not None:
            return self._recover_checked(goal)
        if self._poses is None:
            self._poses = GoalPoses(self.arm, orientation=self.orientation)
        poses = self._poses
        q_now = np.array(controller.q_cmd)
        # What has been captured stays captured along the line: the tip (keep_tip), the orientation in its cone.
        cone = math.radians(CONE_RADIUS_DEG) * KEEP_CONE_SHARE if self._orientation_captured else None
        tip_m = KEEP_TIP_M if keep_tip else None
        certifier = self._line_certifier()
        clearance = self._line_clearance_m
        certified = False
        if certifier is not None:  # a goal orientation's: a line certified clear, followed where rows act
            pose = poses.search(
                goal,
                q_now,
                accept=lambda q: (
                    ((tip_m is None and cone is None) or poses.line_keeps(q_now, q, goal, tip_m, cone))
                    and certifier.certify(q_now, q, clearance)
                ),
            )
            certified = pose is not None
        else:
            pose = None
        if pose is None and (tip_m is not None or cone is not None):
            pose = poses.search(goal, q_now, accept=lambda q: poses.line_keeps(q_now, q, goal, tip_m, cone))
        elif pose is None:
            pose = poses.search(goal, q_now)
        hold_tip = keep_tip
        if pose is None and keep_tip and not self._orientation_captured:
            # No line keeps the tip, and the pose was never captured (the tool never within its cone with the
            # tip in the sphere): the tip goes round again, a transfer to a pose for the whole goal, as after
            # a jump. Once the pose has been captured, nothing leaves it.
            pose = poses.search(goal, q_now)
            if pose is not None:
                controller.problem.reset_capture()
                hold_tip = False
        if pose is None:
            return False
        controller.start_transfer(pose.q, hold_tip=hold_tip, certified=certified)
        rules.defer(int(math.ceil((pose.transfer_s + TRANSFER_RAMP_S) * self.config.rate_hz)) + 1)
        logger.debug("recovery: transfer of %.2f s to a goal pose", pose.transfer_s)
        return True

    def _recover_checked(self, goal: np.ndarray) -> bool:
        """:meth:`_recover` of a position goal with collisions on: a checked pose, reached on a certified line
        or a plan, followed to its end with the rows on (:mod:`iiwa_mj.sim.transfers`)."""
        controller = self.controller
        assert controller is not None
        route = self._checked_route(goal)
        if route is None:
            return False
        controller.start_transfer(route.target, certified=True, guarded=True, waypoints=route.waypoints)
        self._await_transfer()
        logger.debug("recovery: a checked transfer, %s", "a line" if route.plan is None else "a plan")
        return True

    def _checked_route(self, goal: np.ndarray, may_end: bool = True) -> Route | None:
        """The checked recovery's route from where the arm is (:meth:`CheckedRecovery.route`); None where there
        is none, and then, if a plan found no path and ``may_end``, the run is to end ``no_path`` (a last
        millimetre's route may not: the stall rule then names the run's end)."""
        checked = self.checked
        assert checked is not None
        if self._poses is None:
            self._poses = GoalPoses(self.arm)
        route = checked.route(self._poses, goal, self._angles())
        if route is None and may_end:
            self._no_path = checked.failed_plan is not None
        return route

    def _await_transfer(self) -> None:
        """Puts the stop rules off while a checked transfer runs: past any end it may have (the rows may slow it
        to a crawl), then, from the tick it ends, :meth:`StopRules.resume` (:meth:`_ticks`)."""
        assert self.rules is not None
        self.rules.defer(self.max_ticks)
        self._awaiting_transfer = True

    def _angles(self) -> np.ndarray:
        """The arm's measured angles inside its limits [rad]: where a checked route starts."""
        meas = self.meas
        assert meas is not None
        return np.clip(meas.q, self.arm.q_lower, self.arm.q_upper)

    def _relieve(self, tick: int, structural: bool) -> bool:
        """The last millimetre's recovery (a position goal): the tip stalled within the fixture short of the
        tolerance. Measured: a joint on its limit with the others singular for the tip (the iiwa's base on its
        limit, its wrist straight), where no increment helps and no motion holding the tip bends the wrist
        (a roll-out climbing the free joints' manipulability stayed at 4e-3 m/rad). So the tip goes round
        again: the fixture back on its approach rows, a transfer to a goal pose (checked, with collisions on),
        the capture figures afresh from here (:attr:`capture_restarts`). ``structural``: only where that is the
        stall: a joint on a limit, and no pose near the command, inside the limits, takes the tip the rest of
        the way (:meth:`~iiwa_mj.control.recovery.GoalPoses.reaches_nearby`); the recovery's watch asks at each
        of its checks within the fixture, while the run could still get there.

        Returns whether a transfer started (the stop rules then wait for it); where a plan found no path, the
        run ends ``no_path``.
        """
        controller, rules = self.controller, self.rules
        assert controller is not None and rules is not None
        goal = controller.goal
        if distance_beyond_reach(self.arm, goal) > 0.0 or controller.transferring:
            return False
        if self._poses is None:
            self._poses = GoalPoses(self.arm)
        q_now = np.array(controller.q_cmd)
        if structural:
            if not joints_on_limits(self.arm, q_now):
                return False
            # Where the commanded tip must go for the true tip to reach the goal (the servos' sag between them).
            target = self._poses.tip(q_now) + (goal - self.true_tip)
            if self._poses.reaches_nearby(target, q_now, self.config.tolerance_m):
                return False
        if self._relief_routes >= MAX_RELIEF_ROUTES:
            return False
        self._relief_routes += 1
        if self.checked is not None:
            route = self._checked_route(goal, may_end=False)
            if route is None:
                return False
            target, corners, certified = route.target, route.waypoints, True
        else:
            pose = self._poses.search(goal, q_now)
            if pose is None:
                return False
            target, corners, certified = pose.q, (), False
        controller.problem.reset_capture()
        self.capture_restarts.append(tick)
        # It starts at the goal: not handed over before the tip has left it.
        controller.start_transfer(target, certified=certified, guarded=certified, waypoints=corners, depart=True)
        self._await_transfer()
        logger.debug("last millimetre: a transfer to another goal pose (%d corners)", len(corners))
        return True


def _distance(a: np.ndarray, b: np.ndarray) -> float:
    """``|a - b|`` for 3-vectors: what ``np.linalg.norm`` computes for a vector, ``sqrt(d . d)``, without its layers."""
    d = a - b
    return math.sqrt(d.dot(d))
