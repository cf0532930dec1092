"""Sweep files: a sweep written as TOML (:data:`SWEEP_FILE_KEYS`), read into the
:class:`~iiwa_mj.sweep.options.SweepOptions` the same flags would give.

Every key and the kind of each value are checked here, an error naming 'file' (``--file``), the file and
the key; the values themselves are checked by :func:`~iiwa_mj.sweep.options.build_spec`, as the flags'
are. Relative paths in the file (a goals CSV, waypoint files, arm profiles) are read beside it.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from iiwa_mj.arm.profile import load_profile, read_toml
from iiwa_mj.arm.spec import BUILTIN_ARM, ArmSpec
from iiwa_mj.errors import InvalidInputError
from iiwa_mj.sweep.options import SweepOptions
from iiwa_mj.sweep.spec import PARAMS
from iiwa_mj.sweep.trajectories import TrajectoryOptions

SWEEP_FILE_KEYS = {
    "seed": "a whole number >= 0",
    "pair_starts": "true or false",
    "arms": "a list of arm profile paths",
    "goals": "a table: one of list, csv, grid, random (with box or shell), reachable; quat or axis (an orientation "
    "for every goal)",
    "trajectories": "a table, in place of goals: waypoints (a list of CSV files) and/or path (a list of "
    "names) with speed (a list of m/s), center, size, laps, normal, axis, ramp_s; track_from_s",
    "starts": "a table: q0 (a list of starts) or random",
    "params": f"a table of lists, keys among {list(PARAMS)}",
}
"""The keys of a sweep file (TOML) and what each holds."""

GOAL_KEYS = {
    "list": "goal",
    "csv": "goals_csv",
    "grid": "goals_grid",
    "random": "goals_random",
    "box": "goals_box",
    "shell": "goals_shell",
    "reachable": "goals_reachable",
    "quat": "goal_quat",
    "axis": "goal_axis",
}
"""The keys of a sweep file's ``[goals]`` table, and the option each gives."""

SHAPE_SIZES = {"grid": 9, "box": 6, "shell": 2, "quat": 4, "axis": 3}
"""How many numbers each list of ``[goals]`` holds."""

TRAJECTORY_KEYS = {
    "waypoints": "a list of waypoint CSV files",
    "path": "a list of path names",
    "speed": "a list of speeds [m/s]",
    "center": "3 numbers [m]",
    "size": "a number [m]",
    "laps": "a whole number >= 1",
    "normal": "3 numbers",
    "axis": "3 numbers",
    "ramp_s": "a number [s]",
    "track_from_s": "a number [s]",
}
"""The keys of a sweep file's ``[trajectories]`` table (:class:`~iiwa_mj.sweep.trajectories.TrajectoryOptions`'s
fields) and what each holds."""


def _numbers(path: Path, key: str, value: object, count: int | None = None) -> list[float]:
    """A sweep file's list of numbers, checked (bools and strings refused)."""
    if (
        not isinstance(value, list)
        or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
        or (count is not None and len(value) != count)
    ):
        size = f"{count} numbers" if count is not None else "a list of numbers"
        raise InvalidInputError("file", f"{path}: {key} = {value!r}; accepted: {size}")
    return [float(v) for v in value]


def _count(path: Path, key: str, value: object) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or value < 1:
        raise InvalidInputError("file", f"{path}: {key} = {value!r}; accepted: a whole number >= 1")
    return value


def load_sweep_file(path: str | Path) -> SweepOptions:
    """The options of a sweep file (TOML; see :data:`SWEEP_FILE_KEYS`), for
    :func:`~iiwa_mj.sweep.options.build_spec`.

    Raises:
        InvalidInputError: Naming 'file', the file and the key that is wrong.
    """
    path = Path(path)
    values = read_toml(path, "file", "a sweep file (.toml)")
    accepted = f"accepted keys: {', '.join(f'{k} ({v})' for k, v in SWEEP_FILE_KEYS.items())}"
    for key in values:
        if key not in SWEEP_FILE_KEYS:
            raise InvalidInputError("file", f"{path}: unknown key {key!r}; {accepted}")
    pair = values.get("pair_starts", False)
    if not isinstance(pair, bool):
        raise InvalidInputError("file", f"{path}: pair_starts = {pair!r}; accepted: true or false")
    seed = values.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise InvalidInputError("file", f"{path}: seed = {seed!r}; accepted: a whole number >= 0")
    goals = values.get("goals", {})
    if not isinstance(goals, dict):
        raise InvalidInputError("file", f"{path}: goals = {goals!r}; {accepted}")
    options = _goal_options(path, goals)
    q0, starts_random = _starts(path, values.get("starts", {}))
    params = values.get("params", {})
    if not isinstance(params, dict):
        raise InvalidInputError("file", f"{path}: params = {params!r}; {accepted}")
    for key, value in params.items():
        if key not in PARAMS:
            raise InvalidInputError("file", f"{path}: unknown key params.{key}; accepted: {list(PARAMS)}")
        if not isinstance(value, list) or not value:
            raise InvalidInputError("file", f"{path}: params.{key} = {value!r}; accepted: a list of one or more values")
    return dataclasses.replace(
        options,
        q0=q0,
        starts_random=starts_random,
        pair_starts=pair,
        seed=seed,
        params=params,
        arms=_arms(path, values.get("arms")),
        trajectories=_trajectories(path, values.get("trajectories")),
    )


def _goal_options(path: Path, goals: dict[str, object]) -> SweepOptions:
    """The goal options of a file's ``[goals]`` table, each checked for its kind."""
    lists: dict[str, list[float]] = {}
    counts: dict[str, int] = {}
    goal_list = goals_csv = None
    for key, value in goals.items():
        if key not in GOAL_KEYS:
            raise InvalidInputError("file", f"{path}: unknown key goals.{key}; accepted: {list(GOAL_KEYS)}")
        if key == "list":
            if not isinstance(value, list) or not value:
                raise InvalidInputError("file", f"{path}: goals.list = {value!r}; accepted: a list of [x, y, z]")
            goal_list = [_numbers(path, "goals.list[]", g, 3) for g in value]
        elif key == "csv":
            if not isinstance(value, str):
                raise InvalidInputError("file", f"{path}: goals.csv = {value!r}; accepted: a file name")
            goals_csv = str(Path(value) if Path(value).is_absolute() else path.parent / value)  # beside the file
        elif key in ("random", "reachable"):
            counts[key] = _count(path, f"goals.{key}", value)
        else:
            lists[key] = _numbers(path, f"goals.{key}", value, SHAPE_SIZES[key])
    return SweepOptions(
        goal=goal_list,
        goals_csv=goals_csv,
        goals_grid=lists.get("grid"),
        goals_random=counts.get("random"),
        goals_box=lists.get("box"),
        goals_shell=lists.get("shell"),
        goals_reachable=counts.get("reachable"),
        goal_quat=lists.get("quat"),
        goal_axis=lists.get("axis"),
    )


def _trajectories(path: Path, table: object) -> TrajectoryOptions | None:
    """A file's ``[trajectories]`` table, each value checked for its kind (its range is checked by
    :func:`~iiwa_mj.sweep.trajectories.build_trajectories`); None if not given."""
    if table is None:
        return None
    accepted = f"accepted keys: {', '.join(f'{k} ({v})' for k, v in TRAJECTORY_KEYS.items())}"
    if not isinstance(table, dict):
        raise InvalidInputError("file", f"{path}: trajectories = {table!r}; {accepted}")
    fields: dict[str, object] = {}
    for key, value in table.items():
        if key not in TRAJECTORY_KEYS:
            raise InvalidInputError("file", f"{path}: unknown key trajectories.{key}; {accepted}")
        where = f"trajectories.{key}"
        if key in ("waypoints", "path"):
            if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
                raise InvalidInputError("file", f"{path}: {where} = {value!r}; accepted: {TRAJECTORY_KEYS[key]}")
            # Waypoint files beside the sweep file, as a goals CSV is.
            fields[key] = [v if key == "path" or Path(v).is_absolute() else str(path.parent / v) for v in value]
        elif key == "speed":
            fields[key] = _numbers(path, where, value)
        elif key in ("center", "normal", "axis"):
            fields[key] = _numbers(path, where, value, 3)
        elif key == "laps":
            fields[key] = _count(path, where, value)
        elif isinstance(value, int | float) and not isinstance(value, bool):
            fields[key] = float(value)
        else:
            raise InvalidInputError("file", f"{path}: {where} = {value!r}; accepted: {TRAJECTORY_KEYS[key]}")
    return TrajectoryOptions(**fields)  # type: ignore[arg-type]


def _starts(path: Path, starts: object) -> tuple[list[list[float]] | None, int | None]:
    """A file's ``[starts]`` table: its starts (``q0``) and its count of random ones, each checked for its kind."""
    q0 = random = None
    for key, value in starts.items() if isinstance(starts, dict) else [("?", starts)]:
        if key not in ("q0", "random"):
            raise InvalidInputError("file", f"{path}: unknown key starts.{key}; accepted: ['q0', 'random']")
        if key == "random":
            random = _count(path, "starts.random", value)
        elif not isinstance(value, list):
            raise InvalidInputError("file", f"{path}: starts.q0 = {value!r}; accepted: a list of starts [rad]")
        else:
            q0 = [_numbers(path, "starts.q0[]", q) for q in value]
    return q0, random


def _arms(path: Path, arms: object) -> tuple[ArmSpec, ...]:
    """A file's ``arms``: profiles read beside it (``builtin`` the iiwa 14); none if not given."""
    if arms is None:
        return ()
    if not isinstance(arms, list) or not all(isinstance(a, str) for a in arms):
        raise InvalidInputError("file", f"{path}: arms = {arms!r}; accepted: a list of arm profile paths")
    return tuple(
        BUILTIN_ARM if a == "builtin" else load_profile(Path(a) if Path(a).is_absolute() else path.parent / a)
        for a in arms
    )
