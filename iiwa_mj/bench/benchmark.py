"""Controller-rate benchmark: a tick phase by phase, against its floor and a peer library.

A benchmark run drives the simulated arm through the report's goals in turn
(close, far, close, ... every ``goal_period_s``), exactly as
:func:`iiwa_mj.sim.simulate.simulate` does, with every phase of every tick
timed by ``time.perf_counter_ns``:

- ``measure``: copy the joint state, tip and tool axis out of ``MjData``;
- ``jacobian``: ``mj_jacSite`` into the measurement (and, with collision
  rows, the pairs' distances and rows, :mod:`iiwa_mj.control.collision`);
- ``build``: fill the QP's buffers;
- ``solve``: push them into OSQP and run it;
- ``check_command``: check the answer, integrate it, write ``ctrl``;
- ``physics``: ``mj_step2``, the physics steps to the next tick and its
  ``mj_step1`` (not part of the tick);
- ``record``: write the tick's row (not part of the tick).

The *tick* is the first five. Its *floor* is what no tick can avoid, timed in
the same run on the same problems: one ``mj_jacSite`` call alone (a second
call, into scratch buffers), with collision rows MuJoCo's distance and
Jacobian calls for them alone (``DistanceRows.queries_alone``), plus the wall
time inside the OSQP update and solve calls (with a fixture, the face check between the free and the full
solve is ours and counts in the tick, not the floor). OSQP's own timers
(``info.update_time`` and ``info.solve_time``) say how much of the floor is
the solver itself.
"""

from __future__ import annotations

import dataclasses
import gc
import importlib.metadata
import itertools
import logging
import os
import platform
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from iiwa_mj.arm.model import BUILTIN_ARM, ArmModel, ArmSpec, load_arm
from iiwa_mj.control.collision.guard import DEFAULT_SAFETY_M
from iiwa_mj.control.collision.separation import run_pairs
from iiwa_mj.control.solver import FIXTURE_TOLERANCE_M, OSQP_SETTINGS, Solution, TickStatus
from iiwa_mj.errors import InvalidInputError
from iiwa_mj.sim.config import RunConfig
from iiwa_mj.sim.goals import SteppedGoal
from iiwa_mj.sim.loop import ClosedLoop, PhaseClock
from iiwa_mj.sim.recorder import Recorder
from iiwa_mj.sim.scenarios import CLOSE_GOAL, FAR_GOAL, SCENARIOS
from iiwa_mj.sim.simulate import simulate

if TYPE_CHECKING:
    from iiwa_mj.bench.peer_mink import StretchTimer

logger = logging.getLogger(__name__)

PHASES: tuple[str, ...] = ("measure", "jacobian", "build", "solve", "check_command", "physics", "record")
TICK_PHASES: tuple[str, ...] = PHASES[:5]
DEFAULT_WINDOW_S = 10.0
"""Control time timed at each rate by default: two close-far cycles of the
goal, so that every rate of a sweep is timed on the same motion (5000 ticks
at 500 Hz, 20000 at 2000 Hz)."""
DEFAULT_WARMUP_S = 1.0
"""Control time run untimed first at each rate by default (500 ticks at 500 Hz)."""
DEFAULT_GOAL_PERIOD_S = 2.5
MAX_TICKS = 2_000_000
"""Most timed (and warm-up) ticks a rate accepts: 1000 s of control at 2 kHz, some 300 MB of timings and record."""
PEER_STRETCH_TICKS = 250
"""With a peer, it replays each stretch of this many of our timed ticks right
after our loop ran it, so that the host's changes of speed (this project's VM
runs in fast and slow spells) meet both sides of the ratio alike."""
GOALS: tuple[tuple[float, float, float], ...] = (CLOSE_GOAL, FAR_GOAL)

ProgressFn = Callable[[str], None]


@dataclasses.dataclass(frozen=True)
class Percentiles:
    """p50, p95, p99 and max of a set of durations [us]."""

    p50: float
    p95: float
    p99: float
    max: float

    @classmethod
    def of(cls, values_us: np.ndarray) -> Percentiles:
        """The percentiles of ``values_us``."""
        p50, p95, p99 = np.percentile(values_us, [50, 95, 99])
        return cls(float(p50), float(p95), float(p99), float(np.max(values_us)))

    def to_dict(self) -> dict[str, float]:
        """As ``{"p50", "p95", "p99", "max"}``."""
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class Tracking:
    """How well the controller did at a rate, over the four scenarios.

    Attributes:
        converged: Runs that converged (of 4: :func:`tracking_runs`).
        ticks_to_converge: Ticks each run took, by name.
        max_final_error_m: Worst final tip error [m].
        max_error_after_capture_m: Worst error after first entering 3 mm [m].
        limit_violations: Ticks whose command left the joint limits or whose
            increment exceeded ``qdot_max dt`` (by more than 1e-9 rad).
        capture_violations: Ticks after capture with the tip beyond 3 mm.
        fixture_slack_ticks: Ticks where the fixture gave way.
        holds: Ticks whose answer was refused.
    """

    converged: int
    ticks_to_converge: dict[str, int]
    max_final_error_m: float
    max_error_after_capture_m: float
    limit_violations: int
    capture_violations: int
    fixture_slack_ticks: int
    holds: int


@dataclasses.dataclass(frozen=True)
class PeerResult:
    """One peer's per-tick times on our task."""

    name: str
    tick_us: Percentiles
    failures: int


@dataclasses.dataclass(frozen=True)
class BenchResult:
    """The benchmark of one control rate.

    Attributes:
        rate_hz: Control rate [Hz].
        ticks: Timed ticks.
        warmup: Untimed ticks before them.
        tick_us: The tick (measure to command) [us].
        floor_us: ``mj_jacSite`` alone plus OSQP update and solve alone [us].
        phases_us: Each phase [us].
        jacobian_alone_us: ``mj_jacSite`` alone [us].
        forward_kinematics_us: ``mj_kinematics`` + ``mj_comPos`` alone [us]:
            what a tick that computed its own kinematics (as mink's does) adds.
        osqp_internal_us: OSQP's own update + solve time (its info timers) [us].
        osqp_iterations: ADMM iterations per tick, p50/p95/p99/max.
        ticks_per_s: Controller ticks per second of compute (1 / mean tick).
        realtime_factor: Simulated time over wall time of the whole loop
            (physics and recording included).
        holds: Timed ticks whose answer was refused.
        osqp_direct: Whether OSQP was called through its compiled solver
            object (True) or its Python wrapper.
        tracking: Tracking quality over the four scenarios at this rate, or None.
        distance_alone_us: With collision rows: ``mj_geomDistance`` and
            ``mj_jac`` of the tick's pairs alone [us] (part of the floor).
        distance_rows_p50: Median distance rows set a tick.
        tick_without_rows_us: With collision rows: the tick of the same motion
            timed with the rows off just after [us] (what the rows cost).
        floor_without_rows_us: Its floor [us].
    """

    rate_hz: int
    ticks: int
    warmup: int
    tick_us: Percentiles
    floor_us: Percentiles
    phases_us: dict[str, Percentiles]
    jacobian_alone_us: Percentiles
    forward_kinematics_us: Percentiles
    osqp_internal_us: Percentiles
    osqp_iterations: Percentiles
    ticks_per_s: float
    realtime_factor: float
    holds: int
    osqp_direct: bool
    tracking: Tracking | None = None
    distance_alone_us: Percentiles | None = None
    distance_rows_p50: float = 0.0
    tick_without_rows_us: Percentiles | None = None
    floor_without_rows_us: Percentiles | None = None

    def to_dict(self) -> dict[str, object]:
        """JSON-ready builtins."""
        out = dataclasses.asdict(self)
        out["phases_us"] = {k: v.to_dict() for k, v in self.phases_us.items()}
        return out


def ticks_for(rate_hz: int, ticks: int | None, warmup: int | None) -> tuple[int, int]:
    """Timed and warm-up ticks at ``rate_hz``: those given, else DEFAULT_WINDOW_S and DEFAULT_WARMUP_S of control."""
    timed = int(round(DEFAULT_WINDOW_S * rate_hz)) if ticks is None else ticks
    untimed = int(round(DEFAULT_WARMUP_S * rate_hz)) if warmup is None else warmup
    return timed, untimed


def check_window(ticks: int, warmup: int) -> tuple[int, int]:
    """The timed and warm-up ticks, checked: 1 to ``MAX_TICKS`` timed, 0 to ``MAX_TICKS`` warm-up.

    Raises:
        InvalidInputError: Naming 'ticks' or 'warmup' and the accepted range.
    """
    if not 1 <= ticks <= MAX_TICKS:
        raise InvalidInputError("ticks", f"{ticks} timed ticks; accepted: a whole number in [1, {MAX_TICKS}]")
    if not 0 <= warmup <= MAX_TICKS:
        raise InvalidInputError("warmup", f"{warmup} warm-up ticks; accepted: a whole number in [0, {MAX_TICKS}]")
    return ticks, warmup


def bench_goals(arm: ArmModel) -> tuple[tuple[float, float, float], ...]:
    """The goals a benchmark alternates between: the report's close and far goals on the built-in iiwa.

    Any other arm gets two goals it can reach: the tip positions of two
    seeded random configurations in the middle half of its joint ranges, at
    least 0.1 m above the floor.
    """
    if arm.spec.builtin:
        return GOALS
    rng = np.random.default_rng(0)
    data = mujoco.MjData(arm.model)
    mid, half = (arm.q_lower + arm.q_upper) / 2, (arm.q_upper - arm.q_lower) / 4
    goals: list[tuple[float, float, float]] = []
    for _ in range(1000):
        if arm.keyframe is not None:
            mujoco.mj_resetDataKeyframe(arm.model, data, arm.keyframe)
        data.qpos[arm.qpos_adr] = mid + half * rng.uniform(-1.0, 1.0, arm.nq)
        mujoco.mj_kinematics(arm.model, data)
        tip = data.site_xpos[arm.tip_site_id]
        if tip[2] >= 0.1:
            goals.append((float(tip[0]), float(tip[1]), float(tip[2])))
            if len(goals) == 2:
                return tuple(goals)
    raise InvalidInputError("arm", f"found no two benchmark goals 0.1 m above the floor for {arm.name!r}")


class _TickTimer:
    """The benchmark's observer: reads the loop's phase stamps each tick and times the floor beside them."""

    def __init__(
        self,
        stamps: np.ndarray,
        warmup: int,
        ticks: int,
        n: int,
        after_stretch: Callable[[np.ndarray, np.ndarray], None] | None,
    ) -> None:
        self._stamps = stamps
        self._warmup = warmup
        self.ticks = ticks
        self.times = np.zeros((len(PHASES), ticks), dtype=np.int64)
        self.jac_alone = np.zeros(ticks, dtype=np.int64)
        self.dist_alone = np.zeros(ticks, dtype=np.int64)
        self.osqp_calls = np.zeros(ticks, dtype=np.int64)
        self.fk_alone = np.zeros(ticks, dtype=np.int64)
        self.osqp_internal = np.zeros(ticks)
        self.iterations = np.zeros(ticks)
        self.rows_set = np.zeros(ticks)
        self.q_rows = np.zeros((ticks, n))
        self.goal_rows = np.zeros((ticks, 3))
        self.holds = 0
        self.outside_ns = 0  # time spent in after_stretch
        self.wall_start = 0
        self.wall_end = 0
        self._after = after_stretch
        self._last_end = 0

    def start(self, loop: ClosedLoop) -> None:
        self._loop = loop
        self._model = loop.model
        self._data = loop.data
        self._site = loop.arm.tip_site_id
        self._jacp = np.zeros((3, loop.model.nv))
        self._jacr = np.zeros((3, loop.model.nv))
        self._fk_data = mujoco.MjData(loop.model)
        self._solver = loop.controller.solver  # type: ignore[union-attr]
        self._goal = loop.controller.goal  # type: ignore[union-attr]
        self._rows = loop.guard.rows if loop.guard is not None else None
        gc.collect()

    def tick(self, loop: ClosedLoop, k: int, solution: Solution) -> None:
        clock = time.perf_counter_ns
        t_record = clock()
        s = self._stamps
        warmup = self._warmup
        if k == warmup:
            self.wall_start = int(s[0])
        elif k > warmup:  # the physics between the last tick's end and this tick's measurement
            self.times[5, k - warmup - 1] = s[0] - self._last_end
        if k >= warmup:
            i = k - warmup
            self.times[:5, i] = (s[1] - s[0], s[2] - s[1], s[3] - s[7], s[5] - s[3], s[6] - s[5])
            self.times[6, i] = t_record - s[6]  # the other observers: the record
            j0 = clock()
            mujoco.mj_jacSite(self._model, self._data, self._jacp, self._jacr, self._site)
            self.jac_alone[i] = clock() - j0
            if self._rows is not None:
                d0 = clock()
                self._rows.queries_alone(self._data)
                self.dist_alone[i] = clock() - d0
            self.osqp_calls[i] = (s[4] - s[3]) + self._solver.solve_calls_ns
            self._fk_data.qpos[:] = self._data.qpos
            f0 = clock()
            mujoco.mj_kinematics(self._model, self._fk_data)
            mujoco.mj_comPos(self._model, self._fk_data)
            self.fk_alone[i] = clock() - f0
            self.osqp_internal[i] = self._solver.osqp_time_s * 1e6
            self.iterations[i] = solution.iterations
            if self._rows is not None:
                self.rows_set[i] = self._loop.controller.problem.distance_count  # type: ignore[union-attr]
            self.q_rows[i] = loop.meas.q  # type: ignore[union-attr]
            self.goal_rows[i] = self._goal
            if self._after is not None and ((i + 1) % PEER_STRETCH_TICKS == 0 or i + 1 == self.ticks):
                h0 = clock()
                first = i - i % PEER_STRETCH_TICKS
                self._after(self.q_rows[first : i + 1], self.goal_rows[first : i + 1])
                self.outside_ns += clock() - h0
            self.holds += solution.status != TickStatus.SOLVED
        self._last_end = clock()

    def finish(self, loop: ClosedLoop) -> None:
        self.wall_end = time.perf_counter_ns()
        if self.ticks:  # the last tick's physics: its steps and the final measurement's mj_step1
            self.times[5, self.ticks - 1] = self.wall_end - self._last_end


def bench_rate(
    arm: ArmModel,
    rate_hz: int,
    ticks: int | None = None,
    warmup: int | None = None,
    r: float = 0.0,
    fixture: str = "sphere",
    fixture_grid: tuple[int, int] = (8, 8),
    goal_period_s: float = DEFAULT_GOAL_PERIOD_S,
    after_stretch: Callable[[np.ndarray, np.ndarray], None] | None = None,
    collisions: bool = True,
) -> tuple[BenchResult, np.ndarray, np.ndarray]:
    """Times ``ticks`` control ticks at ``rate_hz`` after ``warmup`` untimed ones.

    The loop is :class:`iiwa_mj.sim.loop.ClosedLoop`, the one every run uses, with
    a :class:`~iiwa_mj.sim.recorder.Recorder` keeping every tick (the work a run
    does) and the phases of each tick timed; it does not stop at convergence.

    Args:
        arm: The loaded arm (its default tip).
        rate_hz: Control rate [Hz].
        ticks: Timed ticks; None: :data:`DEFAULT_WINDOW_S` of control.
        warmup: Untimed ticks first; None: :data:`DEFAULT_WARMUP_S` of control.
        r: Axis weight.
        fixture: 'sphere' or 'none'.
        fixture_grid: The fixture's grid.
        goal_period_s: The goal alternates between :func:`bench_goals` this often [s].
        after_stretch: Called with the measured joint angles and goals of each
            :data:`PEER_STRETCH_TICKS` timed ticks as soon as they are timed
            (a peer replays them), outside every timing and the loop's wall time.
        collisions: With the collision rows (on by default, as in a run).

    Returns:
        The result, and the measured joint angles and goals of the timed ticks,
        (N, n) and (N, 3).

    Raises:
        InvalidInputError: If an input is out of range.
    """
    goals = bench_goals(arm)
    # The rate first: the default window is counted in its ticks.
    config = _arm_config(arm, goals[0], r, rate_hz, fixture, fixture_grid, collisions)
    ticks, warmup = check_window(*ticks_for(rate_hz, ticks, warmup))
    total = warmup + ticks
    period_ticks = max(1, int(round(goal_period_s * rate_hz)))
    cycle = itertools.cycle(goals[1:] + goals[:1])
    goal = SteppedGoal(goals[0], lambda: next(cycle), period_ticks)
    clock = PhaseClock()
    timer = _TickTimer(clock.stamps, warmup, ticks, arm.nq, after_stretch)
    # The record a simulate() run keeps, so that the loop does the same work.
    recorder = Recorder(1, total, arm.nq, arm.qdot_max * config.dt, arm.q_lower, arm.q_upper)
    loop = ClosedLoop(config, arm, goal, (recorder, timer), stop=False, ticks=total, phase_clock=clock)
    loop.run()
    alone = timer.fk_alone.sum() + timer.jac_alone.sum() + timer.dist_alone.sum()
    wall_s = (timer.wall_end - timer.wall_start - alone - timer.outside_ns) / 1e9

    us = timer.times / 1e3
    tick = us[: len(TICK_PHASES)].sum(axis=0)
    jac_us = timer.jac_alone / 1e3
    dist_us = timer.dist_alone / 1e3
    floor = jac_us + dist_us + timer.osqp_calls / 1e3
    result = BenchResult(
        rate_hz=rate_hz,
        ticks=ticks,
        warmup=warmup,
        tick_us=Percentiles.of(tick),
        floor_us=Percentiles.of(floor),
        phases_us={name: Percentiles.of(us[i]) for i, name in enumerate(PHASES)},
        jacobian_alone_us=Percentiles.of(jac_us),
        forward_kinematics_us=Percentiles.of(timer.fk_alone / 1e3),
        osqp_internal_us=Percentiles.of(timer.osqp_internal),
        osqp_iterations=Percentiles.of(timer.iterations),
        ticks_per_s=float(1e6 / tick.mean()),
        realtime_factor=float((ticks / rate_hz) / wall_s),
        holds=int(timer.holds),
        osqp_direct=loop.controller.solver.direct,  # type: ignore[union-attr]
        distance_alone_us=Percentiles.of(dist_us) if loop.guard is not None else None,
        distance_rows_p50=float(np.median(timer.rows_set)) if loop.guard is not None else 0.0,
    )
    return result, timer.q_rows, timer.goal_rows


def _arm_config(
    arm: ArmModel,
    goal: tuple[float, float, float],
    r: float,
    rate_hz: int,
    fixture: str,
    grid: tuple[int, int],
    collisions: bool = True,
) -> RunConfig:
    """A run of ``arm`` (its spec and tip) to ``goal``."""
    return RunConfig(
        goal=goal,
        r=r,
        rate_hz=rate_hz,
        fixture=fixture,
        fixture_grid=grid,
        arm=arm.spec,
        tip_offset=tuple(arm.tip_offset.tolist()),
        collisions=collisions,
    )


def tracking_runs(arm: ArmModel) -> tuple[tuple[str, tuple[float, float, float], float], ...]:
    """The runs a benchmark's tracking check makes: ``(name, goal, r)``.

    The report's four scenarios on the built-in iiwa; on another arm, its two
    :func:`bench_goals` at r = 0 and r = 1.
    """
    if arm.spec.builtin:
        return tuple((s.name, s.goal, s.r) for s in SCENARIOS)
    goals = bench_goals(arm)
    return tuple(
        (f"{part}-goal{i + 1}", goal, r) for part, r in (("A", 0.0), ("B", 1.0)) for i, goal in enumerate(goals)
    )


def tracking_at(
    arm: ArmModel, rate_hz: int, fixture: str, fixture_grid: tuple[int, int], collisions: bool = True
) -> Tracking:
    """Runs :func:`tracking_runs` at ``rate_hz`` and sums up how they went."""
    ticks, final, after, limits, capture, slack, holds, converged = {}, 0.0, 0.0, 0, 0, 0, 0, 0
    for name, goal, r in tracking_runs(arm):
        result = simulate(_arm_config(arm, goal, r, rate_hz, fixture, fixture_grid, collisions), arm)
        rec, summary = result.record, result.summary
        assert rec is not None  # every tick kept
        ticks[name] = summary.ticks
        converged += summary.converged
        final = max(final, summary.final_error_m)
        errors = rec.errors_with_final()
        inside = np.flatnonzero(errors <= 3e-3)
        if inside.size:
            after = max(after, float(errors[inside[0] :].max()))
            capture += int(np.count_nonzero(errors[inside[0] :] > 3e-3))
        outside = (rec.q_cmd < rec.q_lower) | (rec.q_cmd > rec.q_upper) | (np.abs(rec.dq) > rec.step_max + 1e-9)
        limits += int(np.count_nonzero(outside.any(axis=1)))
        slack += int(np.count_nonzero(rec.fixture_excess_m > FIXTURE_TOLERANCE_M))
        holds += summary.holds
    return Tracking(converged, ticks, final, after, limits, capture, slack, holds)


def peer_timers(
    arm: ArmModel, rate_hz: int, ticks: int, warmup: int, collisions: bool = True
) -> dict[str, StretchTimer]:
    """mink's ``solve_ik`` (osqp and daqp backends), each ready to be timed a stretch of our run at a time.

    With ``collisions``, each gets mink's ``CollisionAvoidanceLimit`` on the pairs our run keeps apart.

    Raises:
        iiwa_mj.bench.peer_mink.PeerUnavailableError: If mink is not installed.
    """
    from iiwa_mj.bench.peer_mink import PEER_SOLVERS, MinkPeer, StretchTimer

    pairs = run_pairs(arm, DEFAULT_SAFETY_M)[0] if collisions else ()
    return {
        f"mink_{solver}": StretchTimer(MinkPeer(arm, 1.0 / rate_hz, solver, collision_pairs=pairs), ticks, warmup)
        for solver in PEER_SOLVERS
    }


def peer_results(timers: dict[str, StretchTimer]) -> dict[str, PeerResult]:
    """What the timers of :func:`peer_timers` measured."""
    out = {}
    for name, timer in timers.items():
        timing = timer.timing()
        out[name] = PeerResult(name, Percentiles.of(timing.durations_us), timing.failures)
    return out


def environment() -> dict[str, object]:
    """Package versions and the CPU, for the record."""
    versions = {"python": platform.python_version()}
    for dist in ("iiwa-mj", "mujoco", "numpy", "scipy", "osqp", "mink", "qpsolvers", "daqp"):
        try:
            versions[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            continue
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {"versions": versions, "cpu": cpu, "cores": os.cpu_count(), "platform": platform.platform()}


def run_benchmark(
    rates: Sequence[int],
    ticks: int | None = None,
    warmup: int | None = None,
    r: float = 0.0,
    fixture: str = "sphere",
    fixture_grid: tuple[int, int] = (8, 8),
    peer: str | None = None,
    tracking: bool = True,
    progress: ProgressFn | None = None,
    arm: ArmSpec = BUILTIN_ARM,
    collisions: bool = True,
) -> dict[str, object]:
    """The whole benchmark as one JSON-ready object.

    The top-level timing keys (``tick_us``, ``floor_us``, ``phases_us``,
    ``ticks_per_s``, ``realtime_factor``, ``peers``, ``peer_ratio_p50``) are
    those of the first rate; ``rates`` holds every rate's result.

    Args:
        rates: Control rates [Hz].
        ticks: Timed ticks per rate; None: :data:`DEFAULT_WINDOW_S` of control at each.
        warmup: Untimed ticks first; None: :data:`DEFAULT_WARMUP_S` of control at each.
        r: Axis weight (the mink peer is position only: r must be 0 with a peer).
        fixture: 'sphere' or 'none'.
        fixture_grid: The fixture's grid.
        peer: 'mink' to time mink's solve_ik on the same task, or None.
        tracking: Also run the four scenarios (:func:`tracking_runs`) at each rate.
        progress: Called with a line of text as each part finishes.
        arm: The arm; the built-in iiwa 14 by default.
        collisions: With the collision rows (on by default, as in a run): each
            rate is then also timed without them, just after (but the rate a
            peer is timed beside), and the mink peer gets
            ``CollisionAvoidanceLimit`` on the same pairs.

    Returns:
        The benchmark record.
    """
    if not rates:
        raise InvalidInputError("rate", "give at least one control rate")
    for rate in rates:  # every input before any work (a peer allocates its timings for the window)
        RunConfig(goal=GOALS[0], rate_hz=rate, r=r, fixture=fixture, fixture_grid=fixture_grid)
        check_window(*ticks_for(rate, ticks, warmup))
    if peer not in (None, "mink"):
        raise InvalidInputError("peer", f"{peer!r}; accepted: ['mink']")
    if peer is not None and r != 0.0:
        raise InvalidInputError("r", f"the mink peer is position only; accepted with --peer: 0, got {r}")
    arm_model = load_arm(arm)
    report = progress or (lambda line: None)
    results: list[BenchResult] = []
    peers: dict[str, PeerResult] = {}
    for i, rate in enumerate(rates):
        timers: dict[str, StretchTimer] = {}
        if peer is not None and i == 0:
            timers = peer_timers(arm_model, rate, *ticks_for(rate, ticks, warmup), collisions=collisions)

        def each_stretch(q_rows: np.ndarray, goal_rows: np.ndarray, timers: dict[str, StretchTimer] = timers) -> None:
            for timer in timers.values():
                timer(q_rows, goal_rows)

        result, _, _ = bench_rate(
            arm_model,
            rate,
            ticks,
            warmup,
            r,
            fixture,
            fixture_grid,
            after_stretch=each_stretch if timers else None,
            collisions=collisions,
        )
        if collisions and not timers:
            # The same motion without the rows, just after (the warmer run): what the rows cost. Not beside a
            # peer: mink's replays between stretches slow our loop's caches, and the bare run would have none.
            bare, _, _ = bench_rate(arm_model, rate, ticks, warmup, r, fixture, fixture_grid, collisions=False)
            result = dataclasses.replace(result, tick_without_rows_us=bare.tick_us, floor_without_rows_us=bare.floor_us)
        report(f"{rate} Hz: tick p50 {result.tick_us.p50:.1f} us" + (", mink timed beside it" if timers else ""))
        if tracking:
            result = dataclasses.replace(
                result, tracking=tracking_at(arm_model, rate, fixture, fixture_grid, collisions)
            )
            report(f"{rate} Hz: scenarios run")
        if timers:
            peers = peer_results(timers)
        results.append(result)

    first = results[0]
    out: dict[str, object] = {
        "tick_us": first.tick_us.to_dict(),
        "floor_us": first.floor_us.to_dict(),
        "phases_us": {k: v.to_dict() for k, v in first.phases_us.items()},
        "ticks_per_s": first.ticks_per_s,
        "realtime_factor": first.realtime_factor,
        "settings": {
            "arm": arm_model.name,
            "rates_hz": list(rates),
            "ticks": ticks,
            "warmup": warmup,
            "window_s": DEFAULT_WINDOW_S if ticks is None else None,
            "warmup_s": DEFAULT_WARMUP_S if warmup is None else None,
            "r": r,
            "fixture": fixture,
            "fixture_grid": list(fixture_grid) if fixture != "none" else None,
            "collisions": collisions,
            "goal_period_s": DEFAULT_GOAL_PERIOD_S,
            "goals": [list(g) for g in bench_goals(arm_model)],
            "osqp": {**OSQP_SETTINGS, "direct_calls": first.osqp_direct},
        },
        **environment(),
        "rates": [res.to_dict() for res in results],
    }
    if peers:
        # Like for like: mink's tick computes the kinematics of the q it is
        # given, ours reads them from the simulation; ours counts that cost too.
        ours = first.tick_us.p50 + first.forward_kinematics_us.p50
        out["peers"] = {name: {"tick_us": p.tick_us.to_dict(), "failures": p.failures} for name, p in peers.items()}
        out["peer_ratio_p50"] = {name: p.tick_us.p50 / ours for name, p in peers.items()}
        out["peer_baseline_us"] = ours
    return out


def _row(name: str, p: dict[str, float]) -> str:
    return f"  {name:<24} {p['p50']:>8.1f} {p['p95']:>8.1f} {p['p99']:>8.1f} {p['max']:>8.1f}"


def window_text(settings: dict[str, object]) -> str:
    """What each rate timed, from a result's settings: '10 s of control per rate after 1 s warm-up', say.

    Results saved before the window was counted in seconds hold only ``ticks`` and ``warmup``.
    """
    if settings.get("ticks") is not None:
        ticks = f"{settings['ticks']} ticks"
    else:
        ticks = f"{settings.get('window_s') or DEFAULT_WINDOW_S:g} s of control"
    if settings.get("warmup") is not None:
        warmup = f"{settings['warmup']}"
    else:
        warmup = f"{settings.get('warmup_s') or DEFAULT_WARMUP_S:g} s"
    return f"{ticks} per rate after {warmup} warm-up"


def format_report(result: dict[str, object]) -> str:
    """The benchmark as text: per rate, phases and tick against floor; then the sweep and the peers."""
    settings = result["settings"]  # type: ignore[index]
    lines = [
        f"iiwa-mj bench: {settings.get('arm', 'iiwa14')}, {window_text(settings)}, "  # type: ignore[union-attr, arg-type]
        f"r = {settings['r']}, fixture {settings['fixture']}"  # type: ignore[index]
        + (f" {settings['fixture_grid'][0]}x{settings['fixture_grid'][1]}" if settings["fixture_grid"] else "")  # type: ignore[index]
        + (", collision rows on" if settings.get("collisions") else ", collision rows off"),  # type: ignore[union-attr]
        f"cpu: {result['cpu']} ({result['cores']} cores); "
        + ", ".join(f"{k} {v}" for k, v in result["versions"].items()),  # type: ignore[union-attr]
    ]
    for rate in result["rates"]:  # type: ignore[union-attr]
        lines.append("")
        lines.append(
            f"{rate['rate_hz']} Hz control [us]        p50      p95      p99      max   ({rate['ticks']} ticks)"
        )
        for name, p in rate["phases_us"].items():
            tag = "" if name in TICK_PHASES else "  (not in tick)"
            lines.append(_row(name + tag, p))
        lines.append(_row("tick", rate["tick_us"]))
        distance = rate.get("distance_alone_us")
        lines.append(_row("floor: jacSite + OSQP" + (" + dist." if distance else ""), rate["floor_us"]))
        lines.append(_row("  mj_jacSite alone", rate["jacobian_alone_us"]))
        if distance:
            lines.append(_row("  distance queries alone", distance))
        lines.append(_row("  OSQP's own timers", rate["osqp_internal_us"]))
        lines.append(_row("OSQP iterations", rate["osqp_iterations"]))
        tick, floor = rate["tick_us"], rate["floor_us"]
        lines.append(
            f"  tick / floor p50 {tick['p50'] / floor['p50']:.2f}; tick p99 / p50 {tick['p99'] / tick['p50']:.2f}; "
            f"{rate['ticks_per_s']:.0f} ticks/s; whole loop {rate['realtime_factor']:.1f}x real time; "
            f"held {rate['holds']}"
        )
        bare = rate.get("tick_without_rows_us")
        if bare:
            bare_floor = rate["floor_without_rows_us"]
            lines.append(
                f"  collision rows: tick p50 {tick['p50']:.1f} us against {bare['p50']:.1f} us without them "
                f"(the same motion, timed just after): {tick['p50'] / bare['p50']:.2f}x; without them "
                f"tick / floor p50 {bare['p50'] / bare_floor['p50']:.2f}"
            )
    lines.append("")
    tracked = next((rate["tracking"] for rate in result["rates"] if rate["tracking"]), None)  # type: ignore[union-attr]
    names = " ".join(tracked["ticks_to_converge"]) if tracked else "A-close A-far B-close B-far"
    lines.append(
        f"rate   tick p50  p99  floor p50  converged  ticks ({names})  final [mm]  "
        "worst<3mm [mm]  limit viol.  3mm viol.  fixture gave"
    )
    for rate in result["rates"]:  # type: ignore[union-attr]
        t = rate["tracking"]
        tick, floor = rate["tick_us"], rate["floor_us"]
        if t is None:
            lines.append(f"{rate['rate_hz']:>4}  {tick['p50']:>8.1f} {tick['p99']:>5.1f} {floor['p50']:>9.1f}")
            continue
        ticks = " ".join(f"{v:>5}" for v in t["ticks_to_converge"].values())
        lines.append(
            f"{rate['rate_hz']:>4}  {tick['p50']:>8.1f} {tick['p99']:>5.1f} {floor['p50']:>9.1f}  {t['converged']:>5}/4"
            f"  {ticks:>38}  {1e3 * t['max_final_error_m']:>10.4f}  {1e3 * t['max_error_after_capture_m']:>14.3f}"
            f"  {t['limit_violations']:>11}  {t['capture_violations']:>9}  {t['fixture_slack_ticks']:>12}"
        )
    if "peers" in result:
        lines.append("")
        base = result["peer_baseline_us"]
        lines.append(
            f"peer on the same task and limits, {result['rates'][0]['rate_hz']} Hz "  # type: ignore[index]
            f"(ours: tick + forward kinematics = {base:.1f} us p50)"
        )
        for name, p in result["peers"].items():  # type: ignore[union-attr]
            ratio = result["peer_ratio_p50"][name]  # type: ignore[index]
            lines.append(
                _row(name, p["tick_us"])
                + f"   {ratio:.1f}x ours at p50"
                + (f", {p['failures']} failed" if p["failures"] else "")
            )
    return "\n".join(lines)


def format_comparison(result: dict[str, object], baseline: dict[str, object]) -> str:
    """Ratios of this result to a saved one (new / old), rate by rate."""
    old_rates = {r["rate_hz"]: r for r in baseline.get("rates", [])}  # type: ignore[union-attr]
    lines = ["against the saved result (new / old)           p50      p95      p99      max"]
    for rate in result["rates"]:  # type: ignore[union-attr]
        old = old_rates.get(rate["rate_hz"])
        if old is None:
            lines.append(f"{rate['rate_hz']} Hz: not in the saved result")
            continue
        if rate.get("ticks") != old.get("ticks"):
            lines.append(
                f"  {rate['rate_hz']:>4} Hz timed {rate.get('ticks')} ticks, the saved result "
                f"{old.get('ticks')}: not the same stretch of motion"
            )
        for key in ("tick_us", "floor_us"):
            cells = " ".join(f"{rate[key][p] / old[key][p]:>8.2f}" for p in ("p50", "p95", "p99", "max"))
            lines.append(f"  {rate['rate_hz']:>4} Hz {key:<32} {cells}")
        for name in rate["phases_us"]:
            if name in old["phases_us"]:
                cells = " ".join(
                    f"{rate['phases_us'][name][p] / old['phases_us'][name][p]:>8.2f}"
                    for p in ("p50", "p95", "p99", "max")
                )
                lines.append(f"  {rate['rate_hz']:>4} Hz   {name:<30} {cells}")
    for name in result.get("peers", {}):  # type: ignore[union-attr]
        if name in baseline.get("peers", {}):  # type: ignore[operator]
            new_p50 = result["peers"][name]["tick_us"]["p50"]  # type: ignore[index]
            old_p50 = baseline["peers"][name]["tick_us"]["p50"]  # type: ignore[index]
            lines.append(f"  peer {name:<34} {new_p50 / old_p50:>8.2f}")
    return "\n".join(lines)
