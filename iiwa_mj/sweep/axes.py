"""A sweep's goal and start axes: goal lists from a grid, a CSV (positions, optionally with an orientation each),
random points in a box or a shell, reachable points, and random starts.

The random axes draw from the generator they are given (:func:`~iiwa_mj.sweep.options.build_spec` seeds one
stream for the goals and another for the starts); each returns plain tuples of floats, as a
:class:`~iiwa_mj.sweep.spec.SweepSpec` holds them.
"""

from __future__ import annotations

import csv
import itertools
import math
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import mujoco
import numpy as np

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.control.orientation import OrientationGoal
from iiwa_mj.errors import InvalidInputError
from iiwa_mj.sweep.spec import MAX_AXIS, MAX_RUNS, Goal, Start
from iiwa_mj.validation import finite_number, finite_vector, whole_number

MAX_RANDOM_M = 100.0
"""Largest coordinate or radius [m] of a goal grid, box or shell: far past any arm's reach."""

BOX_DEFAULT = (-0.8, 0.8, -0.8, 0.8, 0.1, 1.0)
"""The default box of ``--goals-random`` [m]: around the iiwa's shoulder, above the floor."""

QUAT_COLUMNS = ("qw", "qx", "qy", "qz")
"""A goals CSV's columns of a full pose: the tip frame's orientation, a quaternion in MuJoCo's order (w first)."""

AXIS_COLUMNS = ("ax", "ay", "az")
"""A goals CSV's columns of a tool axis direction (the roll free)."""


class GoalTable(NamedTuple):
    """What a goals CSV holds: the positions [m] and, where it has the columns, each row's orientation.

    Attributes:
        goals: One position a row.
        orientations: One orientation a row (its pose or tool axis, normalised), or none.
    """

    goals: tuple[Goal, ...]
    orientations: tuple[OrientationGoal, ...]


def as_goal(values: Sequence[float] | np.ndarray) -> Goal:
    """Three coordinates [m] as a goal tuple of Python floats."""
    return (float(values[0]), float(values[1]), float(values[2]))


def goals_grid(values: Sequence[float]) -> tuple[Goal, ...]:
    """A grid of goals from ``X0 X1 NX Y0 Y1 NY Z0 Z1 NZ`` (``np.linspace`` on each axis).

    Raises:
        InvalidInputError: Naming 'goals_grid' when it is not 9 numbers or a count is not a whole number >= 1.
    """
    if len(values) != 9:
        raise InvalidInputError("goals_grid", f"{len(values)} numbers; accepted: X0 X1 NX Y0 Y1 NY Z0 Z1 NZ")
    axes = []
    for i, name in enumerate("xyz"):
        lo = finite_number(values[3 * i], "goals_grid", minimum=-MAX_RANDOM_M, maximum=MAX_RANDOM_M, unit="m")
        hi = finite_number(values[3 * i + 1], "goals_grid", minimum=-MAX_RANDOM_M, maximum=MAX_RANDOM_M, unit="m")
        try:
            n = whole_number(values[3 * i + 2], "goals_grid", minimum=1, maximum=MAX_RUNS)
        except InvalidInputError as err:
            raise InvalidInputError(
                "goals_grid", f"N{name.upper()} = {values[3 * i + 2]!r}; accepted: a whole number of points >= 1"
            ) from err
        axes.append((lo, hi, n))
    count = math.prod(n for _, _, n in axes)
    if count > MAX_AXIS:
        raise InvalidInputError("goals_grid", f"{count} points; accepted: at most {MAX_AXIS} goals")
    grids = [np.linspace(lo, hi, n) for lo, hi, n in axes]
    return tuple((float(x), float(y), float(z)) for x, y, z in itertools.product(*grids))


def goals_csv(path: str | Path) -> GoalTable:
    """Goals read from a CSV file with a header naming columns x, y and z [m] and, optionally, qw, qx, qy, qz (a
    full pose) or ax, ay, az (a tool axis) for each row's orientation; other columns ignored.

    Raises:
        InvalidInputError: Naming 'goals_csv', the file, and the line of a bad row, or the columns of a header
            that names both orientations or a part of one.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as err:
        raise InvalidInputError("goals_csv", f"{path}: cannot read it ({err.strerror}); accepted: a CSV file") from err
    reader = csv.DictReader(text.splitlines())
    columns = {f.strip() for f in reader.fieldnames or ()}
    if not {"x", "y", "z"} <= columns:
        raise InvalidInputError(
            "goals_csv", f"{path}: header {reader.fieldnames}; accepted: a header naming the columns x, y and z"
        )
    orientation = _orientation_columns(path, columns)
    goals, orientations = [], []
    for row in reader:
        values = {k.strip(): v for k, v in row.items() if k is not None}
        try:
            goal = finite_vector([float(values[a]) for a in "xyz"], "goal", 3, "m")
        except (TypeError, ValueError, InvalidInputError) as err:
            raise InvalidInputError(
                "goals_csv",
                f"{path}, line {reader.line_num}: {[values.get(a) for a in 'xyz']}; accepted: 3 finite numbers [m]",
            ) from err
        goals.append(as_goal(goal))
        if orientation:
            orientations.append(_row_orientation(path, reader.line_num, orientation, values))
    if not goals:
        raise InvalidInputError("goals_csv", f"{path}: no rows; accepted: one goal a row")
    return GoalTable(tuple(goals), tuple(orientations))


_ORIENTATION_ACCEPTED = (
    "accepted: beside x,y,z either qw,qx,qy,qz (the full pose, w first) or ax,ay,az (the tool axis, roll free), "
    "all of one set, or neither (positions only)"
)


def _orientation_columns(path: Path, columns: set[str]) -> tuple[str, ...]:
    """The orientation columns a goals CSV's header names (all of one set, or none)."""
    quat = [c for c in QUAT_COLUMNS if c in columns]
    axis = [c for c in AXIS_COLUMNS if c in columns]
    if quat and axis:
        raise InvalidInputError("goals_csv", f"{path}: header names both {quat} and {axis}; {_ORIENTATION_ACCEPTED}")
    for named, full in ((quat, QUAT_COLUMNS), (axis, AXIS_COLUMNS)):
        if named and len(named) != len(full):
            missing = [c for c in full if c not in named]
            raise InvalidInputError(
                "goals_csv", f"{path}: header names {named} but not {missing}; {_ORIENTATION_ACCEPTED}"
            )
    return tuple(quat or axis)


def _row_orientation(path: Path, line: int, columns: tuple[str, ...], values: dict[str, str | None]) -> OrientationGoal:
    """A goals CSV row's orientation, from its ``columns`` (:data:`QUAT_COLUMNS` or :data:`AXIS_COLUMNS`)."""
    cells = [values.get(c) for c in columns]
    pose = columns == QUAT_COLUMNS
    try:
        numbers = [float(c) for c in cells]  # type: ignore[arg-type]
        return OrientationGoal.pose(numbers) if pose else OrientationGoal.tool_axis(numbers)
    except (TypeError, ValueError, InvalidInputError) as err:
        kind = "W X Y Z, a quaternion" if pose else "AX AY AZ, a direction"
        raise InvalidInputError(
            "goals_csv",
            f"{path}, line {line}: {','.join(columns)} = {cells}; accepted: {len(columns)} finite numbers {kind}, "
            "not all zero (normalised)",
        ) from err


def goals_random_box(n: int, box: Sequence[float], rng: np.random.Generator) -> tuple[Goal, ...]:
    """``n`` goals uniform in the box ``X0 X1 Y0 Y1 Z0 Z1`` [m]."""
    lo = np.array(box[0::2], dtype=float)
    hi = np.array(box[1::2], dtype=float)
    return tuple(as_goal(rng.uniform(lo, hi)) for _ in range(n))


def goals_random_shell(
    n: int, r0: float, r1: float, centre: Sequence[float] | np.ndarray, rng: np.random.Generator, min_z: float = 0.1
) -> tuple[Goal, ...]:
    """``n`` goals uniform in volume in the shell ``r0 <= |g - centre| <= r1`` [m], ``min_z`` above the floor.

    Raises:
        InvalidInputError: Naming 'goals_shell' when the shell holds no goals ``min_z`` above the floor.
    """
    goals: list[Goal] = []
    centre_arr = np.asarray(centre, dtype=float)
    for _ in range(1000 * n):
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        radius = (rng.uniform(r0**3, r1**3)) ** (1 / 3)
        goal = centre_arr + radius * direction
        if goal[2] >= min_z:
            goals.append(as_goal(goal))
            if len(goals) == n:
                return tuple(goals)
    raise InvalidInputError("goals_shell", f"the shell [{r0:g}, {r1:g}] m holds no goals {min_z:g} m above the floor")


def central_configurations(arm: ArmModel, n: int, rng: np.random.Generator, share: float = 0.9) -> np.ndarray:
    """``n`` configurations uniform in the central ``share`` of every joint range [rad], (n, nq)."""
    mid, half = (arm.q_lower + arm.q_upper) / 2, share * (arm.q_upper - arm.q_lower) / 2
    return mid + half * rng.uniform(-1.0, 1.0, size=(n, arm.nq))


def goals_reachable(
    arm: ArmModel,
    n: int,
    rng: np.random.Generator,
    min_z: float = 0.1,
    min_axis_distance: float = 0.15,
) -> tuple[Goal, ...]:
    """``n`` goals the arm can reach: tip positions of configurations in the central 90 % of its ranges.

    Kept only at least ``min_z`` above the floor and ``min_axis_distance`` from
    the vertical axis through the shoulder (the base axis).

    Raises:
        InvalidInputError: Naming 'goals_reachable' when fewer than ``n`` such goals are found.
    """
    data = mujoco.MjData(arm.model)
    goals: list[Goal] = []
    for _ in range(1000 * max(n, 1)):
        if arm.keyframe is not None:
            mujoco.mj_resetDataKeyframe(arm.model, data, arm.keyframe)
        data.qpos[arm.qpos_adr] = central_configurations(arm, 1, rng)[0]
        mujoco.mj_kinematics(arm.model, data)
        tip = data.site_xpos[arm.tip_site_id]
        if tip[2] >= min_z and math.hypot(*(tip[:2] - arm.shoulder[:2])) >= min_axis_distance:
            goals.append(as_goal(tip))
            if len(goals) == n:
                return tuple(goals)
    raise InvalidInputError("goals_reachable", f"found fewer than {n} reachable goals above the floor")


def starts_random(arm: ArmModel, n: int, rng: np.random.Generator) -> tuple[Start, ...]:
    """``n`` starts uniform in the central 90 % of every joint range [rad]."""
    return tuple(tuple(float(v) for v in q) for q in central_configurations(arm, n, rng))
