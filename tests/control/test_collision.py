"""Collision pairs, the iiwa's collision geometry, and the velocity-damper distance rows."""

from __future__ import annotations

import copy
import itertools
from pathlib import Path

import mujoco
import numpy as np
import pytest

from iiwa_mj.arm.loader import load_arm
from iiwa_mj.arm.model import ArmModel
from iiwa_mj.arm.spec import ArmSpec
from iiwa_mj.control.collision.pairs import (
    PAIR_KINDS,
    CollisionPair,
    arm_geoms,
    arm_links,
    default_pairs,
    links_apart,
    obstacle_pairs,
    pair_distances,
    tool_geom,
)
from iiwa_mj.control.collision.rows import INERT_ROW, NORMAL_MIN_M, DistanceRows
from iiwa_mj.errors import InvalidInputError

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


# --- the pairs -------------------------------------------------------------------------------------------------


def test_default_pairs_are_the_floor_with_every_moving_geom_and_every_pair_two_links_apart(arm: ArmModel) -> None:
    """Floor pairs: every arm geom but the base's; self pairs: exactly the arm geoms at least two links apart."""
    pairs = default_pairs(arm)
    model = arm.model
    floor = model.geom("floor").id
    geoms = arm_geoms(arm)
    floor_pairs = [p for p in pairs if p.kind == "floor"]
    assert all(p.geom1 == floor for p in floor_pairs)
    assert [p.geom2 for p in floor_pairs] == [g for g in geoms if model.geom(g).name != "base"]
    self_pairs = {(p.geom1, p.geom2) for p in pairs if p.kind == "self"}
    expected = {(g1, g2) for g1, g2 in itertools.combinations(geoms, 2) if links_apart(arm, g1, g2) >= 2}
    assert self_pairs == expected
    names = {p.label(model) for p in pairs if p.kind == "self"}
    # Neighbours and the two geoms of one link are out; the tool with link 5 (two apart) is in.
    neighbours = {"base-link1", "link4-link5", "link4-link5_wrist", "link5-link5_wrist", "link6-tool", "link7-tool"}
    assert not names & neighbours
    assert {"link5-link7", "link5_wrist-link7", "link5-tool", "base-tool", "link1-link3"} <= names
    assert len(pairs) == len(floor_pairs) + len(self_pairs)


def _toy_arm(tmp_path: Path, extra: str = "") -> ArmModel:
    """A slide-and-hinge arm over a floor, with a ball obstacle; its bar lies on the floor at q = 0."""
    path = tmp_path / "toy.xml"
    path.write_text(f"""
<mujoco>
  <compiler autolimits="true"/>
  <worldbody>
    <geom name="floor" type="plane" size="1 1 0.1"/>
    <geom name="ball" type="sphere" size="0.05" pos="0.6 0.2 0.3"/>
    <body name="carriage" pos="0 0 0.05">
      <joint name="lift" type="slide" axis="0 0 1" range="-0.1 1"/>
      <geom name="bar" type="capsule" fromto="0 0 0 0.3 0 0" size="0.05" mass="1"/>
      <body name="upper" pos="0.3 0 0">
        <joint name="swing" axis="0 0 1" range="-3 3"/>
        <geom name="upper" type="capsule" fromto="0 0 0 0.2 0 0" size="0.04" mass="1"/>
        <body name="fore" pos="0.2 0 0">
          <joint name="bend" axis="0 1 0" range="-2 2"/>
          <geom name="fore" type="capsule" fromto="0 0 0 0.2 0 0" size="0.03" mass="1"/>
          <site name="tip" pos="0.2 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>
  {extra}
  <actuator>
    <position joint="lift" kp="100" kv="10"/>
    <position joint="swing" kp="100" kv="10"/>
    <position joint="bend" kp="100" kv="10"/>
  </actuator>
</mujoco>""")
    return load_arm(ArmSpec(model=str(path), site="tip", qdot_max=(1.0, 1.0, 1.0)))


def test_default_pairs_leave_out_what_the_model_excludes_from_contact(tmp_path: Path) -> None:
    """A body pair the model lists in <contact><exclude> gets no self pair; without it, it does."""
    labels = {p.label(a.model) for a in (_toy_arm(tmp_path),) for p in default_pairs(a)}
    assert "bar-fore" in labels
    excluded = _toy_arm(tmp_path, '<contact><exclude body1="carriage" body2="fore"/></contact>')
    assert "bar-fore" not in {p.label(excluded.model) for p in default_pairs(excluded)}


def test_obstacle_pairs_are_each_obstacle_with_every_moving_arm_geom(tmp_path: Path) -> None:
    """obstacle_pairs pairs a marked geom with every arm geom, obstacle first, and refuses a geom on the arm."""
    toy = _toy_arm(tmp_path)
    ball = toy.model.geom("ball").id
    assert [p.label(toy.model) for p in obstacle_pairs(toy, (ball,))] == ["ball-bar", "ball-upper", "ball-fore"]
    with pytest.raises(InvalidInputError, match="obstacles"):
        obstacle_pairs(toy, (toy.model.geom("fore").id,))


# --- the rows --------------------------------------------------------------------------------------------------

SAFETY_M, DETECT_M, GAIN_M = 0.01, 0.1, 0.002


def _fill_at(rows: DistanceRows, arm: ArmModel, data: mujoco.MjData, q: np.ndarray) -> int:
    data.qpos[arm.qpos_adr] = q
    mujoco.mj_fwdPosition(arm.model, data)
    return rows.fill(data)


def _tight_ccd(arm: ArmModel) -> ArmModel:
    """The arm on a copy of its model whose convex-collision solver converges to 1e-10 (its default: 1e-6)."""
    model = copy.copy(arm.model)
    model.opt.ccd_tolerance = 1e-10
    model.opt.ccd_iterations = 200
    return arm.with_model(model)


def _analytic(model: mujoco.MjModel, pair: CollisionPair) -> bool:
    """Whether MuJoCo measures the pair in closed form: a cylinder meets its convex solver unless with a plane."""
    types = {int(model.geom_type[pair.geom1]), int(model.geom_type[pair.geom2])}
    return int(mujoco.mjtGeom.mjGEOM_CYLINDER) not in types or int(mujoco.mjtGeom.mjGEOM_PLANE) in types


def test_rows_are_the_derivative_of_the_distance_by_finite_differences(arm: ArmModel) -> None:
    """n . (J_b - J_a) column j equals the central difference of mj_geomDistance in joint j, apart and overlapping.

    Central differences with h = 1e-5 rad err by h^2/6 |d'''| (~1e-11 m/rad:
    lever arms of about a metre) plus rounding eps / h (~1e-11 m/rad), so
    pairs MuJoCo measures in closed form (capsules, spheres, planes) must
    agree to 1e-8 m/rad (measured: 3e-11). A cylinder with anything but a
    plane goes through MuJoCo's convex solver, whose distance and witness
    points are only as good as its tolerance: on a model copy converged to
    1e-10 those must agree to 1e-5 m/rad, 1e-5 of the largest entries (about
    1 m/rad), which is all a damper row needs (measured: 7e-9; at the
    default tolerance 1e-6, 6e-7 apart and up to 5e-4 overlapping).
    """
    tight = _tight_ccd(arm)
    pairs = default_pairs(tight)
    rows = DistanceRows(tight, pairs, safety_m=SAFETY_M, detect_m=DETECT_M, gain_m=GAIN_M)
    data = mujoco.MjData(tight.model)
    h = 1e-5
    checked = {"analytic": 0, "convex": 0, "overlapping": 0}
    worst = {"analytic": 0.0, "convex": 0.0}
    for q in _random_q(tight, 120, seed=5):
        _fill_at(rows, tight, data, q)
        active = np.flatnonzero(rows.active)
        steps = np.repeat(q[None], 2 * tight.nq, axis=0)
        steps[0::2] += h * np.eye(tight.nq)
        steps[1::2] -= h * np.eye(tight.nq)
        moved = pair_distances(tight, tuple(pairs[i] for i in active), steps, 10.0)
        slopes = (moved[0::2] - moved[1::2]) / (2 * h)  # (n, active)
        for col, i in enumerate(active):
            kind = "analytic" if _analytic(tight.model, pairs[i]) else "convex"
            worst[kind] = max(worst[kind], float(np.abs(slopes[:, col] - rows.coeffs[i]).max()))
            checked[kind] += 1
            checked["overlapping"] += int(rows.distance[i] < 0)
    assert checked["analytic"] >= 200 and checked["convex"] >= 50 and checked["overlapping"] >= 20
    assert worst["analytic"] < 1e-8
    assert worst["convex"] < 1e-5


def test_acting_rows_hold_the_damper_bound_and_a_unit_normal(arm: ArmModel) -> None:
    """A pair closer than d_i has bound -xi (d - d_s) / (d_i - d_s) and a unit normal along b - a (its sign: d's)."""
    rows = DistanceRows(arm, default_pairs(arm), safety_m=SAFETY_M, detect_m=DETECT_M, gain_m=GAIN_M)
    data = mujoco.MjData(arm.model)
    acting = 0
    for q in _random_q(arm, 100, seed=8):
        count = _fill_at(rows, arm, data, q)
        # Every pair within d_i is measured; those no joint can move (inert) take no slot.
        inert = [i for i in np.flatnonzero(rows.active) if np.abs(rows.coeffs[i]).max() < INERT_ROW]
        assert count == int(rows.active.sum()) - len(inert)
        for i in np.flatnonzero(rows.active):
            d = rows.distance[i]
            assert d < DETECT_M
            assert rows.lower[i] == pytest.approx(-GAIN_M * (d - SAFETY_M) / (DETECT_M - SAFETY_M), rel=1e-12)
            assert np.linalg.norm(rows.normal[i]) == pytest.approx(1.0, abs=1e-12)
            a, b = rows.witness[i, :3], rows.witness[i, 3:]
            np.testing.assert_allclose(b - a, d * rows.normal[i], atol=1e-12)
            acting += 1
    assert acting >= 300


def test_fill_reads_for_every_pair_what_mj_geomDistance_reads(arm: ArmModel, tmp_path: Path) -> None:
    """The pairs a bounding-sphere test skips read d_i, as mj_geomDistance would: distances equal its, bit for bit."""
    toy = _toy_arm(tmp_path)
    for model_arm, pairs, q_all in (
        (arm, default_pairs(arm), _random_q(arm, 300, seed=12)),
        (toy, default_pairs(toy) + obstacle_pairs(toy, (toy.model.geom("ball").id,)), _random_q(toy, 300, seed=12)),
    ):
        for detect_m in (0.05, 0.2):
            rows = DistanceRows(model_arm, pairs, safety_m=SAFETY_M, detect_m=detect_m, gain_m=GAIN_M)
            data = mujoco.MjData(model_arm.model)
            expected = pair_distances(model_arm, pairs, q_all, detect_m)
            for q, reference in zip(q_all, expected, strict=True):
                _fill_at(rows, model_arm, data, q)
                np.testing.assert_array_equal(rows.distance, reference)
                np.testing.assert_array_equal(rows.active, reference < detect_m)
            assert 0 < (expected < detect_m).mean() < 1


def test_rows_beyond_detection_are_zero_with_no_bound_also_after_acting(arm: ArmModel) -> None:
    """Every pair at least d_i apart has an all-zero row, bound -inf, zero normal; a row that acted is cleared."""
    rows = DistanceRows(arm, default_pairs(arm), safety_m=SAFETY_M, detect_m=DETECT_M, gain_m=GAIN_M)
    data = mujoco.MjData(arm.model)
    cleared = 0
    for q in _random_q(arm, 100, seed=9):
        before = rows.active.copy()
        _fill_at(rows, arm, data, q)
        far = ~rows.active
        assert np.all(rows.distance[far] == DETECT_M)
        assert np.all(rows.coeffs[far] == 0.0)
        assert np.all(rows.lower[far] == -np.inf)
        assert np.all(rows.normal[far] == 0.0) and np.all(rows.witness[far] == 0.0)
        cleared += int((before & far).sum())
    assert cleared >= 50
    assert rows.coeffs.shape == (len(rows.pairs), arm.nq)


def test_minima_are_each_kinds_smallest_distance(tmp_path: Path, arm: ArmModel) -> None:
    """Per kind, the minimum is that kind's smallest distance; d_i when all are farther; inf for a kind with none."""
    rows = DistanceRows(arm, default_pairs(arm), safety_m=SAFETY_M, detect_m=DETECT_M, gain_m=GAIN_M)
    data = mujoco.MjData(arm.model)
    kinds = np.array([p.kind for p in rows.pairs])
    assert rows.minima == (np.inf, np.inf, np.inf)
    for q in _random_q(arm, 50, seed=10):
        _fill_at(rows, arm, data, q)
        assert rows.minima.floor_m == rows.distance[kinds == "floor"].min()
        assert rows.minima.self_m == rows.distance[kinds == "self"].min()
        assert rows.minima.obstacle_m == np.inf
    # Straight up, the closest pair (link3-link5) is 59.5 mm apart: beyond a d_i of 30 mm.
    near = DistanceRows(arm, default_pairs(arm), safety_m=SAFETY_M, detect_m=0.03, gain_m=GAIN_M)
    _fill_at(near, arm, data, np.zeros(arm.nq))
    assert near.minima == (0.03, 0.03, np.inf)

    toy = _toy_arm(tmp_path)
    pairs = default_pairs(toy) + obstacle_pairs(toy, (toy.model.geom("ball").id,))
    toy_rows = DistanceRows(toy, pairs, safety_m=SAFETY_M, detect_m=1.0, gain_m=GAIN_M)
    _fill_at(toy_rows, toy, mujoco.MjData(toy.model), np.array([0.2, 0.3, 0.0]))
    assert toy_rows.minima.floor_m == pytest.approx(0.2, abs=1e-12)  # the bar, lifted 0.2 m off the floor
    toy_kinds = np.array([p.kind for p in pairs])
    for kind, value in zip(PAIR_KINDS, toy_rows.minima, strict=True):
        assert value == toy_rows.distance[toy_kinds == kind].min()


def test_touching_geoms_take_the_planes_normal_or_the_centre_line(tmp_path: Path) -> None:
    """At d = 0 (witness points coincide) a floor row uses the plane's normal, another pair its centres' line."""
    toy = _toy_arm(tmp_path)
    floor, ball = toy.model.geom("floor").id, toy.model.geom("ball").id
    bar, fore = toy.model.geom("bar").id, toy.model.geom("fore").id
    pairs = (CollisionPair(floor, bar, "floor"), CollisionPair(ball, fore, "obstacle"))
    rows = DistanceRows(toy, pairs, safety_m=SAFETY_M, detect_m=DETECT_M, gain_m=GAIN_M)
    data = mujoco.MjData(toy.model)
    data.qpos[:] = 0.0  # the bar lies on the floor: distance exactly 0
    mujoco.mj_fwdPosition(toy.model, data)
    # Put the ball touching the forearm's end cap, its centre on the forearm's axis.
    mujoco.mj_kinematics(toy.model, data)
    end = data.site_xpos[toy.tip_site_id] + np.array([0.03 + 0.05, 0.0, 0.0])
    data.geom_xpos[ball] = end
    rows.fill(data)
    assert int(rows.active.sum()) == 2  # both measured (the forearm's row, along x, moves with no joint here)
    # Rounding leaves d and b - a at some 1e-17 m, with no direction: below NORMAL_MIN_M.
    assert abs(rows.distance[0]) < 1e-15
    assert np.linalg.norm(rows.witness[0, 3:] - rows.witness[0, :3]) < NORMAL_MIN_M
    np.testing.assert_array_equal(rows.normal[0], [0.0, 0.0, 1.0])
    np.testing.assert_allclose(rows.coeffs[0], [1.0, 0.0, 0.0], atol=1e-12)  # only the lift raises the bar
    assert rows.lower[0] == pytest.approx(GAIN_M * SAFETY_M / (DETECT_M - SAFETY_M))
    assert abs(rows.distance[1]) < 1e-12
    assert np.linalg.norm(rows.witness[1, 3:] - rows.witness[1, :3]) < NORMAL_MIN_M
    np.testing.assert_allclose(rows.normal[1], [-1.0, 0.0, 0.0], atol=1e-9)  # from the ball to the forearm
    assert rows.unresolved == 0


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"safety_m": -0.01}, "safety_m"),
        ({"safety_m": float("nan")}, "safety_m"),
        ({"detect_m": 0.01}, "detect_m"),
        ({"detect_m": 2.0}, "detect_m"),
        ({"gain_m": 0.0}, "gain_m"),
        ({"gain_m": "fast"}, "gain_m"),
    ],
)
def test_bad_damper_settings_are_refused_by_name(arm: ArmModel, kwargs: dict[str, object], field: str) -> None:
    """d_s < 0, d_i <= d_s or > 1 m, xi <= 0, or a non-number is refused, naming the setting."""
    settings: dict[str, object] = {"safety_m": SAFETY_M, "detect_m": DETECT_M, "gain_m": GAIN_M, **kwargs}
    with pytest.raises(InvalidInputError, match=field):
        DistanceRows(arm, default_pairs(arm), **settings)  # type: ignore[arg-type]


def test_bad_pairs_are_refused_by_name(arm: ArmModel) -> None:
    """A pair of an unknown kind, of one geom twice, of a geom the model lacks, or given twice is refused."""
    with pytest.raises(InvalidInputError, match="kind.*accepted.*floor"):
        CollisionPair(0, 1, "wall")
    with pytest.raises(InvalidInputError, match="geom2"):
        CollisionPair(3, 3, "self")
    with pytest.raises(InvalidInputError, match="geom1"):
        CollisionPair(-1, 3, "self")
    settings = {"safety_m": SAFETY_M, "detect_m": DETECT_M, "gain_m": GAIN_M}
    with pytest.raises(InvalidInputError, match="pairs.*lacks"):
        DistanceRows(arm, (CollisionPair(0, arm.model.ngeom, "floor"),), **settings)
    pair = default_pairs(arm)[0]
    with pytest.raises(InvalidInputError, match="pairs.*twice"):
        DistanceRows(arm, (pair, CollisionPair(pair.geom2, pair.geom1, "floor")), **settings)
    with pytest.raises(InvalidInputError, match="pairs"):
        DistanceRows(arm, ((0, 1),), **settings)  # type: ignore[arg-type]
