"""The any-start study's table (SPEC "Beyond the report"; docs/controller.md, "Any start") from its sweep's results.

The study is the sweep ``scripts/studies/any_start.toml``: 1000 starts uniform in
the central 90 % of every joint range, each paired with a reachable goal, at
r = 0 and r = 1 (the built-in iiwa, 500 Hz, fixture and collision rows on,
10 s). Run it (or resume it) with ``iiwa-mj sweep``, then print its table by
r, with the checks the study must pass: joint limit and speed limit
violations, the largest error once within the fixture's 3 mm, and the runs
that made a recovery.

    iiwa-mj sweep --file scripts/studies/any_start.toml --out DIR --workers 2
    python scripts/studies/any_start.py DIR
    python scripts/studies/any_start.py media/any-start/after --before media/any-start/before

``--before`` adds the rows of an earlier folder of the same study (made by
an earlier version of the code). A smaller draw of the same kind, for a quick
look: ``iiwa-mj sweep --out DIR --goals-reachable 20 --starts-random 20
--pair-starts --seed 1 --r 0 1``.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import csv
import multiprocessing
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from iiwa_mj.control.fixture import CAPTURE_RADIUS_M
from iiwa_mj.sweep.journal import RESULTS_FILE

STATUSES = (
    "converged",
    "blocked",
    "joint_limits",
    "local_minimum",
    "no_path",
    "unreachable",
    "time_limit",
    "stuck",
    "error",
)
LIMIT_TOLERANCE_RAD = 1e-9
"""A margin to a joint limit below minus this [rad], or a speed ratio above 1 plus it, is a violation."""
FIXTURE_RADIUS_M = CAPTURE_RADIUS_M


def run_in_pool(
    fn: Callable[..., dict[str, object]], jobs: Sequence[tuple[object, ...]], workers: int
) -> list[dict[str, object]]:
    """``fn(*job)`` for every job in a pool of ``workers`` processes (forkserver), a progress line on stderr;
    the results in the jobs' order (the pose-goal and reach studies' pool)."""
    rows: list[dict[str, object] | None] = [None] * len(jobs)
    start = time.perf_counter()
    with cf.ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("forkserver")) as pool:
        futures = {pool.submit(fn, *job): k for k, job in enumerate(jobs)}
        for done, future in enumerate(cf.as_completed(futures), 1):
            rows[futures[future]] = future.result()
            wall = time.perf_counter() - start
            print(f"\r{done}/{len(jobs)} runs, {wall:.0f} s", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    return [row for row in rows if row is not None]


def read_rows(folder: Path) -> list[dict[str, str]]:
    with open(folder / RESULTS_FILE, newline="") as f:
        return list(csv.DictReader(f))


def table(label: str, rows: list[dict[str, str]]) -> list[str]:
    """The table's lines for one sweep folder, one per r."""
    lines = []
    for r in sorted({row["r"] for row in rows}, key=float):
        group = [row for row in rows if row["r"] == r]
        counts = {
            s: sum(row["status"] == s or (s == "error" and row["error_kind"] != "") for row in group) for s in STATUSES
        }
        done = [row for row in group if row["error_kind"] == ""]
        times = np.array([float(row["sim_time_s"]) for row in done if row["converged"] == "True"])
        tilts = np.array([float(row["tilt_deg"]) for row in done])
        n = len(group)
        cells = [
            label,
            r,
            f"{counts['converged']} ({100.0 * counts['converged'] / n:.1f} %)",
            *(str(counts[s]) for s in STATUSES[1:]),
            f"{np.median(times):.2f}" if times.size else "-",
            f"{np.percentile(times, 95):.2f}" if times.size else "-",
            f"{np.median(tilts):.1f}" if tilts.size else "-",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def checks(rows: list[dict[str, str]]) -> str:
    """Limit, speed and fixture violations over every run, and the recoveries made."""
    done = [row for row in rows if row["error_kind"] == ""]
    margins = np.array([float(row["min_limit_margin_rad"]) for row in done])
    speeds = np.array([float(row["max_speed_ratio"]) for row in done])
    captured = [float(row["max_error_after_capture_m"]) for row in done if row["max_error_after_capture_m"] != ""]
    limit_bad = int(np.count_nonzero(margins < -LIMIT_TOLERANCE_RAD))
    speed_bad = int(np.count_nonzero(speeds > 1.0 + LIMIT_TOLERANCE_RAD))
    fixture_bad = sum(e > FIXTURE_RADIUS_M for e in captured)
    text = (
        f"{len(done)} runs: {limit_bad} joint limit violations (smallest margin {margins.min():.3g} rad), "
        f"{speed_bad} speed limit violations (largest speed ratio {speeds.max():.6f}), "
        f"{fixture_bad} runs left the 3 mm sphere once within it (worst {1e3 * max(captured, default=0.0):.5f} mm)"
    )
    if "recoveries" in rows[0]:
        recovered = {
            r: sum(int(row["recoveries"] or 0) > 0 for row in done if row["r"] == r) for r in {row["r"] for row in done}
        }
        text += "; runs that made a recovery: " + ", ".join(f"r = {r}: {k}" for r, k in sorted(recovered.items()))
    return text


def main(argv: list[str] | None = None) -> int:
    """Prints the table of the sweep folder (and of ``--before``) and the study's checks."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("out", type=Path, metavar="DIR", help="the study's sweep folder (its results.csv)")
    parser.add_argument("--before", type=Path, help="an earlier sweep folder of the same study")
    args = parser.parse_args(argv)
    header = (
        "| | r | converged | " + " | ".join(STATUSES[1:]) + " | time median [s] | time p95 [s] | tilt median [deg] |"
    )
    print(header)
    print("|---|---:|---:|" + "---:|" * (len(STATUSES) - 1) + "---:|---:|---:|")
    folders = ([("before", args.before)] if args.before else []) + [("after" if args.before else "", args.out)]
    for label, folder in folders:
        for line in table(label, read_rows(folder)):
            print(line)
    for label, folder in folders:
        print(f"\n{label or args.out}: {checks(read_rows(folder))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
