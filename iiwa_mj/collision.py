"""Collision pairs of an arm: which geoms keep apart from the floor, from each other and from obstacles.

The arm's links are the bodies on the path from the world to the tool tip's
body, grouped into rigid links (bodies welded together, ``body_weldid``, are
one link; the bodies no joint moves, the iiwa's base, are link 0). Its
geoms are the colliding geoms (``contype`` or ``conaffinity`` set) of those
bodies, planes left out, plus the tool rod (visual only in the physics, but
it is what reaches the floor and the obstacles first).

Three kinds of pair, geom 1 the one nearer the world:

- ``floor``: each plane of the world with each arm geom a joint moves (the
  base stands on the floor and never leaves it).
- ``self``: two arm geoms on links that are not neighbours: a link and its
  parent meet at their joint, where their shells are one continuous
  surface and their capsules overlap by design; the model's own contact
  exclusions (``<exclude>``) are left out too.
- ``obstacle``: a geom the user marks with each arm geom a joint moves.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from iiwa_mj.errors import InvalidInputError
from iiwa_mj.model import ADDED_TOOL_GEOM, TOOL_GEOM, ArmModel

PAIR_KINDS: tuple[str, ...] = ("floor", "self", "obstacle")
"""The kinds of collision pair, in the order summaries list them."""

_PLANE = int(mujoco.mjtGeom.mjGEOM_PLANE)


@dataclasses.dataclass(frozen=True)
class CollisionPair:
    """Two geoms to keep apart.

    Attributes:
        geom1: The geom nearer the world (the floor, an obstacle, the link
            nearer the base); the distance's normal points away from it.
        geom2: The other geom.
        kind: 'floor', 'self' or 'obstacle' (``PAIR_KINDS``).

    Raises:
        InvalidInputError: Naming 'kind' or 'geom1'/'geom2' when one is not
            an accepted value.
    """

    geom1: int
    geom2: int
    kind: str

    def __post_init__(self) -> None:
        if self.kind not in PAIR_KINDS:
            raise InvalidInputError("kind", f"{self.kind!r}; accepted: one of {list(PAIR_KINDS)}")
        for field in ("geom1", "geom2"):
            value = getattr(self, field)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
                raise InvalidInputError(field, f"{value!r}; accepted: a geom id, a whole number >= 0")
            object.__setattr__(self, field, int(value))
        if self.geom1 == self.geom2:
            raise InvalidInputError("geom2", f"{self.geom2} is geom1 too; accepted: two different geoms")

    def label(self, model: mujoco.MjModel) -> str:
        """``name1-name2`` from the model's geom names (``geom<id>`` for an unnamed geom)."""
        return f"{_geom_name(model, self.geom1)}-{_geom_name(model, self.geom2)}"


def _geom_name(model: mujoco.MjModel, geom: int) -> str:
    return model.geom(geom).name or f"geom{geom}"


def arm_links(arm: ArmModel) -> dict[int, int]:
    """The link index of each arm body: 0 for the bodies no joint moves, then one per rigid link, base to tip.

    Returns:
        Body id -> link index, for the bodies on the path from the world
        (excluded) to the tool tip's body.
    """
    model = arm.model
    path: list[int] = []  # body ids, tip body first
    body = int(model.site_bodyid[arm.tip_site_id])
    while body > 0:
        path.append(body)
        body = int(model.body_parentid[body])
    links: dict[int, int] = {}
    welds: list[int] = [0]  # weld ids in chain order; 0: welded to the world
    for body in reversed(path):
        weld = int(model.body_weldid[body])
        if weld != welds[-1]:
            welds.append(weld)
        links[body] = len(welds) - 1
    return links


def tool_geom(arm: ArmModel) -> int:
    """The tool rod's geom id (the built-in's ``tool``, or the one the loader adds to a model file), or -1."""
    model = arm.model
    tip_body = int(model.site_bodyid[arm.tip_site_id])
    for name in (TOOL_GEOM, ADDED_TOOL_GEOM):
        geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
        if geom >= 0 and int(model.geom_bodyid[geom]) == tip_body:
            return geom
    return -1


def arm_geoms(arm: ArmModel) -> tuple[int, ...]:
    """The arm's collision geoms, base first: the colliding non-plane geoms of its links, and the tool rod."""
    model = arm.model
    links = arm_links(arm)
    tool = tool_geom(arm)
    geoms = [
        g
        for g in range(model.ngeom)
        if int(model.geom_bodyid[g]) in links
        and int(model.geom_type[g]) != _PLANE
        and (model.geom_contype[g] or model.geom_conaffinity[g] or g == tool)
    ]
    return tuple(sorted(geoms, key=lambda g: (links[int(model.geom_bodyid[g])], g)))


def floor_geoms(model: mujoco.MjModel) -> tuple[int, ...]:
    """The planes that never move (on the world or a body welded to it): the floor, and any wall."""
    fixed = model.body_weldid[model.geom_bodyid] == 0
    return tuple(g for g in range(model.ngeom) if int(model.geom_type[g]) == _PLANE and fixed[g])


def links_apart(arm: ArmModel, geom1: int, geom2: int) -> int:
    """How many links apart two arm geoms are: 0 on one link, 1 on neighbours, 2 with one link between.

    Raises:
        InvalidInputError: Naming 'geom1' or 'geom2' if it is not on the arm.
    """
    links = arm_links(arm)
    index = []
    for field, geom in (("geom1", geom1), ("geom2", geom2)):
        body = int(arm.model.geom_bodyid[geom]) if 0 <= geom < arm.model.ngeom else -1
        if body not in links:
            raise InvalidInputError(field, f"geom {geom} is not on the arm; accepted: one of {list(arm_geoms(arm))}")
        index.append(links[body])
    return abs(index[0] - index[1])


def _excluded_bodies(model: mujoco.MjModel) -> set[tuple[int, int]]:
    """Body pairs the model excludes from contact (``<exclude>``), both orders."""
    pairs = set()
    for signature in model.exclude_signature:
        body1, body2 = int(signature) >> 16, int(signature) & 0xFFFF
        pairs.update({(body1, body2), (body2, body1)})
    return pairs


def _moves(model: mujoco.MjModel, geom: int) -> bool:
    return int(model.body_weldid[model.geom_bodyid[geom]]) != 0


def default_pairs(arm: ArmModel) -> tuple[CollisionPair, ...]:
    """The floor and self pairs of an arm, read from its model alone (module docstring).

    Returns:
        The floor pairs (each floor plane with each arm geom a joint moves,
        base to tip), then the self pairs (arm geoms on links at least two
        apart and not excluded by the model, the geom nearer the base first).
    """
    model = arm.model
    geoms = arm_geoms(arm)
    links = arm_links(arm)
    link = {g: links[int(model.geom_bodyid[g])] for g in geoms}
    excluded = _excluded_bodies(model)
    pairs = [CollisionPair(f, g, "floor") for f in floor_geoms(model) for g in geoms if _moves(model, g)]
    for i, g1 in enumerate(geoms):
        for g2 in geoms[i + 1 :]:
            bodies = (int(model.geom_bodyid[g1]), int(model.geom_bodyid[g2]))
            if link[g2] - link[g1] >= 2 and bodies not in excluded:
                pairs.append(CollisionPair(g1, g2, "self"))
    return tuple(pairs)


def obstacle_pairs(arm: ArmModel, obstacles: tuple[int, ...]) -> tuple[CollisionPair, ...]:
    """Each obstacle geom with each arm geom a joint moves, obstacle first.

    Raises:
        InvalidInputError: Naming 'obstacles' when one is not a geom of the
            model or is on the arm.
    """
    model = arm.model
    geoms = arm_geoms(arm)
    links = arm_links(arm)
    for geom in obstacles:
        if not 0 <= geom < model.ngeom or int(model.geom_bodyid[geom]) in links:
            raise InvalidInputError(
                "obstacles",
                f"geom {geom} is not a geom off the arm; accepted: geom ids in [0, {model.ngeom}) not on the arm",
            )
    return tuple(CollisionPair(o, g, "obstacle") for o in obstacles for g in geoms if _moves(model, g))


def pair_distances(arm: ArmModel, pairs: tuple[CollisionPair, ...], q: np.ndarray, distmax_m: float) -> np.ndarray:
    """Signed distances of ``pairs`` at each joint configuration (``mj_geomDistance``), for audits of the geometry.

    Args:
        arm: The loaded model; every joint but the arm's at its ``qpos0``.
        pairs: The pairs.
        q: Joint configurations [rad], (N, n).
        distmax_m: Farthest distance measured [m]: a pair farther apart
            reads exactly ``distmax_m``.

    Returns:
        Distances [m], (N, len(pairs)); negative where the geoms overlap (by
        the depth).
    """
    model = arm.model
    data = mujoco.MjData(model)
    q = np.asarray(q, dtype=float).reshape(-1, arm.nq)
    out = np.empty((len(q), len(pairs)))
    for row, qk in enumerate(q):
        data.qpos[arm.qpos_adr] = qk
        mujoco.mj_kinematics(model, data)
        for col, pair in enumerate(pairs):
            out[row, col] = mujoco.mj_geomDistance(model, data, pair.geom1, pair.geom2, distmax_m, None)
    return out
