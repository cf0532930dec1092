"""What a sweep runs: :class:`SweepSpec`, the product of its axes, and each :class:`Run` with its stable id.

A sweep's runs are the product of its goals (or its trajectories: a run that
follows one has its goal from it), starts (or starts paired with the goals),
arms and any :class:`~iiwa_mj.sim.config.RunConfig` field of :data:`PARAMS`
given several values. A goal may carry an orientation (a full pose or a tool
axis: :attr:`SweepSpec.orientations`), one for every goal or one per goal.
A run's id (:func:`run_id`) hashes its inputs only: the arm by its model's
content (:func:`arm_identity`), a trajectory by its waypoints or its path's
values, not its file's name (:func:`trajectory_identity`), each swept value as
RunConfig holds it (:func:`normalized`), a value equal to its default left
out. See docs/sweeps.md.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import itertools
import json
import math
import os
from collections.abc import Iterable, Iterator
from typing import Any, SupportsFloat

import mujoco
import numpy as np

from iiwa_mj.arm.loader import load_arm
from iiwa_mj.arm.spec import BUILTIN_ARM, ArmSpec
from iiwa_mj.control.orientation import OrientationGoal
from iiwa_mj.errors import InvalidInputError
from iiwa_mj.sim.config import DEFAULT_TRACK_FROM_S, RunConfig
from iiwa_mj.sim.trajectory import TrajectorySpec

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
    "orientation_tolerance_deg": ("orientation-tolerance", "deg"),
}
"""The RunConfig fields a sweep may give several values, and their ``iiwa-mj sweep`` flags (without ``--``)."""

ORIENTATION_PARAMS = ("orientation_tolerance_deg",)
"""The fields of :data:`PARAMS` that only a goal with an orientation uses: swept only with one, and columns of
the results table only then (a sweep of positions keeps the columns it had)."""

PARAM_DEFAULTS: dict[str, object] = {f.name: f.default for f in dataclasses.fields(RunConfig)}
"""Each RunConfig field's default: a swept value equal to it is left out of a run's inputs."""

MAX_RUNS = 10_000_000
"""Most runs a sweep may hold, checked before any axis is built (its runs are made as they are cut
into tasks, never held at once)."""

MAX_AXIS = 1_000_000
"""Most goals, or starts, a sweep may hold: an axis is held in memory (some 100 bytes a value)."""

COLLISION_WORDS = {"on": True, "off": False, "true": True, "false": False}
"""The words a sweep takes for ``collisions`` (besides True and False)."""

Goal = tuple[float, float, float]
"""A tip goal [m]."""

Start = tuple[float, ...]
"""A start pose [rad], one angle per arm joint."""


def orientation_inputs(orientation: OrientationGoal) -> dict[str, list[float]]:
    """A goal orientation as a run's inputs: ``goal_quat`` for a full pose, ``goal_axis`` for a tool axis."""
    if orientation.quat is not None:
        return {"goal_quat": list(orientation.quat)}
    return {"goal_axis": list(orientation.axis)}


@dataclasses.dataclass(frozen=True)
class Run:
    """One run of a sweep: its id and its inputs.

    Attributes:
        id: :func:`run_id` of ``inputs``.
        inputs: The run's inputs, JSON builtins: ``arm`` (the ArmSpec as a
            dict), ``goal``, ``q0`` (None: the arm's start, or with a
            trajectory a pose on its first point), ``seed`` and the swept
            fields; a run that follows a trajectory also ``trajectory`` (the
            TrajectorySpec as a dict; ``goal`` is its first point) and
            ``track_from_s`` where it is not the default; a goal with an
            orientation ``goal_quat`` or ``goal_axis`` (unit, as RunConfig holds it).
    """

    id: str
    inputs: dict[str, Any]

    def config(self) -> RunConfig:
        """The run's config (summary only: ``record_every=0``).

        Raises:
            InvalidInputError: If the combination is refused.
        """
        fields = dict(self.inputs)
        fields["arm"] = ArmSpec.from_dict(fields["arm"])
        fields["goal"] = tuple(fields["goal"])
        for field in ("goal_quat", "goal_axis"):
            if fields.get(field) is not None:
                fields[field] = tuple(fields[field])
        if fields.get("q0") is not None:
            fields["q0"] = tuple(fields["q0"])
        if fields.get("trajectory") is not None:
            fields["trajectory"] = TrajectorySpec.from_dict(fields["trajectory"])
        return RunConfig(**fields, record_every=0)

    @property
    def starts_on_path(self) -> bool:
        """A run that follows a trajectory with no start given: it starts with the tip on the first point."""
        return self.inputs.get("trajectory") is not None and self.inputs.get("q0") is None


def run_id(inputs: dict[str, Any], trajectory: str | None = None) -> str:
    """A stable id of a run's inputs: the first 16 hex digits of the SHA-256 of their canonical JSON.

    The arm enters by :func:`arm_identity` (its model's content, not its path), a trajectory by
    :func:`trajectory_identity` (its waypoints, not its file's name), and a swept value enters as
    the type RunConfig gives it (``0`` and ``0.0`` are the same r); a value equal to its default is
    left out of the inputs altogether (:meth:`SweepSpec.runs`), so stating a default changes no id.

    Args:
        inputs: The run's inputs (:attr:`Run.inputs`).
        trajectory: The trajectory's identity where the caller has it already (a sweep's runs share
            a few trajectories); computed from ``inputs`` if None.

    Raises:
        InvalidInputError: If an input is not finite (JSON has no NaN).
    """
    keyed = dict(inputs)
    if isinstance(keyed.get("arm"), dict):
        keyed["arm"] = arm_identity(ArmSpec.from_dict(keyed["arm"]))
    if isinstance(keyed.get("trajectory"), dict):
        keyed["trajectory"] = trajectory if trajectory is not None else trajectory_identity(keyed["trajectory"])
    try:
        text = json.dumps(keyed, sort_keys=True, separators=(",", ":"), allow_nan=False)
    except ValueError as err:
        raise InvalidInputError(
            "goals", f"a run's inputs hold a NaN or infinity ({err}); accepted: finite numbers"
        ) from err
    return hashlib.sha256(f"v{SWEEP_VERSION}:{text}".encode()).hexdigest()[:16]


def trajectory_identity(trajectory: dict[str, Any]) -> str:
    """What a trajectory is, for ids: a hash of its dict (``TrajectorySpec.to_dict``) without the file's name.

    The same waypoints read from another file are the same trajectory; the same file edited is another.

    Raises:
        InvalidInputError: If a value is not finite.
    """
    values = {k: v for k, v in trajectory.items() if k != "file"}
    try:
        text = json.dumps(values, sort_keys=True, separators=(",", ":"), allow_nan=False)
    except ValueError as err:
        raise InvalidInputError("trajectory", f"holds a NaN or infinity ({err}); accepted: finite numbers") from err
    return hashlib.sha256(text.encode()).hexdigest()[:16]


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
        if isinstance(value, bool) or not isinstance(value, str | SupportsFloat):
            raise TypeError(value)
        if field == "rate_hz":
            number = float(value)
            return int(number) if number.is_integer() else number
        return float(value)
    except (TypeError, ValueError) as err:
        kind = "a string" if field == "fixture" else "a number"
        raise InvalidInputError(field, f"{value!r}; accepted: {kind}") from err


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """What a sweep runs: the product of its axes.

    Attributes:
        goals: Tip goals [m], one axis (empty in a sweep of trajectories).
        starts: Start poses [rad], or None for the arm's own (with a
            trajectory: a pose with the tip on its first point); one axis.
        arms: Arms, one axis.
        params: ``(field, values)`` pairs: each a RunConfig field of
            :data:`PARAMS` and its values, one axis each.
        seed: The noise seed of every run (random axes are drawn from it by
            :func:`~iiwa_mj.sweep.options.build_spec` before this).
        pair_starts: Pair the i-th start with the i-th goal (or trajectory)
            instead of crossing them (equal counts).
        trajectories: Goals that move, one axis in place of ``goals``: each
            run follows one, its goal its first point.
        track_from_s: When the tracking figures of a trajectory's run start [s].
        orientations: The goals' orientations (each a full pose or a tool
            axis): none (position goals), one for every goal (or trajectory),
            or one per goal, in their order.

    Raises:
        InvalidInputError: If an axis is empty, both goals and trajectories are
            given, a field is not one of :data:`PARAMS` (or is of
            :data:`ORIENTATION_PARAMS` with no orientation), the orientations
            do not match the goals, or the run count is above :data:`MAX_RUNS`.
    """

    goals: tuple[Goal, ...] = ()
    starts: tuple[Start | None, ...] = (None,)
    arms: tuple[ArmSpec, ...] = (BUILTIN_ARM,)
    params: tuple[tuple[str, tuple[object, ...]], ...] = ()
    seed: int = 0
    pair_starts: bool = False
    trajectories: tuple[TrajectorySpec, ...] = ()
    track_from_s: float = DEFAULT_TRACK_FROM_S
    orientations: tuple[OrientationGoal, ...] = ()

    def __post_init__(self) -> None:
        if self.goals and self.trajectories:
            raise InvalidInputError("goals", "goals and trajectories both given; accepted: one of them")
        targets = "trajectories" if self.trajectories else "goals"
        for name, values in ((targets, self._targets()), ("starts", self.starts), ("arms", self.arms)):
            if not values:
                raise InvalidInputError(name, "no values; accepted: one or more")
        for field, swept in self.params:
            if field not in PARAMS:
                raise InvalidInputError(field, f"cannot be swept; accepted: one of {list(PARAMS)}")
            if not swept:
                raise InvalidInputError(field, "no values; accepted: one or more")
            if field in ORIENTATION_PARAMS and not self.orientations:
                raise InvalidInputError(
                    field,
                    "swept with goals of no orientation; accepted: with --goal-quat or --goal-axis, or a goals CSV "
                    "with the columns qw,qx,qy,qz or ax,ay,az",
                )
        if len(self.orientations) not in (0, 1, len(self._targets())):
            raise InvalidInputError(
                "goals",
                f"{len(self.orientations)} orientations for {len(self._targets())} {targets}; accepted: none, one "
                f"for every goal, or one per goal",
            )
        if self.pair_starts and len(self.starts) != len(self._targets()):
            n = len(self._targets())
            raise InvalidInputError(
                "starts",
                f"{len(self.starts)} starts to pair with {n} {targets}; accepted: as many starts as {targets}",
            )
        if self.count > MAX_RUNS:
            raise InvalidInputError(
                targets,
                f"the sweep holds {self.count} runs; accepted: at most {MAX_RUNS} (fewer {targets}, starts or values)",
            )

    def _targets(self) -> tuple[Goal, ...] | tuple[TrajectorySpec, ...]:
        """The goal axis: the goals, or the trajectories."""
        return self.trajectories or self.goals

    @property
    def count(self) -> int:
        """How many runs the sweep holds."""
        targets = len(self._targets())
        places = targets if self.pair_starts else targets * len(self.starts)
        return places * len(self.arms) * math.prod(len(v) for _, v in self.params)

    def first_goal(self) -> Goal:
        """The first run's goal [m]: the first goal, or the first trajectory's first point."""
        if self.trajectories:
            start = self.trajectories[0].trajectory().start
            return (float(start[0]), float(start[1]), float(start[2]))
        return self.goals[0]

    def _target_inputs(self) -> list[tuple[dict[str, Any], str | None]]:
        """Each goal's inputs (``goal``, its orientation's, and a trajectory's ``trajectory`` and
        ``track_from_s``), and the trajectory's identity (None for a fixed goal)."""
        if not self.trajectories:
            targets: list[tuple[dict[str, Any], str | None]] = [
                ({"goal": [float(x) for x in goal]}, None) for goal in self.goals
            ]
        else:
            targets = []
            for spec in self.trajectories:
                start = spec.trajectory().start  # the goal RunConfig gives a trajectory's run
                inputs: dict[str, Any] = {"goal": [float(x) for x in start], "trajectory": spec.to_dict()}
                if self.track_from_s != DEFAULT_TRACK_FROM_S:
                    inputs["track_from_s"] = float(self.track_from_s)
                targets.append((inputs, trajectory_identity(inputs["trajectory"])))
        if self.orientations:
            each = self.orientations * len(targets) if len(self.orientations) == 1 else self.orientations
            for (inputs, _), orientation in zip(targets, each, strict=True):
                inputs.update(orientation_inputs(orientation))
        return targets

    def runs(self) -> Iterator[Run]:
        """Every run, in a fixed order (arms, then goal and start, then the params, last fastest)."""
        params = self._normalized_params()  # each value normalised once, not once per run
        names = [field for field, _ in params]
        targets = self._target_inputs()
        places: Iterable[tuple[tuple[dict[str, Any], str | None], Start | None]] = (
            zip(targets, self.starts, strict=True) if self.pair_starts else itertools.product(targets, self.starts)
        )
        places = list(places)
        for arm in self.arms:
            arm_dict = arm.to_dict()
            for (target, identity), start in places:
                for values in itertools.product(*(v for _, v in params)):
                    inputs: dict[str, Any] = {
                        "arm": arm_dict,
                        "goal": list(target["goal"]),
                        "q0": None if start is None else [float(x) for x in start],
                        "seed": self.seed,
                    }
                    inputs.update((k, v) for k, v in target.items() if k != "goal")  # a fixed goal's: none
                    for field, value in zip(names, values, strict=True):
                        if value != PARAM_DEFAULTS[field]:  # a default stated or not is the same run
                            inputs[field] = value
                    yield Run(run_id(inputs, trajectory=identity), inputs)

    def _normalized_params(self) -> list[list[Any]]:
        return [[field, [normalized(field, v) for v in values]] for field, values in self.params]

    def to_dict(self) -> dict[str, object]:
        """JSON builtins (what ``sweep.json`` keeps)."""
        out: dict[str, object] = {
            "version": SWEEP_VERSION,
            "goals": [list(g) for g in self.goals],
            "starts": [None if s is None else list(s) for s in self.starts],
            "arms": [a.to_dict() for a in self.arms],
            "params": self._normalized_params(),
            "seed": self.seed,
            "pair_starts": self.pair_starts,
        }
        if self.trajectories:  # a sweep of fixed goals keeps the record (and the digest) it had before them
            out["trajectories"] = [t.to_dict() for t in self.trajectories]
            out["track_from_s"] = float(self.track_from_s)
        if self.orientations:  # as does a sweep of positions
            out["orientations"] = [o.to_dict() for o in self.orientations]
        return out

    def digest(self) -> str:
        """A hash of the whole sweep, its arms and trajectories by content: a folder holds the journal of one
        sweep only."""
        keyed = self.to_dict()
        keyed["arms"] = [arm_identity(a) for a in self.arms]
        if self.trajectories:
            keyed["trajectories"] = [trajectory_identity(t.to_dict()) for t in self.trajectories]
        # An axis of the one default value is no axis: the same runs, the same sweep.
        keyed["params"] = [p for p in self._normalized_params() if p[1] != [PARAM_DEFAULTS[p[0]]]]
        return hashlib.sha256(json.dumps(keyed, sort_keys=True).encode()).hexdigest()[:16]
