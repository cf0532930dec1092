"""Sweeps: the product of axes of run inputs, one summary row per run, resumable, on a process pool or Ray.

A sweep is a :class:`SweepSpec`: goals (a list, a grid, random points in a box
or a shell, or reachable points), starts (the arm's, given ones, or random
ones), arms, and any :class:`~iiwa_mj.sim.config.RunConfig` field with several
values. Its runs are the product of those axes (starts and goals may be
paired instead), each with a stable id from its inputs (:func:`run_id`).

Rows go to ``DIR/journal.jsonl`` as each run finishes (one JSON object a
line, flushed), and at the end to ``DIR/results.csv`` sorted by id (and
``results.parquet`` where pyarrow is installed). ``DIR/sweep.json`` names the
sweep: rerunning the same sweep into the folder runs only the ids missing
from the journal, and another sweep is refused there. A run that raises is a
row with ``error_kind`` and ``error``, not the end of the sweep.

A row is ``id``, the inputs flat (:data:`INPUT_COLUMNS`, ``q0_1``.. for the
start), every key of ``iiwa-mj run --json`` flat (:data:`SUMMARY_COLUMNS`;
``holds_by_reason`` and ``fixture_polytope`` as JSON text), then ``error_kind`` and
``error``. Rows are the same, bit for bit, whatever the engine, the number of
workers or the batch size: a run is deterministic and its row carries no
timing.

Engines (:mod:`iiwa_mj.sweep.engines`): a local process pool (the default) and Ray.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import fcntl
import functools
import hashlib
import itertools
import json
import logging
import math
import os
import time
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path

import mujoco
import numpy as np

from iiwa_mj.arm.model import BUILTIN_ARM, ArmModel, ArmSpec, arm_limits, load_arm
from iiwa_mj.errors import IiwaMjError, InvalidInputError
from iiwa_mj.sim.config import RunConfig
from iiwa_mj.sim.record import RUN_STATUSES, RunSummary
from iiwa_mj.sim.simulate import simulate
from iiwa_mj.validation import finite_number, finite_vector, whole_number

logger = logging.getLogger(__name__)

JOURNAL_FILE = "journal.jsonl"
RESULTS_FILE = "results.csv"
PARQUET_FILE = "results.parquet"
SPEC_FILE = "sweep.json"
LOCK_FILE = ".lock"

SWEEP_VERSION = 4
"""Bumped when a row's meaning changes: a folder of another version is another sweep."""

PARAMS: dict[str, tuple[str, str]] = {
    "r": ("r", "m^2/rad^2"),
    "rate_hz": ("rate", "Hz"),
    "fixture": ("fixture", ""),
    "fixture_radius": ("fixture-radius", "m"),
    "noise_m": ("noise", "m"),
    "max_time_s": ("max-time", "s"),
    "tolerance_m": ("tolerance", "m"),
    "gain_per_s": ("gain", "/s"),
    "max_tip_speed": ("max-tip-speed", "m/s"),
    "damping": ("damping", "m^2/rad^2"),
    "collisions": ("collisions", ""),
}
"""The RunConfig fields a sweep may give several values, and their ``iiwa-mj sweep`` flags (without ``--``)."""

INPUT_COLUMNS: tuple[str, ...] = ("arm", "goal_x", "goal_y", "goal_z", *PARAMS, "seed")
"""The inputs of a row, before the start's ``q0_1``.. columns."""

SUMMARY_COLUMNS: tuple[str, ...] = tuple(
    "fixture_polytope" if f.name == "fixture" else f.name
    for f in dataclasses.fields(RunSummary)
    if f.name not in ("goal", "r", "rate_hz")
)
"""The summary of a row: every key of ``iiwa-mj run --json`` (goal, r and rate are inputs already; the
summary's ``fixture``, the polytope's description, is ``fixture_polytope``: ``fixture`` is the input)."""

_DEFAULTS = {f.name: f.default for f in dataclasses.fields(RunConfig)}

ERROR_COLUMNS = ("error_kind", "error")

MAX_RUNS = 10_000_000
"""Most runs a sweep may hold, checked before any axis is built (its runs are made as they are cut
into tasks, never held at once)."""

MAX_AXIS = 1_000_000
"""Most goals, or starts, a sweep may hold: an axis is held in memory (some 100 bytes a value)."""

MAX_RANDOM_M = 100.0
"""Largest coordinate or radius [m] of a goal grid, box or shell: far past any arm's reach."""

BOX_DEFAULT = (-0.8, 0.8, -0.8, 0.8, 0.1, 1.0)
"""The default box of ``--goals-random`` [m]: around the iiwa's shoulder, above the floor."""


@dataclasses.dataclass(frozen=True)
class Run:
    """One run of a sweep: its id and its inputs.

    Attributes:
        id: :func:`run_id` of ``inputs``.
        inputs: The run's inputs, JSON builtins: ``arm`` (the ArmSpec as a
            dict), ``goal``, ``q0`` (None: the arm's start), ``seed`` and the
            swept fields.
    """

    id: str
    inputs: dict[str, object]

    def config(self) -> RunConfig:
        """The run's config (summary only: ``record_every=0``).

        Raises:
            InvalidInputError: If the combination is refused.
        """
        fields = dict(self.inputs)
        fields["arm"] = ArmSpec.from_dict(fields["arm"])  # type: ignore[arg-type]
        fields["goal"] = tuple(fields["goal"])  # type: ignore[arg-type]
        if fields.get("q0") is not None:
            fields["q0"] = tuple(fields["q0"])  # type: ignore[arg-type]
        return RunConfig(**fields, record_every=0)  # type: ignore[arg-type]


def run_id(inputs: dict[str, object]) -> str:
    """A stable id of a run's inputs: the first 16 hex digits of the SHA-256 of their canonical JSON.

    The arm enters by :func:`arm_identity` (its model's content, not its path), and a swept value
    enters as the type RunConfig gives it (``0`` and ``0.0`` are the same r); a value equal to its
    default is left out of the inputs altogether (:meth:`SweepSpec.runs`), so stating a default
    changes no id.

    Raises:
        InvalidInputError: If an input is not finite (JSON has no NaN).
    """
    keyed = dict(inputs)
    if isinstance(keyed.get("arm"), dict):
        keyed["arm"] = arm_identity(ArmSpec.from_dict(keyed["arm"]))  # type: ignore[arg-type]
    try:
        text = json.dumps(keyed, sort_keys=True, separators=(",", ":"), allow_nan=False)
    except ValueError as err:
        raise InvalidInputError(
            "goals", f"a run's inputs hold a NaN or infinity ({err}); accepted: finite numbers"
        ) from err
    return hashlib.sha256(f"v{SWEEP_VERSION}:{text}".encode()).hexdigest()[:16]


def arm_identity(spec: ArmSpec) -> str:
    """What an arm is, for ids: a hash of its compiled model (MuJoCo's binary of it: every included file
    and asset in it) and of the spec's values, not of the paths they were read from.

    The same model from another folder, or another checkout, is the same arm; the same path with
    the file edited is another (kept per file stamp: an edit is seen).
    """
    stamp = None
    if spec.model is not None:
        with contextlib.suppress(OSError):
            stat = os.stat(spec.model)
            stamp = (stat.st_mtime_ns, stat.st_size)
    return _arm_identity(spec, stamp)


@functools.lru_cache(maxsize=64)
def _arm_identity(spec: ArmSpec, stamp: tuple[int, int] | None) -> str:
    values = {k: v for k, v in spec.to_dict().items() if k not in ("model", "profile", "name")}
    if values.get("scene_obstacles") is None:  # a later field: without it, an arm keeps the identity it had before
        values.pop("scene_obstacles", None)
    digest = hashlib.sha256(json.dumps(values, sort_keys=True).encode())
    if not spec.builtin:
        arm = load_arm(spec)
        size = mujoco.mj_sizeModel(arm.model)
        buffer = np.zeros(size, dtype=np.uint8)
        mujoco.mj_saveModel(arm.model, None, buffer)
        digest.update(buffer.tobytes())
    return digest.hexdigest()[:16]


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """What a sweep runs: the product of its axes.

    Attributes:
        goals: Tip goals [m], one axis.
        starts: Start poses [rad], or None for the arm's own; one axis.
        arms: Arms, one axis.
        params: ``(field, values)`` pairs: each a RunConfig field of
            :data:`PARAMS` and its values, one axis each.
        seed: The noise seed of every run (random axes are drawn from it by
            :func:`build_spec` before this).
        pair_starts: Pair the i-th start with the i-th goal instead of
            crossing them (equal counts).

    Raises:
        InvalidInputError: If an axis is empty, a field is not one of
            :data:`PARAMS`, or the run count is above :data:`MAX_RUNS`.
    """

    goals: tuple[tuple[float, float, float], ...]
    starts: tuple[tuple[float, ...] | None, ...] = (None,)
    arms: tuple[ArmSpec, ...] = (BUILTIN_ARM,)
    params: tuple[tuple[str, tuple[object, ...]], ...] = ()
    seed: int = 0
    pair_starts: bool = False

    def __post_init__(self) -> None:
        for name, values in (("goals", self.goals), ("starts", self.starts), ("arms", self.arms)):
            if not values:
                raise InvalidInputError(name, "no values; accepted: one or more")
        for field, values in self.params:
            if field not in PARAMS:
                raise InvalidInputError(field, f"cannot be swept; accepted: one of {list(PARAMS)}")
            if not values:
                raise InvalidInputError(field, "no values; accepted: one or more")
        if self.pair_starts and len(self.starts) != len(self.goals):
            raise InvalidInputError(
                "starts",
                f"{len(self.starts)} starts to pair with {len(self.goals)} goals; accepted: as many starts as goals",
            )
        if self.count > MAX_RUNS:
            raise InvalidInputError(
                "goals",
                f"the sweep holds {self.count} runs; accepted: at most {MAX_RUNS} (fewer goals, starts or values)",
            )

    @property
    def count(self) -> int:
        """How many runs the sweep holds."""
        places = len(self.goals) if self.pair_starts else len(self.goals) * len(self.starts)
        return places * len(self.arms) * math.prod(len(v) for _, v in self.params)

    def runs(self) -> Iterator[Run]:
        """Every run, in a fixed order (arms, then goal and start, then the params, last fastest)."""
        names = [field for field, _ in self.params]
        places: Iterable[tuple[object, object]] = (
            zip(self.goals, self.starts, strict=True)
            if self.pair_starts
            else itertools.product(self.goals, self.starts)
        )
        places = list(places)
        for arm in self.arms:
            arm_dict = arm.to_dict()
            for goal, start in places:
                for values in itertools.product(*(v for _, v in self.params)):
                    inputs: dict[str, object] = {
                        "arm": arm_dict,
                        "goal": [float(x) for x in goal],  # type: ignore[attr-defined]
                        "q0": None if start is None else [float(x) for x in start],  # type: ignore[attr-defined]
                        "seed": self.seed,
                    }
                    for field, value in zip(names, values, strict=True):
                        value = normalized(field, value)
                        if value != _DEFAULTS[field]:  # a default stated or not is the same run
                            inputs[field] = value
                    yield Run(run_id(inputs), inputs)

    def to_dict(self) -> dict[str, object]:
        """JSON builtins (what ``sweep.json`` keeps)."""
        return {
            "version": SWEEP_VERSION,
            "goals": [list(g) for g in self.goals],
            "starts": [None if s is None else list(s) for s in self.starts],
            "arms": [a.to_dict() for a in self.arms],
            "params": [[field, [normalized(field, v) for v in values]] for field, values in self.params],
            "seed": self.seed,
            "pair_starts": self.pair_starts,
        }

    def digest(self) -> str:
        """A hash of the whole sweep, its arms by content: a folder holds the journal of one sweep only."""
        keyed = self.to_dict()
        keyed["arms"] = [arm_identity(a) for a in self.arms]
        # An axis of the one default value is no axis: the same runs, the same sweep.
        keyed["params"] = [p for p in keyed["params"] if p[1] != [_DEFAULTS[p[0]]]]  # type: ignore[index, union-attr]
        return hashlib.sha256(json.dumps(keyed, sort_keys=True).encode()).hexdigest()[:16]


COLLISION_WORDS = {"on": True, "off": False, "true": True, "false": False}
"""The words a sweep takes for ``collisions`` (besides True and False)."""


def normalized(field: str, value: object) -> object:
    """A swept value as RunConfig holds it: ``rate_hz`` an int, ``fixture`` a string, ``collisions`` a bool
    (or 'on', 'off'), the rest floats.

    Raises:
        InvalidInputError: Naming the field when the value is not of its kind.
    """
    if field == "collisions":
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in COLLISION_WORDS:
            return COLLISION_WORDS[value.lower()]
        raise InvalidInputError(field, f"{value!r}; accepted: true or false, 'on' or 'off'")
    try:
        if field == "fixture":
            if not isinstance(value, str):
                raise TypeError(value)
            return value
        if isinstance(value, bool):
            raise TypeError(value)
        if field == "rate_hz":
            number = float(value)  # type: ignore[arg-type]
            return int(number) if number.is_integer() else number
        return float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as err:
        kind = "a string" if field == "fixture" else "a number"
        raise InvalidInputError(field, f"{value!r}; accepted: {kind}") from err


# --- the axes ---------------------------------------------------------------------------------------


def goals_grid(values: Sequence[float]) -> tuple[tuple[float, float, float], ...]:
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
    if count > MAX_RUNS:
        raise InvalidInputError("goals_grid", f"{count} points; accepted: at most {MAX_AXIS} goals")
    grids = [np.linspace(lo, hi, n) for lo, hi, n in axes]
    return tuple((float(x), float(y), float(z)) for x, y, z in itertools.product(*grids))


def goals_csv(path: str | Path) -> tuple[tuple[float, float, float], ...]:
    """Goals read from a CSV file with a header naming columns x, y and z [m] (other columns ignored).

    Raises:
        InvalidInputError: Naming 'goals_csv', the file, and the line of a bad row.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as err:
        raise InvalidInputError("goals_csv", f"{path}: cannot read it ({err.strerror}); accepted: a CSV file") from err
    reader = csv.DictReader(text.splitlines())
    if reader.fieldnames is None or not {"x", "y", "z"} <= {f.strip() for f in reader.fieldnames}:
        raise InvalidInputError(
            "goals_csv", f"{path}: header {reader.fieldnames}; accepted: a header naming the columns x, y and z"
        )
    goals = []
    for row in reader:
        values = {k.strip(): v for k, v in row.items() if k is not None}
        try:
            goal = finite_vector([float(values[a]) for a in "xyz"], "goal", 3, "m")
        except (TypeError, ValueError, InvalidInputError) as err:
            raise InvalidInputError(
                "goals_csv",
                f"{path}, line {reader.line_num}: {[values.get(a) for a in 'xyz']}; accepted: 3 finite numbers [m]",
            ) from err
        goals.append(tuple(float(x) for x in goal))
    if not goals:
        raise InvalidInputError("goals_csv", f"{path}: no rows; accepted: one goal a row")
    return tuple(goals)  # type: ignore[return-value]


def goals_random_box(n: int, box: Sequence[float], rng: np.random.Generator) -> tuple[tuple[float, float, float], ...]:
    """``n`` goals uniform in the box ``X0 X1 Y0 Y1 Z0 Z1`` [m]."""
    lo = np.array(box[0::2], dtype=float)
    hi = np.array(box[1::2], dtype=float)
    return tuple(tuple(float(v) for v in rng.uniform(lo, hi)) for _ in range(n))  # type: ignore[misc]


def goals_random_shell(
    n: int, r0: float, r1: float, centre: Sequence[float], rng: np.random.Generator, min_z: float = 0.1
) -> tuple[tuple[float, float, float], ...]:
    """``n`` goals uniform in volume in the shell ``r0 <= |g - centre| <= r1`` [m], ``min_z`` above the floor."""
    goals: list[tuple[float, float, float]] = []
    centre_arr = np.asarray(centre, dtype=float)
    for _ in range(1000 * n):
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        radius = (rng.uniform(r0**3, r1**3)) ** (1 / 3)
        goal = centre_arr + radius * direction
        if goal[2] >= min_z:
            goals.append(tuple(float(v) for v in goal))  # type: ignore[arg-type]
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
) -> tuple[tuple[float, float, float], ...]:
    """``n`` goals the arm can reach: tip positions of configurations in the central 90 % of its ranges.

    Kept only at least ``min_z`` above the floor and ``min_axis_distance`` from
    the vertical axis through the shoulder (the base axis).
    """
    data = mujoco.MjData(arm.model)
    goals: list[tuple[float, float, float]] = []
    for _ in range(1000 * max(n, 1)):
        if arm.keyframe is not None:
            mujoco.mj_resetDataKeyframe(arm.model, data, arm.keyframe)
        data.qpos[arm.qpos_adr] = central_configurations(arm, 1, rng)[0]
        mujoco.mj_kinematics(arm.model, data)
        tip = data.site_xpos[arm.tip_site_id]
        if tip[2] >= min_z and math.hypot(*(tip[:2] - arm.shoulder[:2])) >= min_axis_distance:
            goals.append((float(tip[0]), float(tip[1]), float(tip[2])))
            if len(goals) == n:
                return tuple(goals)
    raise InvalidInputError("goals_reachable", f"found fewer than {n} reachable goals above the floor")


def starts_random(arm: ArmModel, n: int, rng: np.random.Generator) -> tuple[tuple[float, ...], ...]:
    """``n`` starts uniform in the central 90 % of every joint range [rad]."""
    return tuple(tuple(float(v) for v in q) for q in central_configurations(arm, n, rng))


GOAL_OPTIONS = ("goal", "goals_csv", "goals_grid", "goals_random", "goals_reachable")
"""The ways to give the goal axis; exactly one."""

SWEEP_FILE_KEYS = {
    "seed": "a whole number >= 0",
    "pair_starts": "true or false",
    "arms": "a list of arm profile paths",
    "goals": "a table: one of list, csv, grid, random (with box or shell), reachable",
    "starts": "a table: q0 (a list of starts) or random",
    "params": f"a table of lists, keys among {list(PARAMS)}",
}
"""The keys of a sweep file (TOML) and what each holds."""


def build_spec(options: dict[str, object], base: Path | None = None) -> SweepSpec:
    """A sweep from its options (what the CLI's flags or a sweep file say).

    Args:
        options: ``goal`` (a list of goals), ``goals_csv``, ``goals_grid`` (9 numbers),
            ``goals_random`` (a count, with ``goals_box`` or ``goals_shell``),
            ``goals_reachable`` (a count); ``q0`` (a list of starts) or
            ``starts_random`` (a count); ``pair_starts``; ``seed``; ``params``
            (field -> values); ``arms`` (ArmSpecs).
        base: Folder that relative paths (a goals CSV) are read from.

    Returns:
        The sweep, its random axes drawn from ``seed``.

    Raises:
        InvalidInputError: Naming the option that is wrong.
    """
    seed = whole_number(options.get("seed", 0), "seed", minimum=0)
    arms = tuple(options.get("arms") or (BUILTIN_ARM,))  # type: ignore[arg-type]
    given = [name for name in GOAL_OPTIONS if options.get(name) is not None]
    if len(given) != 1:
        raise InvalidInputError(
            "goals",
            f"{'none' if not given else ' and '.join(given)} given; accepted: exactly one of "
            "--goal, --goals-csv, --goals-grid, --goals-random, --goals-reachable",
        )
    first_arm = None

    def arm_model() -> ArmModel:
        nonlocal first_arm
        if first_arm is None:
            first_arm = load_arm(arms[0])
        return first_arm

    kind = given[0]
    for option in ("goals_box", "goals_shell"):
        if options.get(option) is not None and kind != "goals_random":
            raise InvalidInputError(option, "shapes --goals-random; accepted: with --goals-random N only")
    if options.get("goals_box") is not None and options.get("goals_shell") is not None:
        raise InvalidInputError("goals_shell", "--goals-box and --goals-shell both given; accepted: one of them")
    _check_count(options, kind)
    # Each random axis draws from its own stream of the seed: adding starts leaves the goals as they were.
    goal_rng, start_rng = (np.random.default_rng([seed, stream]) for stream in (1, 2))
    if kind == "goal":
        goals = tuple(tuple(finite_vector(g, "goal", 3, "m").tolist()) for g in options["goal"])  # type: ignore[union-attr]
    elif kind == "goals_csv":
        path = Path(str(options["goals_csv"]))
        goals = goals_csv(path if path.is_absolute() or base is None else base / path)
    elif kind == "goals_grid":
        goals = goals_grid(options["goals_grid"])  # type: ignore[arg-type]
    elif kind == "goals_random":
        n = whole_number(options["goals_random"], "goals_random", minimum=1, maximum=MAX_RUNS)
        if options.get("goals_shell") is not None:
            r0, r1 = (
                finite_number(v, "goals_shell", minimum=0.0, maximum=MAX_RANDOM_M, unit="m")
                for v in options["goals_shell"]
            )  # type: ignore[union-attr]
            if not r0 < r1:
                raise InvalidInputError("goals_shell", f"[{r0:g}, {r1:g}]; accepted: R0 < R1 [m]")
            goals = goals_random_shell(n, r0, r1, arm_model().shoulder, goal_rng)
        else:
            box = options.get("goals_box") or BOX_DEFAULT
            box = tuple(
                finite_number(v, "goals_box", minimum=-MAX_RANDOM_M, maximum=MAX_RANDOM_M, unit="m") for v in box
            )  # type: ignore[union-attr]
            if len(box) != 6 or not all(box[2 * i] <= box[2 * i + 1] for i in range(3)):
                raise InvalidInputError("goals_box", f"{list(box)}; accepted: X0 X1 Y0 Y1 Z0 Z1 with X0 <= X1 ...")
            goals = goals_random_box(n, box, goal_rng)
    else:
        n = whole_number(options["goals_reachable"], "goals_reachable", minimum=1, maximum=MAX_RUNS)
        goals = goals_reachable(arm_model(), n, goal_rng)
    starts: tuple[tuple[float, ...] | None, ...] = (None,)
    if options.get("q0") is not None and options.get("starts_random") is not None:
        raise InvalidInputError("starts", "--q0 and --starts-random both given; accepted: one of them")
    if options.get("q0") is not None:
        given_starts = list(options["q0"])  # type: ignore[call-overload]
        if not given_starts:
            raise InvalidInputError("q0", "no starts; accepted: one or more")
        starts = tuple(tuple(finite_vector(q, "q0", len(q), "rad").tolist()) for q in given_starts)
    elif options.get("starts_random") is not None:
        n = whole_number(options["starts_random"], "starts_random", minimum=1, maximum=MAX_RUNS)
        starts = starts_random(arm_model(), n, start_rng)
    params = []
    for field, values in dict(options.get("params") or {}).items():  # type: ignore[call-overload]
        values = tuple(values) if isinstance(values, list | tuple) else (values,)
        params.append((field, values))
    return SweepSpec(
        goals=goals,  # type: ignore[arg-type]
        starts=starts,
        arms=arms,
        params=tuple(params),
        seed=seed,
        pair_starts=bool(options.get("pair_starts", False)),
    )


def _check_count(options: dict[str, object], kind: str) -> None:
    """Refuses a sweep of more than MAX_RUNS runs before any axis is drawn or built."""
    if kind == "goals_grid":
        values = list(options["goals_grid"])  # type: ignore[call-overload]
        counts = [values[i] for i in (2, 5, 8)] if len(values) == 9 else [1]
        goals = math.prod(int(c) if isinstance(c, int | float) and math.isfinite(c) and c > 0 else 1 for c in counts)
    elif kind in ("goals_random", "goals_reachable"):
        n = options[kind]
        goals = int(n) if isinstance(n, int | float) and math.isfinite(n) and n > 0 else 1
    elif kind == "goal":
        goals = len(options["goal"])  # type: ignore[arg-type]
    else:
        return  # a CSV: its rows are read, and counted by SweepSpec
    starts = options.get("starts_random") or len(options.get("q0") or [None])  # type: ignore[arg-type]
    starts = int(starts) if isinstance(starts, int | float) and math.isfinite(starts) and starts > 0 else 1
    places = goals if options.get("pair_starts") else goals * starts
    params = dict(options.get("params") or {})  # type: ignore[call-overload]
    values = math.prod(len(v) if isinstance(v, list | tuple) else 1 for v in params.values())
    arms = len(options.get("arms") or (None,))  # type: ignore[arg-type]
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


def load_sweep_file(path: str | Path) -> dict[str, object]:
    """The options of a sweep file (TOML; see :data:`SWEEP_FILE_KEYS`), for :func:`build_spec`.

    Raises:
        InvalidInputError: Naming 'file', the file and the key that is wrong.
    """
    from iiwa_mj.arm.profile import load_profile, read_toml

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
    options: dict[str, object] = {"seed": seed, "pair_starts": pair}
    goals = values.get("goals", {})
    known_goals = {
        "list": "goal",
        "csv": "goals_csv",
        "grid": "goals_grid",
        "random": "goals_random",
        "box": "goals_box",
        "shell": "goals_shell",
        "reachable": "goals_reachable",
    }
    if not isinstance(goals, dict):
        raise InvalidInputError("file", f"{path}: goals = {goals!r}; {accepted}")
    for key, value in goals.items():
        if key not in known_goals:
            raise InvalidInputError("file", f"{path}: unknown key goals.{key}; accepted: {list(known_goals)}")
        if key == "list":
            if not isinstance(value, list) or not value:
                raise InvalidInputError("file", f"{path}: goals.list = {value!r}; accepted: a list of [x, y, z]")
            value = [_numbers(path, "goals.list[]", g, 3) for g in value]
        elif key == "csv":
            if not isinstance(value, str):
                raise InvalidInputError("file", f"{path}: goals.csv = {value!r}; accepted: a file name")
            value = str(Path(value) if Path(value).is_absolute() else path.parent / value)  # beside the file
        elif key in ("random", "reachable"):
            value = _count(path, f"goals.{key}", value)
        else:
            value = _numbers(path, f"goals.{key}", value, {"grid": 9, "box": 6, "shell": 2}[key])
        options[known_goals[key]] = value
    starts = values.get("starts", {})
    for key, value in starts.items() if isinstance(starts, dict) else [("?", starts)]:
        if key not in ("q0", "random"):
            raise InvalidInputError("file", f"{path}: unknown key starts.{key}; accepted: ['q0', 'random']")
        options["q0" if key == "q0" else "starts_random"] = value
    params = values.get("params", {})
    if not isinstance(params, dict):
        raise InvalidInputError("file", f"{path}: params = {params!r}; {accepted}")
    for key, value in params.items():
        if key not in PARAMS:
            raise InvalidInputError("file", f"{path}: unknown key params.{key}; accepted: {list(PARAMS)}")
        if not isinstance(value, list) or not value:
            raise InvalidInputError("file", f"{path}: params.{key} = {value!r}; accepted: a list of one or more values")
    options["params"] = params
    arms = values.get("arms")
    if arms is not None:
        if not isinstance(arms, list) or not all(isinstance(a, str) for a in arms):
            raise InvalidInputError("file", f"{path}: arms = {arms!r}; accepted: a list of arm profile paths")
        options["arms"] = tuple(
            BUILTIN_ARM if a == "builtin" else load_profile(Path(a) if Path(a).is_absolute() else path.parent / a)
            for a in arms
        )
    return options


# --- a batch of runs, in a worker -------------------------------------------------------------------


_ARMS: dict[tuple[object, ...], ArmModel] = {}
"""Arms loaded in this process, by spec, tip and obstacles: a worker loads each model once."""


def _arm_for(config: RunConfig) -> ArmModel:
    key = (config.arm, tuple(config.tip_offset), config.obstacles)
    arm = _ARMS.get(key)
    if arm is None:
        arm = _ARMS[key] = config.load_arm()
    return arm


@dataclasses.dataclass(frozen=True)
class BatchResult:
    """What a batch of runs gave.

    Attributes:
        rows: One row per run, in the batch's order.
        cpu_s: CPU time the runs took in the worker [s].
    """

    rows: list[dict[str, object]]
    cpu_s: float


def run_batch(runs: Sequence[Run]) -> BatchResult:
    """Runs each run (summary only) and returns its row; a run that raises gives a row with its error.

    Safe to run twice (an engine's retry): a row depends on its run's inputs only.
    """
    started = time.process_time()
    rows = [run_row(run) for run in runs]
    return BatchResult(rows, time.process_time() - started)


def run_row(run: Run) -> dict[str, object]:
    """The row of one run (module docstring)."""
    row = input_row(run)
    try:
        config = run.config()
        summary = simulate(config, _arm_for(config)).summary
    except IiwaMjError as err:
        row.update(dict.fromkeys(SUMMARY_COLUMNS))
        row.update(error_kind=type(err).__name__, error=str(err))
        return row
    except Exception as err:  # noqa: BLE001 - a run that raises is a row, never the end of the sweep
        logger.exception("run %s raised", run.id)
        row.update(dict.fromkeys(SUMMARY_COLUMNS))
        row.update(error_kind=type(err).__name__, error=str(err))
        return row
    row.update(summary_row(summary))
    row.update(error_kind=None, error=None)
    return row


def input_row(run: Run) -> dict[str, object]:
    """The row's id and inputs, flat."""
    inputs = run.inputs
    arm = inputs["arm"]
    row: dict[str, object] = {"id": run.id, "arm": arm.get("name") if isinstance(arm, dict) else str(arm)}
    goal = inputs["goal"]
    row["goal_x"], row["goal_y"], row["goal_z"] = goal  # type: ignore[misc]
    for field in PARAMS:
        row[field] = inputs.get(field, _DEFAULTS[field])
    row["seed"] = inputs.get("seed")
    q0 = inputs.get("q0")
    if q0 is None:  # the arm's own start, written out
        try:
            q0 = list(arm_limits(ArmSpec.from_dict(arm)).q_start)  # type: ignore[arg-type]
        except IiwaMjError:
            q0 = []
    for i, value in enumerate(q0, start=1):  # type: ignore[arg-type]
        row[f"q0_{i}"] = value
    return row


def summary_row(summary: RunSummary) -> dict[str, object]:
    """A summary as row columns: ``holds_by_reason``, ``limited_joints`` and ``fixture`` as compact JSON text."""
    values = summary.to_dict()
    values["fixture_polytope"] = values.pop("fixture")
    row = {key: values[key] for key in SUMMARY_COLUMNS}
    row["holds_by_reason"] = json.dumps(values["holds_by_reason"], sort_keys=True, separators=(",", ":"))
    row["limited_joints"] = json.dumps(list(values["limited_joints"]), separators=(",", ":"))
    polytope = values["fixture_polytope"]
    row["fixture_polytope"] = None if polytope is None else json.dumps(polytope, separators=(",", ":"))
    for key, value in row.items():
        if isinstance(value, float) and not math.isfinite(value):
            row[key] = None  # JSON has no infinity (a run of no ticks has no margin)
    return row


def batches(runs: Iterable[Run], size: int) -> Iterator[list[Run]]:
    """``runs`` in lists of ``size``."""
    it = iter(runs)
    while chunk := list(itertools.islice(it, size)):
        yield chunk


# --- the output folder ------------------------------------------------------------------------------


class Journal:
    """The sweep's output folder: its spec, the append-only journal of rows, and the table at the end.

    Args:
        out_dir: The folder; created if missing.
        spec: The sweep.

    Raises:
        InvalidInputError: Naming 'out' when the folder holds another sweep's
            journal, or cannot be a folder.
    """

    def __init__(self, out_dir: Path, spec: SweepSpec) -> None:
        self.out_dir = Path(out_dir)
        self.spec = spec
        self.path = self.out_dir / JOURNAL_FILE
        check_out_dir(self.out_dir, spec)
        self._file = None
        self._lock: int | None = None

    def rows(self) -> Iterator[tuple[int, dict[str, object]]]:
        """Every whole row of the journal with its byte offset; a torn or garbled line is skipped."""
        if not self.path.exists():
            return
        with self.path.open("rb") as f:
            offset = 0
            for line in f:
                start, offset = offset, offset + len(line)
                if not line.endswith(b"\n"):
                    continue  # the row in flight when the sweep was killed: it is run again
                try:
                    row = json.loads(line)
                except ValueError:
                    logger.warning("%s: an unreadable line at byte %d is skipped", self.path, start)
                    continue
                if isinstance(row, dict) and isinstance(row.get("id"), str):
                    yield start, row

    def index(self) -> tuple[dict[str, tuple[int, bool, str]], list[str]]:
        """One pass over the journal: for each id the row that stands for it, and the start columns seen.

        The row that stands for an id is its last real one (a ``WorkerDied`` row only if it has no
        other); it is kept as ``(offset, worker_died, outcome)``, the outcome its status or ``error``,
        so that memory holds the ids and not the rows.
        """
        entries: dict[str, tuple[int, bool, str]] = {}
        starts: dict[str, None] = {}
        for offset, row in self.rows():
            run = str(row["id"])
            died = _died(row)
            previous = entries.get(run)
            if previous is None or previous[1] or not died:
                entries[run] = (offset, died, "error" if row.get("error_kind") else str(row.get("status")))
            starts.update(dict.fromkeys(k for k in row if k.startswith("q0_")))
        return entries, sorted(starts, key=lambda k: int(k[3:]))

    def done_ids(self) -> set[str]:
        """The ids already done: every id with a row that is not ``WorkerDied`` (those are run again)."""
        return {run for run, (_, died, _) in self.index()[0].items() if not died}

    def open(self) -> None:
        """Starts (or resumes) the journal: locks the folder, writes sweep.json, drops a torn last line.

        Raises:
            InvalidInputError: Naming 'out' when another sweep holds the folder's lock, or wrote
                another sweep.json there meanwhile.
        """
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self._lock = os.open(self.out_dir / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as err:
            os.close(self._lock)
            self._lock = None
            raise InvalidInputError(
                "out", f"{self.out_dir} is being written by another sweep now; accepted: another folder, or wait"
            ) from err
        spec_path = self.out_dir / SPEC_FILE
        record = {"digest": self.spec.digest(), "versions": package_versions(), "spec": self.spec.to_dict()}
        try:
            fd = os.open(spec_path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            check_out_dir(self.out_dir, self.spec)  # written by another process since: the same sweep?
        else:
            with os.fdopen(fd, "w") as f:
                f.write(json.dumps(record, indent=1) + "\n")
        self._truncate_torn_tail()
        self._file = self.path.open("a", encoding="utf-8")

    def _truncate_torn_tail(self) -> None:
        if not self.path.exists():
            return
        with self.path.open("rb+") as f:
            data = f.read()
            keep = data.rfind(b"\n") + 1
            if keep != len(data):
                f.truncate(keep)

    def write(self, rows: Iterable[dict[str, object]]) -> None:
        """Appends rows and flushes them to the disk."""
        assert self._file is not None, "open() first"
        for row in rows:
            self._file.write(json.dumps(row, separators=(",", ":"), allow_nan=False) + "\n")
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        """Closes the journal and releases the folder (idempotent)."""
        if self._file is not None:
            self._file.close()
            self._file = None
        if self._lock is not None:
            os.close(self._lock)  # releases the flock
            self._lock = None

    def finish(self) -> tuple[list[Path], dict[str, int]]:
        """Writes results.csv (and results.parquet with pyarrow) from the journal, sorted by id, one row per
        id of this sweep (whatever else got in), and counts the rows by outcome.

        Reads the journal twice (an index of offsets, then the rows in id order), so that memory holds
        the ids and not the rows.

        Returns:
            The files written, and the rows by status (``error`` for runs that raised).
        """
        ids = {run.id for run in self.spec.runs()}
        entries, starts = self.index()
        offsets = {run: entry[0] for run, entry in entries.items() if run in ids}
        header = ["id", *INPUT_COLUMNS, *starts, *SUMMARY_COLUMNS, *ERROR_COLUMNS]
        out = self.out_dir / RESULTS_FILE
        tmp = out.with_suffix(".partial")
        try:
            with self.path.open("rb") as journal, tmp.open("w", newline="", encoding="utf-8") as f:
                writer = csv.DictWriter(f, fieldnames=header, extrasaction="ignore", lineterminator="\n")
                writer.writeheader()
                for run in sorted(offsets):
                    journal.seek(offsets[run])
                    row = json.loads(journal.readline())
                    writer.writerow({k: _cell(v) for k, v in row.items()})
            os.replace(tmp, out)
        finally:
            tmp.unlink(missing_ok=True)
        written = [out]
        parquet = _write_parquet(out, self.out_dir / PARQUET_FILE)
        if parquet is not None:
            written.append(parquet)
        counts: dict[str, int] = {}
        for run, (_, _, outcome) in entries.items():
            if run in ids:
                counts[outcome] = counts.get(outcome, 0) + 1
        order = [*RUN_STATUSES, "error"]
        statuses = dict(sorted(counts.items(), key=lambda kv: order.index(kv[0]) if kv[0] in order else len(order)))
        return written, statuses


def _cell(value: object) -> object:
    """A row value as CSV text: floats at full precision (repr), None empty."""
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return value


def _write_parquet(csv_path: Path, out: Path) -> Path | None:
    try:
        import pyarrow.csv as pacsv
        import pyarrow.parquet as pq
    except ImportError:
        return None
    table = pacsv.read_csv(csv_path)
    tmp = out.with_suffix(".partial")
    try:
        pq.write_table(table, tmp)
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)
    return out


def _died(row: dict[str, object]) -> bool:
    return row.get("error_kind") == "WorkerDied"


def package_versions() -> dict[str, str]:
    """The versions a row depends on: iiwa-mj and the libraries that compute it."""
    import importlib.metadata

    versions = {}
    for dist in ("iiwa-mj", "mujoco", "osqp", "numpy", "scipy"):
        try:
            versions[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            versions[dist] = "none"
    return versions


def check_out_dir(out_dir: Path, spec: SweepSpec) -> None:
    """Refuses a folder that is a file or holds another sweep's journal; the same sweep's is resumed.

    Raises:
        InvalidInputError: Naming 'out'. Nothing is created here.
    """
    out_dir = Path(out_dir)
    for path in (out_dir, *out_dir.parents):
        if path.exists():
            if not path.is_dir():
                raise InvalidInputError("out", f"{path} is a file; accepted: a folder path (new, or this sweep's)")
            break
    spec_path = out_dir / SPEC_FILE
    if spec_path.exists():
        try:
            digest = json.loads(spec_path.read_text())["digest"]
        except (OSError, ValueError, KeyError) as err:
            raise InvalidInputError("out", f"{spec_path} is not a sweep's; accepted: a new folder") from err
        if digest != spec.digest():
            raise InvalidInputError(
                "out",
                f"{out_dir} holds another sweep's journal (sweep {digest}, this one {spec.digest()}); "
                "accepted: a new folder, or this same sweep to resume it",
            )
        recorded = json.loads(spec_path.read_text()).get("versions")
        if recorded is not None and recorded != package_versions():
            raise InvalidInputError(
                "out",
                f"{out_dir}'s rows were made with {recorded}, this is {package_versions()}: resumed, the table "
                "would mix rows of two versions; accepted: a new folder, or the versions it was made with",
            )
    elif (out_dir / JOURNAL_FILE).exists():
        raise InvalidInputError("out", f"{out_dir} holds a journal of no known sweep; accepted: a new folder")


# --- running a sweep --------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class SweepReport:
    """How a sweep went.

    Attributes:
        runs: Runs in the sweep.
        skipped: Runs already in the journal (not run again).
        ran: Runs run now.
        statuses: Rows by status (and ``error`` for rows of runs that raised), over the whole journal.
        wall_s: Wall time of this call [s].
        cpu_s: CPU time of the runs run now, in the workers [s].
        startup_s: Time from the start to the engine's first result [s].
        engine: The engine's name.
        workers: Its worker count.
        files: The tables written.
    """

    runs: int
    skipped: int
    ran: int
    statuses: dict[str, int]
    wall_s: float
    cpu_s: float
    startup_s: float
    engine: str
    workers: int
    files: tuple[Path, ...]

    @property
    def runs_per_s(self) -> float:
        """Runs run now per second of wall time."""
        return self.ran / self.wall_s if self.wall_s > 0 else 0.0

    @property
    def cpu_s_per_run(self) -> float:
        """CPU seconds per run run now."""
        return self.cpu_s / self.ran if self.ran else 0.0

    def lines(self) -> list[str]:
        """The report as text lines."""
        statuses = ", ".join(f"{k} {v}" for k, v in self.statuses.items())
        return [
            f"runs            {self.runs} ({self.ran} run now, {self.skipped} already in the journal)",
            f"statuses        {statuses}",
            f"engine          {self.engine}, {self.workers} workers",
            f"wall time       {self.wall_s:.1f} s ({self.runs_per_s:.1f} runs/s; first result after "
            f"{self.startup_s:.1f} s)",
            f"cpu per run     {self.cpu_s_per_run:.3f} s",
            *(f"wrote           {p}" for p in self.files),
        ]


def check_runs(spec: SweepSpec) -> None:
    """Checks what every run shares before any work: each arm loads and each swept value alone is accepted.

    A combination that is refused (a start outside a swept limit, say) is a row
    with its error, not a refusal of the sweep; a value no run could take is.

    Raises:
        InvalidInputError: Naming the field (its flag: the CLI maps it).
    """
    for arm in spec.arms:
        limits = arm_limits(arm)
        for start in spec.starts:
            if start is not None and len(start) != len(limits.joint_names):
                raise InvalidInputError(
                    "q0", f"expected {len(limits.joint_names)} numbers for arm {arm.name!r}, got {len(start)}"
                )
    goal = spec.goals[0]
    for field, values in spec.params:
        for value in values:
            RunConfig(goal=goal, arm=spec.arms[0], **{field: normalized(field, value)})  # type: ignore[arg-type]


def run_sweep(
    spec: SweepSpec,
    out_dir: Path,
    *,
    engine: object = None,
    progress: bool = False,
) -> SweepReport:
    """Runs every run of ``spec`` not yet in ``out_dir``'s journal, then writes the results table.

    Args:
        spec: The sweep.
        out_dir: Its folder (``journal.jsonl``, ``sweep.json``, ``results.csv``).
        engine: An engine of :mod:`iiwa_mj.sweep.engines`; a local pool of every core if None.
        progress: Show progress on stderr (tqdm); the CLI turns it on.

    Returns:
        How it went.

    Raises:
        InvalidInputError: If the folder holds another sweep, or a swept value is refused.
        KeyboardInterrupt: On SIGINT, after the rows already finished are in the journal.
    """
    from iiwa_mj.sweep.engines import LocalEngine

    started = time.perf_counter()
    check_runs(spec)
    journal = Journal(out_dir, spec)
    done = journal.done_ids()
    # Lazily: a sweep of millions of runs is cut into tasks as it goes, never held whole.
    pending = (run for run in spec.runs() if run.id not in done)
    to_do = spec.count - len(done)
    engine = engine if engine is not None else LocalEngine()
    journal.open()
    ran = 0
    cpu_s = 0.0
    first_result = 0.0
    bar = _progress_bar(to_do, len(done), progress)
    try:
        if to_do:
            for result in engine.run(pending):  # type: ignore[attr-defined]
                if not first_result:
                    first_result = time.perf_counter() - started
                journal.write(result.rows)
                ran += len(result.rows)
                cpu_s += result.cpu_s
                if bar is not None:
                    failed = sum(1 for row in result.rows if row.get("error_kind"))
                    bar.update(len(result.rows))
                    if failed:
                        bar.set_postfix_str(f"{failed} raised", refresh=False)
    finally:
        journal.close()
        if bar is not None:
            bar.close()
    files, statuses = journal.finish()
    return SweepReport(
        runs=spec.count,
        skipped=len(done),
        ran=ran,
        statuses=statuses,
        wall_s=time.perf_counter() - started,
        cpu_s=cpu_s,
        startup_s=first_result,
        engine=engine.name,  # type: ignore[attr-defined]
        workers=engine.workers,  # type: ignore[attr-defined]
        files=tuple(files),
    )


def _progress_bar(total: int, done: int, enabled: bool) -> object | None:
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, initial=0, unit="run", desc=f"sweep ({done} done before)" if done else "sweep", file=None)
