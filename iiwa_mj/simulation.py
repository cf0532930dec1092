"""The closed loop: physics at 1 ms, control every few steps, everything recorded."""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import logging
import math
from collections.abc import Callable, Iterator

import mujoco
import numpy as np

from iiwa_mj.controller import Controller
from iiwa_mj.errors import InvalidInputError, SimulationError
from iiwa_mj.fixture import DEFAULT_GRID, DEFAULT_RADIUS_M, SphereFixture, check_fixture_parameters, sphere_fixture
from iiwa_mj.measurement import Measurement, Sensor
from iiwa_mj.model import (
    DEFAULT_TIP_OFFSET,
    Q0,
    ArmModel,
    check_limits_within,
    check_tip_offset,
    load_model,
    model_joint_ranges,
)
from iiwa_mj.problem import DEFAULT_DAMPING, DEFAULT_GAIN_PER_S, DEFAULT_MAX_TIP_SPEED, ObjectiveWeights
from iiwa_mj.progress import REST_JOINT_SPEED_RAD_S, StallWatch, distance_beyond_reach, stall_status
from iiwa_mj.record import RunRecord, RunSummary, summarize
from iiwa_mj.solver import AnswerFault
from iiwa_mj.validation import finite_number, finite_tuple, whole_number, within_limits

logger = logging.getLogger(__name__)

PHYSICS_RATE_HZ = 1000
"""Physics rate for control rates up to 1 kHz [Hz]; faster control steps physics at its own rate."""

MIN_RATE_HZ, MAX_RATE_HZ = 100, 2000
DEFAULT_RATE_HZ = 500
DEFAULT_TOLERANCE_M = 1e-4
MIN_TOLERANCE_M, MAX_TOLERANCE_M = 1e-6, 0.1
"""Accepted convergence radii [m]: from 1 um (what the servos and OSQP's
tolerance can still resolve) to 10 cm."""
DEFAULT_MAX_TIME_S = 10.0
MAX_TIME_S = 120.0
"""Longest accepted run [s]: a run keeps every tick in memory (about 0.65 kB
a tick, 160 MB for 120 s at 2 kHz); longer studies loop over ``Controller``
themselves, as ``scripts/soak.py`` does."""
MAX_NOISE_M = 0.01
"""Largest accepted measurement noise [m] (1 cm standard deviation)."""
REST_TIP_SPEED_M_S = 1e-3
"""The tip counts as at rest below this speed [m/s], and every joint below
``REST_JOINT_SPEED_RAD_S`` (:mod:`iiwa_mj.progress`)."""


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
        force: World-frame force [N], (3,). Not bounded here: a force the
            physics cannot take ends the run with a SimulationError.
        start_s: When it starts [s], >= 0 and before the run's time limit.
        duration_s: How long it lasts [s], > 0.

    Raises:
        InvalidInputError: Naming 'push.force', 'push.start_s' or
            'push.duration_s' when one is not finite or out of range.
    """

    force: tuple[float, float, float]
    start_s: float
    duration_s: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "force", finite_tuple(self.force, "push.force", 3, "N"))
        object.__setattr__(self, "start_s", finite_number(self.start_s, "push.start_s", minimum=0.0, unit="s"))
        object.__setattr__(
            self, "duration_s", finite_number(self.duration_s, "push.duration_s", minimum=0.0, strict=True, unit="s")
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
        q_lower: Software joint lower limits [rad], 7 numbers inside the
            model's ranges, or None for the model's (Table 1).
        q_upper: Software joint upper limits [rad], likewise.

    Every field is checked here, so that bad input fails before any work,
    naming the field and its accepted values:

    ===============  ==========================================================
    goal             3 finite numbers [m]
    r                [0, 100] m^2/rad^2 (``problem.MAX_R``)
    rate_hz          one of :func:`accepted_rates` (100 ... 2000 Hz, dividing
                     the physics rate)
    tip_offset       3 finite numbers [m], at most 0.5 m from the flange
    q0               7 finite numbers [rad] inside the joint limits
    max_time_s       at least one tick, at most ``MAX_TIME_S`` (120 s)
    tolerance_m      [1e-6, 0.1] m
    gain_per_s       (0, rate_hz] 1/s (the per-tick gain in (0, 1])
    damping          [0, 1e-2] m^2/rad^2 (``problem.MAX_DAMPING``)
    max_tip_speed    > 0 m/s
    fixture          'sphere' or 'none'
    fixture_radius   [1e-4, 0.1] m (checked even when the fixture is off)
    fixture_grid     N M with 2 <= N <= 32, 3 <= M <= 32
    noise_m          [0, 0.01] m
    push             a :class:`Push` starting before ``max_time_s``, or None
    seed             a whole number >= 0
    q_lower/q_upper  7 finite numbers [rad] each, lower below upper, inside
                     the model's ranges
    ===============  ==========================================================

    Raises:
        InvalidInputError: Naming the first field that is wrong and what it accepts.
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
    q_lower: tuple[float, ...] | None = None
    q_upper: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        put = functools.partial(object.__setattr__, self)
        put("goal", finite_tuple(self.goal, "goal", 3, "m"))
        put("tip_offset", tuple(float(x) for x in check_tip_offset(self.tip_offset)))
        put("q0", finite_tuple(self.q0, "q0", 7, "rad"))
        rate = check_rate(self.rate_hz)
        put("rate_hz", rate)
        max_time = finite_number(self.max_time_s, "max_time_s", minimum=0.0, strict=True, maximum=MAX_TIME_S, unit="s")
        if round(max_time * rate) < 1:
            raise InvalidInputError(
                "max_time_s",
                f"{max_time:g} s is less than one tick at {rate} Hz; accepted: [{1 / rate:g}, {MAX_TIME_S:g}] s",
            )
        put("max_time_s", max_time)
        put(
            "tolerance_m",
            finite_number(self.tolerance_m, "tolerance_m", minimum=MIN_TOLERANCE_M, maximum=MAX_TOLERANCE_M, unit="m"),
        )
        put("noise_m", finite_number(self.noise_m, "noise_m", minimum=0.0, maximum=MAX_NOISE_M, unit="m"))
        put("seed", whole_number(self.seed, "seed", minimum=0))
        if not isinstance(self.fixture, str) or self.fixture not in FIXTURE_KINDS:
            raise InvalidInputError(
                "fixture", f"{self.fixture!r} is not a fixture kind; accepted: {' or '.join(map(repr, FIXTURE_KINDS))}"
            )
        radius, grid = check_fixture_parameters(self.fixture_radius, self.fixture_grid)
        put("fixture_radius", radius)
        put("fixture_grid", grid)
        weights = self.weights()  # r, gain, damping, tip speed: named ranges
        if weights.gain_per_s * self.dt > 1.0:
            raise InvalidInputError(
                "gain_per_s",
                f"{weights.gain_per_s:g} /s asks for more than the whole error in one tick at {rate} Hz; "
                f"accepted: (0, {rate}] /s",
            )
        if self.push is not None:
            if not isinstance(self.push, Push):
                raise InvalidInputError("push", f"expected a Push or None, got {self.push!r}")
            if self.push.start_s >= max_time:
                raise InvalidInputError(
                    "push.start_s",
                    f"{self.push.start_s:g} s is not before the time limit {max_time:g} s; "
                    f"accepted: [0, {max_time:g}) s",
                )
        self._check_limits()

    def _check_limits(self) -> None:
        model_lower, model_upper = model_joint_ranges()
        if self.q_lower is not None or self.q_upper is not None:
            lower, upper = check_limits_within(
                model_lower if self.q_lower is None else self.q_lower,
                model_upper if self.q_upper is None else self.q_upper,
                model_lower,
                model_upper,
            )
            object.__setattr__(self, "q_lower", None if self.q_lower is None else tuple(lower.tolist()))
            object.__setattr__(self, "q_upper", None if self.q_upper is None else tuple(upper.tolist()))
        else:
            lower, upper = model_lower, model_upper
        within_limits(np.asarray(self.q0), lower, upper)

    @property
    def custom_limits(self) -> bool:
        """Whether the run narrows the model's joint limits."""
        return self.q_lower is not None or self.q_upper is not None

    def arm_limits(self, arm: ArmModel) -> ArmModel:
        """``arm`` with this run's software joint limits (itself when there are none)."""
        if not self.custom_limits:
            return arm
        return arm.with_limits(
            arm.q_lower if self.q_lower is None else self.q_lower,
            arm.q_upper if self.q_upper is None else self.q_upper,
        )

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


def check_rate(rate_hz: object) -> int:
    """The control rate as an int, checked against :func:`accepted_rates`.

    Raises:
        InvalidInputError: Naming 'rate_hz' and the accepted rates.
    """
    rates = accepted_rates()
    accepted = f"accepted: one of {rates} Hz"
    try:
        rate = whole_number(rate_hz, "rate_hz")
    except InvalidInputError as err:
        raise InvalidInputError("rate_hz", f"expected a whole number of Hz, got {rate_hz!r}; {accepted}") from err
    if rate <= 0:
        raise InvalidInputError("rate_hz", f"{rate} Hz is not positive; {accepted}")
    if rate in rates:
        return rate
    if MIN_RATE_HZ <= rate <= MAX_RATE_HZ:
        raise InvalidInputError("rate_hz", f"{rate} Hz does not divide the physics rate; {accepted}")
    raise InvalidInputError("rate_hz", f"{rate} Hz is outside {MIN_RATE_HZ}..{MAX_RATE_HZ} Hz; {accepted}")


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


def simulate(config: RunConfig, arm: ArmModel | None = None, *, solver_fault: AnswerFault | None = None) -> RunResult:
    """Runs the closed loop until the tip is at the goal and at rest, it stalls, or the time limit.

    Each control tick reads the measured state (after ``mj_step1``), solves the
    increment QP, integrates a valid answer into the position command, and
    completes the physics step (``mj_step2``); the remaining physics steps to
    the next tick follow with ``mj_step``. A run with measurement noise or a
    push does not stop at convergence (nor on a stall): it goes on to
    ``max_time_s`` so that the disturbance and the recovery are in the record.
    Errors are measured on the true tip, whatever the controller saw.

    How a run ends (``RunSummary.status``): ``converged`` (within
    ``tolerance_m`` and at rest), ``unreachable`` or ``stuck`` (the stall rule
    of :mod:`iiwa_mj.progress`: at rest, no longer getting closer; beyond the
    reach sphere or not), or ``time_limit``.

    A tick whose answer is refused holds the last command (see
    :meth:`iiwa_mj.solver.IncrementSolver.check`); the record keeps its
    status and OSQP's, and the summary counts holds by reason.

    Args:
        config: The run's inputs.
        arm: A model loaded with ``config.tip_offset``; loaded here if None.
            ``config``'s software joint limits, if any, are applied to it.
        solver_fault: For fault-injection tests: a replacement of OSQP's raw
            answer each tick (:data:`iiwa_mj.solver.AnswerFault`).

    Returns:
        The run's config, record and summary.

    Raises:
        InvalidInputError: If the start pose is outside the arm's joint
            limits, or ``arm`` has another tip offset than ``config``.
        SimulationError: If MuJoCo warned (its bad-state warnings come with a
            silent reset of the state, which this turns into an error) or the
            state was not finite; the message names the warning and the time.
    """
    if arm is None:
        arm = load_model(config.tip_offset)
    elif not np.allclose(arm.tip_offset, config.tip_offset):
        raise InvalidInputError(
            "arm", f"loaded with tip_offset {arm.tip_offset.tolist()}; accepted: the config's {list(config.tip_offset)}"
        )
    arm = config.arm_limits(arm)
    model = arm.model
    physics_hz = physics_rate_for(config.rate_hz)
    model.opt.timestep = 1.0 / physics_hz
    substeps = physics_hz // config.rate_hz
    dt = config.dt
    goal = np.asarray(config.goal)
    q0 = np.asarray(config.q0)
    within_limits(q0, arm.q_lower, arm.q_upper)
    beyond = distance_beyond_reach(arm, goal)
    if beyond > 0.0:
        logger.info("goal %s is %.3f m beyond the arm's reach (%.3f m from the shoulder)", goal, beyond, arm.reach_m)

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
        "osqp_status": np.zeros(max_ticks, dtype=np.int8),
        "iterations": np.zeros(max_ticks, dtype=np.int32),
        "solve_time_s": np.zeros(max_ticks),
        "fixture_excess_m": np.zeros(max_ticks),
    }
    tip_vel = np.zeros(3)
    status = "time_limit"
    ticks = 0
    with capture_mujoco_warnings() as warning_texts:
        physics = PhysicsWatch(data, dt, warning_texts)
        mujoco.mj_step1(model, data)
        meas = measure()
        physics.check(float(np.linalg.norm(true_tip - goal)), 0)
        # The controller starts from the command the servos hold, as a real arm reports it.
        q_cmd0 = data.ctrl.copy()
        controller = Controller(arm, dt, config.weights(), goal, q_cmd0, meas, fixture, solver_fault=solver_fault)
        ctrl, q_cmd = data.ctrl, controller.q_cmd
        stall = StallWatch(
            config.rate_hz,
            config.tolerance_m,
            config.gain_per_s,
            config.max_tip_speed,
            float(np.linalg.norm(true_tip - goal)),
        )
        if config.disturbed:
            stall.next_check = max_ticks + 1  # never: a disturbed run records to its time limit
        for k in range(max_ticks):
            if k:
                physics_step(mujoco.mj_step1)
                meas = measure()
            error = float(np.linalg.norm(true_tip - goal))
            physics.check(error, k)
            np.matmul(meas.jac_pos, meas.qdot, out=tip_vel)
            if (
                not config.disturbed
                and error <= config.tolerance_m
                and np.linalg.norm(tip_vel) <= REST_TIP_SPEED_M_S
                and np.max(np.abs(meas.qdot)) <= REST_JOINT_SPEED_RAD_S
            ):
                status = "converged"
                break
            if k == stall.next_check and stall.stalled(error):
                status = stall_status(arm, goal)
                break
            solution = controller.step(meas)
            ctrl[:] = q_cmd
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
            rec["osqp_status"][k] = solution.osqp_code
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
            physics.check(float(np.linalg.norm(true_tip - goal)), max_ticks)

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


_RESETTING_WARNINGS = frozenset(
    {mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQACC}
)
"""The warnings after which MuJoCo resets the state to the model's defaults (unless auto-reset is disabled)."""

MAX_WARNING_TEXTS = 16
"""MuJoCo warning texts kept per run (the first ones: the cause)."""


@contextlib.contextmanager
def capture_mujoco_warnings() -> Iterator[list[str]]:
    """Routes MuJoCo's warning texts into a list (and the log) instead of its own print to stderr.

    MuJoCo's handler is process-wide: the previous one is put back on exit.

    Yields:
        The list the texts are appended to (at most ``MAX_WARNING_TEXTS``).
    """
    texts: list[str] = []

    def handler(text: str) -> None:
        if len(texts) < MAX_WARNING_TEXTS:
            texts.append(text.strip())
        logger.debug("MuJoCo: %s", text.strip())

    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(handler)
    try:
        yield texts
    finally:
        mujoco.set_mju_user_warning(previous)


class PhysicsWatch:
    """Turns a MuJoCo warning or a non-finite tip into :class:`SimulationError`, checked once a tick.

    MuJoCo answers a NaN, infinite or huge position, speed or acceleration
    (``mjWARN_BADQPOS``, ``mjWARN_BADQVEL``, ``mjWARN_BADQACC``: "the simulation
    is unstable") by resetting the whole state to the model's defaults and
    carrying on, silently to a caller that only reads the state. It does count
    each warning in ``data.warning``, reset or not; this watch reads those
    counters (a live view: one ``any()`` a tick) so that no warning, and no
    reset, goes unnoticed. Every MuJoCo warning voids a run here (bad control,
    full constraint or contact buffers, singular inertia as well).

    Args:
        data: The run's data.
        dt: Control period [s], to say when it happened.
        texts: MuJoCo's warning texts, from :func:`capture_mujoco_warnings`.
    """

    def __init__(self, data: mujoco.MjData, dt: float, texts: list[str] | None = None) -> None:
        self._counts = data.warning.number  # a live view of MuJoCo's counters, (mjNWARNING,)
        self._dt = dt
        self._texts = texts if texts is not None else []

    def check(self, error_m: float, tick: int) -> None:
        """Raises if MuJoCo has warned or the tip error is not finite.

        Args:
            error_m: This tick's tip error [m] (NaN when the state is).
            tick: The tick index, to say when it happened.

        Raises:
            SimulationError: Naming the warning (or the non-finite state) and the time.
        """
        if self._counts.any() or not math.isfinite(error_m):
            self._fail(error_m, tick)

    def _fail(self, error_m: float, tick: int) -> None:
        t = tick * self._dt
        warned = [mujoco.mjtWarning(int(i)) for i in np.flatnonzero(self._counts)]
        if not warned:
            raise SimulationError(
                f"non-finite state at t = {t:.4f} s (tip error {error_m}): the physics diverged; the run is void"
            )
        names = ", ".join(w.name for w in warned)
        reset = " and MuJoCo reset the state" if any(w in _RESETTING_WARNINGS for w in warned) else ""
        said = f" ('{self._texts[0]}')" if self._texts else ""
        raise SimulationError(
            f"MuJoCo warning {names}{said} by t = {t:.4f} s: the physics diverged{reset}; the run is void "
            "(a smaller force, or a smaller physics step, may keep it stable)"
        )
