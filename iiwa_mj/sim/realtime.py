"""Pacing the loop to the wall clock: each tick starts at its deadline on an absolute schedule.

Tick ``k`` is due at ``t0 + k T`` on the wall clock (``T`` the control period,
``t0`` the first tick's start): the pacer sleeps until ``SPIN_S`` before it,
then spins to it, so sleeps that overshoot cost nothing and the schedule
never drifts. A tick that is due already runs at once. One that starts a
whole period or more late drops the slots it missed instead of running
ticks back to back to catch up: the next tick is due at the next slot of the
same grid (the schedule is never shifted), and the dropped slots are counted.
Simulated time is untouched: every tick still advances it by exactly ``T``.

The figures (:meth:`Pacer.figures`, the summary's ``realtime`` block):
``lateness`` is how late each tick started against its due time;
``deadline_misses`` counts the ticks that started more than half a period
late or whose work (the tick and the physics to the next one) overran its
period; ``wall_time_s`` runs from the first tick's start to the last tick's
end. A pacer that does not sleep (``realtime=False``, the loop as fast as the
CPU allows) still times each tick's work; its lateness is 0.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from iiwa_mj.validation import finite_number

SPIN_S = 2e-4
"""The pacer sleeps until this long before a deadline [s] and spins the rest: Linux's sleeps overshoot by
some 50 to 100 us, and a spin of this length costs a fifth of a 1 kHz period."""

CHUNK_TICKS = 65_536
"""Ticks a block of the pacer's figures holds: a live run of hours keeps 16 bytes a tick, not a fixed array."""


class Pacer:
    """Starts each tick at its wall-clock deadline (module docstring) and keeps the figures of every tick.

    The loop calls :meth:`wait` at the start of every tick and :meth:`finish` after the last.

    Args:
        rate_hz: The control rate [Hz].
        realtime: Sleep to the deadlines; False: no waiting, only the work's times.
        spin_s: How long before a deadline the sleep ends and the spin starts [s].
        clock: The wall clock [ns] (``time.perf_counter_ns``; a test may hand in its own).
        sleep: Sleeps the seconds it is given (``time.sleep``).
    """

    def __init__(
        self,
        rate_hz: float,
        realtime: bool = True,
        spin_s: float = SPIN_S,
        clock: Callable[[], int] = time.perf_counter_ns,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        rate = finite_number(rate_hz, "rate_hz", minimum=0.0, strict=True, unit="Hz")
        self.period_ns = int(round(1e9 / rate))
        self.realtime = bool(realtime)
        self._spin_ns = int(round(finite_number(spin_s, "spin_s", minimum=0.0, maximum=1.0, unit="s") * 1e9))
        self._clock, self._sleep = clock, sleep
        self._t0 = 0
        self._due = 0
        self._start = 0
        self._end = 0
        self.ticks = 0
        """Ticks started so far."""
        self.dropped_slots = 0
        """Deadline slots skipped after ticks that started a whole period or more late."""
        self.halt = False
        """Set (by an observer, a signal handler, a viewer) to end the loop before its next tick."""
        self.misses = 0
        """Deadline misses so far (a live client's running count; :meth:`figures` counts the same)."""
        self._late = False  # whether the tick under way started over half a period late
        self._open = False  # a tick has started whose work is not closed yet
        self._lateness: list[np.ndarray] = [np.zeros(CHUNK_TICKS, dtype=np.int64)]
        self._work: list[np.ndarray] = [np.zeros(CHUNK_TICKS, dtype=np.int64)]

    def wait(self, k: int) -> bool:
        """Waits for tick ``k``'s deadline and starts it; returns False, without starting it, once halted."""
        now = self._clock()
        if self.ticks:
            self._close(now)
        if self.halt:
            self._end = now
            self._open = False
            return False
        if not self.ticks:
            self._t0 = self._due = now
        elif self.realtime:
            period = self.period_ns
            due = self._due + period
            if now < due:
                ahead = due - now - self._spin_ns
                if ahead > 0:
                    self._sleep(ahead * 1e-9)
                while self._clock() < due:  # the spin: the last stretch to the deadline
                    pass
                now = self._clock()
            self._put(self._lateness, self.ticks, now - due)
            self._late = 2 * (now - due) > period
            if now - due >= period:  # a whole period late: drop the missed slots, on the same grid
                missed = (now - due) // period
                self.dropped_slots += missed
                due += missed * period
            self._due = due
        self._start = now
        self.ticks += 1
        self._open = True
        return True

    def finish(self) -> None:
        """Closes the last tick's work (after the loop's last physics step)."""
        now = self._clock()
        if self._open:  # the last tick's work ends here (also when halt came during it, with no wait after)
            self._close(now)
            self._open = False
            self._end = now
        elif not self.ticks:
            self._end = self._t0 = now

    def _close(self, now: int) -> None:
        """Ends the last tick's work at ``now`` and counts it if it missed its deadline."""
        work = now - self._start
        self._put(self._work, self.ticks - 1, work)
        if self._late or work > self.period_ns:
            self.misses += 1
        self._late = False

    def _put(self, chunks: list[np.ndarray], i: int, value: int) -> None:
        block, offset = divmod(i, CHUNK_TICKS)
        while block >= len(chunks):
            chunks.append(np.zeros(CHUNK_TICKS, dtype=np.int64))
        chunks[block][offset] = value

    def _values(self, chunks: list[np.ndarray]) -> np.ndarray:
        values = np.concatenate(chunks)[: self.ticks]
        if len(values) < self.ticks:  # an unpaced run never writes its lateness: 0 past the blocks written
            values = np.concatenate([values, np.zeros(self.ticks - len(values), dtype=np.int64)])
        return values

    @property
    def lateness_s(self) -> np.ndarray:
        """Each tick's lateness [s], (ticks,)."""
        return self._values(self._lateness) * 1e-9

    @property
    def work_s(self) -> np.ndarray:
        """Each tick's work, from its start to the next tick's wait (the tick and its physics) [s], (ticks,)."""
        return self._values(self._work) * 1e-9

    def figures(self) -> dict[str, object]:
        """The ``realtime`` block of the summary (module docstring)."""
        lateness, work = self.lateness_s, self.work_s
        period = self.period_ns * 1e-9
        return {
            "paced": self.realtime,
            "ticks": self.ticks,
            "period_s": period,
            "lateness_p50_s": float(np.percentile(lateness, 50)) if self.ticks else 0.0,
            "lateness_p99_s": float(np.percentile(lateness, 99)) if self.ticks else 0.0,
            "lateness_max_s": float(lateness.max()) if self.ticks else 0.0,
            "deadline_misses": self.misses,
            "dropped_slots": int(self.dropped_slots),
            "work_p99_s": float(np.percentile(work, 99)) if self.ticks else 0.0,
            "wall_time_s": (self._end - self._t0) * 1e-9,
        }
