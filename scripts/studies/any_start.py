"""The any-start study (SPEC "Beyond the report", README "Any start"): reachable goals from random starts.

The sampling is the sweep command's (``iiwa-mj sweep --goals-reachable N
--starts-random N --pair-starts --r 0 1``): starts uniform in the central 90 %
of every joint range, goals the tip of another such pose at least 0.1 m above
the floor and 0.15 m from the base axis; the built-in iiwa, tip 0.1 m,
500 Hz, fixture on, 10 s. This script runs it into a sweep folder (resuming
one that is there) and prints the README's table from its results.csv, with
the checks the study must pass: joint limit and speed limit violations, and
the largest error once within the fixture's 3 mm.

    python scripts/any_start.py --out DIR [--pairs 1000] [--seed 1] [--workers 2]
    python scripts/any_start.py --out DIR --before OLD_DIR     # also the rows of an earlier sweep folder
    python scripts/any_start.py --out media/any-start/after --before media/any-start/before --no-run

``--before`` reads a folder as it is (no run): the study made by an earlier
version of the code with the same command. ``--no-run`` reads ``--out`` as it
is too (the committed study keeps its results.csv, not its journal).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np

from iiwa_mj.sweep.core import RESULTS_FILE, build_spec, run_sweep
from iiwa_mj.sweep.engines import LocalEngine

STATUSES = ("converged", "blocked", "joint_limits", "local_minimum", "unreachable", "time_limit", "stuck", "error")
LIMIT_TOLERANCE_RAD = 1e-9
"""A margin to a joint limit below minus this [rad], or a speed ratio above 1 plus it, is a violation."""
FIXTURE_RADIUS_M = 3e-3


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


def run(args: argparse.Namespace) -> None:
    """Runs (or resumes) the study into ``args.out``."""
    spec = build_spec(
        {
            "goals_reachable": args.pairs,
            "starts_random": args.pairs,
            "pair_starts": True,
            "seed": args.seed,
            "params": {"r": [0.0, 1.0]},
        }
    )
    report = run_sweep(spec, args.out, engine=LocalEngine(workers=args.workers), progress=True)
    print(f"{report.ran} run now; statuses {json.dumps(report.statuses, sort_keys=True)}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, required=True, help="the sweep folder (resumed if it is there)")
    parser.add_argument("--pairs", type=int, default=1000, help="start-goal pairs per r (default 1000)")
    parser.add_argument("--seed", type=int, default=1, help="seed of the starts and goals (default 1)")
    parser.add_argument("--workers", type=int, default=None, help="pool workers (default: every core)")
    parser.add_argument("--before", type=Path, help="an earlier sweep folder of the same study, read as it is")
    parser.add_argument("--no-run", action="store_true", help="only print the table of --out's results.csv")
    args = parser.parse_args(argv)
    if not args.no_run:
        run(args)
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
