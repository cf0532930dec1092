"""``iiwa-mj bench``: the tick timed phase by phase against its floor, the path table, mink beside on request."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from iiwa_mj.arm.loader import load_arm
from iiwa_mj.arm.spec import ArmSpec
from iiwa_mj.bench.benchmark import run_benchmark
from iiwa_mj.bench.pose_timing import DEFAULT_POSE_GOALS, DEFAULT_POSE_PERIOD_S, format_pose_timing, pose_timing
from iiwa_mj.bench.realtime import DEFAULT_REALTIME_TICKS, REALTIME_RATES, format_realtime, run_realtime_benchmark
from iiwa_mj.bench.report import format_comparison, format_report
from iiwa_mj.bench.task import DEFAULT_WARMUP_S, DEFAULT_WINDOW_S
from iiwa_mj.cli.options import Subparsers, add_arm_options, add_fixture_grid, arm_spec
from iiwa_mj.cli.output import json_ready
from iiwa_mj.control.orientation import ORIENTATION_KINDS
from iiwa_mj.errors import InvalidInputError
from iiwa_mj.out_dir import probe_folder
from iiwa_mj.sim.config import DEFAULT_FIXTURE, DEFAULT_RATE_HZ, FIXTURE_KINDS


def add_parser(sub: Subparsers) -> None:
    """Adds the command to the subcommands ``sub``."""
    bench = sub.add_parser(
        "bench",
        help="time the control tick phase by phase",
        description="Drive the arm between the close and far goals, time every phase of every tick after a "
        "warm-up, compare the tick with its floor (mj_jacSite + OSQP alone) and, with --peer, with mink; then "
        "track the circle and the figure-eight at 0.05 to 0.4 m/s (with --peer, mink on the same paths through "
        "the same position servos beside ours).",
    )
    bench.add_argument(
        "--rate",
        type=int,
        nargs="+",
        default=None,
        metavar="HZ",
        help=f"control rate(s) [Hz]; several give a sweep (default {DEFAULT_RATE_HZ}; with --realtime "
        f"{' '.join(map(str, REALTIME_RATES))})",
    )
    bench.add_argument(
        "--realtime",
        action="store_true",
        help="pace the loop to the wall clock instead of timing its phases: at each rate, with the collision "
        f"rows and without, {DEFAULT_REALTIME_TICKS} ticks (--ticks) after 1 s of warm-up; prints the "
        "misses per 10,000 ticks, the lateness p50/p99/max and the tick p99",
    )
    bench.add_argument(
        "--ticks",
        type=int,
        default=None,
        help=f"timed ticks per rate (default {DEFAULT_WINDOW_S:g} s of control at each rate: "
        f"{int(DEFAULT_WINDOW_S * DEFAULT_RATE_HZ)} at {DEFAULT_RATE_HZ} Hz, the same motion at every rate)",
    )
    bench.add_argument(
        "--warmup",
        type=int,
        default=None,
        help=f"untimed ticks first (default {DEFAULT_WARMUP_S:g} s of control: "
        f"{int(DEFAULT_WARMUP_S * DEFAULT_RATE_HZ)} at {DEFAULT_RATE_HZ} Hz)",
    )
    bench.add_argument("--r", type=float, default=0.0, help="axis weight (default 0; the mink peer needs 0)")
    bench.add_argument(
        "--fixture", choices=FIXTURE_KINDS, default=DEFAULT_FIXTURE, help=f"virtual fixture (default {DEFAULT_FIXTURE})"
    )
    add_fixture_grid(bench)
    bench.add_argument("--peer", choices=["mink"], default=None, help="also time mink's solve_ik (osqp, daqp)")
    bench.add_argument(
        "--no-tracking",
        action="store_true",
        help="skip running the four scenarios at each rate and the path table (timing only)",
    )
    bench.add_argument(
        "--no-paths",
        action="store_true",
        help="skip the path table: the circle and the figure-eight at 0.05 to 0.4 m/s at the first rate, our RMS "
        "tracking error (with --peer mink, mink's through the same servos beside it); some 3 s, 6.5 s with mink",
    )
    bench.add_argument(
        "--collisions",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="time the tick with the collision rows, as a run has them, and the same motion without them "
        "(not beside --peer; the mink peer then with CollisionAvoidanceLimit on the same pairs); default on, "
        "--no-collisions: the bare tick alone",
    )
    bench.add_argument(
        "--pose",
        choices=ORIENTATION_KINDS,
        default=None,
        help="time the tick of goals with an orientation instead: the full pose or the tool axis, toward "
        f"--pose-goals seeded goal poses ({DEFAULT_POSE_PERIOD_S:g} s each) at the first --rate, with --peer mink "
        "mink's FrameTask (with AxisAlignTask for the axis) replaying the same states",
    )
    bench.add_argument(
        "--pose-goals",
        type=int,
        default=DEFAULT_POSE_GOALS,
        metavar="N",
        help=f"goal poses of --pose (default {DEFAULT_POSE_GOALS})",
    )
    bench.add_argument("--json", type=Path, default=None, metavar="FILE", help="write the result as JSON")
    bench.add_argument("--compare", type=Path, default=None, metavar="FILE", help="print ratios against a saved result")
    add_arm_options(bench)


def execute(args: argparse.Namespace) -> int:
    """``iiwa-mj bench``: the tick timed phase by phase, its report printed (and saved as JSON with ``--json``)."""
    if args.json is not None:
        if Path(args.json).is_dir():
            raise InvalidInputError("json", f"{args.json} is a folder; accepted: a file path")
        probe_folder(Path(args.json).parent, "json")
    baseline = None
    if args.compare is not None:
        try:
            baseline = json.loads(Path(args.compare).read_text())
        except (OSError, json.JSONDecodeError) as err:
            raise InvalidInputError("compare", f"cannot read a benchmark JSON from {args.compare}: {err}") from err
    arm = arm_spec(args)
    if args.realtime:
        return _realtime(args, arm)
    if args.pose is not None:
        return _pose(args, arm)
    result = run_benchmark(
        args.rate or [DEFAULT_RATE_HZ],
        arm=arm,
        ticks=args.ticks,
        warmup=args.warmup,
        r=args.r,
        fixture=args.fixture,
        fixture_grid=tuple(args.fixture_grid),
        peer=args.peer,
        tracking=not args.no_tracking,
        paths=not args.no_paths,
        progress=lambda line: print(line, file=sys.stderr, flush=True),
        collisions=args.collisions,
    )
    print(format_report(result))
    if baseline is not None:
        print()
        print(format_comparison(result, baseline))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(json_ready(result), indent=2) + "\n")
        print(f"saved to {args.json}")
    return 0


def _realtime(args: argparse.Namespace, arm: ArmSpec) -> int:
    """``iiwa-mj bench --realtime``: the paced table (:mod:`iiwa_mj.bench.realtime`)."""
    result = run_realtime_benchmark(
        args.rate or REALTIME_RATES,
        ticks=args.ticks,
        warmup=args.warmup,
        r=args.r,
        fixture=args.fixture,
        fixture_grid=tuple(args.fixture_grid),
        arm=arm,
        progress=lambda line: print(line, file=sys.stderr, flush=True),
    )
    print(format_realtime(result))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(json_ready(result), indent=2) + "\n")
        print(f"saved to {args.json}")
    return 0


def _pose(args: argparse.Namespace, arm: ArmSpec) -> int:
    """``iiwa-mj bench --pose``: the pose-goal tick, ours and mink's (:mod:`iiwa_mj.bench.pose_timing`)."""
    print(f"timing the {args.pose} tick toward {args.pose_goals} goal poses ...", file=sys.stderr, flush=True)
    timing = pose_timing(
        load_arm(arm),
        rate_hz=(args.rate or [DEFAULT_RATE_HZ])[0],
        goals=args.pose_goals,
        kind=args.pose,
        collisions=args.collisions,
        peers=args.peer is not None,
    )
    print(format_pose_timing(timing))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(timing.to_dict(), indent=2) + "\n")
        print(f"saved to {args.json}")
    return 0
