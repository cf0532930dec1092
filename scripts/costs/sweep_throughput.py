"""A sweep's throughput: the local pool at 1 and 2 workers and Ray against a plain loop over ``simulate``.

Runs one sweep (by default 1000 runs: 500 reachable goals at r = 0 and r = 1,
3 s each, the built-in iiwa) several ways, one after another on this machine,
each into a fresh folder:

- ``loop``: a plain Python loop over :func:`iiwa_mj.sweep.rows.run_row` in this
  process (the work of a sweep without any engine: the yardstick);
- ``local-1``, ``local-2``: ``iiwa-mj sweep``'s process pool;
- ``ray``: a local Ray instance of 2 CPUs (when ray is installed).

For each: wall time, runs/s, the per-run wall cost against the loop's
(workers times wall over runs), the time to the first result (start-up), CPU
seconds per run in the workers; and whether its results.csv equals the
loop's byte for byte. From the loop's CPU seconds per run, the projected wall
time of a 10^6-run sweep on a 256-core Ray cluster (perfect scaling, plus
the measured start-up).

Run: ``python scripts/costs/sweep_throughput.py [--goals N] [--max-time S] [--engines loop local-1 local-2 ray]``.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import tempfile
import time
from collections.abc import Iterable, Iterator
from pathlib import Path

from iiwa_mj.sweep.engine import Engine
from iiwa_mj.sweep.journal import RESULTS_FILE
from iiwa_mj.sweep.local_engine import LocalEngine
from iiwa_mj.sweep.options import SweepOptions, build_spec
from iiwa_mj.sweep.rows import BatchResult, run_row
from iiwa_mj.sweep.runner import run_sweep
from iiwa_mj.sweep.spec import Run

ENGINES = ("loop", "local-1", "local-2", "ray")


class _Loop:
    """No engine: every run in this process, one after another (each its own 'task')."""

    name = "loop"
    workers = 1

    def run(self, runs: Iterable[Run]) -> Iterator[BatchResult]:
        for run in runs:
            started = time.process_time()
            row = run_row(run)
            yield BatchResult([row], time.process_time() - started)

    def close(self) -> None:
        pass


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--goals", type=int, default=500, help="reachable goals (runs: twice this, r = 0 and 1)")
    parser.add_argument("--max-time", type=float, default=3.0, help="each run's time limit [s] (default 3)")
    parser.add_argument("--engines", nargs="+", choices=ENGINES, default=list(ENGINES))
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    params = {"r": [0.0, 1.0], "max_time_s": [args.max_time]}
    spec = build_spec(SweepOptions(goals_reachable=args.goals, seed=args.seed, params=params))
    engines = [e for e in args.engines if e != "ray" or importlib.util.find_spec("ray") is not None]
    print(f"{spec.count} runs ({args.goals} reachable goals x r in (0, 1), {args.max_time:g} s each)")
    print(
        "| engine | workers | wall [s] | runs/s | per-run wall x workers / loop's | first result [s] | "
        "CPU s per run | table = loop's |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---|")
    results: dict[str, tuple[float, float, bytes, float, float]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in engines:
            out = Path(tmp) / name
            engine: Engine
            if name == "loop":
                engine = _Loop()
            elif name == "ray":
                from iiwa_mj.sweep.ray_engine import RayEngine

                engine = RayEngine(workers=2)
            else:
                engine = LocalEngine(workers=int(name.split("-")[1]))
            started = time.perf_counter()
            try:
                report = run_sweep(spec, out, engine=engine, progress=False)
            finally:
                engine.close()
            wall = time.perf_counter() - started
            table = (out / RESULTS_FILE).read_bytes()
            results[name] = (wall, report.startup_s, table, report.cpu_s_per_run, report.workers)
            loop = results.get("loop")
            per_run = wall * report.workers / report.ran
            ratio = f"{per_run / (loop[0] / spec.count):.3f}" if loop else "-"
            same = "yes" if loop and table == loop[2] else ("-" if not loop else "NO")
            print(
                f"| {name} | {report.workers} | {wall:.1f} | {report.ran / wall:.1f} | {ratio} | "
                f"{report.startup_s:.2f} | {report.cpu_s_per_run:.4f} | {same} |",
                flush=True,
            )
    if "local-1" in results and "local-2" in results:
        print(f"\nlocal 2 workers / 1 worker, runs/s: {results['local-1'][0] / results['local-2'][0]:.2f}")
    if "ray" in results and "local-2" in results:
        print(f"ray / local 2 workers, runs/s: {results['local-2'][0] / results['ray'][0]:.2f}")
    if "loop" in results:
        cpu = results["loop"][3]
        startup = results.get("ray", results["loop"])[1]
        hours = (1e6 * cpu / 256 + startup) / 3600
        print(
            f"projected 10^6 runs on 256 cores: {1e6 * cpu:.0f} CPU s / 256 = {hours:.2f} h (at {cpu:.4f} CPU s a run)"
        )
    return 0 if all(r[2] == results[engines[0]][2] for r in results.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
