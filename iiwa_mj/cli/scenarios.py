"""``iiwa-mj scenarios``: the report's four scenarios (A-close, A-far, B-close, B-far), one row or JSON object each."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from iiwa_mj.arm.loader import load_model
from iiwa_mj.cli.options import RUN_FILES, Subparsers, add_controller_options, add_overwrite, controller_overrides
from iiwa_mj.cli.output import fmt_mm, json_ready
from iiwa_mj.out_dir import check_out_dir
from iiwa_mj.sim.record import RunSummary, save_run
from iiwa_mj.sim.scenarios import SCENARIOS
from iiwa_mj.sim.simulate import RunResult, simulate

SCENARIO_HEADER = (
    f"{'name':<8} {'status':<10} {'ticks':>6} {'sim [s]':>8} {'final [mm]':>10} {'worst<3mm [mm]':>14} "
    f"{'tilt [deg]':>10} {'margin [rad]':>12} {'max speed':>10} {'fixture gave':>12}"
)


def add_parser(sub: Subparsers) -> None:
    """Adds the command to the subcommands ``sub``."""
    scen = sub.add_parser(
        "scenarios",
        help="run the report's four scenarios",
        description="Run A-close, A-far, B-close and B-far and print one row each.",
    )
    scen.add_argument(
        "--out", type=Path, default=None, metavar="DIR", help="save each run under DIR/<name>/ (record + summary)"
    )
    add_overwrite(scen, "runs")
    add_controller_options(scen)


def execute(args: argparse.Namespace) -> int:
    """``iiwa-mj scenarios``: the four scenarios run, a row each (and saved under ``--out``)."""
    overrides = controller_overrides(args)
    configs = [(s.name, s.config(**overrides)) for s in SCENARIOS]  # validate every input before any run
    subfolders = [name for name, _ in configs]
    check_out_dir(args.out, overwrite=args.overwrite, holds=RUN_FILES, subfolders=subfolders, what="a run")
    arm = load_model()
    results: list[tuple[str, RunResult]] = []
    if not args.json:
        print(SCENARIO_HEADER)
    for name, config in configs:
        result = simulate(config, arm)
        results.append((name, result))
        if not args.json:
            print(_scenario_row(name, result.summary), flush=True)
    if args.out is not None:
        for name, result in results:
            save_run(args.out / name, result.record, result.summary, result.config.to_dict())
    if args.json:
        print(json.dumps([json_ready({"name": name, **r.summary.to_dict()}) for name, r in results]))
    elif args.out is not None:
        print(f"saved to {args.out}/")
    return 0


def _scenario_row(name: str, s: RunSummary) -> str:
    return (
        f"{name:<8} {s.status:<10} {s.ticks:>6} {s.sim_time_s:>8.3f} {fmt_mm(s.final_error_m):>10} "
        f"{fmt_mm(s.max_error_after_capture_m, 3):>14} {s.tilt_deg:>10.2f} {s.min_limit_margin_rad:>12.4f} "
        f"{s.max_speed_ratio:>10.6f} {s.fixture_slack_ticks:>12}"
    )
