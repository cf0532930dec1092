"""The benchmark in real time: the loop paced to the wall clock at each rate, its lateness and deadline misses.

The controller-rate figure that matters on a real arm is not the mean tick but
the ticks that start late. Each rate runs the benchmark's task (the close and
far goals in turn, :mod:`iiwa_mj.bench.task`) through the loop every run uses,
with the recorder a run keeps and a :class:`~iiwa_mj.sim.realtime.Pacer`, with
and without the collision rows, one after the other; no floor is timed
beside it (that would add work to every tick). After a warm-up, it counts
per timed tick: the lateness of its start against its deadline, its work
(the tick and the physics to the next one) and the tick itself (the loop's
phase stamps, measure to command). A miss is a tick that started more than
half a period late or whose work overran its period. The machine's load
average before and after is kept with the figures: a real-time figure
belongs to the spell it was measured in (docs/benchmark.md).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, TypedDict

import numpy as np

from iiwa_mj.arm.loader import load_arm
from iiwa_mj.arm.model import ArmModel
from iiwa_mj.arm.spec import BUILTIN_ARM, ArmSpec
from iiwa_mj.bench.benchmark import bench_loop
from iiwa_mj.bench.environment import environment
from iiwa_mj.bench.task import DEFAULT_WARMUP_S, check_window
from iiwa_mj.sim.loop import ClosedLoop
from iiwa_mj.sim.realtime import Pacer

if TYPE_CHECKING:
    from iiwa_mj.control.solution import Solution

REALTIME_RATES = (500, 1000, 2000)
"""The rates ``iiwa-mj bench --realtime`` runs when none are given [Hz]."""

DEFAULT_REALTIME_TICKS = 10_000
"""Timed ticks a rate: misses are counted per 10,000 ticks."""


class RealtimeRowJson(TypedDict):
    """One rate, with or without the rows, paced: its figures as the JSON keeps them (times in seconds)."""

    rate_hz: int
    collisions: bool
    ticks: int
    misses: int
    misses_per_10k: float
    dropped_slots: int
    lateness_p50_s: float
    lateness_p99_s: float
    lateness_max_s: float
    tick_p50_s: float
    tick_p99_s: float
    work_p99_s: float
    wall_time_s: float


class RealtimeJson(TypedDict):
    """``iiwa-mj bench --realtime``'s record."""

    environment: dict[str, object]
    load_before: list[float]
    load_after: list[float]
    warmup_s: float
    rows: list[RealtimeRowJson]


class _TickSpans:
    """Reads each timed tick's span from the loop's stamps: measure (0) to the command written (6) [ns]."""

    def __init__(self, warmup: int, ticks: int) -> None:
        self._warmup = warmup
        self.spans = np.zeros(ticks, dtype=np.int64)

    def start(self, loop: ClosedLoop) -> None:
        """Nothing before the first tick."""

    def tick(self, loop: ClosedLoop, k: int, solution: Solution) -> None:
        """Keeps tick ``k``'s span once the warm-up is over."""
        i = k - self._warmup
        if i >= 0:
            stamps = loop.stamps
            self.spans[i] = stamps[6] - stamps[0]

    def finish(self, loop: ClosedLoop) -> None:
        """Nothing after the last tick."""


def realtime_rate(
    arm: ArmModel,
    rate_hz: int,
    ticks: int | None = None,
    warmup: int | None = None,
    r: float = 0.0,
    fixture: str = "sphere",
    fixture_grid: tuple[int, int] = (8, 8),
    collisions: bool = True,
) -> RealtimeRowJson:
    """Runs the benchmark's task paced at ``rate_hz`` and returns its figures (module docstring).

    Args:
        arm: The loaded arm.
        rate_hz: Control rate [Hz].
        ticks: Timed ticks (:data:`DEFAULT_REALTIME_TICKS` if None).
        warmup: Paced ticks before them, not counted (``DEFAULT_WARMUP_S`` of control if None).
        r, fixture, fixture_grid, collisions: The run's.

    Raises:
        InvalidInputError: If an input is out of range.
    """
    ticks, warmup = check_window(
        DEFAULT_REALTIME_TICKS if ticks is None else ticks,
        int(round(DEFAULT_WARMUP_S * rate_hz)) if warmup is None else warmup,
    )
    spans = _TickSpans(warmup, ticks)
    pacer = Pacer(rate_hz)
    bench_loop(arm, rate_hz, warmup + ticks, (spans,), r, fixture, fixture_grid, collisions, pacer=pacer).run()
    period_ns = pacer.period_ns
    lateness = (pacer.lateness_s[warmup:] * 1e9).round().astype(np.int64)
    work = (pacer.work_s[warmup:] * 1e9).round().astype(np.int64)
    misses = int(np.count_nonzero((2 * lateness > period_ns) | (work > period_ns)))
    return {
        "rate_hz": int(rate_hz),
        "collisions": bool(collisions),
        "ticks": int(ticks),
        "misses": misses,
        "misses_per_10k": 1e4 * misses / ticks,
        "dropped_slots": int(np.sum(lateness // period_ns)),
        "lateness_p50_s": float(np.percentile(lateness, 50)) * 1e-9,
        "lateness_p99_s": float(np.percentile(lateness, 99)) * 1e-9,
        "lateness_max_s": float(lateness.max()) * 1e-9,
        "tick_p50_s": float(np.percentile(spans.spans, 50)) * 1e-9,
        "tick_p99_s": float(np.percentile(spans.spans, 99)) * 1e-9,
        "work_p99_s": float(np.percentile(work, 99)) * 1e-9,
        "wall_time_s": float(pacer.figures()["wall_time_s"]),  # type: ignore[arg-type]
    }


def run_realtime_benchmark(
    rates: Sequence[int] = REALTIME_RATES,
    ticks: int | None = None,
    warmup: int | None = None,
    r: float = 0.0,
    fixture: str = "sphere",
    fixture_grid: tuple[int, int] = (8, 8),
    arm: ArmSpec = BUILTIN_ARM,
    progress: Callable[[str], None] | None = None,
) -> RealtimeJson:
    """Each rate paced, with the collision rows and then without them (:func:`realtime_rate`).

    Raises:
        InvalidInputError: If an input is out of range.
    """
    model = load_arm(arm)
    load_before = list(os.getloadavg())
    rows: list[RealtimeRowJson] = []
    for rate in rates:
        for collisions in (True, False):
            row = realtime_rate(model, rate, ticks, warmup, r, fixture, fixture_grid, collisions)
            rows.append(row)
            if progress is not None:
                progress(
                    f"{rate} Hz paced, rows {'on' if collisions else 'off'}: {row['misses']} misses in "
                    f"{row['ticks']} ticks, lateness p99 {1e6 * row['lateness_p99_s']:.1f} us"
                )
    return {
        "environment": dict(environment()),
        "load_before": load_before,
        "load_after": list(os.getloadavg()),
        "warmup_s": DEFAULT_WARMUP_S,
        "rows": rows,
    }


def format_realtime(result: RealtimeJson) -> str:
    """The real-time table as ``iiwa-mj bench --realtime`` prints it."""
    before = ", ".join(f"{x:.2f}" for x in result["load_before"])
    after = ", ".join(f"{x:.2f}" for x in result["load_after"])
    env = result["environment"]
    lines = [
        "iiwa-mj bench --realtime: each tick started at its wall-clock deadline (sleep, then spin), the loop "
        "a run uses with its recorder;",
        f"cpu: {env.get('cpu')} ({env.get('cores')} cores)",
        f"after {result['warmup_s']:g} s of paced warm-up; load average (1, 5, 15 min) {before} before, {after} after",
        "",
        "rate  rows  ticks   misses  per 10k  dropped   lateness p50    p99    max [us]   tick p50   p99 [us]"
        "   work p99 [us]  wall [s]",
    ]
    for row in result["rows"]:
        lines.append(
            f"{row['rate_hz']:>4}  {'on ' if row['collisions'] else 'off'}  {row['ticks']:>6}  {row['misses']:>6}"
            f"  {row['misses_per_10k']:>7.1f}  {row['dropped_slots']:>7}   {1e6 * row['lateness_p50_s']:>12.1f}"
            f"  {1e6 * row['lateness_p99_s']:>6.1f}  {1e6 * row['lateness_max_s']:>8.1f}"
            f"   {1e6 * row['tick_p50_s']:>8.1f}  {1e6 * row['tick_p99_s']:>6.1f}   {1e6 * row['work_p99_s']:>13.1f}"
            f"  {row['wall_time_s']:>8.3f}"
        )
    lines.append(
        "a miss: a tick that started over half a period late, or whose work (the tick and the physics to the "
        "next one) took over a period; dropped: slots skipped after a tick a whole period late (never a "
        "catch-up burst)"
    )
    return "\n".join(lines)
