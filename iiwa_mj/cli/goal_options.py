"""The goal of ``iiwa-mj run``: a fixed point, waypoints from a CSV file, or a named path, and their options; the
goal's orientation (``--goal-quat`` or ``--goal-axis``), which ``run``, ``view`` and ``serve`` share."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TypedDict

from iiwa_mj.control.orientation import DEFAULT_ORIENTATION_TOLERANCE_DEG, MAX_ORIENTATION_TOLERANCE_DEG
from iiwa_mj.sim.config import DEFAULT_TRACK_FROM_S
from iiwa_mj.sim.trajectory import (
    DEFAULT_PATH_AXIS,
    DEFAULT_PATH_CENTER,
    DEFAULT_PATH_NORMAL,
    DEFAULT_PATH_SIZE_M,
    DEFAULT_PATH_SPEED,
    DEFAULT_RAMP_S,
    PATH_NAMES,
    TrajectorySpec,
)


def _numbers(values: tuple[float, ...]) -> str:
    return " ".join(f"{v:g}" for v in values)


def add_goal_options(parser: argparse.ArgumentParser) -> None:
    """Adds ``--goal`` | ``--waypoints`` | ``--path`` (one required) and the path's and tracking's options."""
    goal = parser.add_mutually_exclusive_group(required=True)
    goal.add_argument("--goal", type=float, nargs=3, metavar=("X", "Y", "Z"), help="a fixed tip goal [m]")
    goal.add_argument(
        "--waypoints",
        type=Path,
        metavar="FILE.csv",
        help="a goal that moves through waypoints: a CSV file with the header t,x,y,z (seconds from the run's "
        "start, metres in the world), optionally vx,vy,vz [m/s]; times strictly increasing, at least 2 rows. "
        "Interpolated C2, at rest at its ends unless velocities are given",
    )
    goal.add_argument(
        "--path",
        choices=PATH_NAMES,
        help="a goal that moves along a named path: circle (radius --path-size), eight (a figure-eight "
        "--path-size wide each side) or line (--path-size each side of the centre), at --path-speed, from and "
        "to rest over --path-ramp",
    )
    path = parser.add_argument_group("named paths (--path)")
    path.add_argument(
        "--path-speed",
        type=float,
        default=DEFAULT_PATH_SPEED,
        metavar="V",
        help=f"speed along the path [m/s], the eight's mean (default {DEFAULT_PATH_SPEED:g}); a path too fast "
        "for the joint speed limits has its clock slowed",
    )
    add_path_shape_options(path)


def add_orientation_kind(group: argparse._ArgumentGroup, quat_help: str, axis_help: str) -> None:
    """Adds ``--goal-quat`` | ``--goal-axis`` to ``group``, at most one of them, with their help texts."""
    kind = group.add_mutually_exclusive_group()
    kind.add_argument("--goal-quat", type=float, nargs=4, default=None, metavar=("W", "X", "Y", "Z"), help=quat_help)
    kind.add_argument("--goal-axis", type=float, nargs=3, default=None, metavar=("AX", "AY", "AZ"), help=axis_help)


def add_orientation_options(parser: argparse.ArgumentParser) -> None:
    """Adds the goal's orientation: ``--goal-quat`` | ``--goal-axis`` (at most one) and ``--orientation-tolerance``;
    :func:`orientation_fields` reads them back."""
    group = parser.add_argument_group(
        "goal orientation (default none: a position goal, the tool's orientation free but for --r)"
    )
    add_orientation_kind(
        group,
        "the full pose: the tip site frame's goal orientation in the world, a quaternion in MuJoCo's order "
        "(w first), normalised here, not zero; 1 0 0 0 is the world's own axes",
        "the tool axis only (the tip frame's z) as a direction in the world, normalised here, not zero; the "
        "roll about it is free",
    )
    group.add_argument(
        "--orientation-tolerance",
        type=float,
        default=DEFAULT_ORIENTATION_TOLERANCE_DEG,
        metavar="DEG",
        help=f"convergence tolerance of the orientation [deg], in (0, {MAX_ORIENTATION_TOLERANCE_DEG:g}] "
        f"(default {DEFAULT_ORIENTATION_TOLERANCE_DEG:g}); used with --goal-quat or --goal-axis",
    )


class OrientationFields(TypedDict):
    """The RunConfig fields the orientation options give."""

    goal_quat: tuple[float, ...] | None
    goal_axis: tuple[float, ...] | None
    orientation_tolerance_deg: float


def orientation_fields(args: argparse.Namespace) -> OrientationFields:
    """The RunConfig fields of the options :func:`add_orientation_options` added (RunConfig checks them)."""
    return {
        "goal_quat": None if args.goal_quat is None else tuple(args.goal_quat),
        "goal_axis": None if args.goal_axis is None else tuple(args.goal_axis),
        "orientation_tolerance_deg": args.orientation_tolerance,
    }


def add_path_shape_options(group: argparse._ArgumentGroup, with_defaults: bool = True) -> None:
    """Adds a named path's shape (``--path-center``, ``-size``, ``-laps``, ``-normal``, ``-axis``, ``-ramp``) and
    ``--track-from`` to ``group``: with their defaults, or (``with_defaults=False``, a sweep's, which must tell
    an option given from one not) None for each, the help still naming the default."""

    def default(value: object) -> object:
        return value if with_defaults else None

    group.add_argument(
        "--path-center",
        type=float,
        nargs=3,
        default=default(DEFAULT_PATH_CENTER),
        metavar=("X", "Y", "Z"),
        help=f"the path's centre [m] (default {_numbers(DEFAULT_PATH_CENTER)})",
    )
    group.add_argument(
        "--path-size",
        type=float,
        default=default(DEFAULT_PATH_SIZE_M),
        metavar="M",
        help=f"the circle's radius, the eight's and the line's half width [m] (default {DEFAULT_PATH_SIZE_M:g})",
    )
    group.add_argument(
        "--path-laps", type=int, default=default(1), metavar="N", help="times round a circle or eight (default 1)"
    )
    group.add_argument(
        "--path-normal",
        type=float,
        nargs=3,
        default=default(DEFAULT_PATH_NORMAL),
        metavar=("NX", "NY", "NZ"),
        help=f"the circle's and the eight's plane normal (default {_numbers(DEFAULT_PATH_NORMAL)}: plane x = const)",
    )
    group.add_argument(
        "--path-axis",
        type=float,
        nargs=3,
        default=default(DEFAULT_PATH_AXIS),
        metavar=("AX", "AY", "AZ"),
        help=f"the line's direction (default {_numbers(DEFAULT_PATH_AXIS)})",
    )
    group.add_argument(
        "--path-ramp",
        type=float,
        default=default(DEFAULT_RAMP_S),
        metavar="S",
        help=f"time to reach the path's speed from rest, and to stop [s] (default {DEFAULT_RAMP_S:g})",
    )
    group.add_argument(
        "--track-from",
        type=float,
        default=default(DEFAULT_TRACK_FROM_S),
        metavar="S",
        help=f"a moving goal's tracking figures count from this time [s] (default {DEFAULT_TRACK_FROM_S:g})",
    )


def trajectory_spec(args: argparse.Namespace) -> TrajectorySpec | None:
    """The trajectory of ``--waypoints`` or ``--path``, or None for ``--goal``.

    Raises:
        InvalidInputError: Naming the file, its line and column, or the path option that is wrong.
    """
    if args.waypoints is not None:
        return TrajectorySpec.from_file(args.waypoints)
    if args.path is not None:
        return TrajectorySpec.named(
            args.path,
            center=tuple(args.path_center),
            size=args.path_size,
            speed=args.path_speed,
            laps=args.path_laps,
            normal=tuple(args.path_normal),
            axis=tuple(args.path_axis),
            ramp_s=args.path_ramp,
        )
    return None
