"""Obstacles a run adds to the scene: spheres and boxes fixed in the world.

An obstacle is a geom on the world body, added to the arm's model when it is
loaded (:func:`iiwa_mj.arm.loader.load_arm`), so that it is drawn in every render
and collides with the arm's links in the physics. The controller keeps the
arm's geoms and the tool at the safety distance from it (:mod:`iiwa_mj.control.collision`).

On the command line: ``--obstacle sphere X Y Z R`` or ``--obstacle box X Y Z
HX HY HZ`` (centre [m], radius or half-sizes [m]), repeatable.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
from collections.abc import Iterable

import mujoco

from iiwa_mj.errors import InvalidInputError

OBSTACLE_KINDS: dict[str, int] = {"sphere": 1, "box": 3}
"""Accepted kinds and how many size numbers each takes (radius; half-sizes x y z)."""

MAX_OBSTACLE_COORDINATE_M = 100.0
"""Largest accepted |centre coordinate| [m]."""

MIN_OBSTACLE_SIZE_M = 1e-3
MAX_OBSTACLE_SIZE_M = 10.0
"""Accepted radius or half-size [m]."""

MAX_OBSTACLES = 16
"""Most obstacles a run takes (each adds a distance pair per arm geom)."""

OBSTACLE_GEOM_PREFIX = "iiwa_mj_obstacle_"
"""Name of the i-th added obstacle geom: the prefix and i."""

OBSTACLE_RGBA = (0.85, 0.25, 0.2, 0.55)

_ACCEPTED = (
    "accepted: 'sphere X Y Z R' or 'box X Y Z HX HY HZ' [m], the centre within "
    f"{MAX_OBSTACLE_COORDINATE_M:g} m of the origin, sizes in [{MIN_OBSTACLE_SIZE_M:g}, {MAX_OBSTACLE_SIZE_M:g}] m"
)


@dataclasses.dataclass(frozen=True)
class Obstacle:
    """A sphere or a box fixed in the world.

    Attributes:
        kind: 'sphere' or 'box'.
        center: Its centre in the world [m], 3 numbers.
        size: The radius (a sphere) or the three half-sizes (a box) [m].

    Raises:
        InvalidInputError: Naming 'obstacle' with the accepted forms when a
            value is out of range or not a number.
    """

    kind: str
    center: tuple[float, float, float]
    size: tuple[float, ...]

    def __post_init__(self) -> None:
        if self.kind not in OBSTACLE_KINDS:
            raise InvalidInputError("obstacle", f"kind {self.kind!r}; {_ACCEPTED}")
        center = _floats(self.center, 3, "centre")
        size = _floats(self.size, OBSTACLE_KINDS[self.kind], f"{self.kind} size")
        if any(abs(c) > MAX_OBSTACLE_COORDINATE_M for c in center):
            raise InvalidInputError("obstacle", f"centre {list(center)}; {_ACCEPTED}")
        if any(not MIN_OBSTACLE_SIZE_M <= s <= MAX_OBSTACLE_SIZE_M for s in size):
            raise InvalidInputError("obstacle", f"{self.kind} size {list(size)}; {_ACCEPTED}")
        object.__setattr__(self, "center", center)
        object.__setattr__(self, "size", size)

    @classmethod
    def parse(cls, words: object) -> Obstacle:
        """An obstacle from its command-line words (``['sphere', X, Y, Z, R]``) or a dict (:meth:`to_dict`)."""
        if isinstance(words, Obstacle):
            return words
        if isinstance(words, dict):
            return cls(str(words.get("kind")), words.get("center"), words.get("size"))  # type: ignore[arg-type]
        if isinstance(words, str) or not isinstance(words, list | tuple) or not words:
            raise InvalidInputError("obstacle", f"{words!r}; {_ACCEPTED}")
        kind = str(words[0])
        if kind not in OBSTACLE_KINDS:
            raise InvalidInputError("obstacle", f"kind {kind!r}; {_ACCEPTED}")
        count = 3 + OBSTACLE_KINDS[kind]
        if len(words) - 1 != count:
            raise InvalidInputError("obstacle", f"{kind} takes {count} numbers, got {len(words) - 1}; {_ACCEPTED}")
        x, y, z, *size = _floats(words[1:], count, kind)
        return cls(kind, (x, y, z), tuple(size))

    def to_dict(self) -> dict[str, object]:
        """As JSON-ready builtins: ``{"kind", "center", "size"}``."""
        return {"kind": self.kind, "center": list(self.center), "size": list(self.size)}


def _floats(values: object, count: int, what: str) -> tuple[float, ...]:
    out: tuple[float, ...] | None = None
    if isinstance(values, Iterable):
        with contextlib.suppress(TypeError, ValueError):
            out = tuple(float(v) for v in values)
    if out is None:
        raise InvalidInputError("obstacle", f"{what} {values!r} is not numbers; {_ACCEPTED}")
    if len(out) != count or not all(math.isfinite(v) for v in out):
        raise InvalidInputError("obstacle", f"{what} {list(out)}: expected {count} finite numbers; {_ACCEPTED}")
    return out


def parse_obstacles(values: object) -> tuple[Obstacle, ...]:
    """A run's obstacles from a list of :class:`Obstacle`, command-line word lists or dicts.

    Raises:
        InvalidInputError: Naming 'obstacle' (see :class:`Obstacle`), or more
            than ``MAX_OBSTACLES`` of them.
    """
    if values is None:
        return ()
    if isinstance(values, str | dict) or not isinstance(values, list | tuple):
        raise InvalidInputError("obstacle", f"{values!r}; {_ACCEPTED}")
    out = tuple(Obstacle.parse(v) for v in values)
    if len(out) > MAX_OBSTACLES:
        raise InvalidInputError("obstacle", f"{len(out)} obstacles; accepted: at most {MAX_OBSTACLES}")
    return out


def add_to_spec(spec: mujoco.MjSpec, obstacles: tuple[Obstacle, ...]) -> None:
    """Adds each obstacle to ``spec``'s world body, named ``OBSTACLE_GEOM_PREFIX + i``.

    They collide with every geom whose ``contype`` has bit 0 (the arm's
    links): ``contype`` 0 and ``conaffinity`` 1, as a floor.
    """
    for i, obstacle in enumerate(obstacles):
        geom_type = mujoco.mjtGeom.mjGEOM_SPHERE if obstacle.kind == "sphere" else mujoco.mjtGeom.mjGEOM_BOX
        size = list(obstacle.size) + [0.0] * (3 - len(obstacle.size))
        spec.worldbody.add_geom(
            name=f"{OBSTACLE_GEOM_PREFIX}{i}",
            type=geom_type,
            pos=list(obstacle.center),
            size=size,
            contype=0,
            conaffinity=1,
            rgba=list(OBSTACLE_RGBA),
        )
