"""mink as a peer of our controller: the same tip task and limits, solved by ``mink.solve_ik``, for the benchmark.

Each tick :class:`MinkPeer` poses mink's version of our Part A problem
(position only, ``r = 0``) on our own model and limits, so that the
benchmark's ratio compares two solvers of one problem (the problem is written
out in its docstring). :class:`MinkPosePeer` poses mink's own problem for a
pose goal (issue 22): a ``FrameTask`` with position and orientation cost, or,
for a tool-axis goal, a position-only ``FrameTask`` and an ``AxisAlignTask``,
under the same limits. :class:`StretchTimer` times either along the joint
angles and goals our loop measured. mink, qpsolvers and the QP backends are optional (``pip install
'iiwa-mj[compare]'``) and imported when a peer is built, not with this module.
"""

from __future__ import annotations

import copy
import dataclasses
import importlib
import time
import warnings
from collections.abc import Mapping, Sequence
from types import ModuleType
from typing import Any, Protocol

import mujoco
import numpy as np

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.control.collision.guard import DEFAULT_APPROACH_SPEED, DEFAULT_DETECT_M, DEFAULT_SAFETY_M
from iiwa_mj.control.collision.pairs import CollisionPair
from iiwa_mj.control.orientation import OrientationGoal
from iiwa_mj.control.weights import DEFAULT_DAMPING, ObjectiveWeights
from iiwa_mj.errors import IiwaMjError, InvalidInputError, SolverError

PEER_SOLVERS: tuple[str, ...] = ("osqp", "daqp")
"""mink QP backends the peer is compared with (qpsolvers names)."""

INSTALL_HINT = "pip install 'iiwa-mj[compare]'"

MATCHED_SOLVER_SETTINGS: dict[str, dict[str, object]] = {
    # mink hands qpsolvers the unscaled increment dq [rad], of order
    # qdot_max dt = 3e-3 rad at 500 Hz, and qpsolvers builds a new OSQP each
    # call with OSQP's defaults (eps_abs = eps_rel = 1e-3): a bound could be
    # passed by a third of a step. 1e-9 in dq is about what our 1e-7 in the
    # scaled z = dq / (qdot_max dt) amounts to (3e-10 to 5e-10 rad);
    # check_termination as ours.
    # raise_error=False goes to OSQP's solve (qpsolvers >= 4.13): a failure
    # stays a status, which mink turns into NoSolutionFound, and osqp 1.x
    # stops warning on every call that its default will change.
    "osqp": {
        "eps_abs": 1e-9,
        "eps_rel": 1e-9,
        "max_iter": 4000,
        "polishing": False,
        "check_termination": 5,
        "raise_error": False,
    },
    # DAQP's defaults: active bounds are met exactly, the others to
    # primal_tol = 1e-6 rad, the limit tolerance of iiwa_mj.control.solver.
    "daqp": {},
}
"""Backend settings that ask of mink's QP the accuracy our OSQP is held to."""

LIMIT_TOLERANCE_RAD: dict[str, float] = {
    # OSQP stops once the primal residual is below eps_abs + eps_rel max(|G dq|, |h|),
    # both norms under 1 rad for a tick's step.
    "osqp": float(MATCHED_SOLVER_SETTINGS["osqp"]["eps_abs"]) + float(MATCHED_SOLVER_SETTINGS["osqp"]["eps_rel"]),  # type: ignore[arg-type]
    # DAQP meets its active bounds exactly and the others to its primal_tol.
    "daqp": 1e-6,
}
"""How far past a bound each backend's answer may lie at :data:`MATCHED_SOLVER_SETTINGS` [rad]."""


class PeerUnavailableError(IiwaMjError):
    """mink, qpsolvers or the QP backend a peer needs is not installed."""


def _import(name: str) -> ModuleType:
    try:
        return importlib.import_module(name)
    except ImportError as err:
        raise PeerUnavailableError(
            f"the mink peer needs the Python package {name!r}, which could not be imported ({err}); "
            f"install the comparison extra: {INSTALL_HINT}"
        ) from err


def _import_mink(solver: str) -> ModuleType:
    """mink, once qpsolvers offers ``solver``."""
    mink = _import("mink")
    qpsolvers = _import("qpsolvers")
    if solver not in qpsolvers.available_solvers:
        raise PeerUnavailableError(
            f"qpsolvers has no {solver!r} backend here (found: {sorted(qpsolvers.available_solvers)}); "
            f"install the comparison extra: {INSTALL_HINT}"
        )
    return mink


def _step_gain(solver: str, dt: float, weights: ObjectiveWeights) -> float:
    """The sub-goal's gain a tick, ``gain_per_s dt``, once the peer's inputs are checked.

    Raises:
        InvalidInputError: As :class:`MinkPeer` says.
    """
    if solver not in PEER_SOLVERS:
        raise InvalidInputError("solver", f"{solver!r}; accepted: {list(PEER_SOLVERS)}")
    if not (np.isfinite(dt) and dt > 0.0):
        raise InvalidInputError("dt", f"must be a finite number > 0 [s], got {dt}")
    if weights.r != 0.0:
        raise InvalidInputError("r", f"the mink peer is position only; accepted: 0, got {weights.r}")
    gain = weights.gain_per_s * dt
    if not 0.0 < gain <= 1.0:
        raise InvalidInputError(
            "gain_per_s", f"gain_per_s * dt = {gain:g} must lie in (0, 1]; accepted: (0, {1.0 / dt:g}]"
        )
    return gain


def _collision_limit(
    mink: ModuleType,
    model: mujoco.MjModel,
    collision_pairs: Sequence[CollisionPair],
    dt: float,
    safety_m: float,
    detect_m: float,
    approach_speed: float,
) -> Any:
    """mink's ``CollisionAvoidanceLimit`` on our pairs, matched to our velocity damper (see :class:`MinkPeer`)."""
    paired = copy.copy(model)  # only mink's pair filter reads the copy's contype/conaffinity
    geoms = sorted({g for pair in collision_pairs for g in (pair.geom1, pair.geom2)})
    paired.geom_contype[geoms] = 1
    paired.geom_conaffinity[geoms] = 1
    return mink.CollisionAvoidanceLimit(
        paired,
        [([pair.geom1], [pair.geom2]) for pair in collision_pairs],
        # mink bounds the closing of a step's dq by gain (d - d_min) / dt: dt once more than ours.
        gain=approach_speed * dt * dt / (detect_m - safety_m),
        minimum_distance_from_collisions=safety_m,
        collision_detection_distance=detect_m,
    )


def _limits(
    mink: ModuleType,
    arm: ArmModel,
    dt: float,
    collision_pairs: Sequence[CollisionPair],
    safety_m: float,
    detect_m: float,
    approach_speed: float,
) -> list[Any]:
    """mink's limits on our arm: its joint range and speed limits, and with pairs its collision avoidance."""
    model = arm.model
    ranged = model
    lower, upper = model.jnt_range[arm.joint_ids, 0], model.jnt_range[arm.joint_ids, 1]
    if not (np.array_equal(lower, arm.q_lower) and np.array_equal(upper, arm.q_upper)):
        # Software limits (RunConfig's q_lower, q_upper) narrower than the model's: mink reads jnt_range.
        ranged = copy.copy(model)
        ranged.jnt_range[arm.joint_ids] = np.column_stack([arm.q_lower, arm.q_upper])
    limits = [
        # gain 1: the whole distance to a limit may be used in one tick, as ours allows.
        mink.ConfigurationLimit(ranged, gain=1.0),
        mink.VelocityLimit(
            model, dict(zip(arm.joint_names, np.asarray(arm.qdot_max, dtype=float).tolist(), strict=True))
        ),
    ]
    if collision_pairs:
        limits.append(_collision_limit(mink, model, collision_pairs, dt, safety_m, detect_m, approach_speed))
    return limits


def _pairs_kept(limits: Sequence[Any]) -> int:
    """How many pairs the collision limit among ``limits`` kept (0 without one)."""
    return sum(len(limit.geom_id_pairs) for limit in limits if hasattr(limit, "geom_id_pairs"))


class MinkPeer:
    """mink's ``solve_ik`` on our model, task and limits, one call per tick.

    The problem of a tick::

        min  1/2 ||Jp dq - (x - t)||^2 + 1/2 lambda ||dq||^2
        s.t. q_L - q  <=  dq  <=  q_U - q                     (ConfigurationLimit, gain 1)
             -qdot_max dt  <=  dq  <=  qdot_max dt            (VelocityLimit)

    with ``t`` the tip, ``Jp`` its linear Jacobian and ``x`` the FrameTask
    target of the arm's tip site (position cost 1, orientation cost 0). Our
    step target is reproduced in the task target rather than in mink's task
    gain: ``x`` is the one-tick sub-goal ``t + g (p - t)`` toward the goal
    ``p``, shortened to at most ``max_tip_speed dt`` from the tip, with
    ``g = gain_per_s dt``, and the FrameTask gain is 1. The target's
    orientation is the tip's current one: then the SE(3) log of the pose
    error has no rotation part, mink's position error is ``R' (x - t)`` and
    the position rows of its Jacobian are ``-R' Jp`` exactly (``R`` the tip's
    rotation), so the objective above, written in the world frame, is that of
    :mod:`iiwa_mj.control.problem` at ``r = 0``, halved. A target with any
    other orientation (e.g. ``SE3.from_translation``) would couple the
    rotation error into the position rows even at orientation cost 0.

    Args:
        arm: The loaded model; its ``model`` is shared, never modified.
        dt: Control period [s].
        solver: qpsolvers backend, one of :data:`PEER_SOLVERS`.
        weights: Our objective weights; ``r`` must be 0 (the peer is position
            only). ``gain_per_s`` and ``max_tip_speed`` set the sub-goal,
            ``damping`` is mink's ``damping`` (the same ``lambda``, as mink's
            objective is ours halved).
        solver_settings: Backend settings passed through ``solve_ik``; None
            takes :data:`MATCHED_SOLVER_SETTINGS`, ``{}`` the backend's defaults
            (what a mink user gets).
        collision_pairs: Pairs to keep apart with mink's
            ``CollisionAvoidanceLimit`` (our :mod:`iiwa_mj.control.collision` pairs),
            at ``safety_m`` from ``detect_m`` on, closing at most
            ``approach_speed`` at ``detect_m``: mink's gain is then
            ``approach_speed dt^2 / (detect_m - safety_m)``, since mink bounds
            the closing of a step's ``dq`` by ``gain (d - d_min) / dt``: our
            velocity damper's slope. mink keeps only pairs whose geoms pass MuJoCo's
            contype/conaffinity test, and our arm's links do not collide with
            each other in the physics: the limit gets a copy of the model with
            both set on the paired geoms, so that it keeps every pair (its
            ``pairs`` says how many it kept).

    Raises:
        InvalidInputError: If ``solver`` is not one of :data:`PEER_SOLVERS`,
            ``dt`` is not a positive number, ``r`` is not 0 or
            ``gain_per_s * dt`` is outside (0, 1].
        PeerUnavailableError: If mink, qpsolvers or the backend is missing.
    """

    def __init__(
        self,
        arm: ArmModel,
        dt: float,
        solver: str,
        weights: ObjectiveWeights | None = None,
        solver_settings: Mapping[str, object] | None = None,
        collision_pairs: Sequence[CollisionPair] = (),
        safety_m: float = DEFAULT_SAFETY_M,
        detect_m: float = DEFAULT_DETECT_M,
        approach_speed: float = DEFAULT_APPROACH_SPEED,
    ) -> None:
        weights = ObjectiveWeights() if weights is None else weights
        gain = _step_gain(solver, dt, weights)
        mink = _import_mink(solver)
        self._mink = mink
        self.arm = arm
        self.dt = float(dt)
        self.solver = solver
        self.weights = weights
        self.settings: dict[str, object] = dict(
            MATCHED_SOLVER_SETTINGS[solver] if solver_settings is None else solver_settings
        )
        self._gain = gain
        self._max_step = weights.max_tip_speed * self.dt

        model = arm.model
        self.configuration = mink.Configuration(model)
        self.task = mink.FrameTask(
            frame_name=model.site(arm.tip_site_id).name,
            frame_type="site",
            position_cost=1.0,
            orientation_cost=0.0,
            gain=1.0,
        )
        self.tasks = [self.task]
        self.limits = _limits(mink, arm, self.dt, collision_pairs, safety_m, detect_m, approach_speed)
        self.pairs = _pairs_kept(self.limits)
        """Collision pairs mink's limit kept."""
        self._site = arm.tip_site_id
        self._qpos_adr = np.asarray(arm.qpos_adr)
        self._dof_adr = np.asarray(arm.dof_adr)
        self._qpos = model.qpos0.copy()
        self._target = np.zeros(7)  # wxyz_xyz
        self._offset = np.zeros(3)

    def tick(self, q: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """One ``solve_ik`` from ``q`` toward ``goal``.

        Args:
            q: Joint angles [rad], (7,); they are also where the position
                limits are measured from.
            goal: Tip goal in the world [m], (3,).

        Returns:
            The joint increment ``dq = v dt`` [rad], (7,), a new array.

        Raises:
            SolverError: If mink's backend reports no solution.
            InvalidInputError: If the backend rejects ``solver_settings``.
        """
        mink = self._mink
        cfg = self.configuration
        self._qpos[self._qpos_adr] = q
        cfg.update(self._qpos)
        data = cfg.data
        tip = data.site_xpos[self._site]
        offset = self._offset
        np.subtract(goal, tip, out=offset)
        step = self._gain * float(np.sqrt(offset @ offset))
        offset *= self._gain if step <= self._max_step else self._gain * self._max_step / step
        target = self._target
        mujoco.mju_mat2Quat(target[:4], data.site_xmat[self._site])
        np.add(tip, offset, out=target[4:])
        self.task.set_target(mink.SE3(wxyz_xyz=target))
        try:
            v = mink.solve_ik(
                cfg, self.tasks, self.dt, self.solver, damping=self.weights.damping, limits=self.limits, **self.settings
            )
        except mink.NoSolutionFound as err:
            raise SolverError(f"mink/{self.solver} found no increment: {err}") from err
        except ValueError as err:
            # H = J'J + damping I is convex, so a ValueError from the backend means its settings.
            raise InvalidInputError(
                "solver_settings", f"{self.solver} rejected {sorted(self.settings)}: {err}"
            ) from err
        return v[self._dof_adr] * self.dt


def _check_pose_inputs(solver: str, dt: float, gain: float, costs: Mapping[str, float], lm_damping: float) -> None:
    """The inputs of :class:`MinkPosePeer`, checked.

    Raises:
        InvalidInputError: As :class:`MinkPosePeer` says.
    """
    if solver not in PEER_SOLVERS:
        raise InvalidInputError("solver", f"{solver!r}; accepted: {list(PEER_SOLVERS)}")
    if not (np.isfinite(dt) and dt > 0.0):
        raise InvalidInputError("dt", f"must be a finite number > 0 [s], got {dt}")
    if not (np.isfinite(gain) and 0.0 < gain <= 1.0):
        raise InvalidInputError("gain", f"{gain}; accepted: (0, 1], mink's task gain (1: the whole error a tick)")
    for field, cost in costs.items():
        if not (np.isfinite(cost) and cost >= 0.0):
            raise InvalidInputError(field, f"{cost}; accepted: a finite number >= 0")
    if not (np.isfinite(lm_damping) and lm_damping >= 0.0):
        raise InvalidInputError("lm_damping", f"{lm_damping}; accepted: a finite number >= 0")


class MinkPosePeer:
    """mink's ``solve_ik`` toward a goal pose, or a goal position and tool axis, one call per tick.

    The problem of a tick, for the full pose (``FrameTask``, position and
    orientation cost)::

        min  1/2 ||C (J dq + g e)||^2 + 1/2 (lambda + mu) ||dq||^2
        s.t. q_L - q  <=  dq  <=  q_U - q                     (ConfigurationLimit, gain 1)
             -qdot_max dt  <=  dq  <=  qdot_max dt            (VelocityLimit)
             collision avoidance on our pairs, as MinkPeer    (CollisionAvoidanceLimit)

    with ``e = log(T_tip^-1 T_goal)`` the tip frame's SE(3) error to the goal
    pose, a twist in the tip frame (position first), ``J`` its Jacobian in
    ``q``, ``C = diag(position_cost I, orientation_cost I)``, ``g`` the task
    gain and ``mu = lm_damping ||C g e||^2`` mink's Levenberg-Marquardt term.
    Unlike :class:`MinkPeer` there is no sub-goal: the target is the goal
    itself (mink's way), the gain sets the pace and the speed limits cap it.

    For a tool-axis goal (5-D: the roll about the axis free) the FrameTask
    keeps position cost only, its target's orientation the tip's own (as in
    :class:`MinkPeer`: no rotation leaks into the position rows), and mink's
    ``AxisAlignTask`` on the tip frame's z axis, cost ``orientation_cost``,
    adds ``1/2 orientation_cost^2 ||J_a dq + g (z - R' a)||^2``
    (``R`` the tip's rotation, ``a`` the goal axis): an error of rank two.

    Args:
        arm: The loaded model; its ``model`` is shared, never modified.
        dt: Control period [s].
        solver: qpsolvers backend, one of :data:`PEER_SOLVERS`.
        orientation: The goal orientation (:class:`~iiwa_mj.control.orientation.OrientationGoal`);
            :meth:`set_orientation` changes it.
        gain: mink's task gain ``g`` in (0, 1]: 1, mink's default, asks for the whole error each tick.
        position_cost: The FrameTask's position cost.
        orientation_cost: Its orientation cost (the AxisAlignTask's cost for an axis goal).
        damping: mink's ``damping`` ``lambda`` [m^2/rad^2], ours by default.
        lm_damping: mink's Levenberg-Marquardt scale on the tasks (0: mink's default).
        solver_settings: As :class:`MinkPeer`.
        collision_pairs, safety_m, detect_m, approach_speed: As :class:`MinkPeer`.

    Raises:
        InvalidInputError: If ``solver`` is not one of :data:`PEER_SOLVERS`,
            ``dt`` is not a positive number, ``gain`` is outside (0, 1], or a
            cost or ``lm_damping`` is negative or not finite.
        PeerUnavailableError: If mink, qpsolvers or the backend is missing.
    """

    def __init__(
        self,
        arm: ArmModel,
        dt: float,
        solver: str,
        orientation: OrientationGoal,
        gain: float = 1.0,
        position_cost: float = 1.0,
        orientation_cost: float = 1.0,
        damping: float = DEFAULT_DAMPING,
        lm_damping: float = 0.0,
        solver_settings: Mapping[str, object] | None = None,
        collision_pairs: Sequence[CollisionPair] = (),
        safety_m: float = DEFAULT_SAFETY_M,
        detect_m: float = DEFAULT_DETECT_M,
        approach_speed: float = DEFAULT_APPROACH_SPEED,
    ) -> None:
        costs = {"position_cost": position_cost, "orientation_cost": orientation_cost, "damping": damping}
        _check_pose_inputs(solver, dt, gain, costs, lm_damping)
        mink = _import_mink(solver)
        self._mink = mink
        self.arm = arm
        self.dt = float(dt)
        self.solver = solver
        self.gain = float(gain)
        self.damping = float(damping)
        self.settings: dict[str, object] = dict(
            MATCHED_SOLVER_SETTINGS[solver] if solver_settings is None else solver_settings
        )
        model = arm.model
        site = model.site(arm.tip_site_id).name
        self.configuration = mink.Configuration(model)
        self._pose_task = mink.FrameTask(
            site, "site", position_cost, orientation_cost, gain=gain, lm_damping=lm_damping
        )
        self._position_task = mink.FrameTask(site, "site", position_cost, 0.0, gain=gain, lm_damping=lm_damping)
        self._axis_task = mink.AxisAlignTask(site, "site", (0.0, 0.0, 1.0), orientation_cost, gain, lm_damping)
        self.limits = _limits(mink, arm, self.dt, collision_pairs, safety_m, detect_m, approach_speed)
        self.pairs = _pairs_kept(self.limits)
        """Collision pairs mink's limit kept."""
        self._site = arm.tip_site_id
        self._qpos_adr = np.asarray(arm.qpos_adr)
        self._dof_adr = np.asarray(arm.dof_adr)
        self._qpos = model.qpos0.copy()
        self._target = np.zeros(7)  # wxyz_xyz
        self.tasks: list[Any] = []
        self.orientation = orientation
        self.set_orientation(orientation)

    def set_orientation(self, orientation: OrientationGoal) -> None:
        """Aims the following ticks at ``orientation`` (the tasks of its kind, module docstring)."""
        self.orientation = orientation
        if orientation.full:
            self.tasks = [self._pose_task]
        else:
            self._axis_task.set_target(np.asarray(orientation.axis))
            self.tasks = [self._position_task, self._axis_task]

    def error(self, q: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """The tasks' errors at ``q`` toward ``goal``, stacked: mink's ``compute_error`` of each (costs unapplied)."""
        self._update(q, goal)
        return np.concatenate([task.compute_error(self.configuration) for task in self.tasks])

    def build(self, q: np.ndarray, goal: np.ndarray) -> Any:
        """The tick's QP from ``q`` toward ``goal`` (mink's ``build_ik``: a qpsolvers ``Problem``), not solved.

        Its variable is ``dq`` over the model's ``nv`` dofs.
        """
        self._update(q, goal)
        return self._mink.build_ik(self.configuration, self.tasks, self.dt, self.damping, self.limits)

    def _update(self, q: np.ndarray, goal: np.ndarray) -> None:
        """The configuration at ``q``, the tasks' targets at ``goal`` (and the goal orientation)."""
        cfg = self.configuration
        self._qpos[self._qpos_adr] = q
        cfg.update(self._qpos)
        target = self._target
        quat = self.orientation.quat
        if quat is None:  # an axis goal: the FrameTask's target turns with the tip, its position rows exact
            mujoco.mju_mat2Quat(target[:4], cfg.data.site_xmat[self._site])
        else:
            target[:4] = quat
        target[4:] = goal
        task = self.tasks[0]
        task.set_target(self._mink.SE3(wxyz_xyz=target))

    def tick(self, q: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """One ``solve_ik`` from ``q`` toward ``goal`` and the goal orientation.

        Args:
            q: Joint angles [rad], (n,); also where the limits are measured from.
            goal: Tip goal position in the world [m], (3,).

        Returns:
            The joint increment ``dq = v dt`` [rad], (n,), a new array.

        Raises:
            SolverError: If mink's backend reports no solution.
            InvalidInputError: If the backend rejects ``solver_settings``.
        """
        self._update(q, goal)
        mink = self._mink
        try:
            v = mink.solve_ik(
                self.configuration,
                self.tasks,
                self.dt,
                self.solver,
                damping=self.damping,
                limits=self.limits,
                **self.settings,
            )
        except mink.NoSolutionFound as err:
            raise SolverError(f"mink/{self.solver} found no increment: {err}") from err
        except ValueError as err:
            raise InvalidInputError(
                "solver_settings", f"{self.solver} rejected {sorted(self.settings)}: {err}"
            ) from err
        return v[self._dof_adr] * self.dt


class TickPeer(Protocol):
    """What :class:`StretchTimer` times: a peer's backend name and its tick."""

    solver: str

    def tick(self, q: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """One increment from ``q`` toward ``goal``; raises :class:`~iiwa_mj.errors.SolverError` on a failure."""
        ...


@dataclasses.dataclass(frozen=True)
class PeerTiming:
    """Per-tick wall times of a peer over a sequence of ticks.

    Attributes:
        solver: The peer's backend.
        durations_us: Wall time of each timed ``tick`` call [us], (N,), ticks
            that failed included.
        failures: Timed ticks whose solver reported no solution.
    """

    solver: str
    durations_us: np.ndarray
    failures: int

    def percentile_us(self, p: float) -> float:
        """The ``p``-th percentile of the tick times [us]."""
        return float(np.percentile(self.durations_us, p))


class StretchTimer:
    """Times a peer along rows handed over a stretch at a time, into one set of durations.

    The benchmark hands it each stretch of our run right after our loop timed
    it, so that the host's changes of speed meet ours and the peer's alike.
    The first call also runs ``warmup`` untimed ticks, through its rows.

    Args:
        peer: The peer to time.
        ticks: Timed ticks in all.
        warmup: Untimed ticks before the first timed one.
    """

    def __init__(self, peer: TickPeer, ticks: int, warmup: int) -> None:
        self.peer = peer
        self._durations = np.zeros(ticks, dtype=np.int64)
        self._timed = 0
        self._warmup = warmup
        self.failures = 0

    def __call__(self, q_rows: np.ndarray, goal_rows: np.ndarray) -> None:
        """Times one tick per row (at most as many as are left), warming up first on the first call.

        Args:
            q_rows: Joint angles [rad], (N, 7).
            goal_rows: Goals [m], (N, 3).
        """
        clock = time.perf_counter_ns
        with warnings.catch_warnings():
            # qpsolvers warns on every OSQP call that mink's dense H and G were
            # converted to sparse, and on every OSQP failure (counted here instead).
            warnings.filterwarnings("ignore", message="Converted matrix")
            warnings.filterwarnings("ignore", message="OSQP exited with status")
            if self._warmup:
                for k in range(self._warmup):
                    row = k % len(q_rows)
                    try:
                        self.peer.tick(q_rows[row], goal_rows[row])
                    except SolverError:
                        pass
                self._warmup = 0
            for q, goal in zip(q_rows, goal_rows, strict=True):
                if self._timed == len(self._durations):
                    break
                start = clock()
                try:
                    self.peer.tick(q, goal)
                except SolverError:
                    self.failures += 1
                self._durations[self._timed] = clock() - start
                self._timed += 1

    def timing(self) -> PeerTiming:
        """The ticks timed so far."""
        return PeerTiming(
            solver=self.peer.solver, durations_us=self._durations[: self._timed] / 1e3, failures=self.failures
        )
