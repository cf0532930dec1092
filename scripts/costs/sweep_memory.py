"""Memory over a long sweep: the resident set of the driver and of each pool worker, sampled as rows arrive.

Runs a sweep of ``--runs`` short runs (default 10^4: reachable goals, 0.05 s
each, summaries only) on the local pool, and every ``--every`` rows reads
``VmRSS`` of this process (the driver) and of the pool's workers (the
children of the multiprocessing forkserver). Prints the samples and the
growth from the first sample after warm-up to the end.

Run: ``python scripts/costs/sweep_memory.py [--runs N] [--workers W]``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path

from iiwa_mj.sim.soak import resident_kib
from iiwa_mj.sweep.local_engine import LocalEngine, pool_worker_pids
from iiwa_mj.sweep.options import SweepOptions, build_spec
from iiwa_mj.sweep.rows import BatchResult
from iiwa_mj.sweep.runner import run_sweep
from iiwa_mj.sweep.spec import Run


class SampledEngine(LocalEngine):
    """The local pool, sampling memory every ``every`` rows."""

    def __init__(self, workers: int, every: int) -> None:
        super().__init__(workers)
        self.every = every
        self.samples: list[tuple[int, int, list[int]]] = []

    def run(self, runs: Iterable[Run]) -> Iterator[BatchResult]:
        done = 0
        next_sample = 0
        for result in super().run(runs):
            done += len(result.rows)
            if done >= next_sample:
                self.samples.append((done, resident_kib(), [resident_kib(p) for p in pool_worker_pids()]))
                next_sample += self.every
            yield result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=10_000, help="runs (default 10^4)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--every", type=int, default=1000, help="rows between samples")
    parser.add_argument("--max-time", type=float, default=0.05, help="each run's time limit [s]")
    args = parser.parse_args(argv)
    goals = args.runs // 2
    spec = build_spec(SweepOptions(goals_reachable=goals, params={"r": [0.0, 1.0], "max_time_s": [args.max_time]}))
    engine = SampledEngine(args.workers, args.every)
    with tempfile.TemporaryDirectory() as tmp:
        report = run_sweep(spec, Path(tmp), engine=engine, progress=False)
    print(f"{report.ran} runs in {report.wall_s:.1f} s ({report.runs_per_s:.0f} runs/s), statuses {report.statuses}")
    print("| rows done | driver RSS [KiB] | worker RSS [KiB] |")
    print("|---:|---:|---|")
    for done, driver, workers in engine.samples:
        print(f"| {done} | {driver} | {', '.join(map(str, workers))} |")
    first, last = engine.samples[1] if len(engine.samples) > 1 else engine.samples[0], engine.samples[-1]
    worker_growth = [b - a for a, b in zip(first[2], last[2], strict=False)]
    print(
        f"\ngrowth from {first[0]} to {last[0]} rows: driver {last[1] - first[1]:+d} KiB, workers {worker_growth} KiB"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
