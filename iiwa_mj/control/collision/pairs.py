"""Collision pairs of an arm: which geoms are kept apart, and how fast each joint can change their distance.

Three kinds of pair, geom 1 the one nearer the world: ``floor`` (each plane
with each arm geom a joint moves), ``self`` (arm geoms on links that are not
neighbours, less the model's ``<exclude>`` pairs) and ``obstacle`` (a marked
geom with each arm geom a joint moves). The arm's links are the bodies from
the world to the tool tip's body, welded bodies one link; its geoms are the
colliding geoms of those bodies plus the tool rod. :func:`pair_motion` bounds
how fast each joint can change a pair's distance, good in every pose (the
separation proofs and the rows' motion bound rest on it). The rows these
pairs get: :mod:`iiwa_mj.control.collision.rows`; the whole story:
docs/collisions.md.
"""

from __future__ import annotations

import dataclasses
import hashlib
import logging
from typing import NamedTuple

import mujoco
import numpy as np

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.arm.spec import ADDED_TOOL_GEOM, TOOL_GEOM
from iiwa_mj.errors import InvalidInputError

logger = logging.getLogger(__name__)

PAIR_KINDS: tuple[str, ...] = ("floor", "self", "obstacle")
"""The kinds of collision pair, in the order summaries list them."""

_PLANE = int(mujoco.mjtGeom.mjGEOM_PLANE)
_HINGE = int(mujoco.mjtJoint.mjJNT_HINGE)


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


class PairMotion(NamedTuple):
    """How fast the arm's joints can change a pair's distance: a Lipschitz bound per joint.

    Only the joints that move one geom of the pair and not the other change
    its distance (those that move both move them rigidly together). For a
    hinge ``j`` of them, a point ``p`` of the geom it moves moves at
    ``|omega_j x (p - A_j)| <= |p - A_j|`` per unit of ``q_j``, ``A_j`` its
    anchor; successive hinge anchors keep their distance whatever the joints
    do (each is fixed in the previous joint's body, ``model._reach``), so
    the chain of anchors to the geom's centre plus its ``geom_rbound`` bounds
    ``|p - A_j|`` in every pose. With ``L_j`` that bound, along the straight
    joint-space line between any two configurations:

        |d(q) - d(q')|  <=  sum_j L_j |q_j - q'_j|

    Attributes:
        joints: Arm joint indices (into ``ArmModel.joint_ids``) that change the distance.
        lipschitz: ``L_j`` of each [m/rad].
        reason: Why no bound holds ('' when it does): a geom moved by something
            other than the arm's hinges (a slide, a free body, a mocap body).
    """

    joints: tuple[int, ...]
    lipschitz: tuple[float, ...]
    reason: str = ""


def _moving_joints(model: mujoco.MjModel, body: int) -> list[int]:
    """Every joint that moves ``body``, base first (its own and its ancestors')."""
    joints: list[int] = []
    while body > 0:
        start, count = int(model.body_jntadr[body]), int(model.body_jntnum[body])
        joints[:0] = range(start, start + count)
        body = int(model.body_parentid[body])
    return joints


def _on_mocap(model: mujoco.MjModel, body: int) -> bool:
    while body > 0:
        if int(model.body_mocapid[body]) >= 0:
            return True
        body = int(model.body_parentid[body])
    return False


_MODEL_FIELDS = (
    "geom_type", "geom_size", "geom_pos", "geom_quat", "geom_bodyid", "geom_rbound", "geom_dataid",
    "body_pos", "body_quat", "body_parentid", "body_weldid", "body_jntadr", "body_jntnum", "body_mocapid",
    "jnt_type", "jnt_pos", "jnt_axis", "jnt_qposadr", "jnt_limited", "jnt_range", "qpos0", "mesh_vert",
    "mesh_vertadr", "mesh_vertnum", "geom_contype", "geom_conaffinity", "exclude_signature", "site_bodyid",
    "names",
)  # fmt: skip
"""What a pair's motion bound and its proof depend on in a model."""

_motions: dict[tuple[bytes, int, int], PairMotion] = {}


def model_digest(arm: ArmModel) -> bytes:
    """A digest of the arm's model geometry and kinematic tree and of its joints and ranges, made once per arm.

    Two arms with the same digest have the same pairs, motions and proofs: set-up work is kept per
    process under it, so that a sweep whose runs each load the arm anew does it once.
    """
    return arm.memo(("digest",), lambda: _digest(arm))


def _digest(arm: ArmModel) -> bytes:
    model = arm.model
    h = hashlib.sha1()
    for name in _MODEL_FIELDS:
        h.update(np.ascontiguousarray(getattr(model, name)).tobytes())
    # Not the software limits: the proofs cover the model's ranges (separation), so copies with narrower
    # limits (ArmModel.with_limits) share this memo and its digest rightly.
    for values in (arm.joint_ids, arm.qpos_adr, arm.obstacle_geoms, (arm.tip_site_id,)):
        h.update(np.asarray(values, dtype=float).tobytes())
    return h.digest()


def pair_motion(arm: ArmModel, pair: CollisionPair) -> PairMotion:
    """The joints that change ``pair``'s distance, with a bound on how fast each can (:class:`PairMotion`).

    Kept per process by the model's digest (:func:`model_digest`).
    """
    key = (model_digest(arm), pair.geom1, pair.geom2)
    known = _motions.get(key)
    if known is None:
        if len(_motions) >= 16384:
            _motions.clear()
        known = _motions[key] = _pair_motion(arm, pair)
    return known


def _pair_motion(arm: ArmModel, pair: CollisionPair) -> PairMotion:
    model = arm.model
    bodies = [int(model.geom_bodyid[pair.geom1]), int(model.geom_bodyid[pair.geom2])]
    if any(_on_mocap(model, b) for b in bodies):
        return PairMotion((), (), "a geom on a mocap body")
    moving = [_moving_joints(model, b) for b in bodies]
    shared = set(moving[0]) & set(moving[1])
    own = [[j for j in m if j not in shared] for m in moving]
    arm_index = {int(j): i for i, j in enumerate(arm.joint_ids)}
    for j in own[0] + own[1]:
        if j not in arm_index or int(model.jnt_type[j]) != _HINGE:
            return PairMotion((), (), f"joint {model.joint(j).name or j} is not one of the arm's hinges")
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    joints: list[int] = []
    lipschitz: list[float] = []
    for chain, geom in zip(own, (pair.geom1, pair.geom2), strict=True):
        # Anchor to anchor, then the last anchor to the geom's centre: constants; then the geom's reach.
        points = [data.xanchor[j] for j in chain] + [data.geom_xpos[geom]]
        steps = [float(np.linalg.norm(b - a)) for a, b in zip(points[:-1], points[1:], strict=True)]
        for k, j in enumerate(chain):
            joints.append(arm_index[j])
            lipschitz.append(sum(steps[k:]) + float(model.geom_rbound[geom]))
    return PairMotion(tuple(joints), tuple(lipschitz))
