"""The pacer on a scripted clock: an absolute schedule without drift, a late tick at once, missed slots dropped
rather than caught up, its figures; and a paced run that moves as an unpaced one."""

from __future__ import annotations

import time

import numpy as np
import pytest

from iiwa_mj.sim.config import RunConfig
from iiwa_mj.sim.realtime import CHUNK_TICKS, Pacer
from iiwa_mj.sim.simulate import simulate

PERIOD_NS = 1_000_000  # 1 kHz


class FakeClock:
    """A wall clock that only moves when the test (work) or the pacer (sleep, spin) moves it."""

    def __init__(self) -> None:
        self.now = 10_000_000_000
        self.sleeps: list[float] = []

    def __call__(self) -> int:
        self.now += 100  # every reading costs 0.1 us: the spin ends
        return self.now

    def sleep(self, seconds: float) -> None:
        self.sleeps.append(seconds)
        self.now += int(seconds * 1e9) + 70_000  # Linux oversleeps: 70 us here

    def work(self, ns: int) -> None:
        self.now += ns


def _pacer(clock: FakeClock) -> Pacer:
    return Pacer(1000, clock=clock, sleep=clock.sleep)


def test_ticks_start_on_an_absolute_schedule_without_drift() -> None:
    clock = FakeClock()
    pacer = _pacer(clock)
    starts = []
    for k in range(1000):
        assert pacer.wait(k)
        starts.append(clock.now)
        clock.work(300_000)  # 0.3 ms of work a tick
    pacer.finish()
    offsets = np.array(starts) - starts[0] - PERIOD_NS * np.arange(1000)
    assert offsets.min() >= 0 and offsets.max() < 1_000  # each within a microsecond of its deadline, no drift
    figures = pacer.figures()
    assert figures["deadline_misses"] == 0 and figures["dropped_slots"] == 0
    assert figures["lateness_max_s"] < 1e-6
    assert figures["wall_time_s"] == pytest.approx(0.9993, abs=1e-4)  # 999 periods and the last tick's work
    assert all(s > 0 for s in clock.sleeps)  # it slept (then spun the last 0.2 ms), rather than spin the period


def test_a_late_tick_runs_at_once_and_the_schedule_is_not_shifted() -> None:
    clock = FakeClock()
    pacer = _pacer(clock)
    starts = []
    for k in range(6):
        assert pacer.wait(k)
        starts.append(clock.now)
        clock.work(1_600_000 if k == 2 else 200_000)  # tick 2 overruns: tick 3 starts 0.6 ms late
    pacer.finish()
    assert starts[3] - starts[0] == pytest.approx(3.6e6, abs=1e3)  # at once, not at its deadline
    assert starts[4] - starts[0] == pytest.approx(4e6, abs=1e3)  # back on the grid: no catch-up, no shift
    lateness = pacer.lateness_s
    assert lateness[3] == pytest.approx(0.6e-3, abs=1e-6)
    figures = pacer.figures()
    assert figures["deadline_misses"] == 2  # tick 2's work overran, tick 3 started over half a period late
    assert figures["dropped_slots"] == 0


def test_a_tick_whole_periods_late_drops_the_missed_slots_instead_of_a_burst() -> None:
    clock = FakeClock()
    pacer = _pacer(clock)
    starts = []
    for k in range(6):
        assert pacer.wait(k)
        starts.append(clock.now)
        clock.work(3_500_000 if k == 1 else 100_000)  # a stall of 3.5 periods
    pacer.finish()
    assert starts[2] - starts[0] == pytest.approx(4.5e6, abs=1e3)  # late by 2.5 periods, at once
    # The next ticks take the grid's next slots: 5, 6, 7 periods from the first, one period apart, no burst.
    np.testing.assert_allclose(np.diff(starts[2:]), [0.5e6, 1e6, 1e6], atol=1e3)
    assert pacer.dropped_slots == 2
    assert pacer.figures()["deadline_misses"] == 2


def test_an_unpaced_pacer_never_sleeps_and_halt_ends_before_the_next_tick() -> None:
    clock = FakeClock()
    pacer = Pacer(1000, realtime=False, clock=clock, sleep=clock.sleep)
    for k in range(3):
        assert pacer.wait(k)
        clock.work(50_000)
    pacer.halt = True
    assert not pacer.wait(3)
    pacer.finish()
    assert clock.sleeps == [] and pacer.ticks == 3
    figures = pacer.figures()
    assert figures["lateness_max_s"] == 0.0 and figures["paced"] is False
    np.testing.assert_allclose(pacer.work_s, 50e-6, atol=1e-6)


def test_a_halt_during_the_last_tick_still_closes_its_work_and_the_wall_time() -> None:
    """A loop that ends on its tick limit right after the halt came calls no wait: finish closes the tick."""
    clock = FakeClock()
    pacer = _pacer(clock)
    for k in range(3):
        assert pacer.wait(k)
        clock.work(200_000)
    pacer.halt = True
    pacer.finish()
    assert pacer.work_s[-1] == pytest.approx(200e-6, abs=1e-6)
    assert pacer.figures()["wall_time_s"] == pytest.approx(2.2e-3, abs=1e-5)


def test_an_unpaced_pacer_longer_than_a_block_gives_its_figures() -> None:
    clock = FakeClock()
    pacer = Pacer(1000, realtime=False, clock=clock, sleep=clock.sleep)
    ticks = 70_000  # over CHUNK_TICKS: the lateness blocks were never extended
    for k in range(ticks):
        pacer.wait(k)
    pacer.finish()
    figures = pacer.figures()
    assert figures["ticks"] == ticks and figures["lateness_max_s"] == 0.0
    assert len(pacer.lateness_s) == len(pacer.work_s) == ticks


def test_a_paced_run_moves_as_the_unpaced_one_and_reports_its_figures() -> None:
    config = RunConfig(goal=(-0.5, 0.0, 0.1), max_time_s=0.3, rate_hz=500)
    plain = simulate(config)
    paced = simulate(RunConfig(goal=(-0.5, 0.0, 0.1), max_time_s=0.3, rate_hz=500, realtime=True))
    for name in ("q", "q_cmd", "dq", "tip", "error"):
        np.testing.assert_array_equal(getattr(plain.record, name), getattr(paced.record, name))
    assert "realtime" not in plain.summary.to_dict()
    figures = paced.summary.to_dict()["realtime"]
    assert figures["ticks"] == paced.summary.ticks == 150
    assert figures["wall_time_s"] >= 0.298  # 149 periods at least, on the wall clock
    for key in ("lateness_p50_s", "lateness_p99_s", "lateness_max_s", "deadline_misses"):
        assert key in figures


def test_the_pacers_running_count_of_misses_is_its_figure() -> None:
    """The running count of deadline misses ends equal to the pacer's own figure, paced with late ticks, and an
    unpaced pacer past its first block of figures reports them (lateness 0)."""
    paced = Pacer(500)
    k = 0
    while paced.wait(k):
        if k % 37 == 5:
            time.sleep(0.003)  # a tick whose work overruns, and makes the next late
        k += 1
        paced.halt = k == 300
    paced.finish()
    assert paced.misses == paced.figures()["deadline_misses"] > 0
    unpaced = Pacer(500, realtime=False)
    for k in range(CHUNK_TICKS + 10):
        unpaced.wait(k)
    unpaced.finish()
    figures = unpaced.figures()
    assert figures["ticks"] == CHUNK_TICKS + 10 and figures["lateness_max_s"] == 0.0
    assert unpaced.misses == figures["deadline_misses"]
