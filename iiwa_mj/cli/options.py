"""What the ``iiwa-mj`` commands share: the parser (one-line errors, negative numbers read as values), the exit
codes and error lines, and the option groups several commands take (the arm, the controller, the fixture
grid, ``--overwrite``, the media size), each with the function that reads it back.

The library names a bad input by its field (``InvalidInputError.field``);
:data:`FIELD_FLAGS` turns it into the flag the user typed.
"""

from __future__ import annotations

import argparse
import dataclasses
import re
from pathlib import Path
from typing import Any, NoReturn, TypeAlias, TypedDict

from iiwa_mj.arm.profile import load_profile
from iiwa_mj.arm.spec import BUILTIN_ARM, ArmSpec
from iiwa_mj.control.collision.guard import DEFAULT_DETECT_M, DEFAULT_SAFETY_M, SELF_DETECT_M
from iiwa_mj.control.fixture import DEFAULT_GRID, DEFAULT_RADIUS_M
from iiwa_mj.control.weights import DEFAULT_DAMPING, DEFAULT_GAIN_PER_S, DEFAULT_MAX_TIP_SPEED
from iiwa_mj.errors import IiwaMjError, InvalidInputError
from iiwa_mj.sim.config import (
    DEFAULT_FIXTURE,
    DEFAULT_MAX_TIME_S,
    DEFAULT_RATE_HZ,
    DEFAULT_TOLERANCE_M,
    FIXTURE_KINDS,
    accepted_rates,
)
from iiwa_mj.sim.record import RECORD_FILE, SUMMARY_FILE
from iiwa_mj.view.media import MediaOptions

NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$", re.IGNORECASE)
"""What argparse is to read as a negative number (a value) rather than an option."""

EXIT_BAD_INPUT = 2
"""Exit status for bad input, as argparse uses for malformed arguments."""

EXIT_INTERRUPTED = 130
"""Exit status after Ctrl-C (SIGINT), as shells report a process ended by it."""

EXIT_FAILED = 1
"""Exit status when a run failed for another reason (the physics diverged, the solver could not be set up)."""

FIELD_FLAGS: dict[str, str] = {
    "goal": "--goal",
    "goal_quat": "--goal-quat",
    "goal_axis": "--goal-axis",
    "orientation_tolerance_deg": "--orientation-tolerance",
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
    "waypoints": "--waypoints",
    "trajectory": "--waypoints",
    "path": "--path",
    "path_center": "--path-center",
    "path_size": "--path-size",
    "path_speed": "--path-speed",
    "path_laps": "--path-laps",
    "path_normal": "--path-normal",
    "path_axis": "--path-axis",
    "path_ramp": "--path-ramp",
    "track_from_s": "--track-from",
}
"""The library's field names (``InvalidInputError.field``) as the flags a user typed."""

RUN_FILES = (RECORD_FILE, SUMMARY_FILE)
"""The files that make a saved run: earlier output ``--out`` refuses to replace unasked."""

Subparsers: TypeAlias = "argparse._SubParsersAction[Parser]"
"""The subcommands of the ``iiwa-mj`` parser, to which each command adds its own."""


class Parser(argparse.ArgumentParser):
    """argparse with its error on one line (no usage block), exit status 2 as usual.

    It also reads every negative number as a value, not an option: argparse's
    own pattern takes ``-1e-05``, ``-inf`` and ``-nan`` for unknown flags
    (``--q0 0 -1e-05 ...`` would fail as an unrecognised argument).
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NEGATIVE_NUMBER

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def error_line(err: IiwaMjError) -> str:
    """The one line the CLI prints for a package error, with the flag the user typed for the field.

    ``rate_hz: 300 Hz does not divide...`` becomes ``--rate: 300 Hz does not divide...``.
    """
    if isinstance(err, InvalidInputError):
        return f"iiwa-mj: error: {FIELD_FLAGS.get(err.field, err.field)}: {err.detail}"
    return f"iiwa-mj: error: {err}"


def add_fixture_grid(parser: argparse.ArgumentParser) -> None:
    """Adds ``--fixture-grid N M`` (run, scenarios and bench take it)."""
    parser.add_argument(
        "--fixture-grid",
        type=int,
        nargs=2,
        default=DEFAULT_GRID,
        metavar=("N", "M"),
        help=f"fixture directions: N rings of M (default {DEFAULT_GRID[0]} {DEFAULT_GRID[1]})",
    )


def add_arm_options(parser: argparse.ArgumentParser) -> None:
    """Adds the arm group (``--arm``, or ``--model`` with its ``--site``, ``--qdot-max`` and ``--joints``, and
    ``--scene-obstacles``); :func:`arm_spec` reads it back."""
    group = parser.add_argument_group(
        "arm", "the built-in KUKA iiwa 14 unless one of these is given (see docs/arms.md)"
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


def arm_spec(args: argparse.Namespace) -> ArmSpec:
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


def add_controller_options(parser: argparse.ArgumentParser) -> None:
    """Adds the controller's options (rate, limits, gains, fixture, collision rows) and ``--json``;
    :func:`controller_overrides` reads them back."""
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
    add_fixture_grid(parser)
    _add_collision_options(parser)
    parser.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")


def _add_collision_options(parser: argparse.ArgumentParser) -> None:
    """Adds the collision rows' options: on or off, the safety distance and the distance they act from."""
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


class ControllerFields(TypedDict):
    """The RunConfig fields the controller options give."""

    rate_hz: int
    max_time_s: float
    tolerance_m: float
    gain_per_s: float
    max_tip_speed: float
    damping: float
    fixture: str
    fixture_radius: float
    fixture_grid: tuple[int, int]
    collisions: bool
    safety_distance_m: float
    detect_distance_m: float


def controller_overrides(args: argparse.Namespace) -> ControllerFields:
    """The RunConfig fields of the controller options :func:`add_controller_options` added."""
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


def add_overwrite(parser: argparse.ArgumentParser, what: str) -> None:
    """Adds ``--overwrite``: ``what`` already in ``--out`` may be replaced."""
    parser.add_argument(
        "--overwrite",
        action="store_true",
        help=f"replace {what} already in --out (only once the new output is complete; refused without it)",
    )


def add_media_options(parser: argparse.ArgumentParser) -> None:
    """Adds the media size and pace (``--width``, ``--height``, ``--fps``, ``--speedup``); :func:`media_options`
    reads them back."""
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


def media_options(args: argparse.Namespace) -> MediaOptions:
    """The media options :func:`add_media_options` added."""
    return MediaOptions(width=args.width, height=args.height, fps=args.fps, speedup=args.speedup)
