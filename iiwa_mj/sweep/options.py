"""A sweep as its flags or its file state it (:class:`SweepOptions`), and :func:`build_spec`, which checks them
and draws the random axes into a :class:`~iiwa_mj.sweep.spec.SweepSpec`.

The options are checked here, at the boundary, each error naming its option (the CLI shows the flag):
exactly one way to give the goals (or trajectories in their place,
:mod:`iiwa_mj.sweep.trajectories`), at most one orientation for them all (or a
goals CSV's own, not both), counts and shapes in range, and no more than
:data:`~iiwa_mj.sweep.spec.MAX_RUNS` runs before any axis is drawn.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

from iiwa_mj.arm.loader import load_arm
from iiwa_mj.arm.model import ArmModel
from iiwa_mj.arm.spec import BUILTIN_ARM, ArmSpec
from iiwa_mj.control.orientation import OrientationGoal
from iiwa_mj.errors import InvalidInputError
from iiwa_mj.sweep.axes import (
    BOX_DEFAULT,
    MAX_RANDOM_M,
    as_goal,
    goals_csv,
    goals_grid,
    goals_random_box,
    goals_random_shell,
    goals_reachable,
    starts_random,
)
from iiwa_mj.sweep.spec import MAX_AXIS, MAX_RUNS, Goal, Start, SweepSpec
from iiwa_mj.sweep.trajectories import TrajectoryOptions, build_trajectories, track_from
from iiwa_mj.validation import finite_number, finite_vector, whole_number

GOAL_OPTIONS = ("goal", "goals_csv", "goals_grid", "goals_random", "goals_reachable")
"""The ways to give the goal axis; exactly one, or trajectories (:class:`TrajectoryOptions`) instead."""


@dataclasses.dataclass(frozen=True)
class SweepOptions:
    """What a sweep's flags (or its file) say, unchecked: :func:`build_spec` checks them.

    Attributes:
        goal: Goals [m], a list.
        goals_csv: A CSV file of goals (columns x, y, z; optionally qw, qx, qy, qz or ax, ay, az).
        goals_grid: ``X0 X1 NX Y0 Y1 NY Z0 Z1 NZ``: a grid of goals.
        goals_random: A count of random goals, in ``goals_box`` or ``goals_shell``.
        goals_box: ``X0 X1 Y0 Y1 Z0 Z1`` [m], with ``goals_random``.
        goals_shell: ``R0 R1`` [m] around the shoulder, with ``goals_random``.
        goals_reachable: A count of goals the arm reaches.
        q0: Starts [rad], a list; the arm's own if neither this nor ``starts_random``.
        starts_random: A count of random starts.
        pair_starts: Pair the i-th start with the i-th goal instead of crossing them.
        seed: The seed of every random axis and of the noise.
        params: RunConfig field (:data:`~iiwa_mj.sweep.spec.PARAMS`) -> its values (a list, or one value).
        arms: The arms; the built-in iiwa 14 if empty.
        trajectories: Trajectories to follow, in place of the goals (waypoint files, named paths at
            several speeds), or None.
        goal_quat: One goal orientation for every goal (or trajectory), a quaternion ``(w, x, y, z)``:
            the full pose; or None.
        goal_axis: One goal tool axis for every goal (or trajectory), the roll free; or None.
    """

    goal: Sequence[Sequence[float]] | None = None
    goals_csv: str | Path | None = None
    goals_grid: Sequence[float] | None = None
    goals_random: int | None = None
    goals_box: Sequence[float] | None = None
    goals_shell: Sequence[float] | None = None
    goals_reachable: int | None = None
    q0: Sequence[Sequence[float]] | None = None
    starts_random: int | None = None
    pair_starts: bool = False
    seed: int = 0
    params: Mapping[str, object] = dataclasses.field(default_factory=dict)
    arms: Sequence[ArmSpec] = ()
    trajectories: TrajectoryOptions | None = None
    goal_quat: Sequence[float] | None = None
    goal_axis: Sequence[float] | None = None

    def goal_kind(self) -> str:
        """The one option of :data:`GOAL_OPTIONS` that gives the goals, or 'trajectories'.

        Raises:
            InvalidInputError: Naming 'goals' when none or several are given.
        """
        given = [name for name in GOAL_OPTIONS if getattr(self, name) is not None]
        if self.trajectories is not None and self.trajectories.given:
            given.append("trajectories")
        if len(given) != 1:
            raise InvalidInputError(
                "goals",
                f"{'none' if not given else ' and '.join(given)} given; accepted: exactly one of "
                "--goal, --goals-csv, --goals-grid, --goals-random, --goals-reachable, or trajectories "
                "(--waypoints, --path: their goal moves)",
            )
        return given[0]


def build_spec(options: SweepOptions, base: Path | None = None) -> SweepSpec:
    """A sweep from its options (what the CLI's flags or a sweep file say).

    Args:
        options: The options.
        base: Folder that relative paths (a goals CSV, waypoint files) are read from.

    Returns:
        The sweep, its random axes drawn from ``seed``.

    Raises:
        InvalidInputError: Naming the option that is wrong.
    """
    seed = whole_number(options.seed, "seed", minimum=0)
    arms = tuple(options.arms or (BUILTIN_ARM,))
    kind = options.goal_kind()
    for option in ("goals_box", "goals_shell"):
        if getattr(options, option) is not None and kind != "goals_random":
            raise InvalidInputError(option, "shapes --goals-random; accepted: with --goals-random N only")
    if options.goals_box is not None and options.goals_shell is not None:
        raise InvalidInputError("goals_shell", "--goals-box and --goals-shell both given; accepted: one of them")
    _check_count(options, kind)

    @functools.cache
    def arm_model() -> ArmModel:  # loaded once, and only for an axis that needs it
        return load_arm(arms[0])

    # Each random axis draws from its own stream of the seed: adding starts leaves the goals as they were.
    goal_rng, start_rng = (np.random.default_rng([seed, stream]) for stream in (1, 2))
    track_from_s = track_from(options.trajectories)
    # Built whenever given: a path's option without --path is refused, not left unused.
    trajectories = () if options.trajectories is None else build_trajectories(options.trajectories, base)
    goals, orientations = ((), ()) if kind == "trajectories" else _goals(options, kind, base, arm_model, goal_rng)
    orientations = _orientations(options, orientations)
    starts = _starts(options, arm_model, start_rng)
    params = []
    for field, values in dict(options.params).items():
        params.append((field, tuple(values) if isinstance(values, list | tuple) else (values,)))
    return SweepSpec(
        goals=goals,
        starts=starts,
        arms=arms,
        params=tuple(params),
        seed=seed,
        pair_starts=bool(options.pair_starts),
        trajectories=trajectories,
        track_from_s=track_from_s,
        orientations=orientations,
    )


def _goals(
    options: SweepOptions,
    kind: str,
    base: Path | None,
    arm_model: Callable[[], ArmModel],
    rng: np.random.Generator,
) -> tuple[tuple[Goal, ...], tuple[OrientationGoal, ...]]:
    """The goal axis the one goal option ``kind`` gives, and its orientations (a goals CSV's; none else)."""
    if options.goals_csv is not None:
        path = Path(str(options.goals_csv))
        return goals_csv(path if path.is_absolute() or base is None else base / path)
    return _positions(options, kind, arm_model, rng), ()


def _positions(
    options: SweepOptions, kind: str, arm_model: Callable[[], ArmModel], rng: np.random.Generator
) -> tuple[Goal, ...]:
    """The goal axis of a goal option other than a CSV: positions only."""
    if options.goal is not None:
        return tuple(as_goal(finite_vector(g, "goal", 3, "m")) for g in options.goal)
    if options.goals_grid is not None:
        return goals_grid(options.goals_grid)
    if kind == "goals_random":
        n = whole_number(options.goals_random, "goals_random", minimum=1, maximum=MAX_RUNS)
        if options.goals_shell is not None:
            r0, r1 = (
                finite_number(v, "goals_shell", minimum=0.0, maximum=MAX_RANDOM_M, unit="m")
                for v in options.goals_shell
            )
            if not r0 < r1:
                raise InvalidInputError("goals_shell", f"[{r0:g}, {r1:g}]; accepted: R0 < R1 [m]")
            return goals_random_shell(n, r0, r1, arm_model().shoulder, rng)
        box = tuple(
            finite_number(v, "goals_box", minimum=-MAX_RANDOM_M, maximum=MAX_RANDOM_M, unit="m")
            for v in options.goals_box or BOX_DEFAULT
        )
        if len(box) != 6 or not all(box[2 * i] <= box[2 * i + 1] for i in range(3)):
            raise InvalidInputError("goals_box", f"{list(box)}; accepted: X0 X1 Y0 Y1 Z0 Z1 with X0 <= X1 ...")
        return goals_random_box(n, box, rng)
    n = whole_number(options.goals_reachable, "goals_reachable", minimum=1, maximum=MAX_RUNS)
    return goals_reachable(arm_model(), n, rng)


def _orientations(options: SweepOptions, from_file: tuple[OrientationGoal, ...]) -> tuple[OrientationGoal, ...]:
    """The goals' orientations: the one ``goal_quat`` or ``goal_axis`` gives every goal, or a goals CSV's own.

    Raises:
        InvalidInputError: Naming 'goal_axis' when both are given, the option when its value is refused or it
            is given beside a goals CSV that has orientation columns.
    """
    if options.goal_quat is not None and options.goal_axis is not None:
        raise InvalidInputError(
            "goal_axis",
            "--goal-axis and --goal-quat both given; accepted: one of them (the tool axis, or the full pose)",
        )
    if options.goal_quat is not None:
        field, shared = "goal_quat", OrientationGoal.pose(options.goal_quat, "goal_quat")
    elif options.goal_axis is not None:
        field, shared = "goal_axis", OrientationGoal.tool_axis(options.goal_axis, "goal_axis")
    else:
        return from_file
    if from_file:
        raise InvalidInputError(
            field,
            f"given with a goals CSV that has its own orientation columns ({options.goals_csv}); accepted: the "
            "orientation in the file or in the option, not both",
        )
    return (shared,)


def _starts(
    options: SweepOptions, arm_model: Callable[[], ArmModel], rng: np.random.Generator
) -> tuple[Start | None, ...]:
    """The start axis: the given starts, random ones, or the arm's own (None)."""
    if options.q0 is not None and options.starts_random is not None:
        raise InvalidInputError("starts", "--q0 and --starts-random both given; accepted: one of them")
    if options.q0 is not None:
        given_starts = list(options.q0)
        if not given_starts:
            raise InvalidInputError("q0", "no starts; accepted: one or more")
        return tuple(tuple(finite_vector(q, "q0", len(q), "rad").tolist()) for q in given_starts)
    if options.starts_random is not None:
        n = whole_number(options.starts_random, "starts_random", minimum=1, maximum=MAX_RUNS)
        return starts_random(arm_model(), n, rng)
    return (None,)


def _whole_or_one(value: object) -> int:
    """A count as given, or 1 where it is not a positive finite number (its own check names it later)."""
    return int(value) if isinstance(value, int | float) and math.isfinite(value) and value > 0 else 1


def _check_count(options: SweepOptions, kind: str) -> None:
    """Refuses a sweep of more than MAX_RUNS runs before any axis is drawn or built."""
    if options.goals_grid is not None:
        grid = list(options.goals_grid)
        counts = [grid[i] for i in (2, 5, 8)] if len(grid) == 9 else [1]
        goals = math.prod(_whole_or_one(c) for c in counts)
    elif kind in ("goals_random", "goals_reachable"):
        goals = _whole_or_one(getattr(options, kind))
    elif options.goal is not None:
        goals = len(options.goal)
    elif options.trajectories is not None and kind == "trajectories":
        goals = options.trajectories.count
    else:
        return  # a CSV: its rows are read, and counted by SweepSpec
    starts = _whole_or_one(options.starts_random or len(options.q0 or [None]))
    places = goals if options.pair_starts else goals * starts
    values = math.prod(len(v) if isinstance(v, list | tuple) else 1 for v in dict(options.params).values())
    arms = len(options.arms or (None,))
    if goals > MAX_AXIS or starts > MAX_AXIS:
        field, what, n = (kind, "goals", goals) if goals > MAX_AXIS else ("starts_random", "starts", starts)
        raise InvalidInputError(
            field, f"{n} {what}; accepted: at most {MAX_AXIS} (more runs: add values of a parameter)"
        )
    if places * values * arms > MAX_RUNS:
        raise InvalidInputError(
            kind,
            f"the sweep would hold {places * values * arms} runs; accepted: at most {MAX_RUNS} "
            "(fewer goals, starts or values)",
        )
