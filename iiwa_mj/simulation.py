"""The closed loop: physics at 1 ms, control every few steps, everything recorded."""

from __future__ import annotations

import dataclasses
import functools
import logging
from collections.abc import Callable

import mujoco
import numpy as np

from iiwa_mj.controller import Controller
from iiwa_mj.errors import InvalidInputError, SimulationError
from iiwa_mj.fixture import DEFAULT_GRID, DEFAULT_RADIUS_M, SphereFixture, sphere_fixture
from iiwa_mj.measurement import Measurement, Sensor
from iiwa_mj.model import DEFAULT_TIP_OFFSET, Q0, ArmModel, load_model
from iiwa_mj.problem import DEFAULT_DAMPING, DEFAULT_GAIN_PER_S, DEFAULT_MAX_TIP_SPEED, ObjectiveWeights
from iiwa_mj.record import RunRecord, RunSummary, summarize
from iiwa_mj.validation import finite_number, finite_tuple

logger = logging.getLogger(__name__)

PHYSICS_RATE_HZ = 1000
"""Physics rate for control rates up to 1 kHz [Hz]; faster control steps physics at its own rate."""

MIN_RATE_HZ, MAX_RATE_HZ = 100, 2000
DEFAULT_RATE_HZ = 500
DEFAULT_TOLERANCE_M = 1e-4
DEFAULT_MAX_TIME_S = 10.0
REST_TIP_SPEED_M_S = 1e-3
"""The tip counts as at rest below this speed [m/s]."""
REST_JOINT_SPEED_RAD_S = 1e-2
"""...and every joint below this speed [rad/s]."""


def accepted_rates() -> list[int]:
    """Control rates [Hz] that divide their physics rate evenly, from 100 to 2000 Hz."""
    slow = [r for r in range(MIN_RATE_HZ, PHYSICS_RATE_HZ + 1) if PHYSICS_RATE_HZ % r == 0]
    return slow + [MAX_RATE_HZ]


def physics_rate_for(rate_hz: int) -> int:
    """The physics rate [Hz] used under control at ``rate_hz``."""
    return max(PHYSICS_RATE_HZ, rate_hz)


FIXTURE_KINDS = ("none", "sphere")
"""Accepted values of ``RunConfig.fixture``."""

DEFAULT_FIXTURE = "sphere"


@dataclasses.dataclass(frozen=True)
class Push:
    """A force on the last link (link7, at its centre of mass) for a while.

    Attributes:
        force: World-frame force [N], (3,).
        start_s: When it starts [s].
        duration_s: How long it lasts [s].
    """

    force: tuple[float, float, float]
    start_s: float
    duration_s: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "force", finite_tuple(self.force, "push force", 3))
        object.__setattr__(self, "start_s", finite_number(self.start_s, "push start", minimum=0.0))
        object.__setattr__(
            self, "duration_s", finite_number(self.duration_s, "push duration", minimum=0.0, strict=True)
        )

    def active(self, t: float) -> bool:
        """Whether the push acts at time ``t`` [s]."""
        return self.start_s <= t < self.start_s + self.duration_s


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """The inputs of one run.

    Attributes:
        goal: Tip goal in the world [m], 3 numbers.
        r: Axis weight [m^2/rad^2] (0: position only).
        rate_hz: Control rate [Hz]; one of :func:`accepted_rates`.
        tip_offset: Tool tip in the flange frame [m].
        q0: Start pose [rad], 7 numbers inside the joint limits.
        max_time_s: Simulated time limit [s].
        tolerance_m: Convergence radius [m].
        gain_per_s: Position gain [1/s].
        damping: Damping [m^2/rad^2].
        max_tip_speed: Cap on the tip speed a step asks for [m/s].
        fixture: 'sphere' (the 3 mm virtual fixture) or 'none'.
        fixture_radius: The fixture sphere's radius [m].
        fixture_grid: The fixture's ``(n, m)`` direction grid.
        noise_m: Standard deviation of Gaussian noise on the measured tip [m].
        push: A force on the last link, or None.
        seed: Seed of the measurement noise.
    """

    goal: tuple[float, ...]
    r: float = 0.0
    rate_hz: int = DEFAULT_RATE_HZ
    tip_offset: tuple[float, ...] = DEFAULT_TIP_OFFSET
    q0: tuple[float, ...] = tuple(Q0)
    max_time_s: float = DEFAULT_MAX_TIME_S
    tolerance_m: float = DEFAULT_TOLERANCE_M
    gain_per_s: float = DEFAULT_GAIN_PER_S
    damping: float = DEFAULT_DAMPING
    max_tip_speed: float = DEFAULT_MAX_TIP_SPEED
    fixture: str = DEFAULT_FIXTURE
    fixture_radius: float = DEFAULT_RADIUS_M
    fixture_grid: tuple[int, int] = DEFAULT_GRID
    noise_m: float = 0.0
    push: Push | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "goal", finite_tuple(self.goal, "goal", 3))
        object.__setattr__(self, "tip_offset", finite_tuple(self.tip_offset, "tip_offset", 3))
        object.__setattr__(self, "q0", finite_tuple(self.q0, "q0", 7))
        if self.rate_hz not in accepted_rates():
            raise InvalidInputError(
                "rate_hz", f"{self.rate_hz} Hz does not divide the physics rate; accepted: {accepted_rates()}"
            )
        for name in ("max_time_s", "tolerance_m"):
            finite_number(getattr(self, name), name, minimum=0.0, strict=True)
        finite_number(self.noise_m, "noise_m", minimum=0.0)
        if self.fixture not in FIXTURE_KINDS:
            raise InvalidInputError("fixture", f"{self.fixture!r}; accepted: {list(FIXTURE_KINDS)}")
        object.__setattr__(self, "fixture_grid", tuple(self.fixture_grid))
        # Fail here, naming the field, rather than at the first tick.
        self.weights()
        self.fixture_polytope()

    @property
    def dt(self) -> float:
        """Control period [s]."""
        return 1.0 / self.rate_hz

    @property
    def disturbed(self) -> bool:
        """Noise or a push: such a run goes on to ``max_time_s`` to record the recovery."""
        return self.noise_m > 0.0 or self.push is not None

    def weights(self) -> ObjectiveWeights:
        """The objective weights of this run."""
        return ObjectiveWeights(
            r=self.r, gain_per_s=self.gain_per_s, damping=self.damping, max_tip_speed=self.max_tip_speed
        )

    def fixture_polytope(self) -> SphereFixture | None:
        """The fixture's polytope, or None when it is off."""
        if self.fixture == "none":
            return None
        return _cached_fixture(self.fixture_radius, self.fixture_grid)

    def to_dict(self) -> dict[str, object]:
        """The config as JSON-ready builtins."""
        return _builtins(dataclasses.asdict(self))  # type: ignore[return-value]


def _builtins(obj: object) -> object:
    if isinstance(obj, dict):
        return {k: _builtins(v) for k, v in obj.items()}
    if isinstance(obj, tuple | list):
        return [_builtins(v) for v in obj]
    return obj


@functools.lru_cache(maxsize=16)
def _cached_fixture(radius: float, grid: tuple[int, int]) -> SphereFixture:
    return sphere_fixture(radius, grid)


@dataclasses.dataclass(frozen=True)
class RunResult:
    """A finished run.

    Attributes:
        config: Its inputs.
        record: Every tick.
        summary: Its figures.
    """

    config: RunConfig
    record: RunRecord
    summary: RunSummary


def simulate(config: RunConfig, arm: ArmModel | None = None) -> RunResult:
    """Runs the closed loop until the tip is at the goal and at rest, or the time limit.

    Each control tick reads the measured state (after ``mj_step1``), solves the
    increment QP, integrates a valid answer into the position command, and
    completes the physics step (``mj_step2``); the remaining physics steps to
    the next tick follow with ``mj_step``. A run with measurement noise or a
    push does not stop at convergence: it goes on to ``max_time_s`` so that the
    disturbance and the recovery are in the record. Errors are measured on the
    true tip, whatever the controller saw.

    Args:
        config: The run's inputs.
        arm: A model loaded with ``config.tip_offset``; loaded here if None.

    Returns:
        The run's config, record and summary.

    Raises:
        InvalidInputError: If the start pose is outside the joint limits, or
            ``arm`` has another tip offset than ``config``.
        SimulationError: If the physics produced a NaN or MuJoCo warned.
    """
    if arm is None:
        arm = load_model(config.tip_offset)
    elif not np.allclose(arm.tip_offset, config.tip_offset):
        raise InvalidInputError(
            "arm", f"loaded with tip_offset {arm.tip_offset.tolist()}, config has {config.tip_offset}"
        )
    model = arm.model
    physics_hz = physics_rate_for(config.rate_hz)
    model.opt.timestep = 1.0 / physics_hz
    substeps = physics_hz // config.rate_hz
    dt = config.dt
    goal = np.asarray(config.goal)
    q0 = np.asarray(config.q0)

    if np.any(q0 < arm.q_lower) or np.any(q0 > arm.q_upper):
        raise InvalidInputError(
            "q0",
            f"{np.round(q0, 4).tolist()} is outside the joint limits; accepted: "
            f"{np.round(arm.q_lower, 4).tolist()} <= q0 <= {np.round(arm.q_upper, 4).tolist()} rad",
        )
    data = mujoco.MjData(model)
    data.ctrl[:] = holding_command(arm, data, q0)
    if arm.goal_mocap_id >= 0:
        data.mocap_pos[arm.goal_mocap_id] = goal
    sensor = Sensor(arm)
    fixture = config.fixture_polytope()
    rng = np.random.default_rng(config.seed)
    push = config.push
    push_body = arm.model.body("link7").id
    push_wrench = np.zeros(6)
    if push is not None:
        push_wrench[:3] = push.force
    true_tip = np.zeros(3)

    def measure() -> Measurement:
        # The controller sees the tip through the noise; the record keeps the truth.
        meas = sensor.read(data)
        true_tip[:] = meas.tip
        if config.noise_m > 0.0:
            meas.tip[:] += rng.normal(scale=config.noise_m, size=3)
        return meas

    def physics_step(step: Callable[[mujoco.MjModel, mujoco.MjData], None]) -> None:
        if push is not None:
            data.xfrc_applied[push_body] = push_wrench if push.active(data.time) else 0.0
        step(model, data)

    mujoco.mj_step1(model, data)
    meas = measure()
    # The controller starts from the command the servos hold, as a real arm reports it.
    q_cmd0 = data.ctrl.copy()
    controller = Controller(arm, dt, config.weights(), goal, q_cmd0, meas, fixture)

    ctrl, q_cmd = data.ctrl, controller.q_cmd
    max_ticks = int(round(config.max_time_s * config.rate_hz))
    n = arm.nq
    rec = {
        "t": np.zeros(max_ticks),
        "q": np.zeros((max_ticks, n)),
        "qdot": np.zeros((max_ticks, n)),
        "q_cmd": np.zeros((max_ticks, n)),
        "dq": np.zeros((max_ticks, n)),
        "tip": np.zeros((max_ticks, 3)),
        "tip_measured": np.zeros((max_ticks, 3)),
        "error": np.zeros(max_ticks),
        "tool_axis": np.zeros((max_ticks, 3)),
        "jac_pos": np.zeros((max_ticks, 3, n)),
        "jac_rot": np.zeros((max_ticks, 3, n)),
        "status": np.zeros(max_ticks, dtype=np.int8),
        "iterations": np.zeros(max_ticks, dtype=np.int32),
        "solve_time_s": np.zeros(max_ticks),
        "fixture_excess_m": np.zeros(max_ticks),
    }
    tip_vel = np.zeros(3)
    status = "time_limit"
    ticks = 0
    for k in range(max_ticks):
        if k:
            physics_step(mujoco.mj_step1)
            meas = measure()
        _check_physics(data, meas.q)
        error = float(np.linalg.norm(true_tip - goal))
        np.matmul(meas.jac_pos, meas.qdot, out=tip_vel)
        if (
            not config.disturbed
            and error <= config.tolerance_m
            and np.linalg.norm(tip_vel) <= REST_TIP_SPEED_M_S
            and np.max(np.abs(meas.qdot)) <= REST_JOINT_SPEED_RAD_S
        ):
            status = "converged"
            break
        solution = controller.step(meas)
        np.copyto(ctrl, q_cmd)
        rec["t"][k] = data.time
        rec["q"][k] = meas.q
        rec["qdot"][k] = meas.qdot
        rec["q_cmd"][k] = controller.q_cmd
        rec["dq"][k] = solution.dq
        rec["tip"][k] = true_tip
        rec["tip_measured"][k] = meas.tip
        rec["error"][k] = error
        rec["tool_axis"][k] = meas.tool_axis
        rec["jac_pos"][k] = meas.jac_pos
        rec["jac_rot"][k] = meas.jac_rot
        rec["status"][k] = solution.status
        rec["iterations"][k] = solution.iterations
        rec["solve_time_s"][k] = solution.solve_time_s
        rec["fixture_excess_m"][k] = solution.fixture_excess_m
        ticks = k + 1
        mujoco.mj_step2(model, data)
        for _ in range(substeps - 1):
            physics_step(mujoco.mj_step)
    else:
        physics_step(mujoco.mj_step1)
        meas = measure()
        _check_physics(data, meas.q)

    record = RunRecord(
        **{key: value[:ticks].copy() for key, value in rec.items()},
        q_cmd0=q_cmd0,
        final_t=float(data.time),
        final_q=meas.q.copy(),
        final_tip=true_tip.copy(),
        final_tool_axis=meas.tool_axis.copy(),
        goal=goal.copy(),
        q_lower=np.array(arm.q_lower),
        q_upper=np.array(arm.q_upper),
        step_max=arm.qdot_max * dt,
    )
    summary = summarize(record, status, config.r, config.rate_hz, fixture)
    logger.info(
        "run %s after %d ticks, %.3f s: error %.3g m", status, summary.ticks, summary.sim_time_s, summary.final_error_m
    )
    return RunResult(config=config, record=record, summary=summary)


def holding_command(arm: ArmModel, data: mujoco.MjData, q: np.ndarray) -> np.ndarray:
    """The servo command that holds the arm at rest at ``q`` under gravity.

    The arm is at rest at ``q0`` when a run starts, as a real arm holding its
    pose is: its position servos then command ``q + tau_g / kp``, ahead of the
    pose by the static sag. Sets ``data``'s state to ``q`` at rest.

    Args:
        arm: The loaded model.
        data: Data to compute the gravity torques in.
        q: The pose [rad], (7,).

    Returns:
        The command [rad], (7,), clipped to the joint ranges.
    """
    data.qpos[arm.qpos_adr] = q
    data.qvel[:] = 0.0
    mujoco.mj_forward(arm.model, data)
    gravity = data.qfrc_bias[arm.dof_adr]  # at rest: gravity only
    kp = arm.model.actuator_gainprm[:, 0]
    return np.clip(q + gravity / kp, arm.q_lower, arm.q_upper)


_FATAL_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQPOS,
)


def _check_physics(data: mujoco.MjData, q: np.ndarray) -> None:
    for warning in _FATAL_WARNINGS:
        if data.warning[warning].number:
            raise SimulationError(f"MuJoCo warning {warning.name} at t = {data.time:.4f} s: the physics diverged")
    if not np.all(np.isfinite(q)):
        raise SimulationError(f"non-finite joint state at t = {data.time:.4f} s")
