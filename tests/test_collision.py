"""Collision pairs, the iiwa's collision geometry, and the velocity-damper distance rows."""

from __future__ import annotations

import itertools

import mujoco
import numpy as np

from iiwa_mj.collision import (
    arm_geoms,
    arm_links,
    default_pairs,
    links_apart,
    pair_distances,
    tool_geom,
)
from iiwa_mj.model import ArmModel

GEOMETRY_CONFIGS = 2000
"""Random configurations of the geometry tests (about 0.1 s)."""


def _names(arm: ArmModel, geoms: tuple[int, ...]) -> list[str]:
    return [arm.model.geom(g).name for g in geoms]


def _random_q(arm: ArmModel, count: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(arm.q_lower, arm.q_upper, size=(count, arm.nq))


def test_every_link_and_the_tool_have_collision_geometry(arm: ArmModel) -> None:
    """The iiwa's base, its seven links and the tool rod (a capsule of a few mm) are all among the arm's geoms."""
    geoms = arm_geoms(arm)
    bodies = {arm.model.body(int(arm.model.geom_bodyid[g])).name for g in geoms}
    assert bodies == {"base", *(f"link{i}" for i in range(1, 8))}
    tool = tool_geom(arm)
    assert tool in geoms
    assert arm.model.geom_type[tool] == mujoco.mjtGeom.mjGEOM_CAPSULE
    assert 0.002 <= arm.model.geom_size[tool, 0] <= 0.01
    links = arm_links(arm)
    assert [links[arm.model.body(f"link{i}").id] for i in range(1, 8)] == list(range(1, 8))
    assert links[arm.model.body("base").id] == 0


def _joints_between(arm: ArmModel, geom1: int, geom2: int) -> list[int]:
    """Indices (into the arm's joints) of the joints on the links after geom1's, up to geom2's."""
    links = arm_links(arm)
    low, high = sorted(links[int(arm.model.geom_bodyid[g])] for g in (geom1, geom2))
    return [i for i, j in enumerate(arm.joint_ids) if low < links[int(arm.model.jnt_bodyid[j])] <= high]


def test_links_two_apart_never_overlap_over_a_grid_of_the_joints_between_them(arm: ArmModel) -> None:
    """Geoms one link apart stay clear over a 41 x 41 grid of the two joints that set their relative pose."""
    pairs = [p for p in default_pairs(arm) if p.kind == "self" and links_apart(arm, p.geom1, p.geom2) == 2]
    assert len(pairs) >= 6
    for pair in pairs:
        joints = _joints_between(arm, pair.geom1, pair.geom2)
        assert len(joints) == 2
        grids = [np.linspace(arm.q_lower[i], arm.q_upper[i], 41) for i in joints]
        q = np.zeros((41 * 41, arm.nq))
        q[:, joints] = np.array(list(itertools.product(*grids)))
        worst = pair_distances(arm, (pair,), q, 0.1).min()
        assert worst > 0.0, f"{pair.label(arm.model)} overlaps by {-worst * 1e3:.1f} mm"


def test_no_self_pair_overlaps_in_random_poses_above_the_floor(arm: ArmModel) -> None:
    """Over random configurations in the limits, no self pair overlaps where no arm geom is below the floor."""
    pairs = default_pairs(arm)
    self_pairs = tuple(p for p in pairs if p.kind == "self")
    floor_pairs = tuple(p for p in pairs if p.kind == "floor")
    q = _random_q(arm, GEOMETRY_CONFIGS, seed=13)
    above = np.all(pair_distances(arm, floor_pairs, q, 0.1) >= 0.0, axis=1)
    assert above.sum() > 0.8 * GEOMETRY_CONFIGS  # the filter leaves most of the box
    dist = pair_distances(arm, self_pairs, q[above], 0.1)
    worst = dist.min(axis=0)
    overlapping = [f"{p.label(arm.model)} {w * 1e3:.1f} mm" for p, w in zip(self_pairs, worst, strict=True) if w <= 0]
    assert not overlapping
