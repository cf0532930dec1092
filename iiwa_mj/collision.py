"""Collision pairs of an arm and their velocity-damper distance rows, filled in place each tick.

Which pairs. The arm's links are the bodies on the path from the world to
the tool tip's body, grouped into rigid links (bodies welded together,
``body_weldid``, are one link; the bodies no joint moves, the iiwa's base,
are link 0). Its geoms are the colliding geoms (``contype`` or
``conaffinity`` set) of those bodies, planes left out, plus the tool rod
(visual only in the physics, but it is what reaches the floor and the
obstacles first). Three kinds of pair, geom 1 the one nearer the world:

- ``floor``: each plane of the world with each arm geom a joint moves (the
  base stands on the floor and never leaves it).
- ``self``: two arm geoms on links that are not neighbours: a link and its
  parent meet at their joint, where their shells are one continuous
  surface and their capsules overlap by design; the model's own contact
  exclusions (``<exclude>``) are left out too.
- ``obstacle``: a geom the user marks with each arm geom a joint moves.

The rows (SPEC "Beyond the report", collision-free motion). For a pair at
signed distance ``d`` [m] (``mj_geomDistance``: negative by the depth where
the geoms overlap) with witness points ``a`` on geom 1 and ``b`` on geom 2,
``n`` is the unit normal from geom 1 to geom 2. MuJoCo writes the witness
points as ``pos -+ d/2 n`` (its contact normal, from geom 1 to geom 2), so
``b - a = d n``: ``n = (b - a) / |b - a|`` while the geoms are apart and the
opposite, ``(a - b) / |a - b|``, while they overlap; ``n = (b - a) / d``
either way. For convex geoms the distance moves, to first order, with the
witness points' relative velocity along the normal (the points also slide
over the surfaces, which changes nothing at first order):

    d(q + dq)  ~  d + n . (J_b - J_a) dq

``J_a`` and ``J_b`` being the linear Jacobians (3, n) of the points ``a``
and ``b`` fixed in their bodies, over the arm's joints (zero for a body no
arm joint moves: the world, the floor, the base). The velocity damper
(Faverjon and Tournassoud) keeps the pair apart:

    n . (J_b - J_a) dq  >=  -xi (d - d_s) / (d_i - d_s)        while d < d_i

with ``d_s`` the safety distance [m], ``d_i`` the distance at which the row
acts [m] and ``xi`` [m] the most the pair may close in one increment at
``d_i``; at ``d_s`` it may not close at all, and below ``d_s`` the row asks
it to open. Beyond ``d_i`` the row is all zeros with no bound, so that a QP
keeps one sparsity pattern whichever rows act.

Where the witness points coincide (the geoms just touch, ``d = 0``) MuJoCo
gives no normal: the plane's normal stands in for a floor pair, else the
line between the geoms' centres; where that is none either the row is left
without a bound and counted (``DistanceRows.unresolved``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import heapq
import logging
import math
from typing import NamedTuple

import mujoco
import numpy as np

from iiwa_mj.errors import InvalidInputError
from iiwa_mj.model import ADDED_TOOL_GEOM, TOOL_GEOM, ArmModel
from iiwa_mj.validation import finite_number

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


FAR_M = 1.0
"""How far a pair's distance is measured [m] (``distmax``): a pair farther reads this; the farther a pair is
known to be, the longer the motion bound lets it go unasked."""

MAX_DETECT_M = 1.0
"""Largest accepted detection distance ``d_i`` [m]: an arm's whole length; beyond it every row always acts."""

INERT_ROW = 1e-9
"""A row whose every coefficient is below this [m/rad] moves with no joint: it is measured, not set."""

NORMAL_MIN_M = 1e-9
"""Witness points closer than this [m] give no normal of their own: their difference is rounding."""


class ClassMinima(NamedTuple):
    """The smallest signed distance of each kind of pair at one fill [m].

    A kind whose pairs are all at least ``d_i`` apart reads ``d_i`` (they were
    not measured farther); a kind with no pairs reads ``inf``.
    """

    floor_m: float
    self_m: float
    obstacle_m: float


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
    memo = arm._setup
    digest = memo.get(("digest",))
    if isinstance(digest, bytes):
        return digest
    model = arm.model
    h = hashlib.sha1()
    for name in _MODEL_FIELDS:
        h.update(np.ascontiguousarray(getattr(model, name)).tobytes())
    # Not the software limits: the proofs cover the model's ranges (separation), so copies with narrower
    # limits (ArmModel.with_limits) share this memo and its digest rightly.
    for values in (arm.joint_ids, arm.qpos_adr, arm.obstacle_geoms, (arm.tip_site_id,)):
        h.update(np.asarray(values, dtype=float).tobytes())
    digest = h.digest()
    memo[("digest",)] = digest
    return digest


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


class DistanceRows:
    """The velocity-damper rows of a fixed list of pairs, preallocated and refilled in place (module docstring).

    Each :meth:`fill` asks ``mj_geomDistance`` only for the pairs that may be
    within ``d_i``, and gives each pair within it the Jacobians of its
    witness points (``mj_jac``) and its row. Which pairs may be: a pair's
    distance changes by at most ``sum_j L_j |dq_j|`` when the joints move by
    ``dq`` (:class:`PairMotion`), so with ``L_j`` the largest over the pairs,
    a pair measured at ``d >= d_i`` cannot be within ``d_i`` until the joints
    have travelled ``sum_j L_j |dq_j| >= d - d_i`` (summed over fills) since.
    Until then it reads ``d_i``, as ``mj_geomDistance`` with ``distmax = d_i``
    would read it; a pair within ``d_i`` is asked at every fill, and a pair
    that something besides the arm's hinges moves (``PairMotion.reason``) too.
    Distances are asked up to ``FAR_M``. A fill where no pair can be within
    ``d_i`` costs one product of ``L`` with the step (``scripts/
    distance_rows_cost.py`` times fills; README "Collisions" the tick's cost
    with the rows). The arrays below are the evaluator's own, rewritten by
    each fill: copy what you keep. Row ``i`` is pair ``i``; ``k =
    len(pairs)``, ``n`` the arm's joints.

    Attributes:
        pairs: The pairs, in row order.
        coeffs: ``n . (J_b - J_a)`` over the arm's joints [m/rad], (k, n);
            all zeros while the row does not act.
        lower: The rows' bounds ``-xi (d - d_s) / (d_i - d_s)`` [m], (k,):
            ``coeffs @ dq >= lower``; ``-inf`` while the row does not act.
        distance: Signed distance of each pair [m], (k,); ``d_i`` where the
            pair is at least that far apart.
        active: Whether each row acts (``d < d_i``), (k,).
        normal: Unit normal from geom 1 to geom 2, (k, 3); zeros while the
            row does not act.
        witness: Witness points ``a`` then ``b`` in the world [m], (k, 6);
            zeros while the row does not act.
        unresolved: Rows so far left without a bound for want of a normal
            (touching geoms with coinciding centres).

    Args:
        arm: The loaded model.
        pairs: The pairs (``default_pairs``, ``obstacle_pairs``), each once.
        safety_m: ``d_s``, the distance a pair is kept at [m], >= 0.
        detect_m: ``d_i``, the distance at which a pair's row starts to act
            [m], in ``(d_s, MAX_DETECT_M]``.
        gain_m: ``xi``, the most a pair may close in one increment at
            ``d_i`` [m], > 0.

    Raises:
        InvalidInputError: Naming 'safety_m', 'detect_m' or 'gain_m' when out
            of range, or 'pairs' when one is not a :class:`CollisionPair`,
            names a geom the model lacks, or comes twice.
    """

    def __init__(
        self,
        arm: ArmModel,
        pairs: tuple[CollisionPair, ...],
        *,
        safety_m: float,
        detect_m: float,
        gain_m: float,
        self_detect_m: float | None = None,
    ) -> None:
        self.safety_m = finite_number(safety_m, "safety_m", minimum=0.0, unit="m")
        self.detect_m = finite_number(
            detect_m, "detect_m", minimum=self.safety_m, maximum=MAX_DETECT_M, strict=True, unit="m"
        )
        self.self_detect_m = (
            self.detect_m
            if self_detect_m is None
            else finite_number(
                self_detect_m, "self_detect_m", minimum=self.safety_m, maximum=MAX_DETECT_M, strict=True, unit="m"
            )
        )
        self.gain_m = finite_number(gain_m, "gain_m", minimum=0.0, strict=True, unit="m")
        model = arm.model
        pairs = tuple(pairs)
        seen: set[frozenset[int]] = set()
        for pair in pairs:
            if not isinstance(pair, CollisionPair):
                raise InvalidInputError("pairs", f"{pair!r}; accepted: CollisionPair items")
            if max(pair.geom1, pair.geom2) >= model.ngeom:
                raise InvalidInputError(
                    "pairs", f"{pair} names a geom the model lacks; accepted: geom ids in [0, {model.ngeom})"
                )
            key = frozenset((pair.geom1, pair.geom2))
            if key in seen:
                raise InvalidInputError("pairs", f"{pair.label(model)} comes twice; accepted: each pair once")
            seen.add(key)
        self.pairs = pairs
        self._model = model
        k, n, nv = len(pairs), arm.nq, model.nv
        self.coeffs = np.zeros((k, n))
        self.lower = np.full(k, -np.inf)
        # d_i of each pair: the self pairs' own, the others' detect_m.
        self._detect = [self.self_detect_m if p.kind == "self" else self.detect_m for p in pairs]
        self._detect_arr = np.array(self._detect, dtype=float)
        self.distance = self._detect_arr.copy()
        self.active = np.zeros(k, dtype=bool)
        self.normal = np.zeros((k, 3))
        self.witness = np.zeros((k, 6))
        self.unresolved = 0
        self._minima = [math.inf] * len(PAIR_KINDS)
        # A fill starts each kind at d_i (what 'farther' reads), a kind without pairs at inf.
        kinds = {p.kind for p in pairs}
        self._minima_start = [
            (self.self_detect_m if kind == "self" else self.detect_m) if kind in kinds else math.inf
            for kind in PAIR_KINDS
        ]

        # Per pair, as plain Python values for the loop.
        self._geoms = [(p.geom1, p.geom2) for p in pairs]
        self._bodies = [(int(model.geom_bodyid[p.geom1]), int(model.geom_bodyid[p.geom2])) for p in pairs]
        # A body welded to the world has a zero Jacobian: no call for it.
        self._moves = [(bool(model.body_weldid[b1]), bool(model.body_weldid[b2])) for b1, b2 in self._bodies]
        self._kind = [PAIR_KINDS.index(p.kind) for p in pairs]
        self._planes = [
            (int(model.geom_type[p.geom1]) == _PLANE, int(model.geom_type[p.geom2]) == _PLANE) for p in pairs
        ]
        self.scale = self.gain_m / (self._detect_arr - self.safety_m)
        """Each row's ``xi / (d_i - d_s)`` [1], (k,)."""
        self._scale_list = self.scale.tolist()
        self._lower_list = [-math.inf] * k  # lower as Python floats, for the guard
        self._witness_rows = [self.witness[i] for i in range(k)]
        self._acting: list[int] = []
        # The motion bound (class docstring): L_j of each joint, the largest over the pairs it bounds.
        self._always = [False] * k
        self._lipschitz = np.zeros(n)
        for i, pair in enumerate(pairs):
            motion = pair_motion(arm, pair)
            if motion.reason:
                self._always[i] = True
                continue
            for j, bound in zip(motion.joints, motion.lipschitz, strict=True):
                self._lipschitz[j] = max(self._lipschitz[j], bound)
        # (travel at which it may be within d_i, row) of each pair known farther than d_i; the others are asked.
        self._schedule: list[tuple[float, int]] = []
        self._asked = list(range(k))  # the pairs the next fill asks whatever the travel: within d_i, or always
        self._travel = 0.0
        adr = np.asarray(arm.qpos_adr)
        contiguous = bool(np.array_equal(adr, np.arange(adr[0], adr[0] + n))) if n else True
        self._q_slice = slice(int(adr[0]), int(adr[0]) + n) if contiguous and n else None
        self._qpos_adr = adr
        self._lipschitz_list = self._lipschitz.tolist()
        self._q_last: list[float] | None = None
        self._data: mujoco.MjData | None = None
        self._q_view: np.ndarray | None = None
        dofs = np.asarray(arm.dof_adr)
        # The arm's joints are the model's only dofs: rows are then written straight into coeffs.
        self._direct = nv == n and bool(np.array_equal(dofs, np.arange(n)))
        self._dofs = dofs
        # Rows 0-2: J_a, rows 3-5: J_b; the row is (-n, n) . that, a static side's n zeroed.
        self._jac = np.zeros((6, nv))
        self._jac_a, self._jac_b = self._jac[:3], self._jac[3:]
        self._n6 = np.zeros(6)
        self._n3 = np.zeros(3)
        self._row_nv = np.zeros(nv)
        self._points = [(self.witness[i, :3], self.witness[i, 3:]) for i in range(k)]
        self._candidates: list[int] = []
        self._scratch_witness = np.zeros(6)
        self._scratch_jac = np.zeros((3, nv))

    def queries_alone(self, data: mujoco.MjData) -> None:
        """MuJoCo's own work of the last :meth:`fill`, again, into scratch buffers (the benchmark's floor).

        One ``mj_geomDistance`` for each pair the motion bound left to ask and
        one ``mj_jac`` for each moving side of each acting pair: what no
        implementation of these rows can avoid; the rest of a fill is ours.
        """
        model = self._model
        geom_distance, jac = mujoco.mj_geomDistance, mujoco.mj_jac
        witness, scratch = self._scratch_witness, self._scratch_jac
        for i in self._candidates:
            g1, g2 = self._geoms[i]
            geom_distance(model, data, g1, g2, FAR_M, witness)
        for i in self._acting:
            (body1, body2), (moves1, moves2) = self._bodies[i], self._moves[i]
            point_a, point_b = self._points[i]
            if moves1:
                jac(model, data, scratch, None, point_a, body1)
            if moves2:
                jac(model, data, scratch, None, point_b, body2)

    @property
    def minima(self) -> ClassMinima:
        """The smallest distance of each kind of pair at the last fill (``inf`` before the first)."""
        return ClassMinima(*self._minima)

    def fill(self, data: mujoco.MjData) -> int:
        """Measures the pairs in ``data`` that may be within ``d_i`` and rewrites their rows in place.

        Args:
            data: The model's data, its positions current: ``mj_kinematics``
                and ``mj_comPos`` (or ``mj_fwdPosition``, ``mj_step1``) run
                for its ``qpos``, as :class:`~iiwa_mj.measurement.Sensor`
                needs.

        Returns:
            How many rows act: pairs closer than ``d_i`` whose distance the
            arm's joints can change (``INERT_ROW``), with a normal.
        """
        if data is not self._data:  # a view of the arm's qpos, made once per data
            self._data = data
            self._q_view = data.qpos[self._q_slice] if self._q_slice is not None else None
        view = self._q_view
        q = (view if view is not None else data.qpos[self._qpos_adr]).tolist()
        last = self._q_last
        if last is not None:  # Python floats: cheaper than numpy's calls for a few joints
            travel = self._travel
            for now, before, bound in zip(q, last, self._lipschitz_list, strict=True):
                travel += bound * abs(now - before)
            self._travel = travel
        self._q_last = q
        travel = self._travel
        if not travel < math.inf:  # a joint angle not finite: no bound holds, so ask every pair from here on
            self._travel = travel = 0.0
            self._schedule.clear()
            self._asked = list(range(len(self.pairs)))
        schedule, asked = self._schedule, self._asked
        if not asked and (not schedule or travel < schedule[0][0]):  # no pair can be within d_i yet
            self._candidates = asked
            return 0
        model = self._model
        geom_distance = mujoco.mj_geomDistance
        detect, always = self._detect, self._always
        candidates = asked
        while schedule and schedule[0][0] <= travel:
            candidates.append(heapq.heappop(schedule)[1])
        self._candidates = candidates
        asked = self._asked = []
        minima = self._minima
        minima[:] = self._minima_start
        distance, active = self.distance, self.active
        acting: list[int] = []
        for i in candidates:
            g1, g2 = self._geoms[i]
            detect_i = detect[i]
            witness = self._witness_rows[i]
            d = geom_distance(model, data, g1, g2, FAR_M, witness)
            if d >= detect_i:
                if always[i]:
                    asked.append(i)
                else:  # the joints must travel d - d_i before it can be within d_i
                    heapq.heappush(schedule, (travel + (d - detect_i), i))
                if active[i]:
                    self._clear(i)
                else:
                    witness.fill(0.0)
                continue
            asked.append(i)
            distance[i] = d
            kind = self._kind[i]
            if d < minima[kind]:
                minima[kind] = d
            active[i] = True
            normal = self._set_normal(i, data, d)
            if normal is not None:
                row = self._set_row(i, data, normal)
                bound = self._scale_list[i] * (self.safety_m - d)
                self.lower[i] = bound
                self._lower_list[i] = bound
                if max(map(abs, row.tolist())) >= INERT_ROW:
                    acting.append(i)
                # else: no motion of the arm's joints changes this distance (link 1 over the floor: it only
                # turns about the vertical), so the row is no constraint and takes no slot.
            else:
                self.coeffs[i] = 0.0
                self.lower[i] = -np.inf
                self.unresolved += 1
                logger.debug("%s: touching with no normal; row left without a bound", self.pairs[i].label(model))
        self._acting = acting
        return len(acting)

    def _clear(self, i: int) -> None:
        self.active[i] = False
        self.distance[i] = self._detect[i]
        self.coeffs[i] = 0.0
        self.lower[i] = -np.inf
        self.normal[i] = 0.0
        self.witness[i] = 0.0

    def _set_normal(self, i: int, data: mujoco.MjData, d: float) -> tuple[float, float, float] | None:
        """Writes ``normal[i]`` and returns it; None where there is none."""
        ax, ay, az, bx, by, bz = self._witness_rows[i].tolist()
        nx, ny, nz = bx - ax, by - ay, bz - az
        length = math.sqrt(nx * nx + ny * ny + nz * nz)
        if length >= NORMAL_MIN_M:
            scale = (1.0 if d > 0.0 else -1.0) / length  # b - a = d n
            normal = (nx * scale, ny * scale, nz * scale)
            self.normal[i] = normal
            return normal
        g1, g2 = self._geoms[i]
        plane1, plane2 = self._planes[i]
        if plane1 or plane2:  # the plane's own z axis, turned to point from geom 1 to geom 2
            axis = data.geom_xmat[g1 if plane1 else g2][2::3]
            self.normal[i] = axis if plane1 else -axis
        else:
            centres = data.geom_xpos[g2] - data.geom_xpos[g1]
            length = float(np.linalg.norm(centres))
            if length < NORMAL_MIN_M:
                self.normal[i] = 0.0
                return None
            self.normal[i] = centres / length
        nx, ny, nz = self.normal[i].tolist()
        return nx, ny, nz

    def _set_row(self, i: int, data: mujoco.MjData, normal: tuple[float, float, float]) -> np.ndarray:
        """Writes and returns ``coeffs[i] = normal . (J_b - J_a)`` over the arm's joints."""
        model = self._model
        body1, body2 = self._bodies[i]
        moves1, moves2 = self._moves[i]
        point_a, point_b = self._points[i]
        out = self.coeffs[i] if self._direct else self._row_nv
        if moves1 and moves2:
            nx, ny, nz = normal
            self._n6[:] = (-nx, -ny, -nz, nx, ny, nz)
            mujoco.mj_jac(model, data, self._jac_a, None, point_a, body1)
            mujoco.mj_jac(model, data, self._jac_b, None, point_b, body2)
            np.dot(self._n6, self._jac, out=out)
        elif moves2:  # geom 1 is fixed (the floor, an obstacle): n . J_b
            self._n3[:] = normal
            mujoco.mj_jac(model, data, self._jac_b, None, point_b, body2)
            np.dot(self._n3, self._jac_b, out=out)
        else:  # geom 2 fixed: -n . J_a
            nx, ny, nz = normal
            self._n3[:] = (-nx, -ny, -nz)
            mujoco.mj_jac(model, data, self._jac_a, None, point_a, body1)
            np.dot(self._n3, self._jac_a, out=out)
        if self._direct:
            return out
        return np.take(self._row_nv, self._dofs, out=self.coeffs[i])


DEFAULT_SAFETY_M = 0.01
"""``d_s``: the distance the controller keeps every pair at [m]."""

DEFAULT_DETECT_M = 0.12
"""``d_i``: the distance at which a floor or obstacle pair's row starts to act [m].

The servos lag their command by ``tau`` (about 0.1 s on the iiwa): a geom
closing at the tip speed cap, 0.5 m/s, covers some 50 mm after its command
stops; the rows must act before that, from ``d_s + 50 mm`` and a margin on.
"""

SELF_DETECT_M = 0.05
"""``d_i`` of the arm's own pairs [m] (at most ``detect_m``): two links close on each other more slowly than
a link closes on the floor, and the links next but one to each other are always within some 0.1 m (the wrist's
two capsules 15 to 45 mm apart): a larger ``d_i`` would keep their rows acting all the time for nothing."""

DEFAULT_APPROACH_SPEED = 0.25
"""The fastest a pair may close at ``d_i`` [m/s]: ``xi = DEFAULT_APPROACH_SPEED * dt`` a tick, half the
tip speed cap (at 0.5 m/s, from random starts, the servos' lag carried a geom up to 5.7 mm inside ``d_s``)."""

HEADED_LAGS = 2.0
"""How far ahead a pair's distance is taken, in servo lags: ``d' = d + HEADED_LAGS tau ddot``. One lag is where a
first-order servo coasts to; position servos of finite stiffness under a load that grows as the arm descends
(a folded arm swinging out over the floor) sag on past it, at up to 1.7 times the commanded speed in the
collision study, and one lag let such arms reach 1.2 mm inside ``d_s``."""

RECOVERY_S = 0.01
"""Headed inside ``d_s``, a pair's row asks it to open by ``(dt / RECOVERY_S) (d_s - d')`` a tick, ``d'`` where it
is headed: a fifth of the way back a tick at 500 Hz. The damper's own slope, ``xi / (d_i - d_s)`` (a 0.4 s time
constant), let a folded arm swinging out over the floor sag 7 mm inside ``d_s`` while its servos took up the
growing load; 0.1 s still let one sink 4 mm, 0.02 s 1 mm; at 0.01 s the 520 runs of the collision study all stay
within 0.5 mm of ``d_s``."""

RECOVERY_MAX_SHARE = 0.5
"""At most this share of the way back a tick (at 200 Hz and below): a whole share would ask for the
penetration and the servo lag's worth in one tick."""

DISTANCE_SLOTS = 8
"""Distance rows the QP takes in a tick: the nearest acting pairs, where more act."""

BLOCKED_MARGIN_M = 2e-3
"""A run that stalls with a pair within ``d_s`` plus this [m] ends ``blocked``."""


class CollisionGuard:
    """The loop's collision rows: measures the pairs each tick and sets the QP's distance rows.

    Each :meth:`update` fills the pairs' rows (:class:`DistanceRows`), takes
    the nearest acting ones (at most the problem's slots) and writes them into
    the problem with their bounds taken where the arm is headed: the servos
    lag the command by ``tau`` (``servo_lag_s``), so a pair closing at
    ``ddot = n . (J_b - J_a) qdot`` is, in effect, nearer than it is, and the
    bound is ``-xi (d' - d_s) / (d_i - d_s)`` with ``d' = d + HEADED_LAGS tau
    ddot``, as the fixture takes the tip where it is headed. Headed inside
    ``d_s`` (``d' < d_s``) the bound is the steeper ``(dt /
    RECOVERY_S) (d_s - d')``: position servos of finite stiffness sag further
    as the load on them grows (a folded arm swinging out over the floor), and
    the damper's own slope let such an arm sink 7 mm inside ``d_s`` before its
    command had opened the gap far enough for the servos to hold it.

    It also keeps the run's figures: the smallest distance of each kind, the
    ticks a row acted, and the ticks a commanded answer broke a row (its
    slack gave, :meth:`count`).

    Args:
        arm: The loaded arm (its model holds any obstacles).
        pairs: The pairs to keep apart.
        problem: The increment problem whose distance slots are written.
        dt: The control period [s].
        safety_m, detect_m, approach_speed: ``d_s`` [m], ``d_i`` [m], and the
            closing speed allowed at ``d_i`` [m/s].
        separated: The proofs of the pairs left out of ``pairs``
            (``separation.run_pairs``), kept for the run's figures.
    """

    def __init__(
        self,
        arm: ArmModel,
        pairs: tuple[CollisionPair, ...],
        problem: object,
        dt: float,
        *,
        safety_m: float = DEFAULT_SAFETY_M,
        detect_m: float = DEFAULT_DETECT_M,
        approach_speed: float = DEFAULT_APPROACH_SPEED,
        separated: tuple[object, ...] = (),
    ) -> None:
        self.separated = tuple(separated)
        """The pairs left out because they are proven to stay ``d_s`` apart (:mod:`iiwa_mj.separation`)."""
        approach_speed = finite_number(approach_speed, "approach_speed", minimum=0.0, strict=True, unit="m/s")
        self.rows = DistanceRows(
            arm,
            pairs,
            safety_m=safety_m,
            detect_m=detect_m,
            gain_m=approach_speed * dt,
            self_detect_m=min(detect_m, SELF_DETECT_M) if min(detect_m, SELF_DETECT_M) > safety_m else detect_m,
        )
        self.problem = problem
        slots = int(problem.distance_slots)  # type: ignore[attr-defined]
        n = arm.nq
        self._slots = slots
        self._lag = HEADED_LAGS * float(arm.servo_lag_s)
        self._coeffs = np.zeros((slots, n))
        self._lower = np.zeros(slots)
        self._lag_scale = (self.rows.scale * self._lag).tolist()  # xi HEADED_LAGS tau / (d_i - d_s) of each pair
        # Inside d_s the bound is min(RECOVERY_MAX_SHARE, dt / RECOVERY_S) (d_s - d'): the damper's slope times this.
        self._recovery = np.maximum(1.0, min(RECOVERY_MAX_SHARE, dt / RECOVERY_S) / self.rows.scale).tolist()
        self._safety = self.rows.safety_m
        self.min_m = [math.inf] * len(PAIR_KINDS)
        """The smallest distance of each kind over the run [m] (``PAIR_KINDS`` order; ``d_i`` where never nearer)."""
        self.active_ticks = 0
        """Ticks at which a distance row acted."""
        self.relaxed_ticks = 0
        """Ticks whose commanded answer broke a distance row (its slack gave)."""
        self.nearest_now_m = math.inf
        """The smallest distance of any pair at the last update [m]."""
        self._kinds_present = {p.kind for p in pairs}

    def update(self, data: mujoco.MjData, qdot: np.ndarray) -> int:
        """Measures the pairs in ``data`` and writes this tick's distance rows; returns how many were set."""
        rows = self.rows
        acting = rows.fill(data)
        if rows._candidates:  # else nothing was measured: the minima are d_i's, as at the last fill
            minima = rows._minima
            best = self.min_m
            for k in range(len(best)):
                if minima[k] < best[k]:
                    best[k] = minima[k]
        problem = self.problem
        if acting == 0:
            self.nearest_now_m = rows.detect_m
            if problem.distance_count:  # type: ignore[attr-defined]
                problem.set_distance_rows(self._coeffs[:0], self._lower[:0])  # type: ignore[attr-defined]
            return 0
        self.active_ticks += 1
        chosen = rows._acting
        distance = rows.distance
        if acting > self._slots:
            chosen = sorted(chosen, key=distance.__getitem__)[: self._slots]
        count = len(chosen)
        coeffs = self._coeffs[:count]
        rows.coeffs.take(chosen, axis=0, out=coeffs, mode="clip")
        # d' = d + HEADED_LAGS tau ddot: where the arm is headed. The fill's bound is -xi (d - d_s) / (d_i - d_s);
        # this one's is that less xi HEADED_LAGS tau ddot / (d_i - d_s), ddot = coeffs @ qdot.
        lower = self._lower[:count]
        np.dot(coeffs, qdot, out=lower)
        lag_scale, fill_lower, recovery = self._lag_scale, rows._lower_list, self._recovery
        nearest = math.inf
        for slot, (i, rate) in enumerate(zip(chosen, lower.tolist(), strict=True)):
            bound = fill_lower[i] - lag_scale[i] * rate
            # Headed inside d_s: open at the recovery rate, not the damper's slope (RECOVERY_S).
            lower[slot] = bound * recovery[i] if bound > 0.0 else bound
            nearest = min(nearest, distance[i])
        self.nearest_now_m = float(nearest)
        problem.set_distance_rows(coeffs, lower)  # type: ignore[attr-defined]
        return count

    def count(self, relaxed: bool) -> None:
        """Counts a tick's commanded answer (``Solution.distance_relaxed``)."""
        if relaxed:
            self.relaxed_ticks += 1

    @property
    def blocked(self) -> bool:
        """Whether a pair is now within ``d_s + BLOCKED_MARGIN_M`` (a stall here is the geometry's doing)."""
        return self.nearest_now_m <= self._safety + BLOCKED_MARGIN_M

    def minima(self) -> dict[str, float | None]:
        """The run's smallest distance of each kind [m]; None for a kind with no pairs."""
        return {kind: (self.min_m[k] if kind in self._kinds_present else None) for k, kind in enumerate(PAIR_KINDS)}
