"""The closed loop: physics at 1 ms, control every few steps, everything recorded."""

from __future__ import annotations

import dataclasses
import logging

import mujoco
import numpy as np

from iiwa_mj.controller import Controller
from iiwa_mj.errors import InvalidInputError, SimulationError
from iiwa_mj.measurement import Sensor
from iiwa_mj.model import DEFAULT_TIP_OFFSET, Q0, ArmModel, load_model
from iiwa_mj.problem import DEFAULT_DAMPING, DEFAULT_GAIN_PER_S, DEFAULT_MAX_TIP_SPEED, ObjectiveWeights
from iiwa_mj.record import RunRecord, RunSummary, summarize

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

    def __post_init__(self) -> None:
        object.__setattr__(self, "goal", _vector(self.goal, "goal", 3))
        object.__setattr__(self, "tip_offset", _vector(self.tip_offset, "tip_offset", 3))
        object.__setattr__(self, "q0", _vector(self.q0, "q0", 7))
        if self.rate_hz not in accepted_rates():
            raise InvalidInputError(
                "rate_hz", f"{self.rate_hz} Hz does not divide the physics rate; accepted: {accepted_rates()}"
            )
        for name in ("max_time_s", "tolerance_m"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise InvalidInputError(name, f"must be a finite number > 0, got {value}")
        # Fails here, naming the field, rather than at the first tick.
        self.weights()

    @property
    def dt(self) -> float:
        """Control period [s]."""
        return 1.0 / self.rate_hz

    def weights(self) -> ObjectiveWeights:
        """The objective weights of this run."""
        return ObjectiveWeights(
            r=self.r, gain_per_s=self.gain_per_s, damping=self.damping, max_tip_speed=self.max_tip_speed
        )

    def to_dict(self) -> dict[str, object]:
        """The config as JSON-ready builtins."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}


def _vector(value: object, field: str, size: int) -> tuple[float, ...]:
    try:
        arr = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as err:
        raise InvalidInputError(field, f"expected {size} numbers, got {value!r}") from err
    if arr.shape != (size,):
        raise InvalidInputError(field, f"expected {size} numbers, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(field, f"must be finite numbers, got {arr.tolist()}")
    return tuple(float(x) for x in arr)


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
    the next tick follow with ``mj_step``.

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

    data = mujoco.MjData(model)
    data.qpos[arm.qpos_adr] = q0
    data.ctrl[:] = q0
    if arm.goal_mocap_id >= 0:
        data.mocap_pos[arm.goal_mocap_id] = goal
    sensor = Sensor(arm)
    mujoco.mj_step1(model, data)
    meas = sensor.read(data)
    controller = Controller(arm, dt, config.weights(), goal, q0, meas)

    max_ticks = int(round(config.max_time_s * config.rate_hz))
    n = arm.nq
    rec = {
        "t": np.zeros(max_ticks),
        "q": np.zeros((max_ticks, n)),
        "qdot": np.zeros((max_ticks, n)),
        "q_cmd": np.zeros((max_ticks, n)),
        "dq": np.zeros((max_ticks, n)),
        "tip": np.zeros((max_ticks, 3)),
        "error": np.zeros(max_ticks),
        "tool_axis": np.zeros((max_ticks, 3)),
        "jac_pos": np.zeros((max_ticks, 3, n)),
        "jac_rot": np.zeros((max_ticks, 3, n)),
        "status": np.zeros(max_ticks, dtype=np.int8),
        "iterations": np.zeros(max_ticks, dtype=np.int32),
        "solve_time_s": np.zeros(max_ticks),
    }
    tip_vel = np.zeros(3)
    status = "time_limit"
    ticks = 0
    for k in range(max_ticks):
        if k:
            mujoco.mj_step1(model, data)
            meas = sensor.read(data)
        _check_physics(data, meas.q)
        error = float(np.linalg.norm(meas.tip - goal))
        np.matmul(meas.jac_pos, meas.qdot, out=tip_vel)
        if (
            error <= config.tolerance_m
            and np.linalg.norm(tip_vel) <= REST_TIP_SPEED_M_S
            and np.max(np.abs(meas.qdot)) <= REST_JOINT_SPEED_RAD_S
        ):
            status = "converged"
            break
        solution = controller.step(meas)
        data.ctrl[:] = controller.q_cmd
        rec["t"][k] = data.time
        rec["q"][k] = meas.q
        rec["qdot"][k] = meas.qdot
        rec["q_cmd"][k] = controller.q_cmd
        rec["dq"][k] = solution.dq
        rec["tip"][k] = meas.tip
        rec["error"][k] = error
        rec["tool_axis"][k] = meas.tool_axis
        rec["jac_pos"][k] = meas.jac_pos
        rec["jac_rot"][k] = meas.jac_rot
        rec["status"][k] = solution.status
        rec["iterations"][k] = solution.iterations
        rec["solve_time_s"][k] = solution.solve_time_s
        ticks = k + 1
        mujoco.mj_step2(model, data)
        for _ in range(substeps - 1):
            mujoco.mj_step(model, data)
    else:
        mujoco.mj_step1(model, data)
        meas = sensor.read(data)
        _check_physics(data, meas.q)

    record = RunRecord(
        **{key: value[:ticks].copy() for key, value in rec.items()},
        final_t=float(data.time),
        final_q=meas.q.copy(),
        final_tip=meas.tip.copy(),
        final_tool_axis=meas.tool_axis.copy(),
        goal=goal.copy(),
        q_lower=np.array(arm.q_lower),
        q_upper=np.array(arm.q_upper),
        step_max=arm.qdot_max * dt,
    )
    summary = summarize(record, status, config.r, config.rate_hz)
    logger.info(
        "run %s after %d ticks, %.3f s: error %.3g m", status, summary.ticks, summary.sim_time_s, summary.final_error_m
    )
    return RunResult(config=config, record=record, summary=summary)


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
