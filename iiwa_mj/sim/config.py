"""A run's inputs, ``RunConfig``, every field checked once, before any work."""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any

import numpy as np

from iiwa_mj.arm.limits import GOAL_REACH_FACTOR, ArmLimits, check_limits_within
from iiwa_mj.arm.loader import arm_limits, compile_arm
from iiwa_mj.arm.model import ArmModel
from iiwa_mj.arm.obstacles import Obstacle, parse_obstacles
from iiwa_mj.arm.spec import BUILTIN_ARM, ArmSpec, check_tip_offset
from iiwa_mj.control.collision.guard import DEFAULT_DETECT_M, DEFAULT_SAFETY_M
from iiwa_mj.control.controller import COMMAND_LAWS
from iiwa_mj.control.fixture import (
    DEFAULT_GRID,
    DEFAULT_RADIUS_M,
    SphereFixture,
    check_fixture_parameters,
    sphere_fixture,
)
from iiwa_mj.control.orientation import (
    DEFAULT_ORIENTATION_TOLERANCE_DEG,
    OrientationGoal,
    check_axis,
    check_quaternion,
    check_tolerance_deg,
)
from iiwa_mj.control.weights import DEFAULT_DAMPING, DEFAULT_GAIN_PER_S, DEFAULT_MAX_TIP_SPEED, ObjectiveWeights
from iiwa_mj.errors import InvalidInputError
from iiwa_mj.sim.goals import GoalSource, TrajectoryGoal
from iiwa_mj.sim.physics import PHYSICS_RATE_HZ
from iiwa_mj.sim.trajectory import Trajectory, TrajectorySpec
from iiwa_mj.validation import finite_number, finite_tuple, whole_number, within_limits

MIN_RATE_HZ, MAX_RATE_HZ = 100, 2000
DEFAULT_RATE_HZ = 500
DEFAULT_TOLERANCE_M = 1e-4
MIN_TOLERANCE_M, MAX_TOLERANCE_M = 1e-6, 0.1
"""Accepted convergence radii [m]: from 1 um (what the servos and OSQP's
tolerance can still resolve) to 10 cm."""
DEFAULT_MAX_TIME_S = 10.0
MAX_TIME_S = 120.0
DEFAULT_TRACK_FROM_S = 0.5
"""When the tracking figures of a moving goal start [s]: after the start's transient."""
MAX_TRAJECTORY_S = 600.0
"""The longest trajectory a run takes [s]."""
"""Longest accepted run [s]: a run that keeps every tick holds about 0.65 kB
a tick (160 MB for 120 s at 2 kHz); longer studies keep every k-th tick or
none (``record_every``), or loop over ``ClosedLoop`` themselves, as
``iiwa_mj.sim.soak`` does."""
MAX_NOISE_M = 0.01
"""Largest accepted measurement noise [m] (1 cm standard deviation)."""

MAX_SAFETY_DISTANCE_M = 0.1
"""Largest accepted safety distance ``d_s`` [m]."""

MAX_DETECT_DISTANCE_M = 0.5
"""Largest accepted detection distance ``d_i`` [m]."""

MAX_RECORD_EVERY = 1_000_000
"""Largest accepted ``record_every``."""


def accepted_rates() -> list[int]:
    """Control rates [Hz] that divide their physics rate evenly, from 100 to 2000 Hz."""
    slow = [r for r in range(MIN_RATE_HZ, PHYSICS_RATE_HZ + 1) if PHYSICS_RATE_HZ % r == 0]
    return slow + [MAX_RATE_HZ]


ORIENTATION_FIELDS = ("goal_quat", "goal_axis", "orientation_tolerance_deg")
"""The fields of a goal orientation: left out of :meth:`RunConfig.to_dict` for a position goal."""

FIXTURE_KINDS = ("none", "sphere")
"""Accepted values of ``RunConfig.fixture``."""

DEFAULT_FIXTURE = "sphere"


@dataclasses.dataclass(frozen=True)
class Push:
    """A force on the control site's body (the iiwa's link7), at its centre of mass, for a while.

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
        goal: Tip goal in the world [m], 3 numbers; with a trajectory, its
            first point (set from it when None).
        r: Axis weight [m^2/rad^2] (0: position only).
        rate_hz: Control rate [Hz]; one of :func:`accepted_rates`.
        tip_offset: Tool tip in the control site's frame (the iiwa's flange)
            [m]; None: the arm's default (0, 0, 0.1 for the iiwa 14).
        q0: Start pose [rad], n numbers inside the joint limits; None: the
            arm's start pose (the report's q0 for the iiwa 14).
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
        q_lower: Software joint lower limits [rad], n numbers inside the
            arm's ranges, or None for the arm's (Table 1 for the iiwa 14).
        q_upper: Software joint upper limits [rad], likewise.
        arm: The arm to drive (:class:`~iiwa_mj.arm.spec.ArmSpec`); the
            built-in iiwa 14 by default.
        record_every: Which ticks the record keeps: 1 every tick, k every
            k-th, 0 none (summary only); the summary covers every tick.
        command_law: 'integrated' (``q_cmd += dq``) or 'measured'.
        collisions: Keep the floor, the arm's own links and the obstacles
            apart (:mod:`iiwa_mj.control.collision`); on by default, False for
            studies of the bare controller (obstacles then collide in the
            physics alone).
        obstacles: Spheres and boxes added to the scene
            (:class:`~iiwa_mj.arm.obstacles.Obstacle`).
        safety_distance_m: ``d_s``, the distance every pair is kept at [m].
        detect_distance_m: ``d_i``, the distance at which a pair's row acts [m].
        trajectory: A goal that moves along a trajectory known ahead
            (:class:`~iiwa_mj.sim.trajectory.TrajectorySpec`: waypoints or a
            named path), or None for a fixed goal. ``max_time_s`` then counts
            from the trajectory's end.
        track_from_s: When the tracking figures of a moving goal start [s].
        realtime: Pace the ticks to the wall clock (:mod:`iiwa_mj.sim.realtime`);
            the motion is the same, the summary adds its ``realtime`` figures.
        goal_quat: The tip frame's goal orientation in the world, a quaternion
            ``(w, x, y, z)`` (MuJoCo's order; normalised here), or None.
        goal_axis: The goal direction of the tool axis (the tip frame's z) in
            the world, roll free (normalised here), or None. Not with ``goal_quat``.
        orientation_tolerance_deg: The orientation's convergence tolerance [deg].

    Every field is checked here, so that bad input fails before any work,
    naming the field and its accepted values:

    ===============  ==========================================================
    goal             3 finite numbers [m] within 10 times the arm's reach of
                     its shoulder (``limits.GOAL_REACH_FACTOR``)
    r                [0, 100] m^2/rad^2 (``control.weights.MAX_R``)
    rate_hz          one of :func:`accepted_rates` (100 ... 2000 Hz, dividing
                     the physics rate)
    tip_offset       3 finite numbers [m], at most 0.5 m from the site
    q0               n finite numbers [rad] inside the joint limits
    max_time_s       at least one tick, at most ``MAX_TIME_S`` (120 s)
    tolerance_m      [1e-6, 0.1] m
    gain_per_s       (0, rate_hz] 1/s (the per-tick gain in (0, 1])
    damping          [0, 1e-2] m^2/rad^2 (``control.weights.MAX_DAMPING``)
    max_tip_speed    > 0 m/s
    fixture          'sphere' or 'none'
    fixture_radius   [1e-4, 0.1] m (checked even when the fixture is off)
    fixture_grid     N M with 2 <= N <= 32, 3 <= M <= 32
    noise_m          [0, 0.01] m
    push             a :class:`Push` starting before ``max_time_s``, or None
    seed             a whole number >= 0
    q_lower/q_upper  n finite numbers [rad] each, lower below upper, inside
                     the arm's ranges
    arm              an :class:`~iiwa_mj.arm.spec.ArmSpec` that loads
    record_every     a whole number in [0, 1e6]
    command_law      'integrated' or 'measured'
    collisions       True or False
    obstacles        at most 16 :class:`~iiwa_mj.arm.obstacles.Obstacle` (or their
                     command-line words, or dicts)
    safety_distance  [0, 0.1] m
    detect_distance  (safety_distance_m, 0.5] m
    trajectory       a :class:`~iiwa_mj.sim.trajectory.TrajectorySpec` (or its
                     dict) of at most ``MAX_TRAJECTORY_S`` (600 s), every
                     point within the goal's distance of the shoulder
    track_from_s     [0, ``MAX_TRAJECTORY_S``] s
    realtime         True or False
    goal_quat        4 finite numbers W X Y Z, not zero, or None
    goal_axis        3 finite numbers, not zero, or None; not with goal_quat
    orientation_tol  (0, 10] deg
    ===============  ==========================================================

    Raises:
        InvalidInputError: Naming the first field that is wrong and what it accepts.
    """

    goal: tuple[float, ...] | None = None
    r: float = 0.0
    rate_hz: int = DEFAULT_RATE_HZ
    tip_offset: tuple[float, ...] | None = None
    q0: tuple[float, ...] | None = None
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
    arm: ArmSpec = BUILTIN_ARM
    record_every: int = 1
    command_law: str = "integrated"
    collisions: bool = True
    obstacles: tuple[Obstacle, ...] = ()
    safety_distance_m: float = DEFAULT_SAFETY_M
    detect_distance_m: float = DEFAULT_DETECT_M
    trajectory: TrajectorySpec | None = None
    track_from_s: float = DEFAULT_TRACK_FROM_S
    realtime: bool = False
    goal_quat: tuple[float, ...] | None = None
    goal_axis: tuple[float, ...] | None = None
    orientation_tolerance_deg: float = DEFAULT_ORIENTATION_TOLERANCE_DEG

    def __post_init__(self) -> None:
        self._check_orientation()
        limits = self._check_arm_and_goal()
        self._check_time()
        self._check_options()
        self._check_gain_and_push()
        self._check_limits(limits.joint_names, np.array(limits.q_lower), np.array(limits.q_upper))
        self._check_collisions()

    def _set(self, field: str, value: object) -> None:
        """Sets a field of this frozen config to its checked, normalised value."""
        object.__setattr__(self, field, value)

    def _check_orientation(self) -> None:
        """The goal orientation: a quaternion or a tool axis (not both), normalised; the tolerance."""
        if self.goal_quat is not None and self.goal_axis is not None:
            raise InvalidInputError(
                "goal_axis",
                "given with goal_quat; accepted: one of goal_quat (the full pose) or goal_axis (the tool axis, "
                "roll free), or neither (a position goal)",
            )
        if self.goal_quat is not None:
            self._set("goal_quat", check_quaternion(self.goal_quat, "goal_quat"))
        if self.goal_axis is not None:
            self._set("goal_axis", check_axis(self.goal_axis, "goal_axis"))
        self._set("orientation_tolerance_deg", check_tolerance_deg(self.orientation_tolerance_deg))
        if self.has_orientation and self.r != 0:
            raise InvalidInputError(
                "r",
                f"{self.r!r} with a goal orientation; accepted: 0 (the orientation's stage 2 takes the axis "
                "term's place: --goal-axis holds the tool axis where you want it)",
            )

    @property
    def has_orientation(self) -> bool:
        """Whether the goal carries an orientation (``goal_quat`` or ``goal_axis``)."""
        return self.goal_quat is not None or self.goal_axis is not None

    def orientation_goal(self) -> OrientationGoal | None:
        """The goal orientation (:class:`~iiwa_mj.control.orientation.OrientationGoal`), or None for a position goal."""
        if self.goal_quat is not None:
            return OrientationGoal.pose(self.goal_quat)
        if self.goal_axis is not None:
            return OrientationGoal.tool_axis(self.goal_axis)
        return None

    def _check_arm_and_goal(self) -> ArmLimits:
        """The goal, the arm, the tip and the start pose; returns what the arm's limits are."""
        trajectory = self.trajectory
        if isinstance(trajectory, dict):
            trajectory = TrajectorySpec.from_dict(trajectory)
            self._set("trajectory", trajectory)
        if trajectory is not None:
            if not isinstance(trajectory, TrajectorySpec):
                raise InvalidInputError("trajectory", f"expected a TrajectorySpec or None, got {trajectory!r}")
            start = tuple(trajectory.trajectory().start.tolist())
            if self.goal is None:
                self._set("goal", start)
            elif not np.allclose(finite_tuple(self.goal, "goal", 3, "m"), start, rtol=0.0, atol=1e-9):
                raise InvalidInputError(
                    "goal",
                    f"{list(self.goal)} with a trajectory that starts at {[round(x, 6) for x in start]}; "
                    "accepted: no goal (the trajectory's first point is the goal), or that point",
                )
        elif self.goal is None:
            raise InvalidInputError("goal", "missing; accepted: 3 finite numbers [m], or a trajectory")
        self._set("goal", finite_tuple(self.goal, "goal", 3, "m"))
        if not isinstance(self.arm, ArmSpec):
            raise InvalidInputError("arm", f"expected an ArmSpec, got {self.arm!r}")
        limits = arm_limits(self.arm)  # loads a model file once; bad model input fails here
        if self.tip_offset is None:
            self._set("tip_offset", self.arm.default_tip_offset())  # the spec checked its own
        else:
            self._set("tip_offset", tuple(float(x) for x in check_tip_offset(self.tip_offset)))
        farthest = limits.farthest_goal_m(self.tip_offset)
        if trajectory is not None:  # its own points first: the goal is one of them
            self._check_trajectory(trajectory, limits, farthest)
        distance = math.dist(self.goal, limits.shoulder)  # scaled: no overflow for huge goals
        if not distance <= farthest:  # also catches a distance that overflows to inf
            raise InvalidInputError(
                "goal",
                f"{list(self.goal)} is {distance:.3g} m from the arm's shoulder, over {GOAL_REACH_FACTOR:g} times its "
                f"reach; accepted: 3 finite numbers [m] within {farthest:.4g} m of the shoulder "
                f"{[round(x, 4) for x in limits.shoulder]} (a goal merely out of reach runs and ends 'unreachable')",
            )
        # The run's start: its own q0, or the arm's (a model file's keyframe is checked nowhere before).
        n = len(limits.joint_names)
        self._set("q0", finite_tuple(limits.q_start if self.q0 is None else self.q0, "q0", n, "rad"))
        return limits

    def _check_trajectory(self, spec: TrajectorySpec, limits: ArmLimits, farthest: float) -> None:
        """Its length, and every point within the goal's distance of the shoulder (a file in mm, say)."""
        trajectory = spec.trajectory()
        if trajectory.duration_s > MAX_TRAJECTORY_S:
            raise InvalidInputError(
                "waypoints" if spec.kind == "waypoints" else "path",
                f"{trajectory.duration_s:.4g} s long; accepted: at most {MAX_TRAJECTORY_S:g} s",
            )
        points = np.asarray(spec.points) if spec.kind == "waypoints" else _path_points(trajectory)
        far = np.flatnonzero(np.linalg.norm(points - np.asarray(limits.shoulder), axis=1) > farthest)
        if far.size:
            i = int(far[0])
            where = f"waypoint {i + 1}" if spec.kind == "waypoints" else f"the {spec.kind}"
            if spec.file is not None:
                where = f"{spec.file}, {where}" + (f" (line {spec.lines[i]})" if i < len(spec.lines) else "")
            raise InvalidInputError(
                "waypoints" if spec.kind == "waypoints" else "path",
                f"{where}: {np.round(points[i], 4).tolist()} is over {GOAL_REACH_FACTOR:g} times the arm's reach "
                f"from its shoulder; accepted: points within {farthest:.4g} m of it (metres, not millimetres)",
            )
        if spec.kind == "waypoints":  # between the waypoints too: nearly equal times make a wild interpolant
            times = np.asarray(spec.times)
            between = _samples(
                trajectory,
                np.concatenate(
                    [
                        0.25 * times[1:] + 0.75 * times[:-1],
                        0.5 * (times[1:] + times[:-1]),
                        0.75 * times[1:] + 0.25 * times[:-1],
                    ]
                ),
            )
            if not np.all(np.isfinite(between)) or np.any(
                np.linalg.norm(between - np.asarray(limits.shoulder), axis=1) > farthest
            ):
                where = spec.file if spec.file is not None else "waypoints"
                raise InvalidInputError(
                    "waypoints",
                    f"{where}: the curve through the waypoints leaves {farthest:.4g} m of the arm's shoulder "
                    "between them (waypoints too close in time for the distance between them); accepted: times "
                    "and points the goal can move between",
                )

    def goal_source(self) -> GoalSource:
        """The run's goal source: its trajectory's, or the fixed goal."""
        if self.trajectory is not None:
            return TrajectoryGoal(self.trajectory.trajectory())
        return GoalSource(self.goal)

    def _check_time(self) -> None:
        """The control rate and the time limit: at least one tick."""
        rate = check_rate(self.rate_hz)
        self._set("rate_hz", rate)
        max_time = finite_number(self.max_time_s, "max_time_s", minimum=0.0, strict=True, maximum=MAX_TIME_S, unit="s")
        if round(max_time * rate) < 1:
            raise InvalidInputError(
                "max_time_s",
                f"{max_time:g} s is less than one tick at {rate} Hz; accepted: [{1 / rate:g}, {MAX_TIME_S:g}] s",
            )
        self._set("max_time_s", max_time)

    def _check_options(self) -> None:
        """Tolerance, noise, seed, record policy, command law and the fixture."""
        self._set(
            "tolerance_m",
            finite_number(self.tolerance_m, "tolerance_m", minimum=MIN_TOLERANCE_M, maximum=MAX_TOLERANCE_M, unit="m"),
        )
        self._set("noise_m", finite_number(self.noise_m, "noise_m", minimum=0.0, maximum=MAX_NOISE_M, unit="m"))
        self._set("seed", whole_number(self.seed, "seed", minimum=0))
        self._set("record_every", whole_number(self.record_every, "record_every", minimum=0, maximum=MAX_RECORD_EVERY))
        if self.command_law not in COMMAND_LAWS:
            raise InvalidInputError(
                "command_law", f"{self.command_law!r}; accepted: {' or '.join(map(repr, COMMAND_LAWS))}"
            )
        if not isinstance(self.fixture, str) or self.fixture not in FIXTURE_KINDS:
            raise InvalidInputError(
                "fixture", f"{self.fixture!r} is not a fixture kind; accepted: {' or '.join(map(repr, FIXTURE_KINDS))}"
            )
        self._set(
            "track_from_s",
            finite_number(self.track_from_s, "track_from_s", minimum=0.0, maximum=MAX_TRAJECTORY_S, unit="s"),
        )
        radius, grid = check_fixture_parameters(self.fixture_radius, self.fixture_grid)
        self._set("fixture_radius", radius)
        self._set("fixture_grid", grid)

    def _check_gain_and_push(self) -> None:
        """The objective weights (at most the whole error in one tick) and the push (before the time limit)."""
        weights = self.weights()  # r, gain, damping, tip speed: named ranges
        if weights.gain_per_s * self.dt > 1.0:
            raise InvalidInputError(
                "gain_per_s",
                f"{weights.gain_per_s:g} /s asks for more than the whole error in one tick at {self.rate_hz} Hz; "
                f"accepted: (0, {self.rate_hz}] /s",
            )
        if self.push is not None:
            if not isinstance(self.push, Push):
                raise InvalidInputError("push", f"expected a Push or None, got {self.push!r}")
            if self.push.start_s >= self.max_time_s:
                raise InvalidInputError(
                    "push.start_s",
                    f"{self.push.start_s:g} s is not before the time limit {self.max_time_s:g} s; "
                    f"accepted: [0, {self.max_time_s:g}) s",
                )

    def _check_collisions(self) -> None:
        """The collision switch, the obstacles and the two distances, ``d_s < d_i``."""
        if not isinstance(self.collisions, bool):
            raise InvalidInputError("collisions", f"{self.collisions!r}; accepted: True or False")
        if not isinstance(self.realtime, bool):
            raise InvalidInputError("realtime", f"{self.realtime!r}; accepted: True or False")
        self._set("obstacles", parse_obstacles(self.obstacles))
        safety = finite_number(
            self.safety_distance_m, "safety_distance_m", minimum=0.0, maximum=MAX_SAFETY_DISTANCE_M, unit="m"
        )
        self._set("safety_distance_m", safety)
        detect = finite_number(
            self.detect_distance_m,
            "detect_distance_m",
            minimum=safety,
            strict=True,
            maximum=MAX_DETECT_DISTANCE_M,
            unit="m",
        )
        self._set("detect_distance_m", detect)

    def load_arm(self) -> ArmModel:
        """Loads this run's arm: its spec, tip offset and obstacles (all checked here already).

        Raises:
            InvalidInputError: Never for this config's own values; as
                :func:`~iiwa_mj.arm.loader.compile_arm` if the model file
                changed since the config was made.
        """
        return compile_arm(self.arm, np.asarray(self.tip_offset, dtype=float), self.obstacles)

    def _check_limits(self, names: tuple[str, ...], model_lower: np.ndarray, model_upper: np.ndarray) -> None:
        if self.q_lower is not None or self.q_upper is not None:
            lower, upper = check_limits_within(
                model_lower if self.q_lower is None else self.q_lower,
                model_upper if self.q_upper is None else self.q_upper,
                model_lower,
                model_upper,
                names,
            )
            self._set("q_lower", None if self.q_lower is None else tuple(lower.tolist()))
            self._set("q_upper", None if self.q_upper is None else tuple(upper.tolist()))
        else:
            lower, upper = model_lower, model_upper
        within_limits(np.asarray(self.q0), lower, upper, names=names)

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
        out = {name: _builtins(value) for name, value in dataclasses.asdict(self).items()}
        out["arm"] = self.arm.to_dict()
        out["obstacles"] = [o.to_dict() for o in self.obstacles]
        out["trajectory"] = None if self.trajectory is None else self.trajectory.to_dict()
        if not self.has_orientation:  # a position goal's config reads as it always has
            for key in ORIENTATION_FIELDS:
                del out[key]
        return out

    @classmethod
    def from_dict(cls, values: dict[str, object]) -> RunConfig:
        """The inverse of :meth:`to_dict` (a saved run's ``config``); keys it does not know are ignored.

        Raises:
            InvalidInputError: As the constructor.
        """
        known = {f.name for f in dataclasses.fields(cls)}
        # Read JSON: whatever its values are, the constructor checks them.
        fields: dict[str, Any] = {k: v for k, v in values.items() if k in known}
        for key, value in list(fields.items()):
            if isinstance(value, list) and key != "obstacles":
                fields[key] = tuple(value)
        if isinstance(fields.get("arm"), dict):
            fields["arm"] = ArmSpec.from_dict(fields["arm"])
        if isinstance(fields.get("push"), dict):
            push = fields["push"]
            fields["push"] = Push(tuple(push["force"]), push["start_s"], push["duration_s"])
        if "fixture_grid" in fields:
            fields["fixture_grid"] = tuple(fields["fixture_grid"])
        return cls(**fields)


def _path_points(trajectory: Trajectory, samples: int = 64) -> np.ndarray:
    """A trajectory's points at ``samples`` times from its start to its end, to find one beyond reach."""
    return _samples(trajectory, np.linspace(0.0, trajectory.duration_s, samples))


def _samples(trajectory: Trajectory, times: np.ndarray) -> np.ndarray:
    """A trajectory's points at ``times`` [s], (len(times), 3)."""
    p, v, a = np.zeros(3), np.zeros(3), np.zeros(3)
    points = []
    for s in times:
        trajectory.sample(float(s), p, v, a)
        points.append(p.copy())
    return np.array(points)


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
