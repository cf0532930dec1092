"""Markdown tables of saved benchmark results (``iiwa-mj bench --json FILE``), as docs/benchmark.md shows them.

Run: ``python scripts/docs/bench_table.py FILE [FILE ...]``.
"""

from __future__ import annotations

import argparse
import json

from iiwa_mj.bench.report import window_text

RATE_COLUMNS = (
    "rate [Hz]",
    "tick p50 / p95 / p99 / max [us]",
    "floor p50 [us]",
    "tick / floor",
    "p99 / p50",
    "OSQP's own p50 [us]",
    "iterations p50 / p99",
    "loop x real time",
    "converged",
    "ticks A-close / A-far / B-close / B-far",
    "final, worst [mm]",
    "worst after 3 mm [mm]",
    "limit viol.",
    "3 mm viol.",
    "fixture gave",
)


ROWS_COLUMNS = ("without the rows: tick p50 [us]", "its tick / floor", "tick with / without the rows")
"""With the collision rows on, each rate's tick timed without them just after (the rows' cost)."""


def pct(p: dict[str, float]) -> str:
    """p50 / p95 / p99 / max."""
    return f"{p['p50']:.1f} / {p['p95']:.1f} / {p['p99']:.1f} / {p['max']:.1f}"


def row(cells: list[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def table(path: str, result: dict) -> None:
    """Prints the rate sweep, the peers and the first rate's phases of one result."""
    s = result["settings"]
    grid = "x".join(str(v) for v in s["fixture_grid"]) if s["fixture_grid"] else ""
    print(f"\n`{path}`: fixture {s['fixture']} {grid}, {window_text(s)}\n")
    rows_cost = any(x.get("tick_without_rows_us") for x in result["rates"])
    columns = list(RATE_COLUMNS) + (list(ROWS_COLUMNS) if rows_cost else [])
    print(row(columns))
    print(row(["---:"] * len(columns)))
    for x in result["rates"]:
        tick, floor, t = x["tick_us"], x["floor_us"], x["tracking"]
        cells = [
            str(x["rate_hz"]),
            pct(tick),
            f"{floor['p50']:.1f}",
            f"{tick['p50'] / floor['p50']:.2f}",
            f"{tick['p99'] / tick['p50']:.2f}",
            f"{x['osqp_internal_us']['p50']:.1f}",
            f"{x['osqp_iterations']['p50']:.0f} / {x['osqp_iterations']['p99']:.0f}",
            f"{x['realtime_factor']:.1f}",
        ]
        if t is None:
            cells += ["-"] * 7
        else:
            cells += [
                f"{t['converged']}/4",
                " / ".join(str(v) for v in t["ticks_to_converge"].values()),
                f"{1e3 * t['max_final_error_m']:.4f}",
                f"{1e3 * t['max_error_after_capture_m']:.3f}",
                str(t["limit_violations"]),
                str(t["capture_violations"]),
                str(t["fixture_slack_ticks"]),
            ]
        if rows_cost:
            bare, bare_floor = x["tick_without_rows_us"], x["floor_without_rows_us"]
            cells += [
                f"{bare['p50']:.1f}",
                f"{bare['p50'] / bare_floor['p50']:.2f}",
                f"{tick['p50'] / bare['p50']:.2f}",
            ]
        print(row(cells))
    if "peers" in result:
        base = result["peer_baseline_us"]
        print(f"\nPeers, same task, limits and dt, same run (ours: tick + forward kinematics = {base:.1f} us p50):\n")
        print(row(["peer", "tick p50 / p95 / p99 / max [us]", "its p50 / ours"]))
        print(row(["---", "---", "---:"]))
        for name, peer in result["peers"].items():
            print(row([name, pct(peer["tick_us"]), f"{result['peer_ratio_p50'][name]:.1f}"]))
    first = result["rates"][0]
    print(f"\nPhases at {first['rate_hz']} Hz:\n")
    print(row(["phase", "p50 / p95 / p99 / max [us]"]))
    print(row(["---", "---"]))
    for name, p in first["phases_us"].items():
        print(row([name, pct(p)]))
    print(row(["mj_jacSite alone", pct(first["jacobian_alone_us"])]))
    print(row(["OSQP's own timers", pct(first["osqp_internal_us"])]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("files", nargs="+", metavar="FILE", help="a saved benchmark (iiwa-mj bench --json FILE)")
    for path in parser.parse_args().files:
        with open(path) as f:
            table(path, json.load(f))


if __name__ == "__main__":
    main()
