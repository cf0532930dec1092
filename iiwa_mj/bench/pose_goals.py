"""Goal poses the arm can take: the tip frame of random joint configurations clear of the floor and of itself.

A goal of the pose-goal study (issue 22) is the tip site's position and
orientation at a configuration drawn uniform in the central 90 % of every
joint range, kept only if every floor, self and obstacle pair of the arm
(:mod:`iiwa_mj.control.collision.pairs`, the tool rod among its geoms) is at
least :data:`GOAL_CLEARANCE_M` apart there (``mj_geomDistance``): reachable by
construction, by a pose with room to spare. Random starts are drawn by the
same rule.
"""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.control.collision.pairs import CollisionPair, default_pairs, obstacle_pairs, pair_distances
from iiwa_mj.control.orientation import OrientationGoal, matrix_to_quat
from iiwa_mj.errors import InvalidInputError
from iiwa_mj.sweep.axes import central_configurations

GOAL_CLEARANCE_M = 0.02
"""How far every pair of the arm must be apart at a goal's (or a random start's) configuration [m]."""

JOINT_RANGE_SHARE = 0.9
"""The central share of every joint range the configurations are drawn from."""

MAX_DRAWS_PER_POSE = 200
"""Draws allowed per configuration kept before the search gives up."""

_BATCH = 64
"""Configurations whose distances are measured at once."""


@dataclasses.dataclass(frozen=True)
class PoseGoal:
    """A goal pose: the tip frame at a joint configuration.

    Attributes:
        q: The configuration [rad], (n,).
        position: The tip site's position in the world [m].
        quat: The tip site frame's orientation in the world, ``(w, x, y, z)``, ``w >= 0``.
    """

    q: tuple[float, ...]
    position: tuple[float, float, float]
    quat: tuple[float, float, float, float]

    @property
    def axis(self) -> tuple[float, float, float]:
        """The frame's z axis in the world: the tool axis of the 5-D goal."""
        return OrientationGoal.pose(self.quat).axis

    def orientation(self, kind: str) -> OrientationGoal:
        """The goal orientation of ``kind``: 'pose' (the whole frame) or 'axis' (its z axis, roll free).

        Raises:
            InvalidInputError: Naming 'kind' if it is neither.
        """
        if kind == "pose":
            return OrientationGoal.pose(self.quat)
        if kind == "axis":
            return OrientationGoal.tool_axis(self.axis)
        raise InvalidInputError("kind", f"{kind!r}; accepted: 'pose' or 'axis'")

    def to_dict(self) -> dict[str, list[float]]:
        """As JSON-ready lists: ``q``, ``position``, ``quat`` and ``axis``."""
        return {"q": list(self.q), "position": list(self.position), "quat": list(self.quat), "axis": list(self.axis)}


FIXED_PAIR_SPREAD_M = 1e-6
"""A pair whose distance varies less than this over :data:`FIXED_PAIR_PROBES` configurations is fixed [m]."""

FIXED_PAIR_PROBES = 64
"""Configurations (seeded, over the whole joint ranges) a pair's distance is probed at to tell a fixed pair."""


def clearance_pairs(arm: ArmModel) -> tuple[CollisionPair, ...]:
    """The pairs the clearance rule measures: the arm's floor, self and obstacle pairs, less the fixed ones.

    A fixed pair keeps one distance in every pose, whatever it is (the UR5e-like arm's base and shoulder
    housing, 16.5 mm apart about the axis they share): that is the model's geometry, not the pose's, and
    no configuration could clear it by more. It is told by its distance varying less than
    :data:`FIXED_PAIR_SPREAD_M` over :data:`FIXED_PAIR_PROBES` seeded configurations.
    """
    return arm.memo(("clearance_pairs",), lambda: _moving_pairs(arm))


def _moving_pairs(arm: ArmModel) -> tuple[CollisionPair, ...]:
    pairs = default_pairs(arm) + obstacle_pairs(arm, arm.obstacle_geoms)
    probes = central_configurations(arm, FIXED_PAIR_PROBES, np.random.default_rng(0), 1.0)
    distances = pair_distances(arm, pairs, probes, 10.0)
    spread = distances.max(axis=0) - distances.min(axis=0)
    return tuple(pair for pair, s in zip(pairs, spread.tolist(), strict=True) if s >= FIXED_PAIR_SPREAD_M)


def clearance(arm: ArmModel, q: np.ndarray, pairs: tuple[CollisionPair, ...] | None = None) -> np.ndarray:
    """The smallest distance of any pair at each configuration [m], (N,), read to ``GOAL_CLEARANCE_M`` and a bit.

    Args:
        arm: The loaded arm.
        q: Configurations [rad], (N, n) or (n,).
        pairs: The pairs (:func:`clearance_pairs` if None).
    """
    pairs = clearance_pairs(arm) if pairs is None else pairs
    # MuJoCo's distance search stops at distmax: a pair farther apart reads distmax, which is all the rule needs.
    return pair_distances(arm, pairs, np.asarray(q, dtype=float), 2.0 * GOAL_CLEARANCE_M).min(axis=1)


def clear_configurations(
    arm: ArmModel, n: int, rng: np.random.Generator, clearance_m: float = GOAL_CLEARANCE_M
) -> np.ndarray:
    """``n`` configurations uniform in the central 90 % of every joint range, every pair ``clearance_m`` apart.

    Args:
        arm: The loaded arm.
        n: How many.
        rng: The draws' generator.
        clearance_m: The smallest distance of any pair allowed [m], at most ``2 GOAL_CLEARANCE_M``.

    Returns:
        The configurations [rad], (n, nq), in the order drawn.

    Raises:
        InvalidInputError: Naming 'clearance_m' if out of range, or 'arm' if fewer than ``n`` are found in
            ``MAX_DRAWS_PER_POSE n`` draws.
    """
    if not 0.0 <= clearance_m <= 2.0 * GOAL_CLEARANCE_M:
        raise InvalidInputError("clearance_m", f"{clearance_m}; accepted: [0, {2.0 * GOAL_CLEARANCE_M}] m")
    pairs = clearance_pairs(arm)
    kept: list[np.ndarray] = []
    drawn = 0
    while sum(len(k) for k in kept) < n:
        if drawn >= MAX_DRAWS_PER_POSE * max(n, 1):
            raise InvalidInputError(
                "arm",
                f"{arm.name}: only {sum(len(k) for k in kept)} of {drawn} configurations had every pair "
                f"{1e3 * clearance_m:g} mm apart; accepted: an arm whose links clear each other and the floor "
                "in most of its joint ranges",
            )
        q = central_configurations(arm, _BATCH, rng, JOINT_RANGE_SHARE)
        drawn += _BATCH
        kept.append(q[clearance(arm, q, pairs) >= clearance_m])
    return np.concatenate(kept)[:n]


def tip_pose(arm: ArmModel, q: np.ndarray) -> tuple[np.ndarray, tuple[float, float, float, float]]:
    """The tip site's position [m], (3,), and orientation ``(w, x, y, z)`` at ``q`` (forward kinematics).

    The model's other joints are at its keyframe's values, if it has one, else at ``qpos0``.
    """
    model = arm.model
    data = mujoco.MjData(model)
    if arm.keyframe is not None:
        mujoco.mj_resetDataKeyframe(model, data, arm.keyframe)
    data.qpos[arm.qpos_adr] = q
    mujoco.mj_kinematics(model, data)
    return data.site_xpos[arm.tip_site_id].copy(), matrix_to_quat(data.site_xmat[arm.tip_site_id])


def pose_goals(
    arm: ArmModel, n: int, rng: np.random.Generator, clearance_m: float = GOAL_CLEARANCE_M
) -> tuple[PoseGoal, ...]:
    """``n`` goal poses: the tip frames of :func:`clear_configurations`.

    Raises:
        InvalidInputError: As :func:`clear_configurations`.
    """
    goals = []
    for q in clear_configurations(arm, n, rng, clearance_m):
        position, quat = tip_pose(arm, q)
        x, y, z = (float(v) for v in position)
        goals.append(PoseGoal(tuple(float(v) for v in q), (x, y, z), quat))
    return tuple(goals)


def angle_deg(quat_a: tuple[float, ...], quat_b: tuple[float, ...]) -> float:
    """The angle between two orientations ``(w, x, y, z)`` [deg]."""
    dot = abs(float(np.dot(quat_a, quat_b))) / (float(np.linalg.norm(quat_a)) * float(np.linalg.norm(quat_b)))
    return math.degrees(2.0 * math.acos(min(1.0, dot)))
