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
time inside the OSQP update and solve calls (with a fixture, the face check
between the free and the full solve is ours and counts in the tick, not the
floor). OSQP's own timers (``info.update_time`` and ``info.solve_time``) say
how much of the floor is the solver itself.

The phases are read by :class:`~iiwa_mj.bench.timer.TickTimer`, the task is
:mod:`iiwa_mj.bench.task`'s, the text is :mod:`iiwa_mj.bench.report`'s. After
every timing, :mod:`iiwa_mj.bench.paths` tracks named paths (ours, and mink
through the same servos). See docs/benchmark.md.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable, Sequence

import numpy as np

from iiwa_mj.arm.loader import load_arm
from iiwa_mj.arm.model import ArmModel
from iiwa_mj.arm.spec import BUILTIN_ARM, ArmSpec
from iiwa_mj.bench.environment import environment
from iiwa_mj.bench.paths import path_table
from iiwa_mj.bench.peer_mink import PEER_SOLVERS, MinkPeer, StretchTimer
from iiwa_mj.bench.result import BenchJson, BenchResult, PeerResult, Percentiles, SettingsJson
from iiwa_mj.bench.task import (
    DEFAULT_GOAL_PERIOD_S,
    DEFAULT_WARMUP_S,
    DEFAULT_WINDOW_S,
    GOALS,
    arm_config,
    bench_goals,
    check_window,
    ticks_for,
)
from iiwa_mj.bench.timer import PHASES, TICK_PHASES, StretchFn, TickTimer
from iiwa_mj.bench.tracking import tracking_at
from iiwa_mj.control.collision.guard import DEFAULT_SAFETY_M
from iiwa_mj.control.collision.separation import run_pairs
from iiwa_mj.control.osqp_instance import OSQP_SETTINGS
from iiwa_mj.errors import InvalidInputError
from iiwa_mj.sim.config import RunConfig
from iiwa_mj.sim.goals import SteppedGoal
from iiwa_mj.sim.loop import ClosedLoop, Observer
from iiwa_mj.sim.realtime import Pacer
from iiwa_mj.sim.recorder import Recorder

ProgressFn = Callable[[str], None]


def bench_rate(
    arm: ArmModel,
    rate_hz: int,
    ticks: int | None = None,
    warmup: int | None = None,
    r: float = 0.0,
    fixture: str = "sphere",
    fixture_grid: tuple[int, int] = (8, 8),
    goal_period_s: float = DEFAULT_GOAL_PERIOD_S,
    after_stretch: StretchFn | None = None,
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
            :data:`~iiwa_mj.bench.timer.PEER_STRETCH_TICKS` timed ticks as soon as they are timed
            (a peer replays them), outside every timing and the loop's wall time.
        collisions: With the collision rows (on by default, as in a run).

    Returns:
        The result, and the measured joint angles and goals of the timed ticks,
        (N, n) and (N, 3).

    Raises:
        InvalidInputError: If an input is out of range.
    """
    # The rate first: the default window is counted in its ticks.
    ticks, warmup = check_window(*ticks_for(rate_hz, ticks, warmup))
    timer = TickTimer(warmup, ticks, arm.nq, after_stretch)
    loop = bench_loop(arm, rate_hz, warmup + ticks, (timer,), r, fixture, fixture_grid, collisions, goal_period_s)
    loop.run()
    controller = loop.controller
    if controller is None:
        raise RuntimeError("the benchmark's loop ran no tick")
    return _result(timer, rate_hz, ticks, warmup, controller.solver.direct, loop.guard is not None)


def bench_loop(
    arm: ArmModel,
    rate_hz: int,
    total: int,
    observers: Sequence[Observer],
    r: float = 0.0,
    fixture: str = "sphere",
    fixture_grid: tuple[int, int] = (8, 8),
    collisions: bool = True,
    goal_period_s: float = DEFAULT_GOAL_PERIOD_S,
    pacer: Pacer | None = None,
) -> ClosedLoop:
    """The benchmark's task as a loop of ``total`` ticks, not stopping: the goal between :func:`bench_goals`
    every ``goal_period_s``, the recorder a :func:`~iiwa_mj.sim.simulate.simulate` run keeps (so that the loop
    does the same work), then ``observers``; paced by ``pacer`` if one is given.

    Raises:
        InvalidInputError: If an input is out of range.
    """
    goals = bench_goals(arm)
    config = arm_config(arm, goals[0], r, rate_hz, fixture, fixture_grid, collisions)
    cycle = itertools.cycle(goals[1:] + goals[:1])
    goal = SteppedGoal(goals[0], lambda: next(cycle), max(1, int(round(goal_period_s * rate_hz))))
    recorder = Recorder(1, total, arm.nq, arm.qdot_max * config.dt, arm.q_lower, arm.q_upper)
    return ClosedLoop(config, arm, goal, (recorder, *observers), stop=False, ticks=total, pacer=pacer)


def _result(
    timer: TickTimer, rate_hz: int, ticks: int, warmup: int, osqp_direct: bool, rows: bool
) -> tuple[BenchResult, np.ndarray, np.ndarray]:
    """What ``timer`` measured over a loop's run, as :func:`bench_rate` returns it."""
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
        osqp_direct=osqp_direct,
        distance_alone_us=Percentiles.of(dist_us) if rows else None,
        distance_rows_p50=float(np.median(timer.rows_set)) if rows else 0.0,
    )
    return result, timer.q_rows, timer.goal_rows


def peer_timers(
    arm: ArmModel, rate_hz: int, ticks: int, warmup: int, collisions: bool = True
) -> dict[str, StretchTimer]:
    """mink's ``solve_ik`` (osqp and daqp backends), each ready to be timed a stretch of our run at a time.

    With ``collisions``, each gets mink's ``CollisionAvoidanceLimit`` on the pairs our run keeps apart.

    Raises:
        iiwa_mj.bench.peer_mink.PeerUnavailableError: If mink is not installed.
    """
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
    paths: bool = True,
) -> BenchJson:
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
        tracking: Also run the four scenarios (:func:`~iiwa_mj.bench.tracking.tracking_runs`) at each rate.
        paths: With ``tracking``, also the path table at the first rate
            (:func:`~iiwa_mj.bench.paths.path_table`: ours, and mink beside it with
            ``peer``), after every timing; the built-in iiwa 14 only (its paths are placed for it).
        progress: Called with a line of text as each part finishes.
        arm: The arm; the built-in iiwa 14 by default.
        collisions: With the collision rows (on by default, as in a run): each
            rate is then also timed without them, just after (but the rate a
            peer is timed beside), and the mink peer gets
            ``CollisionAvoidanceLimit`` on the same pairs (in the path table too).

    Returns:
        The benchmark record.

    Raises:
        InvalidInputError: If a rate, the window, ``r``, the fixture or the
            peer is not accepted (before any work).
    """
    _check_inputs(rates, ticks, warmup, r, fixture, fixture_grid, peer)
    arm_model = load_arm(arm)
    report = progress or (lambda line: None)
    results: list[BenchResult] = []
    peers: dict[str, PeerResult] = {}
    for i, rate in enumerate(rates):
        timers: dict[str, StretchTimer] = {}
        if peer is not None and i == 0:
            timers = peer_timers(arm_model, rate, *ticks_for(rate, ticks, warmup), collisions=collisions)
        result = _time_rate(arm_model, rate, ticks, warmup, r, fixture, fixture_grid, collisions, timers)
        report(f"{rate} Hz: tick p50 {result.tick_us.p50:.1f} us" + (", mink timed beside it" if timers else ""))
        if tracking:
            result = dataclasses.replace(
                result, tracking=tracking_at(arm_model, rate, fixture, fixture_grid, collisions)
            )
            report(f"{rate} Hz: scenarios run")
        if timers:
            peers = peer_results(timers)
        results.append(result)
    settings = SettingsJson(
        arm=arm_model.name,
        rates_hz=list(rates),
        ticks=ticks,
        warmup=warmup,
        window_s=DEFAULT_WINDOW_S if ticks is None else None,
        warmup_s=DEFAULT_WARMUP_S if warmup is None else None,
        r=r,
        fixture=fixture,
        fixture_grid=list(fixture_grid) if fixture != "none" else None,
        collisions=collisions,
        goal_period_s=DEFAULT_GOAL_PERIOD_S,
        goals=[list(g) for g in bench_goals(arm_model)],
        osqp={**OSQP_SETTINGS, "direct_calls": results[0].osqp_direct},
    )
    out = _document(settings, results, peers)
    if tracking and paths:
        if arm_model.spec.builtin:
            out["paths"] = path_table(
                arm_model, rates[0], fixture, fixture_grid, collisions, peer=peer is not None, progress=report
            )
        else:
            report("path table skipped: its paths are placed for the built-in iiwa 14")
    return out


def _check_inputs(
    rates: Sequence[int],
    ticks: int | None,
    warmup: int | None,
    r: float,
    fixture: str,
    fixture_grid: tuple[int, int],
    peer: str | None,
) -> None:
    """Every input of :func:`run_benchmark`, checked before any work (a peer allocates its timings for the window).

    Raises:
        InvalidInputError: Naming the first input not accepted.
    """
    if not rates:
        raise InvalidInputError("rate", "give at least one control rate")
    for rate in rates:
        RunConfig(goal=GOALS[0], rate_hz=rate, r=r, fixture=fixture, fixture_grid=fixture_grid)
        check_window(*ticks_for(rate, ticks, warmup))
    if peer not in (None, "mink"):
        raise InvalidInputError("peer", f"{peer!r}; accepted: ['mink']")
    if peer is not None and r != 0.0:
        raise InvalidInputError("r", f"the mink peer is position only; accepted with --peer: 0, got {r}")


def _time_rate(
    arm: ArmModel,
    rate: int,
    ticks: int | None,
    warmup: int | None,
    r: float,
    fixture: str,
    fixture_grid: tuple[int, int],
    collisions: bool,
    timers: dict[str, StretchTimer],
) -> BenchResult:
    """One rate timed, each stretch replayed by the peers' ``timers``; with the rows and no peer, timed bare too."""

    def each_stretch(q_rows: np.ndarray, goal_rows: np.ndarray) -> None:
        for timer in timers.values():
            timer(q_rows, goal_rows)

    result, _, _ = bench_rate(
        arm,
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
        bare, _, _ = bench_rate(arm, rate, ticks, warmup, r, fixture, fixture_grid, collisions=False)
        result = dataclasses.replace(result, tick_without_rows_us=bare.tick_us, floor_without_rows_us=bare.floor_us)
    return result


def _document(settings: SettingsJson, results: Sequence[BenchResult], peers: dict[str, PeerResult]) -> BenchJson:
    """The benchmark's JSON: the first rate's timings on top, the settings, the host, every rate, the peers."""
    first = results[0]
    env = environment()
    out = BenchJson(
        tick_us=first.tick_us.to_dict(),
        floor_us=first.floor_us.to_dict(),
        phases_us={k: v.to_dict() for k, v in first.phases_us.items()},
        ticks_per_s=first.ticks_per_s,
        realtime_factor=first.realtime_factor,
        settings=settings,
        versions=env["versions"],
        cpu=env["cpu"],
        cores=env["cores"],
        platform=env["platform"],
        rates=[res.to_dict() for res in results],
    )
    if peers:
        # Like for like: mink's tick computes the kinematics of the q it is
        # given, ours reads them from the simulation; ours counts that cost too.
        ours = first.tick_us.p50 + first.forward_kinematics_us.p50
        out["peers"] = {name: {"tick_us": p.tick_us.to_dict(), "failures": p.failures} for name, p in peers.items()}
        out["peer_ratio_p50"] = {name: p.tick_us.p50 / ours for name, p in peers.items()}
        out["peer_baseline_us"] = ours
    return out
