"""The soak: the closed loop for many ticks with the goal moving, every tick checked, memory flat.

:func:`soak` runs :class:`~iiwa_mj.sim.loop.ClosedLoop` (the loop a run uses)
with an observer of its own instead of a record; every ``goal_period_s`` the
goal jumps to a new random point (:class:`~iiwa_mj.sim.goals.SteppedGoal`,
fixed seed). :class:`SoakChecks` counts limit and fixture violations and holds,
bins the controller's tick time, and samples memory; :class:`SoakReport` is
what it found. ``scripts/studies/soak.py`` is its command line; see
docs/errors.md ("The soak") for what it checks and what it found.
"""

from __future__ import annotations

import dataclasses
import gc
import math
import time
from pathlib import Path

import numpy as np

from iiwa_mj.arm.loader import load_model
from iiwa_mj.control.fixture import CAPTURE_RADIUS_M
from iiwa_mj.control.solution import Solution, TickStatus, hold_reason
from iiwa_mj.sim.config import RunConfig
from iiwa_mj.sim.goals import SteppedGoal
from iiwa_mj.sim.loop import ClosedLoop
from iiwa_mj.sim.scenarios import CLOSE_GOAL
from iiwa_mj.validation import finite_number, whole_number

DEFAULT_TICKS = 1_000_000
DEFAULT_RATE_HZ = 1000
DEFAULT_GOAL_PERIOD_S = 5.0
STEP_TOLERANCE_RAD = 1e-9
"""A step may exceed ``qdot_max dt`` by rounding only."""

GOAL_REGION = {"x": (-0.75, 0.15), "y": (-0.5, 0.5), "z": (0.15, 0.75)}
"""Where the random goals are drawn [m]: in front of the start pose's tip
(-0.4, 0, 0.554), where both of the report's goals lie, above the floor."""
GOAL_SHOULDER_DISTANCE_M = (0.3, 0.8)
"""...and this far from the shoulder [m], well inside the 1.046 m reach."""

HISTOGRAM_US = 20_000
"""Tick times are binned per microsecond up to this (longer ones in the last bin; the worst is kept exactly)."""


@dataclasses.dataclass(frozen=True)
class SoakReport:
    """What a soak found.

    Attributes:
        ticks: Control ticks run.
        rate_hz: Control rate [Hz].
        sim_time_s: Simulated time [s].
        goals: Goals driven to (including the first).
        goals_captured: Goals whose 3 mm sphere the true tip entered.
        uncaptured_error_median_m: Median, over the goals never captured, of
            the tip error when the goal moved on [m] (0 if all were captured).
        uncaptured_error_max_m: Largest such error [m].
        limit_violations: Ticks whose command left the joint limits, broke a
            speed limit by more than 1e-9 rad or was not finite.
        fixture_violation_ticks: Ticks after capture with the true tip beyond 3 mm.
        fixture_violation_goals: Goals with at least one such tick.
        worst_error_after_capture_m: Largest true tip error after capture, over all goals [m].
        holds: Ticks whose answer was refused (command held).
        holds_by_reason: ``holds`` by reason.
        rss_start_kib: Resident set after the first goal [KiB].
        rss_end_kib: Resident set at the end [KiB].
        rss_growth_kib: ``rss_end_kib - rss_start_kib``.
        objects_start: Live Python objects (``gc``) after the first goal.
        objects_end: Live Python objects at the end.
        tick_p50_us: Median tick time [us].
        tick_p999_us: 99.9th percentile tick time [us].
        tick_worst_us: Worst tick time [us].
        worst_tick: Index of the worst tick.
        wall_s: Wall-clock time of the loop [s].
    """

    ticks: int
    rate_hz: int
    sim_time_s: float
    goals: int
    goals_captured: int
    uncaptured_error_median_m: float
    uncaptured_error_max_m: float
    limit_violations: int
    fixture_violation_ticks: int
    fixture_violation_goals: int
    worst_error_after_capture_m: float
    holds: int
    holds_by_reason: dict[str, int]
    rss_start_kib: int
    rss_end_kib: int
    rss_growth_kib: int
    objects_start: int
    objects_end: int
    tick_p50_us: float
    tick_p999_us: float
    tick_worst_us: float
    worst_tick: int
    wall_s: float

    def lines(self) -> list[str]:
        """The report as aligned ``name  value`` lines."""
        rows = [
            ("ticks", f"{self.ticks} at {self.rate_hz} Hz"),
            ("simulated time", f"{self.sim_time_s:.1f} s"),
            ("goals", f"{self.goals} ({self.goals_captured} captured within 3 mm)"),
            (
                "goals not captured",
                f"{self.goals - self.goals_captured}: tip left {self.uncaptured_error_median_m * 1e3:.1f} mm "
                f"(median), {self.uncaptured_error_max_m * 1e3:.1f} mm (worst) away when the goal moved",
            ),
            ("limit violations", str(self.limit_violations)),
            ("fixture violations", f"{self.fixture_violation_ticks} ticks in {self.fixture_violation_goals} goals"),
            ("worst error after capture", f"{self.worst_error_after_capture_m * 1e3:.5f} mm"),
            ("holds", f"{self.holds} {self.holds_by_reason if self.holds else ''}".strip()),
            ("resident memory", f"{self.rss_start_kib} -> {self.rss_end_kib} KiB ({self.rss_growth_kib:+d} KiB)"),
            ("live Python objects", f"{self.objects_start} -> {self.objects_end}"),
            (
                "tick time",
                f"median {self.tick_p50_us:.1f} us, 99.9 % {self.tick_p999_us:.1f} us, "
                f"worst {self.tick_worst_us:.1f} us (tick {self.worst_tick})",
            ),
            ("wall time", f"{self.wall_s:.1f} s"),
        ]
        width = max(len(k) for k, _ in rows)
        return [f"{k:<{width}}  {v}" for k, v in rows]


def resident_kib(pid: int | str = "self") -> int:
    """A process's resident set size [KiB] (``VmRSS``; this one's by default), or -1 where it or /proc is gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        pass
    return -1


def random_goal(rng: np.random.Generator, shoulder: np.ndarray) -> np.ndarray:
    """A goal [m] in ``GOAL_REGION`` within ``GOAL_SHOULDER_DISTANCE_M`` of the shoulder (rejection sampling).

    Args:
        rng: The goals' random stream.
        shoulder: The arm's shoulder in the world [m].

    Returns:
        The goal, shape (3,).
    """
    low = np.array([GOAL_REGION[a][0] for a in "xyz"])
    high = np.array([GOAL_REGION[a][1] for a in "xyz"])
    while True:
        goal = rng.uniform(low, high)
        if GOAL_SHOULDER_DISTANCE_M[0] <= np.linalg.norm(goal - shoulder) <= GOAL_SHOULDER_DISTANCE_M[1]:
            return goal


def _percentile_us(histogram: np.ndarray, fraction: float) -> float:
    cumulative = np.cumsum(histogram)
    return float(np.searchsorted(cumulative, fraction * cumulative[-1]))


class SoakChecks:
    """The soak's observer: checks every tick as it happens.

    Counts limit violations (a command outside the joint limits, a step over
    ``qdot_max dt + STEP_TOLERANCE_RAD``, a non-finite command), fixture
    violations (after the true tip first came within 3 mm of the current goal,
    a tick farther than 3 mm), holds by reason, and bins the controller's tick
    time (sensor read, QP build, solve and command, from the phase clock).

    Args:
        period_ticks: Ticks between goal moves.
    """

    def __init__(self, period_ticks: int) -> None:
        self._period = period_ticks
        self._stamps: list[int] = []
        self.histogram = np.zeros(HISTOGRAM_US + 1, dtype=np.int64)
        self.limit_violations = self.fixture_ticks = self.holds = 0
        self.goals, self.goals_captured = 1, 0
        self.violated_goals: set[int] = set()
        self.uncaptured: list[float] = []
        self.holds_by_reason: dict[str, int] = {}
        self.captured = False
        self.worst_after = 0.0
        self.worst_ns, self.worst_tick = 0, -1
        self.rss_start = self.objects_start = -1
        self._error = math.inf
        self.wall_s = 0.0

    def start(self, loop: ClosedLoop) -> None:
        """Reads the limits and the command array once; starts the wall clock."""
        controller = loop.controller
        if controller is None:  # the loop sets its controller up before it starts its observers
            raise RuntimeError("the soak's checks started before the loop's controller")
        arm = loop.arm
        self._lower, self._upper = arm.q_lower, arm.q_upper
        self._step_limit = arm.qdot_max * loop.dt + STEP_TOLERANCE_RAD
        self._q_cmd = controller.q_cmd
        self._stamps = loop.stamps
        gc.collect()
        self._wall_start = time.perf_counter()

    def tick(self, loop: ClosedLoop, k: int, solution: Solution) -> None:
        """Checks tick ``k``'s command, hold, tip error and time."""
        if k and k % self._period == 0:  # the goal moved this tick
            if k == self._period:  # the first goal's allocations are done: the baseline
                gc.collect()
                self.rss_start, self.objects_start = resident_kib(), len(gc.get_objects())
            if not self.captured:
                self.uncaptured.append(self._error)
            self.goals += 1
            self.captured = False
        s = self._stamps
        # The controller's tick (the loop's phase stamps): the sensor read (0 to 2) and the QP build, solve and
        # command (3 to 6), not the loop's own checks between them.
        elapsed = int((s[2] - s[0]) + (s[6] - s[3]))
        self.histogram[min(elapsed // 1000, HISTOGRAM_US)] += 1
        if elapsed > self.worst_ns:
            self.worst_ns, self.worst_tick = elapsed, k
        q_cmd = self._q_cmd
        if (
            not np.all(np.isfinite(q_cmd))
            or (q_cmd < self._lower).any()
            or (q_cmd > self._upper).any()
            or (np.abs(solution.dq) > self._step_limit).any()
        ):
            self.limit_violations += 1
        if solution.status != TickStatus.SOLVED:
            self.holds += 1
            reason = hold_reason(solution.status, solution.osqp_code)
            self.holds_by_reason[reason] = self.holds_by_reason.get(reason, 0) + 1
        # The error measured this tick is the one the step just answered.
        error = self._error = loop.error
        if self.captured:
            self.worst_after = max(self.worst_after, error)
            if error > CAPTURE_RADIUS_M:
                self.fixture_ticks += 1
                self.violated_goals.add(self.goals)
        elif error <= CAPTURE_RADIUS_M:
            self.captured = True
            self.goals_captured += 1
            self.worst_after = max(self.worst_after, error)

    def finish(self, loop: ClosedLoop) -> None:
        """Stops the wall clock; a last goal never captured counts as such."""
        self.wall_s = time.perf_counter() - self._wall_start
        if not self.captured:
            self.uncaptured.append(self._error)


def soak(
    ticks: int = DEFAULT_TICKS,
    rate_hz: int = DEFAULT_RATE_HZ,
    goal_period_s: float = DEFAULT_GOAL_PERIOD_S,
    seed: int = 0,
    r: float = 0.0,
    fixture: str = "sphere",
    collisions: bool = True,
) -> SoakReport:
    """Runs the soak on the package's closed loop (the built-in iiwa) and returns what it found.

    Args:
        ticks: Control ticks to run (>= 1).
        rate_hz: Control rate [Hz], one of ``accepted_rates()``.
        goal_period_s: The goal moves this often [s] (> 0).
        seed: Seed of the goals.
        r: Axis weight.
        fixture: 'sphere' or 'none'.
        collisions: With the collision rows (on, as in a run; False: the bare controller).

    Returns:
        The report.

    Raises:
        InvalidInputError: If an input is out of range.
        SimulationError: If the physics diverged.
    """
    ticks = whole_number(ticks, "ticks", minimum=1)
    goal_period_s = finite_number(goal_period_s, "goal_period_s", minimum=0.0, strict=True, unit="s")
    config = RunConfig(goal=CLOSE_GOAL, r=r, rate_hz=rate_hz, fixture=fixture, collisions=collisions)
    arm = load_model()
    period_ticks = max(1, int(round(goal_period_s * config.rate_hz)))
    rng = np.random.default_rng(seed)
    goal = SteppedGoal(random_goal(rng, arm.shoulder), lambda: random_goal(rng, arm.shoulder), period_ticks)
    checks = SoakChecks(period_ticks)
    loop = ClosedLoop(config, arm, goal, (checks,), stop=False, ticks=ticks)
    loop.run()
    gc.collect()
    rss_end, objects_end = resident_kib(), len(gc.get_objects())
    rss_start, objects_start = checks.rss_start, checks.objects_start
    if rss_start < 0:  # shorter than one goal period: the baseline is the end
        rss_start, objects_start = rss_end, objects_end
    uncaptured = checks.uncaptured
    return SoakReport(
        ticks=ticks,
        rate_hz=config.rate_hz,
        sim_time_s=float(loop.data.time),
        goals=checks.goals,
        goals_captured=checks.goals_captured,
        uncaptured_error_median_m=float(np.median(uncaptured)) if uncaptured else 0.0,
        uncaptured_error_max_m=max(uncaptured, default=0.0),
        limit_violations=checks.limit_violations,
        fixture_violation_ticks=checks.fixture_ticks,
        fixture_violation_goals=len(checks.violated_goals),
        worst_error_after_capture_m=checks.worst_after,
        holds=checks.holds,
        holds_by_reason=dict(sorted(checks.holds_by_reason.items())),
        rss_start_kib=rss_start,
        rss_end_kib=rss_end,
        rss_growth_kib=rss_end - rss_start,
        objects_start=objects_start,
        objects_end=objects_end,
        tick_p50_us=_percentile_us(checks.histogram, 0.5),
        tick_p999_us=_percentile_us(checks.histogram, 0.999),
        tick_worst_us=checks.worst_ns / 1e3,
        worst_tick=checks.worst_tick,
        wall_s=checks.wall_s,
    )
