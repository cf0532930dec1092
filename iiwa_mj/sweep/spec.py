"""What a sweep runs: :class:`SweepSpec`, the product of its axes, and each :class:`Run` with its stable id.

A sweep's runs are the product of its goals, starts (or starts paired with the
goals), arms and any :class:`~iiwa_mj.sim.config.RunConfig` field of
:data:`PARAMS` given several values. A run's id (:func:`run_id`) hashes its
inputs only: the arm by its model's content (:func:`arm_identity`), each swept
value as RunConfig holds it (:func:`normalized`), a value equal to its default
left out. See docs/sweeps.md.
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
from iiwa_mj.errors import InvalidInputError
from iiwa_mj.sim.config import RunConfig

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
    inputs: dict[str, Any]

    def config(self) -> RunConfig:
        """The run's config (summary only: ``record_every=0``).

        Raises:
            InvalidInputError: If the combination is refused.
        """
        fields = dict(self.inputs)
        fields["arm"] = ArmSpec.from_dict(fields["arm"])
        fields["goal"] = tuple(fields["goal"])
        if fields.get("q0") is not None:
            fields["q0"] = tuple(fields["q0"])
        return RunConfig(**fields, record_every=0)


def run_id(inputs: dict[str, Any]) -> str:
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
        keyed["arm"] = arm_identity(ArmSpec.from_dict(keyed["arm"]))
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
        goals: Tip goals [m], one axis.
        starts: Start poses [rad], or None for the arm's own; one axis.
        arms: Arms, one axis.
        params: ``(field, values)`` pairs: each a RunConfig field of
            :data:`PARAMS` and its values, one axis each.
        seed: The noise seed of every run (random axes are drawn from it by
            :func:`~iiwa_mj.sweep.options.build_spec` before this).
        pair_starts: Pair the i-th start with the i-th goal instead of
            crossing them (equal counts).

    Raises:
        InvalidInputError: If an axis is empty, a field is not one of
            :data:`PARAMS`, or the run count is above :data:`MAX_RUNS`.
    """

    goals: tuple[Goal, ...]
    starts: tuple[Start | None, ...] = (None,)
    arms: tuple[ArmSpec, ...] = (BUILTIN_ARM,)
    params: tuple[tuple[str, tuple[object, ...]], ...] = ()
    seed: int = 0
    pair_starts: bool = False

    def __post_init__(self) -> None:
        for name, values in (("goals", self.goals), ("starts", self.starts), ("arms", self.arms)):
            if not values:
                raise InvalidInputError(name, "no values; accepted: one or more")
        for field, swept in self.params:
            if field not in PARAMS:
                raise InvalidInputError(field, f"cannot be swept; accepted: one of {list(PARAMS)}")
            if not swept:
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
        params = self._normalized_params()  # each value normalised once, not once per run
        names = [field for field, _ in params]
        places: Iterable[tuple[Goal, Start | None]] = (
            zip(self.goals, self.starts, strict=True)
            if self.pair_starts
            else itertools.product(self.goals, self.starts)
        )
        places = list(places)
        for arm in self.arms:
            arm_dict = arm.to_dict()
            for goal, start in places:
                for values in itertools.product(*(v for _, v in params)):
                    inputs: dict[str, Any] = {
                        "arm": arm_dict,
                        "goal": [float(x) for x in goal],
                        "q0": None if start is None else [float(x) for x in start],
                        "seed": self.seed,
                    }
                    for field, value in zip(names, values, strict=True):
                        if value != PARAM_DEFAULTS[field]:  # a default stated or not is the same run
                            inputs[field] = value
                    yield Run(run_id(inputs), inputs)

    def _normalized_params(self) -> list[list[Any]]:
        return [[field, [normalized(field, v) for v in values]] for field, values in self.params]

    def to_dict(self) -> dict[str, object]:
        """JSON builtins (what ``sweep.json`` keeps)."""
        return {
            "version": SWEEP_VERSION,
            "goals": [list(g) for g in self.goals],
            "starts": [None if s is None else list(s) for s in self.starts],
            "arms": [a.to_dict() for a in self.arms],
            "params": self._normalized_params(),
            "seed": self.seed,
            "pair_starts": self.pair_starts,
        }

    def digest(self) -> str:
        """A hash of the whole sweep, its arms by content: a folder holds the journal of one sweep only."""
        keyed = self.to_dict()
        keyed["arms"] = [arm_identity(a) for a in self.arms]
        # An axis of the one default value is no axis: the same runs, the same sweep.
        keyed["params"] = [p for p in self._normalized_params() if p[1] != [PARAM_DEFAULTS[p[0]]]]
        return hashlib.sha256(json.dumps(keyed, sort_keys=True).encode()).hexdigest()[:16]
