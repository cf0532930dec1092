"""Pairs of geoms proven to stay apart anywhere in the joint ranges: a branch and bound over the joints between them.

Along a straight joint-space line a pair's distance changes by at most
``sum_j L_j |q_j - q'_j|`` (``pairs.pair_motion``), so a box of joint values
with centre ``c`` and half-widths ``h`` holds no configuration closer than
``d(c) - sum_j L_j h_j``. The search splits boxes until every one is proven at
least ``threshold_m`` apart, or a centre is closer (the pair can close), or
its budget runs out (the pair keeps its row). Results are kept per process by
the pair's geometry, and a model's whole answer by its digest (:func:`run_pairs`).
Why and how, with the iiwa's figures: docs/collisions.md, "Pairs proven apart take no row".
"""

from __future__ import annotations

import dataclasses
import hashlib
import logging
import math

import mujoco
import numpy as np

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.control.collision.pairs import CollisionPair, default_pairs, model_digest, obstacle_pairs, pair_motion

logger = logging.getLogger(__name__)

RANGE_MARGIN_RAD = 0.02
"""Each joint's range is widened by this much on both sides for the proof [rad] (about 1.1 deg)."""

MAX_EVALUATIONS = 4000
"""Distance evaluations a proof may take before it gives up (the pair keeps its row); about 20 ms."""

MAX_JOINTS = 3
"""Pairs with more joints than this between them are not searched (the boxes multiply; they keep their rows)."""

_CACHE_SIZE = 4096
_cache: dict[bytes, Separation] = {}

_MESH = int(mujoco.mjtGeom.mjGEOM_MESH)


@dataclasses.dataclass(frozen=True)
class Separation:
    """The outcome of a proof for one pair.

    Attributes:
        pair: The pair.
        proven: Whether the pair stays at least ``threshold_m`` apart at every
            configuration of the joint box.
        threshold_m: The distance proven [m].
        nearest_m: The smallest distance at any configuration evaluated [m]
            (an upper bound on the pair's true minimum over the box).
        evaluations: Distance evaluations the search took.
        reason: Why it is not proven ('' when it is).
    """

    pair: CollisionPair
    proven: bool
    threshold_m: float
    nearest_m: float
    evaluations: int
    reason: str = ""


def _ranges(arm: ArmModel, index: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """The joints' ranges a proof covers: the model's own where it limits the joint (the physics holds a joint
    there, as it does not at a software limit: a push can carry the arm past one), else the arm's."""
    model = arm.model
    lower = np.array([float(arm.q_lower[i]) for i in index])
    upper = np.array([float(arm.q_upper[i]) for i in index])
    for k, i in enumerate(index):
        joint = int(arm.joint_ids[i])
        if model.jnt_limited[joint]:
            lower[k], upper[k] = (float(v) for v in model.jnt_range[joint])
    return lower, upper


class _Pair:
    """What the search of one pair needs: the joints between the geoms, their box and Lipschitz bounds."""

    def __init__(self, arm: ArmModel, pair: CollisionPair, threshold_m: float) -> None:
        self.pair = pair
        self.threshold_m = threshold_m
        motion = pair_motion(arm, pair)
        self.reason = motion.reason
        if not self.reason and len(motion.joints) > MAX_JOINTS:
            self.reason = f"{len(motion.joints)} joints between the geoms (at most {MAX_JOINTS} are searched)"
        self.index = list(motion.joints)
        self.lipschitz = list(motion.lipschitz)
        lower, upper = _ranges(arm, self.index)
        lower -= RANGE_MARGIN_RAD
        upper += RANGE_MARGIN_RAD
        periodic = upper - lower > 2.0 * math.pi  # a hinge turned a whole turn repeats itself
        lower[periodic], upper[periodic] = -math.pi, math.pi
        self.lower, self.upper = lower, upper
        self.qpos_adr = [int(arm.qpos_adr[i]) for i in self.index]

    def key(self, arm: ArmModel) -> bytes:
        """The pair's geometry, box and threshold, as a cache key."""
        model = arm.model
        digest = hashlib.sha1()
        for geom in (self.pair.geom1, self.pair.geom2):
            for field in (model.geom_type, model.geom_size, model.geom_pos, model.geom_quat, model.geom_rbound):
                digest.update(np.ascontiguousarray(field[geom]).tobytes())
            mesh = int(model.geom_dataid[geom])
            if int(model.geom_type[geom]) == _MESH and mesh >= 0:
                start, count = int(model.mesh_vertadr[mesh]), int(model.mesh_vertnum[mesh])
                digest.update(np.ascontiguousarray(model.mesh_vert[start : start + count]).tobytes())
            body = int(model.geom_bodyid[geom])
            while body > 0:
                for field in (model.body_pos, model.body_quat, model.body_jntnum, model.body_parentid):
                    digest.update(np.ascontiguousarray(field[body]).tobytes())
                start, count = int(model.body_jntadr[body]), int(model.body_jntnum[body])
                for j in range(start, start + count):
                    for field in (model.jnt_type, model.jnt_pos, model.jnt_axis):
                        digest.update(np.ascontiguousarray(field[j]).tobytes())
                body = int(model.body_parentid[body])
        digest.update(np.array([self.threshold_m, RANGE_MARGIN_RAD, MAX_EVALUATIONS], dtype=float).tobytes())
        digest.update(np.ascontiguousarray(model.qpos0[self.qpos_adr]).tobytes())  # the ranges are in qpos terms
        digest.update(np.asarray(self.lower).tobytes() + np.asarray(self.upper).tobytes())
        return digest.digest()

    def search(self, arm: ArmModel) -> Separation:
        model = arm.model
        data = mujoco.MjData(model)
        lipschitz = np.array(self.lipschitz)
        geom1, geom2, threshold = self.pair.geom1, self.pair.geom2, self.threshold_m
        adr = self.qpos_adr
        centre0 = (self.lower + self.upper) / 2.0
        half0 = (self.upper - self.lower) / 2.0
        distmax = threshold + float(lipschitz @ half0) + 1e-3  # farther than this proves the whole box at once
        stack = [(centre0, half0)]
        evaluations = 0
        nearest = math.inf
        while stack:
            centre, half = stack.pop()
            data.qpos[adr] = centre
            mujoco.mj_kinematics(model, data)
            d = mujoco.mj_geomDistance(model, data, geom1, geom2, distmax, None)
            evaluations += 1
            nearest = min(nearest, d)
            if d < threshold:
                return Separation(self.pair, False, threshold, nearest, evaluations, "closer at some configuration")
            reach = lipschitz * half
            if d - float(reach.sum()) >= threshold:
                continue
            if evaluations >= MAX_EVALUATIONS:
                return Separation(self.pair, False, threshold, nearest, evaluations, "search budget spent")
            axis = int(np.argmax(reach))
            half = half.copy()
            half[axis] /= 2.0
            for sign in (-1.0, 1.0):
                child = centre.copy()
                child[axis] += sign * half[axis]
                stack.append((child, half))
        return Separation(self.pair, True, threshold, nearest, evaluations)


def separation(arm: ArmModel, pair: CollisionPair, threshold_m: float) -> Separation:
    """Proves, or not, that ``pair`` stays at least ``threshold_m`` apart over the arm's joint box (module docstring).

    Args:
        arm: The loaded arm.
        pair: Two geoms of its model.
        threshold_m: The distance to prove [m].

    Returns:
        The outcome; kept per process by the pair's geometry.
    """
    threshold_m = float(threshold_m)
    work = _Pair(arm, pair, threshold_m)
    if work.reason:
        return Separation(pair, False, threshold_m, math.nan, 0, work.reason)
    key = work.key(arm)
    found = _cache.get(key)
    if found is not None:
        return dataclasses.replace(found, pair=pair)
    result = work.search(arm)
    if len(_cache) >= _CACHE_SIZE:
        _cache.clear()
    _cache[key] = result
    return result


def watched_pairs(
    arm: ArmModel, pairs: tuple[CollisionPair, ...], threshold_m: float
) -> tuple[tuple[CollisionPair, ...], tuple[Separation, ...]]:
    """Splits ``pairs`` into those a distance row must watch and those proven to stay ``threshold_m`` apart.

    Every pair is tried; in practice the proofs that succeed are of links a
    joint or two apart (and of a link near the base over the floor): the
    others have more joints between them than a search takes.

    Returns:
        The pairs to watch, in their order, and the proofs of the others.
    """
    watched: list[CollisionPair] = []
    proven: list[Separation] = []
    for pair in pairs:
        result = separation(arm, pair, threshold_m)
        if result.proven:
            proven.append(result)
        else:
            watched.append(pair)
    if proven:
        logger.debug(
            "%d of %d pairs proven at least %.4g m apart over the joint ranges; rows watch %d",
            len(proven),
            len(pairs),
            threshold_m,
            len(watched),
        )
    return tuple(watched), tuple(proven)


def run_pairs(arm: ArmModel, safety_m: float) -> tuple[tuple[CollisionPair, ...], tuple[Separation, ...]]:
    """A run's pairs: the floor, self and obstacle pairs of ``arm``, less those proven ``safety_m`` apart.

    Kept per process by the model's digest (``collision.model_digest``): a sweep's runs, each loading the
    arm anew, make them once.

    Returns:
        The pairs the rows watch and the proofs of the others (:func:`watched_pairs`).
    """
    key = (model_digest(arm), float(safety_m))
    known = _runs.get(key)
    if known is None:
        if len(_runs) >= 256:
            _runs.clear()
        known = _runs[key] = watched_pairs(arm, default_pairs(arm) + obstacle_pairs(arm, arm.obstacle_geoms), safety_m)
    return known


_runs: dict[tuple[bytes, float], tuple[tuple[CollisionPair, ...], tuple[Separation, ...]]] = {}
"""run_pairs's answers, per process, by the model's digest and the distance."""
