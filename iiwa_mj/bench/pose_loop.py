"""mink to a goal pose through the position servos: the closed loop of the pose-goal study beside ours.

:func:`mink_to_pose` drives the arm of a :class:`~iiwa_mj.sim.config.RunConfig`
with a goal orientation (``goal_quat`` or ``goal_axis``) by mink's
``solve_ik`` (:class:`~iiwa_mj.bench.peer_mink.MinkPosePeer`) in place of our
controller, on our loop's physics (:func:`~iiwa_mj.bench.paths.mink_on_path`'s:
the same model, physics step, start state and ``mj_step1`` / ``mj_step2``
split). The law is mink's actuator example's, as on the paths: the
configuration integrates mink's answer, ``q + v dt``, and the servos are sent
``q`` plus the sag that holds the arm at rest at ``q``
(:func:`~iiwa_mj.sim.physics.holding_command` at the commanded ``q``).
The path table (:func:`~iiwa_mj.bench.paths.mink_on_path`) adds the start
pose's sag once; to a fixed goal far from the start that leaves the tip off
by the change of the sag (3.5 to 64 mm on six iiwa goals), so here it
follows the command. Two other laws measured on the same six goals at gain
1: solving from the measured ``q`` and integrating the command, as ours
does, did not settle (35 to 61 mm off after 10 s), and solving from the
measured ``q`` with the start's sag (the path table's ``resync``) went
astray (0.7 to 1.2 m off).

It ends ``converged`` as ours does (:class:`~iiwa_mj.sim.stop.StopRules`):
the true tip within ``tolerance_m`` and ``orientation_tolerance_deg`` of the
goal, the tip slower than ``REST_TIP_SPEED_M_S`` and every joint slower than
``REST_JOINT_SPEED_RAD_S``; else ``time_limit`` after ``max_time_s``. mink has
no stall rule nor recovery: a run it cannot finish runs out its time.
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings

import mujoco
import numpy as np

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.bench.paths import OUR_LIMIT_TOLERANCE_RAD, PATH_PEER_SOLVER, limit_violations
from iiwa_mj.bench.peer_mink import LIMIT_TOLERANCE_RAD, MinkPosePeer
from iiwa_mj.bench.result import Percentiles
from iiwa_mj.control.collision.separation import run_pairs
from iiwa_mj.control.fixture import CAPTURE_RADIUS_M
from iiwa_mj.control.orientation import CONE_RADIUS_DEG, OrientationGoal
from iiwa_mj.errors import InvalidInputError, SolverError
from iiwa_mj.sim.config import RunConfig
from iiwa_mj.sim.physics import PhysicsWatch, capture_mujoco_warnings, holding_command, physics_rate_for
from iiwa_mj.sim.stop import CONVERGED, REST_JOINT_SPEED_RAD_S, REST_TIP_SPEED_M_S, joints_on_limits

TIME_LIMIT = "time_limit"


@dataclasses.dataclass(frozen=True)
class MinkPoseRun:
    """What mink did on one pose goal (:func:`mink_to_pose`).

    Attributes:
        status: 'converged' or 'time_limit'.
        converged: ``status == 'converged'``.
        ticks: Control ticks run.
        time_to_converge_s: Simulated time at convergence [s], or None.
        final_error_m: The true tip's distance to the goal at the end [m].
        final_orientation_error_deg: Its orientation error at the end [deg]
            (:meth:`~iiwa_mj.control.orientation.OrientationGoal.error_deg`).
        max_error_after_capture_m: Largest distance after the tip first came within
            ``CAPTURE_RADIUS_M`` (3 mm) [m]; None if it never did.
        max_orientation_error_after_capture_deg: Largest orientation error after it
            first came within ``CONE_RADIUS_DEG`` (1 deg) with the tip within 3 mm [deg]
            (the pose captured, as our summary has it); None if it never did.
        tick_us: mink's tick (``MinkPosePeer.tick``: its kinematics, QP and solve) [us].
        failures: Ticks whose backend found no answer (the command held).
        limit_violations: Ticks whose command left the joint limits or whose step
            exceeded ``qdot_max dt``, beyond the backend's tolerance.
        limited_joints: Joints commanded within ``ON_LIMIT_RAD`` of a limit at the end.
        solver: mink's backend.
    """

    status: str
    converged: bool
    ticks: int
    time_to_converge_s: float | None
    final_error_m: float
    final_orientation_error_deg: float
    max_error_after_capture_m: float | None
    max_orientation_error_after_capture_deg: float | None
    tick_us: Percentiles
    failures: int
    limit_violations: int
    limited_joints: tuple[str, ...]
    solver: str

    def to_dict(self) -> dict[str, object]:
        """As JSON-ready builtins (``tick_us`` as ``{"p50", "p95", "p99", "max"}``)."""
        out = dataclasses.asdict(self)
        out["tick_us"] = self.tick_us.to_dict()
        out["limited_joints"] = list(self.limited_joints)
        return out


class _Capture:
    """The largest error once within a radius: the position's (3 mm) or the orientation's (1 deg)."""

    def __init__(self, radius: float) -> None:
        self.radius = radius
        self.max: float | None = None

    def add(self, error: float, also: bool = True) -> None:
        """Adds a tick's error; ``also``: what else capture needs this tick (the orientation's: the tip inside)."""
        if self.max is not None:
            self.max = max(self.max, error)
        elif error <= self.radius and also:
            self.max = error


def pose_peer(config: RunConfig, arm: ArmModel, solver: str, gain: float) -> MinkPosePeer:
    """mink aiming at ``config``'s goal pose, with our damping and, with the rows, our pairs.

    Raises:
        InvalidInputError: Naming 'goal_quat' if ``config`` has no goal orientation.
    """
    orientation = config.orientation_goal()
    if orientation is None:
        raise InvalidInputError("goal_quat", "none; accepted: a run with goal_quat or goal_axis")
    pairs = run_pairs(arm, config.safety_distance_m)[0] if config.collisions else ()
    return MinkPosePeer(
        arm,
        config.dt,
        solver,
        orientation,
        gain=gain,
        damping=config.weights().damping,
        collision_pairs=pairs,
        safety_m=config.safety_distance_m,
        detect_m=config.detect_distance_m,
    )


def mink_to_pose(
    config: RunConfig, arm: ArmModel | None = None, solver: str = PATH_PEER_SOLVER, gain: float = 1.0
) -> MinkPoseRun:
    """mink's ``solve_ik`` driving the arm to ``config``'s goal pose through its position servos (module docstring).

    Args:
        config: A run with ``goal_quat`` or ``goal_axis``; its rate, start, time
            limit, tolerances, damping, collision rows (mink's
            CollisionAvoidanceLimit on the same pairs) and software limits hold.
        arm: Its arm, loaded with its tip offset; loaded here if None.
        solver: mink's backend (:data:`~iiwa_mj.bench.peer_mink.PEER_SOLVERS`).
        gain: mink's task gain (1: mink's default, the whole error asked each tick).

    Raises:
        InvalidInputError: If ``config`` has no goal orientation (field 'goal_quat')
            or a peer input is out of range.
        PeerUnavailableError: If mink or the backend is not installed.
        SimulationError: If MuJoCo warned or the state was not finite.
    """
    arm = config.arm_limits(config.load_arm() if arm is None else arm)
    arm = arm.with_timestep(1.0 / physics_rate_for(config.rate_hz))
    peer = pose_peer(config, arm, solver, gain)
    orientation = peer.orientation
    model, data, hold = arm.model, mujoco.MjData(arm.model), mujoco.MjData(arm.model)
    for d in (data, hold):
        if arm.keyframe is not None:
            mujoco.mj_resetDataKeyframe(model, d, arm.keyframe)
    q = np.asarray(config.q0, dtype=float).copy()
    data.ctrl[arm.ctrl_adr] = holding_command(arm, data, q)  # our loop's start state
    goal = np.asarray(config.goal, dtype=float)
    limit = int(round(config.max_time_s * config.rate_hz))
    q_cmd, dq_rows, tick_ns = np.zeros((limit, arm.nq)), np.zeros((limit, arm.nq)), np.zeros(limit, dtype=np.int64)
    substeps, site, failures = physics_rate_for(config.rate_hz) // config.rate_hz, arm.tip_site_id, 0
    position, turn = _Capture(CAPTURE_RADIUS_M), _Capture(CONE_RADIUS_DEG)
    status, k, clock = TIME_LIMIT, 0, time.perf_counter_ns
    with capture_mujoco_warnings() as texts, warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Converted matrix")  # qpsolvers, each OSQP call
        warnings.filterwarnings("ignore", message="OSQP exited with status")  # counted as failures
        watch = PhysicsWatch(data, config.dt, texts)
        mujoco.mj_step1(model, data)
        while True:
            error, turned = _errors(data, site, goal, orientation)
            watch.check(error, k)
            position.add(error)
            turn.add(turned, error <= CAPTURE_RADIUS_M)  # the pose captured: sphere and cone, as ours
            if _converged(config, arm, data, error, turned):
                status = CONVERGED
                break
            if k == limit:
                break
            start = clock()
            try:
                step = peer.tick(q, goal)
            except SolverError:
                failures += 1
                step = np.zeros(arm.nq)
            tick_ns[k] = clock() - start
            q = q + step
            q_cmd[k], dq_rows[k] = q, step
            data.ctrl[arm.ctrl_adr] = holding_command(arm, hold, q)
            mujoco.mj_step2(model, data)
            for _ in range(substeps - 1):
                mujoco.mj_step(model, data)
            mujoco.mj_step1(model, data)
            k += 1
    tolerance = LIMIT_TOLERANCE_RAD.get(solver, OUR_LIMIT_TOLERANCE_RAD)
    return MinkPoseRun(
        status=status,
        converged=status == CONVERGED,
        ticks=k,
        time_to_converge_s=float(data.time) if status == CONVERGED else None,
        final_error_m=error,
        final_orientation_error_deg=turned,
        max_error_after_capture_m=position.max,
        max_orientation_error_after_capture_deg=turn.max,
        tick_us=Percentiles.of(tick_ns[: max(k, 1)] / 1e3),
        failures=failures,
        limit_violations=limit_violations(
            q_cmd[:k], dq_rows[:k], arm.q_lower, arm.q_upper, arm.qdot_max * config.dt, tolerance
        ),
        limited_joints=joints_on_limits(arm, q),
        solver=solver,
    )


def _errors(data: mujoco.MjData, site: int, goal: np.ndarray, orientation: OrientationGoal) -> tuple[float, float]:
    """The true tip's distance to the goal [m] and its orientation error [deg]."""
    d = data.site_xpos[site] - goal
    return math.sqrt(d.dot(d)), orientation.error_deg(data.site_xmat[site])


def _converged(config: RunConfig, arm: ArmModel, data: mujoco.MjData, error: float, turned: float) -> bool:
    """Within both tolerances and at rest, as our stop rules judge it (module docstring)."""
    if error > config.tolerance_m or turned > config.orientation_tolerance_deg:
        return False
    qdot = data.qvel[arm.dof_adr]
    if np.max(np.abs(qdot)) > REST_JOINT_SPEED_RAD_S:
        return False
    jac_pos = np.zeros((3, arm.model.nv))
    mujoco.mj_jacSite(arm.model, data, jac_pos, None, arm.tip_site_id)
    return float(np.linalg.norm(jac_pos[:, arm.dof_adr] @ qdot)) <= REST_TIP_SPEED_M_S
