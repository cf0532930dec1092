"""The ``iiwa-mj`` command line: wires library calls together and prints their results."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import itertools
import json
import logging
import math
import os
import re
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

from iiwa_mj._version import __version__
from iiwa_mj.arm.model import BUILTIN_ARM, ArmSpec, load_model
from iiwa_mj.arm.profile import load_profile
from iiwa_mj.bench.benchmark import DEFAULT_WARMUP_S, DEFAULT_WINDOW_S, format_comparison, format_report, run_benchmark
from iiwa_mj.control.collision.guard import DEFAULT_DETECT_M, DEFAULT_SAFETY_M, SELF_DETECT_M
from iiwa_mj.control.fixture import DEFAULT_GRID, DEFAULT_RADIUS_M
from iiwa_mj.control.problem import DEFAULT_DAMPING, DEFAULT_GAIN_PER_S, DEFAULT_MAX_TIP_SPEED
from iiwa_mj.errors import IiwaMjError, InvalidInputError, SimulationError, SolverError
from iiwa_mj.sim.config import (
    DEFAULT_FIXTURE,
    DEFAULT_MAX_TIME_S,
    DEFAULT_RATE_HZ,
    DEFAULT_TOLERANCE_M,
    FIXTURE_KINDS,
    Push,
    RunConfig,
    accepted_rates,
)
from iiwa_mj.sim.record import RECORD_FILE, SUMMARY_FILE, RunSummary, save_run
from iiwa_mj.sim.scenarios import SCENARIOS
from iiwa_mj.sim.simulate import RunResult, simulate
from iiwa_mj.view.media import MEDIA_FILES, MediaOptions, write_demo, write_run_media

_NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$", re.IGNORECASE)
"""What argparse is to read as a negative number (a value) rather than an option."""

EXIT_BAD_INPUT = 2
"""Exit status for bad input, as argparse uses for malformed arguments."""

EXIT_INTERRUPTED = 130
"""Exit status after Ctrl-C (SIGINT), as shells report a process ended by it."""

EXIT_FAILED = 1
"""Exit status when a run failed for another reason (the physics diverged, the solver could not be set up)."""

FIELD_FLAGS: dict[str, str] = {
    "goal": "--goal",
    "r": "--r",
    "tip_offset": "--tip",
    "q0": "--q0",
    "q_lower": "--q-lower",
    "q_upper": "--q-upper",
    "rate_hz": "--rate",
    "max_time_s": "--max-time",
    "tolerance_m": "--tolerance",
    "gain_per_s": "--gain",
    "max_tip_speed": "--max-tip-speed",
    "damping": "--damping",
    "fixture": "--fixture",
    "fixture_radius": "--fixture-radius",
    "fixture_grid": "--fixture-grid",
    "noise_m": "--noise",
    "push": "--push",
    "push.force": "--push FX FY FZ",
    "push.start_s": "--push T0",
    "push.duration_s": "--push DURATION",
    "seed": "--seed",
    "collisions": "--collisions",
    "obstacle": "--obstacle",
    "obstacles": "--obstacle",
    "safety_distance_m": "--safety-distance",
    "detect_distance_m": "--detect-distance",
    "out": "--out",
    "run_dir": "RUN_DIR",
    "ticks": "--ticks",
    "warmup": "--warmup",
    "compare": "--compare",
    "json": "--json",
    "peer": "--peer",
    "width": "--width",
    "height": "--height",
    "fps": "--fps",
    "speedup": "--speedup",
    "arm": "--arm",
    "model": "--model",
    "site": "--site",
    "qdot_max": "--qdot-max",
    "joints": "--joints",
    "scene_obstacles": "--scene-obstacles",
    "file": "--file",
    "goals": "--goal",
    "goals_csv": "--goals-csv",
    "goals_grid": "--goals-grid",
    "goals_random": "--goals-random",
    "goals_box": "--goals-box",
    "goals_shell": "--goals-shell",
    "goals_reachable": "--goals-reachable",
    "starts": "--q0",
    "starts_random": "--starts-random",
    "engine": "--engine",
    "workers": "--workers",
    "batch_size": "--batch",
    "address": "--address",
    "arms": "--arm",
    "sweep_dir": "DIR",
}
"""The library's field names (``InvalidInputError.field``) as the flags a user typed."""


class _Parser(argparse.ArgumentParser):
    """argparse with its error on one line (no usage block), exit status 2 as usual.

    It also reads every negative number as a value, not an option: argparse's
    own pattern takes ``-1e-05``, ``-inf`` and ``-nan`` for unknown flags
    (``--q0 0 -1e-05 ...`` would fail as an unrecognised argument).
    """

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self._negative_number_matcher = _NEGATIVE_NUMBER

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _add_fixture_grid(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--fixture-grid",
        type=int,
        nargs=2,
        default=DEFAULT_GRID,
        metavar=("N", "M"),
        help=f"fixture directions: N rings of M (default {DEFAULT_GRID[0]} {DEFAULT_GRID[1]})",
    )


def _add_arm_options(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group(
        "arm", "the built-in KUKA iiwa 14 unless one of these is given (see README, 'Your own arm')"
    )
    group.add_argument(
        "--arm", type=Path, default=None, metavar="PROFILE", help="an arm profile (TOML): model, site, speed limits..."
    )
    group.add_argument("--model", type=Path, default=None, metavar="PATH", help="an MJCF model file of the arm")
    group.add_argument("--site", default=None, metavar="NAME", help="with --model: the control site (the tip's frame)")
    group.add_argument(
        "--qdot-max",
        type=float,
        nargs="+",
        default=None,
        metavar="V",
        help="with --model: joint speed limits [rad/s], one per arm joint (MJCF has none)",
    )
    group.add_argument(
        "--joints",
        nargs="+",
        default=None,
        metavar="NAME",
        help="with --model: the arm joints (default: the hinge and slide joints from the world to the site)",
    )
    group.add_argument(
        "--scene-obstacles",
        nargs="+",
        default=None,
        metavar="NAME",
        help="geoms of the model's scene to keep the arm from as obstacles, by name, or 'all' (every colliding "
        "geom not on the arm, the floor planes and the goal marker left out); replaces a profile's obstacles; "
        "on 'run' it turns --collisions on",
    )


def _arm_spec(args: argparse.Namespace) -> ArmSpec:
    """The arm the flags name (the built-in iiwa 14 when none do); checks them before any work.

    With ``--model``, ``--q-lower`` and ``--q-upper`` are the arm's software
    limits (a joint the model leaves unlimited needs them); they are taken out
    of ``args`` so that the run does not apply them twice.
    """
    model_flags = [f for f, v in (("--site", args.site), ("--qdot-max", args.qdot_max), ("--joints", args.joints)) if v]
    if args.arm is not None and args.model is not None:
        raise InvalidInputError(
            "arm", "--arm and --model both given; accepted: one of them (a profile, or a model file)"
        )
    if args.model is None and model_flags:
        raise InvalidInputError(
            "model", f"{model_flags[0]} needs --model; accepted: --model PATH --site NAME --qdot-max V1..Vn"
        )
    scene = None if args.scene_obstacles is None else tuple(args.scene_obstacles)
    if args.arm is not None:
        spec = load_profile(args.arm)
        return spec if scene is None else dataclasses.replace(spec, scene_obstacles=scene)
    if args.model is None:
        return BUILTIN_ARM if scene is None else dataclasses.replace(BUILTIN_ARM, scene_obstacles=scene)
    if args.site is None:
        raise InvalidInputError("site", "required with --model; accepted: the name of a site of the model")
    spec = ArmSpec(
        model=str(args.model),
        site=args.site,
        joints=None if args.joints is None else tuple(args.joints),
        qdot_max=None if args.qdot_max is None else tuple(args.qdot_max),
        q_lower=None if getattr(args, "q_lower", None) is None else tuple(args.q_lower),
        q_upper=None if getattr(args, "q_upper", None) is None else tuple(args.q_upper),
        name=Path(args.model).stem,
        scene_obstacles=scene,
    )
    if hasattr(args, "q_lower"):
        args.q_lower = args.q_upper = None
    return spec


def _add_controller_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--rate",
        type=int,
        default=DEFAULT_RATE_HZ,
        metavar="HZ",
        help=f"control rate [Hz], one of {accepted_rates()} (default {DEFAULT_RATE_HZ})",
    )
    parser.add_argument(
        "--max-time", type=float, default=DEFAULT_MAX_TIME_S, metavar="S", help="simulated time limit [s] (default 10)"
    )
    parser.add_argument(
        "--tolerance",
        type=float,
        default=DEFAULT_TOLERANCE_M,
        metavar="M",
        help="convergence radius [m] (default 1e-4)",
    )
    parser.add_argument(
        "--gain",
        type=float,
        default=DEFAULT_GAIN_PER_S,
        metavar="PER_S",
        help=f"position gain [1/s]; per-tick gain = gain / rate (default {DEFAULT_GAIN_PER_S})",
    )
    parser.add_argument(
        "--max-tip-speed",
        type=float,
        default=DEFAULT_MAX_TIP_SPEED,
        metavar="M_S",
        help=f"cap on the tip speed asked of each step [m/s] (default {DEFAULT_MAX_TIP_SPEED})",
    )
    parser.add_argument(
        "--damping",
        type=float,
        default=DEFAULT_DAMPING,
        metavar="L",
        help=f"damping lambda [m^2/rad^2] (default {DEFAULT_DAMPING:g})",
    )
    parser.add_argument(
        "--fixture",
        choices=FIXTURE_KINDS,
        default=DEFAULT_FIXTURE,
        help=f"3 mm virtual fixture: 'sphere' (inscribed polytope) or 'none' (default {DEFAULT_FIXTURE})",
    )
    parser.add_argument(
        "--fixture-radius",
        type=float,
        default=DEFAULT_RADIUS_M,
        metavar="M",
        help=f"fixture sphere radius [m] (default {DEFAULT_RADIUS_M:g})",
    )
    _add_fixture_grid(parser)
    parser.add_argument(
        "--collisions",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="keep the floor, the arm's own links and the obstacles at the safety distance with distance rows "
        "in the QP (default on; --no-collisions: the bare controller, obstacles colliding in the physics alone)",
    )
    parser.add_argument(
        "--safety-distance",
        type=float,
        default=DEFAULT_SAFETY_M,
        metavar="M",
        help=f"distance d_s every collision pair is kept at [m] (default {DEFAULT_SAFETY_M:g})",
    )
    parser.add_argument(
        "--detect-distance",
        type=float,
        default=DEFAULT_DETECT_M,
        metavar="M",
        help=f"distance d_i at which a floor or obstacle pair's row starts to act [m]; the arm's own pairs act "
        f"from the smaller of this and {SELF_DETECT_M:g} m (default {DEFAULT_DETECT_M:g})",
    )
    parser.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="iiwa-mj",
        description="Drive a simulated arm's tool tip to a goal with a per-tick OSQP increment: the KUKA LBR "
        "iiwa 14 built in, or any MuJoCo arm (--arm PROFILE, or --model PATH --site NAME --qdot-max V..).",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="log progress to stderr (-vv: debug)")
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="run one goal", description="Run the controller to one goal and summarise it.")
    run.add_argument("--goal", type=float, nargs=3, required=True, metavar=("X", "Y", "Z"), help="tip goal [m]")
    run.add_argument("--r", type=float, default=0.0, help="axis weight [m^2/rad^2]; 0 = position only (default 0)")
    run.add_argument(
        "--tip",
        type=float,
        nargs=3,
        default=None,
        metavar=("X", "Y", "Z"),
        help="tool tip in the control site's frame [m] (default: the iiwa's 0 0 0.1 along its flange axis; "
        "a profile's tip; the site itself for --model)",
    )
    run.add_argument(
        "--q0",
        type=float,
        nargs="+",
        metavar="Q",
        default=None,
        help="start pose [rad], one per arm joint (default: the report's q0 on the iiwa; a profile's q0; "
        "else the model's first keyframe, else its qpos0)",
    )
    run.add_argument(
        "--q-lower",
        type=float,
        nargs="+",
        metavar="Q",
        default=None,
        help="software joint lower limits [rad], one per arm joint, inside the model's (default the model's)",
    )
    run.add_argument(
        "--q-upper",
        type=float,
        nargs="+",
        metavar="Q",
        default=None,
        help="software joint upper limits [rad], one per arm joint, inside the model's (default the model's)",
    )
    run.add_argument("--out", type=Path, default=None, metavar="DIR", help="save record.npz and summary.json here")
    _add_overwrite(run, "a run")
    run.add_argument(
        "--noise",
        type=float,
        default=0.0,
        metavar="SIGMA",
        help="Gaussian noise on the measured tip position, standard deviation [m]; the run goes on to --max-time",
    )
    run.add_argument(
        "--push",
        type=float,
        nargs=5,
        default=None,
        metavar=("FX", "FY", "FZ", "T0", "DURATION"),
        help="force [N] on the last link from T0 for DURATION [s]; the run goes on to --max-time",
    )
    run.add_argument("--seed", type=int, default=0, help="seed of the measurement noise (default 0)")
    run.add_argument(
        "--obstacle",
        nargs="+",
        action="append",
        default=None,
        metavar="WORD",
        help="an obstacle in the world, kept at the safety distance: 'sphere X Y Z R' or "
        "'box X Y Z HX HY HZ' [m]; repeatable",
    )
    _add_controller_options(run)
    _add_arm_options(run)

    scen = sub.add_parser(
        "scenarios",
        help="run the report's four scenarios",
        description="Run A-close, A-far, B-close and B-far and print one row each.",
    )
    scen.add_argument(
        "--out", type=Path, default=None, metavar="DIR", help="save each run under DIR/<name>/ (record + summary)"
    )
    _add_overwrite(scen, "runs")
    _add_controller_options(scen)

    demo = sub.add_parser(
        "demo",
        help="run the four scenarios and write their media",
        description="Run A-close, A-far, B-close and B-far and write each one's run, GIFs, stills and plots "
        "under DIR/<name>/ (off-screen: EGL, else OSMesa).",
    )
    demo.add_argument("--out", type=Path, default=Path("media"), metavar="DIR", help="output folder (default media)")
    _add_overwrite(demo, "runs and media")
    demo.add_argument(
        "--rate", type=int, default=DEFAULT_RATE_HZ, metavar="HZ", help=f"control rate [Hz] (default {DEFAULT_RATE_HZ})"
    )
    _add_media_options(demo)
    _add_arm_options(demo)

    render = sub.add_parser(
        "render",
        help="render a run saved by 'iiwa-mj run --out'",
        description="Write the GIFs, stills and plots of a saved run (record.npz + summary.json).",
    )
    render.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="folder written by 'iiwa-mj run --out'")
    render.add_argument("--out", type=Path, default=None, metavar="DIR", help="output folder (default RUN_DIR)")
    _add_overwrite(render, "media")
    _add_media_options(render)

    bench = sub.add_parser(
        "bench",
        help="time the control tick phase by phase",
        description="Drive the arm between the close and far goals, time every phase of every tick after a "
        "warm-up, compare the tick with its floor (mj_jacSite + OSQP alone) and, with --peer, with mink.",
    )
    bench.add_argument(
        "--rate",
        type=int,
        nargs="+",
        default=[DEFAULT_RATE_HZ],
        metavar="HZ",
        help=f"control rate(s) [Hz]; several give a sweep (default {DEFAULT_RATE_HZ})",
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
    _add_fixture_grid(bench)
    bench.add_argument("--peer", choices=["mink"], default=None, help="also time mink's solve_ik (osqp, daqp)")
    bench.add_argument(
        "--no-tracking", action="store_true", help="skip running the four scenarios at each rate (timing only)"
    )
    bench.add_argument(
        "--collisions",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="time the tick with the collision rows, as a run has them, and the same motion without them "
        "(not beside --peer; the mink peer then with CollisionAvoidanceLimit on the same pairs); default on, "
        "--no-collisions: the bare tick alone",
    )
    bench.add_argument("--json", type=Path, default=None, metavar="FILE", help="write the result as JSON")
    bench.add_argument("--compare", type=Path, default=None, metavar="FILE", help="print ratios against a saved result")
    _add_arm_options(bench)
    _add_sweep(sub)
    plot = sub.add_parser(
        "sweep-plot",
        help="draw a sweep's figures",
        description="Draw the figures of a sweep (workspace maps of the outcome, success against each swept "
        "parameter, r = 0 against r = 1) from DIR/results.csv into DIR/plots/, and print its summary table.",
    )
    plot.add_argument("sweep_dir", type=Path, metavar="DIR", help="a folder written by 'iiwa-mj sweep --out'")
    plot.add_argument("--out", type=Path, default=None, metavar="PLOTS", help="where the PNGs go (default DIR/plots)")
    return parser


def _add_sweep(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    sweep = sub.add_parser(
        "sweep",
        help="run the product of goals, starts and parameters, one row per run",
        description="Run every combination of the goal axis, the start axis and each parameter given several "
        "values, on a local process pool (default) or a Ray cluster, into DIR: journal.jsonl (one row per "
        "finished run, as it finishes), results.csv sorted by id at the end. Rerun the same sweep into DIR to "
        "run only what is missing.",
    )
    sweep.add_argument("--out", type=Path, required=True, metavar="DIR", help="the sweep's folder (required)")
    sweep.add_argument("--file", type=Path, default=None, metavar="SWEEP.toml", help="the sweep as a TOML file")
    goals = sweep.add_argument_group("goals (exactly one)")
    goals.add_argument(
        "--goal", type=float, nargs=3, action="append", default=None, metavar=("X", "Y", "Z"), help="a goal [m]; repeat"
    )
    goals.add_argument("--goals-csv", type=Path, default=None, metavar="FILE", help="goals from a CSV with x, y, z")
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
    starts = sweep.add_argument_group("starts (default: the arm's start pose)")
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
    params = sweep.add_argument_group("parameters (each value a run; several values an axis)")
    from iiwa_mj.sweep.core import PARAMS

    for field, (flag, unit) in PARAMS.items():
        kind = str if field in ("fixture", "collisions") else int if field == "rate_hz" else float
        params.add_argument(
            f"--{flag}",
            dest=f"param_{field}",
            type=kind,
            nargs="+",
            default=None,
            metavar="V",
            help=(
                "collision rows: on (the default, as in a run) or off (the bare controller); both: an axis"
                if field == "collisions"
                else f"{field}{f' [{unit}]' if unit else ''}"
            ),
        )
    sweep.add_argument("--seed", type=int, default=None, help="seed of every random axis and of the noise (default 0)")
    sweep.add_argument(
        "--arm",
        type=Path,
        action="append",
        default=None,
        metavar="PROFILE",
        help="an arm profile; repeat (default iiwa)",
    )
    run = sweep.add_argument_group("engine")
    run.add_argument(
        "--engine", choices=["local", "ray"], default="local", help="local process pool or Ray (default local)"
    )
    run.add_argument(
        "--workers", type=int, default=None, help="worker processes (local) or CPUs (local Ray); default all"
    )
    run.add_argument("--batch", type=int, default=None, metavar="N", help="runs per task (default: about 1 s of work)")
    run.add_argument(
        "--address",
        default=None,
        help="with --engine ray: join the cluster at HOST:PORT, with its token from RAY_AUTH_TOKEN, "
        "RAY_AUTH_TOKEN_PATH or ~/.ray/auth_token (without it: a new local instance, token-authenticated)",
    )
    sweep.add_argument("--dry-run", action="store_true", help="print the run count and the first runs, run nothing")
    sweep.add_argument("--plot", action="store_true", help="then draw the sweep's figures into DIR/plots/")
    sweep.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")


def _add_overwrite(parser: argparse.ArgumentParser, what: str) -> None:
    parser.add_argument(
        "--overwrite",
        action="store_true",
        help=f"replace {what} already in --out (only once the new output is complete; refused without it)",
    )


def _add_media_options(parser: argparse.ArgumentParser) -> None:
    defaults = MediaOptions()
    parser.add_argument(
        "--width", type=int, default=defaults.width, help=f"frame width [px] (default {defaults.width})"
    )
    parser.add_argument(
        "--height", type=int, default=defaults.height, help=f"frame height [px] (default {defaults.height})"
    )
    parser.add_argument("--fps", type=float, default=defaults.fps, help=f"GIF frame rate (default {defaults.fps:g})")
    parser.add_argument(
        "--speedup",
        type=float,
        default=defaults.speedup,
        help=f"simulated seconds per GIF second (default {defaults.speedup:g}: real time)",
    )


def _media_options(args: argparse.Namespace) -> MediaOptions:
    return MediaOptions(width=args.width, height=args.height, fps=args.fps, speedup=args.speedup)


class _ProgressBar:
    """Progress on stderr: a redrawn bar on a terminal, else one line per stage."""

    def __init__(self) -> None:
        self._tty = sys.stderr.isatty()
        self._stage = ""

    def __call__(self, done: int, total: int, what: str) -> None:
        if self._tty:
            filled = int(30 * done / max(total, 1))
            sys.stderr.write(f"\r[{'#' * filled}{'.' * (30 - filled)}] {done:>4}/{total} {what:<30.30}")
            if done >= total:
                sys.stderr.write("\n")
            sys.stderr.flush()
        elif what != self._stage:
            self._stage = what
            print(f"{what} ({done}/{total})", file=sys.stderr, flush=True)


def _controller_overrides(args: argparse.Namespace) -> dict[str, object]:
    return {
        "rate_hz": args.rate,
        "max_time_s": args.max_time,
        "tolerance_m": args.tolerance,
        "gain_per_s": args.gain,
        "max_tip_speed": args.max_tip_speed,
        "damping": args.damping,
        "fixture": args.fixture,
        "fixture_radius": args.fixture_radius,
        "fixture_grid": tuple(args.fixture_grid),
        "collisions": args.collisions,
        "safety_distance_m": args.safety_distance,
        "detect_distance_m": args.detect_distance,
    }


def _fmt_mm(value: float | None, digits: int = 4) -> str:
    return "-" if value is None else f"{value * 1e3:.{digits}f}"


def _fixture_text(fixture: dict[str, object] | None) -> str:
    if fixture is None:
        return "none"
    n, m = fixture["grid"]  # type: ignore[misc]
    return (
        f"sphere r = {1e3 * float(fixture['radius_m']):g} mm, {n}x{m} faces, "  # type: ignore[arg-type]
        f"inner radius {1e3 * float(fixture['inner_radius_m']):.3f} mm"  # type: ignore[arg-type]
    )


def _holds_text(summary: RunSummary) -> str:
    if not summary.holds:
        return "0"
    reasons = ", ".join(f"{name} {count}" for name, count in summary.holds_by_reason.items())
    return f"{summary.holds} ({reasons})"


def _print_summary(summary: RunSummary) -> None:
    rows = [
        ("status", summary.status),
        ("ticks", str(summary.ticks)),
        ("simulated time", f"{summary.sim_time_s:.3f} s"),
        ("final error", f"{_fmt_mm(summary.final_error_m)} mm"),
        ("worst error after 3 mm", f"{_fmt_mm(summary.max_error_after_capture_m, 3)} mm"),
        ("tool-axis tilt", f"{summary.tilt_deg:.2f} deg (max {summary.max_tilt_deg:.2f})"),
        ("min joint-limit margin", f"{summary.min_limit_margin_rad:.4f} rad"),
        ("max |dq|/(qdot_max dt)", f"{summary.max_speed_ratio:.6f}"),
        ("held ticks", _holds_text(summary)),
        ("fixture", _fixture_text(summary.fixture)),
        ("fixture gave way", f"{summary.fixture_slack_ticks} ticks"),
        ("mean OSQP iterations", f"{summary.mean_iterations:.1f}"),
    ]
    if summary.min_distance_floor_m is not None or summary.min_distance_self_m is not None:
        nearest = ", ".join(
            f"{kind} {_fmt_mm(value, 1)} mm"
            for kind, value in (
                ("floor", summary.min_distance_floor_m),
                ("self", summary.min_distance_self_m),
                ("obstacle", summary.min_distance_obstacle_m),
            )
            if value is not None
        )
        if summary.separated_pairs:
            nearest += f" ({summary.separated_pairs} pairs proven apart, not watched)"
        rows.append(("nearest pairs", nearest))
        rows.append(
            ("distance rows", f"acted {summary.distance_active_ticks} ticks, gave way {summary.distance_relaxed_ticks}")
        )
    if summary.best_error_m < summary.final_error_m:
        rows.insert(4, ("best error", f"{_fmt_mm(summary.best_error_m)} mm"))
    width = max(len(k) for k, _ in rows)
    for key, value in rows:
        print(f"{key:<{width}}  {value}")


SCENARIO_HEADER = (
    f"{'name':<8} {'status':<10} {'ticks':>6} {'sim [s]':>8} {'final [mm]':>10} {'worst<3mm [mm]':>14} "
    f"{'tilt [deg]':>10} {'margin [rad]':>12} {'max speed':>10} {'fixture gave':>12}"
)


def _scenario_row(name: str, s: RunSummary) -> str:
    return (
        f"{name:<8} {s.status:<10} {s.ticks:>6} {s.sim_time_s:>8.3f} {_fmt_mm(s.final_error_m):>10} "
        f"{_fmt_mm(s.max_error_after_capture_m, 3):>14} {s.tilt_deg:>10.2f} {s.min_limit_margin_rad:>12.4f} "
        f"{s.max_speed_ratio:>10.6f} {s.fixture_slack_ticks:>12}"
    )


def _json_ready(obj: object) -> object:
    """Replaces non-finite floats (not valid JSON) with None."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _json_ready(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_json_ready(v) for v in obj]
    return obj


RUN_FILES = (RECORD_FILE, SUMMARY_FILE)


def _check_out_dir(
    out: Path | None,
    overwrite: bool = False,
    holds: Sequence[str] = RUN_FILES,
    subfolders: Sequence[str] = ("",),
    what: str = "a run",
) -> None:
    """Refuses an ``--out`` that cannot become a folder, or that holds earlier output, before any work.

    Args:
        out: The folder, or None (nothing to check).
        overwrite: ``--overwrite``: earlier output may be replaced (once the new output is complete).
        holds: The files that make earlier output.
        subfolders: Where under ``out`` to look for them (the scenarios' folders, say).
        what: What they are, for the message.

    Raises:
        InvalidInputError: Naming 'out', the folder and the way out. Nothing is created here.
    """
    if out is None:
        return
    out = Path(out)
    for path in (out, *out.parents):
        if path.exists():
            if not path.is_dir():
                raise InvalidInputError("out", f"{path} is a file; accepted: a folder path (new or existing)")
            break
    _probe_folder(out, "out")
    if overwrite:
        return
    for sub in subfolders:
        folder = out / sub if sub else out
        found = [name for name in holds if (folder / name).exists()]
        if found:
            raise InvalidInputError(
                "out",
                f"{folder} already holds {what} ({', '.join(found)}); accepted: another folder, or --overwrite "
                "to replace it once the new one is complete",
            )


def _probe_folder(folder: Path, field: str) -> None:
    """Refuses a folder that cannot be made or written, before any work; leaves nothing behind.

    Raises:
        InvalidInputError: Naming ``field``, the folder and the system's reason.
    """
    folder = Path(folder)
    made: list[Path] = []
    try:
        for path in reversed([folder, *folder.parents]):
            if not path.exists():
                path.mkdir()
                made.append(path)
        probe = folder / f".iiwa-mj-probe-{os.getpid()}"
        probe.write_text("")
        probe.unlink()
    except OSError as err:
        raise InvalidInputError(
            field, f"{folder} cannot be written ({err.strerror or err}); accepted: a folder you may write"
        ) from err
    finally:
        for path in reversed(made):
            with contextlib.suppress(OSError):
                path.rmdir()


def _cmd_run(args: argparse.Namespace) -> int:
    arm = _arm_spec(args)
    fields: dict[str, object] = {"goal": tuple(args.goal), "r": args.r, "arm": arm}
    if args.tip is not None:
        fields["tip_offset"] = tuple(args.tip)
    if args.q0 is not None:
        fields["q0"] = tuple(args.q0)
    if args.push is not None:
        fx, fy, fz, t0, duration = args.push
        fields["push"] = Push(force=(fx, fy, fz), start_s=t0, duration_s=duration)
    if args.q_lower is not None:
        fields["q_lower"] = tuple(args.q_lower)
    if args.q_upper is not None:
        fields["q_upper"] = tuple(args.q_upper)
    fields["noise_m"] = args.noise
    fields["seed"] = args.seed
    if args.obstacle is not None:
        fields["obstacles"] = tuple(args.obstacle)  # each the kind and its numbers as typed (Obstacle.parse)
    config = RunConfig(**fields, **_controller_overrides(args))  # type: ignore[arg-type]
    _check_out_dir(args.out, args.overwrite)
    result = simulate(config)
    if args.out is not None:
        save_run(args.out, result.record, result.summary, config.to_dict())
    if args.json:
        print(json.dumps(_json_ready(result.summary.to_dict())))
    else:
        _print_summary(result.summary)
        if args.out is not None:
            print(f"saved to {args.out}/")
    return 0


def _cmd_scenarios(args: argparse.Namespace) -> int:
    overrides = _controller_overrides(args)
    configs = [(s.name, s.config(**overrides)) for s in SCENARIOS]  # validate every input before any run
    _check_out_dir(args.out, args.overwrite, subfolders=[name for name, _ in configs])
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
        print(json.dumps([_json_ready({"name": name, **r.summary.to_dict()}) for name, r in results]))
    elif args.out is not None:
        print(f"saved to {args.out}/")
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    options = _media_options(args)
    arm = _arm_spec(args)
    RunConfig(goal=(0.0, 0.0, 0.5), rate_hz=args.rate, arm=arm)  # checks the rate and the arm before any work
    _check_out_dir(
        args.out, args.overwrite, (*RUN_FILES, *MEDIA_FILES), [s.name for s in SCENARIOS], "a run or its media"
    )
    results = write_demo(args.out, rate_hz=args.rate, options=options, progress=_ProgressBar(), arm=arm)
    for result in results:
        sizes = ", ".join(f"{p.name} {p.stat().st_size / 1e6:.2f} MB" for p in result.files if p.suffix == ".gif")
        print(
            f"{result.out_dir}/: {result.frames} frames at {result.speedup:g}x ({sizes}), "
            f"rendered in {result.render_s + result.plot_s:.1f} s"
        )
    return 0


def _cmd_render(args: argparse.Namespace) -> int:
    _check_out_dir(args.out if args.out is not None else args.run_dir, args.overwrite, MEDIA_FILES, what="media")
    result = write_run_media(args.run_dir, args.out, options=_media_options(args), progress=_ProgressBar())
    for path in result.files:
        print(path)
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    if args.json is not None:
        if Path(args.json).is_dir():
            raise InvalidInputError("json", f"{args.json} is a folder; accepted: a file path")
        _probe_folder(Path(args.json).parent, "json")
    baseline = None
    if args.compare is not None:
        try:
            baseline = json.loads(Path(args.compare).read_text())
        except (OSError, json.JSONDecodeError) as err:
            raise InvalidInputError("compare", f"cannot read a benchmark JSON from {args.compare}: {err}") from err
    arm = _arm_spec(args)
    result = run_benchmark(
        args.rate,
        arm=arm,
        ticks=args.ticks,
        warmup=args.warmup,
        r=args.r,
        fixture=args.fixture,
        fixture_grid=tuple(args.fixture_grid),
        peer=args.peer,
        tracking=not args.no_tracking,
        progress=lambda line: print(line, file=sys.stderr, flush=True),
        collisions=args.collisions,
    )
    print(format_report(result))
    if baseline is not None:
        print()
        print(format_comparison(result, baseline))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(_json_ready(result), indent=2) + "\n")
        print(f"saved to {args.json}")
    return 0


SWEEP_AXIS_OPTIONS = (
    "goal",
    "goals_csv",
    "goals_grid",
    "goals_random",
    "goals_box",
    "goals_shell",
    "goals_reachable",
    "q0",
    "starts_random",
)
"""The sweep's axis options (``iiwa_mj.sweep.build_spec``'s keys), as argparse names them."""


def _sweep_options(args: argparse.Namespace) -> dict[str, object]:
    from iiwa_mj.sweep.core import PARAMS, load_sweep_file

    axis_flags = [name for name in (*SWEEP_AXIS_OPTIONS, "arm", "seed") if getattr(args, name) is not None] + [
        f"param_{f}" for f in PARAMS if getattr(args, f"param_{f}") is not None
    ]
    if args.file is not None:
        if axis_flags or args.pair_starts:
            flag = "--" + (axis_flags[0].removeprefix("param_") if axis_flags else "pair-starts").replace("_", "-")
            raise InvalidInputError("file", f"{flag} given with --file; accepted: the sweep in the file, or in flags")
        return load_sweep_file(args.file)
    options: dict[str, object] = {name: getattr(args, name) for name in SWEEP_AXIS_OPTIONS}
    options["seed"] = 0 if args.seed is None else args.seed
    options["pair_starts"] = args.pair_starts
    options["params"] = {f: getattr(args, f"param_{f}") for f in PARAMS if getattr(args, f"param_{f}") is not None}
    if args.arm is not None:
        options["arms"] = tuple(load_profile(p) for p in args.arm)
    return options


def _cmd_sweep(args: argparse.Namespace) -> int:
    from iiwa_mj.sweep.core import build_spec, check_out_dir, check_runs, input_row, run_sweep
    from iiwa_mj.sweep.engines import make_engine

    spec = build_spec(_sweep_options(args), base=Path.cwd())
    check_runs(spec)
    check_out_dir(args.out, spec)
    _probe_folder(args.out, "out")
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
        close = getattr(engine, "close", None)
        if close is not None:
            close()
    print("\n".join(report.lines()))
    if args.plot:
        _print_plots(args.out, None)
    return 0


def _print_plots(sweep_dir: Path, out: Path | None) -> None:
    from iiwa_mj.sweep.plot import load_results, plot_sweep, summary_table

    for path in plot_sweep(sweep_dir, out):
        print(path)
    print(summary_table(load_results(sweep_dir)))


def _cmd_sweep_plot(args: argparse.Namespace) -> int:
    _print_plots(args.sweep_dir, args.out)
    return 0


def error_line(err: IiwaMjError) -> str:
    """The one line the CLI prints for a package error, with the flag the user typed for the field.

    ``rate_hz: 300 Hz does not divide...`` becomes ``--rate: 300 Hz does not divide...``.
    """
    if isinstance(err, InvalidInputError):
        return f"iiwa-mj: error: {FIELD_FLAGS.get(err.field, err.field)}: {err.detail}"
    return f"iiwa-mj: error: {err}"


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``iiwa-mj``; returns the exit status.

    Bad input prints one line on stderr naming the flag and what it accepts,
    writes nothing else, and returns 2 (``EXIT_BAD_INPUT``): malformed
    arguments (argparse's own checks), values the library refuses
    (:class:`InvalidInputError`) and the package's other input errors (a
    missing run folder, no GL backend) alike. A run that fails on its own (the
    physics diverged, :class:`SimulationError`; OSQP refused the problem,
    :class:`SolverError`) prints one line and returns 1 (``EXIT_FAILED``).
    """
    try:
        args = _parser().parse_args(argv)
    except SystemExit as done:  # --help, --version, or argparse's one-line error
        return int(done.code or 0) if not isinstance(done.code, str) else EXIT_BAD_INPUT
    level = [logging.WARNING, logging.INFO, logging.DEBUG][min(args.verbose, 2)]
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    commands = {
        "run": _cmd_run,
        "scenarios": _cmd_scenarios,
        "demo": _cmd_demo,
        "render": _cmd_render,
        "bench": _cmd_bench,
        "sweep": _cmd_sweep,
        "sweep-plot": _cmd_sweep_plot,
    }
    try:
        return commands[args.command](args)
    except KeyboardInterrupt:
        print(
            "iiwa-mj: interrupted; what finished is kept (a sweep's journal: run the same command to resume)",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # The reader went away (`iiwa-mj run | head -3`): no traceback, and none at exit when Python
        # flushes stdout into the closed pipe (the recipe of Python's signal docs).
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_FAILED
    except OSError as err:  # the disk full, a folder taken away: one line, no traceback
        print(f"iiwa-mj: error: {err}", file=sys.stderr)
        return EXIT_FAILED
    except IiwaMjError as err:
        print(error_line(err), file=sys.stderr)
        return EXIT_FAILED if isinstance(err, SimulationError | SolverError) else EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
