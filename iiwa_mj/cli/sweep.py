"""``iiwa-mj sweep``: the product of goals (or trajectories), starts and parameters run into a folder, one row per
run, resumable; ``--file`` reads the sweep from TOML instead of the flags.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import time
from pathlib import Path

from iiwa_mj.arm.profile import load_profile
from iiwa_mj.cli.goal_options import add_orientation_kind, add_path_shape_options
from iiwa_mj.cli.options import Subparsers
from iiwa_mj.control.orientation import DEFAULT_ORIENTATION_TOLERANCE_DEG, MAX_ORIENTATION_TOLERANCE_DEG
from iiwa_mj.errors import InvalidInputError
from iiwa_mj.sim.trajectory import (
    DEFAULT_PATH_SPEED,
    PATH_NAMES,
)
from iiwa_mj.sweep.engine import ENGINES
from iiwa_mj.sweep.files import load_sweep_file
from iiwa_mj.sweep.options import SweepOptions, build_spec
from iiwa_mj.sweep.spec import PARAMS
from iiwa_mj.sweep.trajectories import TrajectoryOptions

SWEEP_AXIS_OPTIONS = (
    "goal",
    "goals_csv",
    "goals_grid",
    "goals_random",
    "goals_box",
    "goals_shell",
    "goals_reachable",
    "goal_quat",
    "goal_axis",
    "q0",
    "starts_random",
    "waypoints",
    "path",
    "path_speed",
    "path_center",
    "path_size",
    "path_laps",
    "path_normal",
    "path_axis",
    "path_ramp",
    "track_from",
)
"""The sweep's axis options (fields of :class:`~iiwa_mj.sweep.options.SweepOptions`), as argparse names them."""


def add_parser(sub: Subparsers) -> None:
    """Adds the command to the subcommands ``sub``."""
    sweep = sub.add_parser(
        "sweep",
        help="run the product of goals, starts and parameters, one row per run",
        description="Run every combination of the goal axis (or the trajectory axis: waypoint files, named paths "
        "at several speeds), the start axis and each parameter given several values, on a local process pool "
        "(default) or a Ray cluster, into DIR: journal.jsonl (one row per finished run, as it finishes), "
        "results.csv sorted by id at the end. Rerun the same sweep into DIR to run only what is missing.",
    )
    sweep.add_argument("--out", type=Path, required=True, metavar="DIR", help="the sweep's folder (required)")
    sweep.add_argument("--file", type=Path, default=None, metavar="SWEEP.toml", help="the sweep as a TOML file")
    _add_goal_options(sweep)
    _add_trajectory_options(sweep)
    _add_start_options(sweep)
    _add_param_options(sweep)
    sweep.add_argument("--seed", type=int, default=None, help="seed of every random axis and of the noise (default 0)")
    sweep.add_argument(
        "--arm",
        type=Path,
        action="append",
        default=None,
        metavar="PROFILE",
        help="an arm profile; repeat (default iiwa)",
    )
    _add_engine_options(sweep)
    sweep.add_argument("--dry-run", action="store_true", help="print the run count and the first runs, run nothing")
    sweep.add_argument("--plot", action="store_true", help="then draw the sweep's figures into DIR/plots/")
    sweep.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")


def _add_goal_options(parser: argparse.ArgumentParser) -> None:
    """Adds the goal group: the ways to give the goals, exactly one."""
    goals = parser.add_argument_group("goals (exactly one)")
    goals.add_argument(
        "--goal", type=float, nargs=3, action="append", default=None, metavar=("X", "Y", "Z"), help="a goal [m]; repeat"
    )
    goals.add_argument(
        "--goals-csv",
        type=Path,
        default=None,
        metavar="FILE",
        help="goals from a CSV with the columns x, y, z [m], and optionally qw, qx, qy, qz (each row's full pose, "
        "w first) or ax, ay, az (its tool axis, roll free)",
    )
    goals.add_argument(
        "--goals-grid", type=float, nargs=9, default=None, metavar="V", help="X0 X1 NX Y0 Y1 NY Z0 Z1 NZ: a grid [m]"
    )
    goals.add_argument("--goals-random", type=int, default=None, metavar="N", help="N random goals (in a box or shell)")
    goals.add_argument(
        "--goals-box", type=float, nargs=6, default=None, metavar="V", help="with --goals-random: X0 X1 Y0 Y1 Z0 Z1 [m]"
    )
    goals.add_argument(
        "--goals-shell",
        type=float,
        nargs=2,
        default=None,
        metavar=("R0", "R1"),
        help="with --goals-random: a shell around the shoulder [m]",
    )
    goals.add_argument(
        "--goals-reachable",
        type=int,
        default=None,
        metavar="N",
        help="N goals the arm reaches: tips of random configurations in the central 90%% of its ranges, "
        "0.1 m above the floor, 0.15 m from the base axis",
    )
    orientation = parser.add_argument_group(
        "goal orientation (at most one, the same for every goal; default none, or a goals CSV's own columns)"
    )
    add_orientation_kind(
        orientation,
        "the full pose: the tip site frame's goal orientation in the world, a quaternion (w first), as "
        "`iiwa-mj run --goal-quat`",
        "the tool axis only, a direction in the world (the roll free), as `iiwa-mj run --goal-axis`",
    )


def _add_trajectory_options(parser: argparse.ArgumentParser) -> None:
    """Adds the trajectory group: waypoint files and named paths at several speeds, in place of the goals."""
    moving = parser.add_argument_group(
        "trajectories (in place of the goals: each run follows one, its tip starting on its first point unless "
        "starts are given; as `iiwa-mj run --waypoints`, `--path`)"
    )
    moving.add_argument(
        "--waypoints",
        type=Path,
        nargs="+",
        default=None,
        metavar="FILE.csv",
        help="waypoint files (t,x,y,z[,vx,vy,vz])",
    )
    moving.add_argument("--path", choices=PATH_NAMES, nargs="+", default=None, help="named paths")
    moving.add_argument(
        "--path-speed",
        type=float,
        nargs="+",
        default=None,
        metavar="V",
        help=f"the paths' speeds [m/s], an axis (default {DEFAULT_PATH_SPEED:g})",
    )
    add_path_shape_options(moving, with_defaults=False)


def _trajectory_options(args: argparse.Namespace) -> TrajectoryOptions | None:
    """The trajectory flags as options, or None when none is given."""
    options = TrajectoryOptions(
        waypoints=args.waypoints,
        path=args.path,
        speed=args.path_speed,
        center=args.path_center,
        size=args.path_size,
        laps=args.path_laps,
        normal=args.path_normal,
        axis=args.path_axis,
        ramp_s=args.path_ramp,
        track_from_s=args.track_from,
    )
    return None if options == TrajectoryOptions() else options


def _add_start_options(parser: argparse.ArgumentParser) -> None:
    """Adds the start group: given starts, random ones, and their pairing with the goals."""
    starts = parser.add_argument_group("starts (default: the arm's start pose)")
    starts.add_argument(
        "--q0", type=float, nargs="+", action="append", default=None, metavar="Q", help="a start [rad]; repeat"
    )
    starts.add_argument(
        "--starts-random",
        type=int,
        default=None,
        metavar="N",
        help="N starts uniform in the central 90%% of the ranges",
    )
    starts.add_argument(
        "--pair-starts", action="store_true", help="pair the i-th start with the i-th goal (no product)"
    )


_PARAM_HELP = {
    "collisions": "collision rows: on (the default, as in a run) or off (the bare controller); both: an axis",
    "orientation_tolerance_deg": f"orientation_tolerance_deg [deg], in (0, {MAX_ORIENTATION_TOLERANCE_DEG:g}] "
    f"(default {DEFAULT_ORIENTATION_TOLERANCE_DEG:g}); with a goal orientation only",
}
"""The help of a parameter flag that says more than its field and unit."""


def _add_param_options(parser: argparse.ArgumentParser) -> None:
    """Adds a flag per RunConfig field a sweep may give several values (:data:`PARAMS`)."""
    params = parser.add_argument_group("parameters (each value a run; several values an axis)")
    for field, (flag, unit) in PARAMS.items():
        kind = str if field in ("fixture", "collisions") else int if field == "rate_hz" else float
        params.add_argument(
            f"--{flag}",
            dest=f"param_{field}",
            type=kind,
            nargs="+",
            default=None,
            metavar="V",
            help=_PARAM_HELP.get(field, f"{field}{f' [{unit}]' if unit else ''}"),
        )


def _add_engine_options(parser: argparse.ArgumentParser) -> None:
    """Adds the engine group: local pool or Ray, the workers, the batch size, a cluster."""
    engine = parser.add_argument_group("engine")
    engine.add_argument(
        "--engine", choices=list(ENGINES), default="local", help="local process pool or Ray (default local)"
    )
    engine.add_argument(
        "--workers", type=int, default=None, help="worker processes (local) or CPUs (local Ray); default all"
    )
    engine.add_argument(
        "--batch", type=int, default=None, metavar="N", help="runs per task (default: about 1 s of work)"
    )
    engine.add_argument(
        "--address",
        default=None,
        help="with --engine ray: join the cluster at HOST:PORT, with its token from RAY_AUTH_TOKEN, "
        "RAY_AUTH_TOKEN_PATH or ~/.ray/auth_token (without it: a new local instance, token-authenticated)",
    )


def sweep_options(args: argparse.Namespace) -> SweepOptions:
    """The sweep the flags state, or the one ``--file`` holds (no axis flag beside it).

    Raises:
        InvalidInputError: Naming 'file' when a flag of the sweep is given with ``--file``, or what the
            file holds is wrong.
    """
    axis_flags = [name for name in (*SWEEP_AXIS_OPTIONS, "arm", "seed") if getattr(args, name) is not None] + [
        f"param_{f}" for f in PARAMS if getattr(args, f"param_{f}") is not None
    ]
    if args.file is not None:
        if axis_flags or args.pair_starts:
            flag = "--" + (axis_flags[0].removeprefix("param_") if axis_flags else "pair-starts").replace("_", "-")
            raise InvalidInputError("file", f"{flag} given with --file; accepted: the sweep in the file, or in flags")
        return load_sweep_file(args.file)
    return SweepOptions(
        goal=args.goal,
        goals_csv=args.goals_csv,
        goals_grid=args.goals_grid,
        goals_random=args.goals_random,
        goals_box=args.goals_box,
        goals_shell=args.goals_shell,
        goals_reachable=args.goals_reachable,
        q0=args.q0,
        starts_random=args.starts_random,
        pair_starts=args.pair_starts,
        seed=0 if args.seed is None else args.seed,
        params={f: getattr(args, f"param_{f}") for f in PARAMS if getattr(args, f"param_{f}") is not None},
        arms=() if args.arm is None else tuple(load_profile(p) for p in args.arm),
        trajectories=_trajectory_options(args),
        goal_quat=args.goal_quat,
        goal_axis=args.goal_axis,
    )


def execute(args: argparse.Namespace) -> int:
    """``iiwa-mj sweep``: the sweep checked, then run on the engine asked for (or only counted, ``--dry-run``)."""
    # The journal, the engines and the plots are imported here: every other command starts without them.
    from iiwa_mj.cli.sweep_plot import print_plots
    from iiwa_mj.out_dir import probe_folder
    from iiwa_mj.sweep.journal import check_sweep_dir
    from iiwa_mj.sweep.rows import input_row
    from iiwa_mj.sweep.runner import check_runs, make_engine, run_sweep

    spec = build_spec(sweep_options(args), base=Path.cwd())
    check_runs(spec)
    check_sweep_dir(args.out, spec)
    probe_folder(args.out, "out")
    if args.dry_run:
        print(f"{spec.count} runs into {args.out}/")
        for run in itertools.islice(spec.runs(), 10):
            print(json.dumps(input_row(run)))
        if spec.count > 10:
            print(f"... and {spec.count - 10} more")
        return 0
    started = time.perf_counter()
    engine = make_engine(args.engine, workers=args.workers, batch_size=args.batch, address=args.address)
    engine_s = time.perf_counter() - started  # a Ray instance's start, or joining a cluster
    try:
        report = run_sweep(spec, args.out, engine=engine, progress=not args.no_progress)
        report = dataclasses.replace(report, wall_s=report.wall_s + engine_s, startup_s=report.startup_s + engine_s)
    finally:
        engine.close()
    print("\n".join(report.lines()))
    if args.plot:
        print_plots(args.out, None)
    return 0
