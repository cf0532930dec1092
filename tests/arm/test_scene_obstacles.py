"""Obstacles from the arm's own scene: the geoms a user names, or 'all' of them off the arm, kept d_s away."""

from __future__ import annotations

import dataclasses
import json
import math
import pickle
from pathlib import Path

import mujoco
import numpy as np
import pytest

from iiwa_mj.arm.loader import load_arm
from iiwa_mj.arm.model import ArmModel
from iiwa_mj.arm.obstacles import Obstacle
from iiwa_mj.arm.profile import load_profile
from iiwa_mj.arm.spec import BUILTIN_ARM, SCENE_OBSTACLES_ALL, ArmSpec
from iiwa_mj.cli.main import main
from iiwa_mj.control.collision.guard import DEFAULT_SAFETY_M
from iiwa_mj.control.collision.pairs import arm_geoms, floor_geoms, obstacle_pairs, pair_distances, pair_motion
from iiwa_mj.control.collision.rows import DistanceRows
from iiwa_mj.control.collision.separation import run_pairs
from iiwa_mj.errors import InvalidInputError
from iiwa_mj.sim.config import RunConfig
from iiwa_mj.sim.simulate import simulate
from iiwa_mj.sweep.spec import arm_identity

TOLERANCE_M = 0.5e-3
"""No obstacle pair may come closer than d_s minus this (the issue's tolerance)."""

TOY_XML = """
<mujoco model="scene_toy">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast"/>
  <default><joint armature="0.05" damping="0.5"/></default>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1"/>
    <geom name="table" type="box" size="0.1 0.2 0.1" pos="0.45 0 0.1"/>
    <geom name="label" type="sphere" size="0.02" pos="-0.3 0 0.9" contype="0" conaffinity="0"/>
    <body name="base">
      <geom name="base" type="cylinder" size="0.06 0.05" pos="0 0 0.05"/>
      <body name="link1" pos="0 0 0.1">
        <joint name="yaw" axis="0 0 1" range="-3.1 3.1"/>
        <geom name="link1" type="capsule" fromto="0 0 0 0 0 0.15" size="0.04" mass="1"/>
        <body name="link2" pos="0 0 0.2">
          <joint name="shoulder" axis="0 1 0" range="-2 2"/>
          <geom name="link2" type="capsule" fromto="0 0 0 0.3 0 0" size="0.035" mass="1"/>
          <body name="link3" pos="0.3 0 0">
            <joint name="elbow" axis="0 1 0" range="-2.5 2.5"/>
            <geom name="link3" type="capsule" fromto="0 0 0 0.25 0 0" size="0.03" mass="0.5"/>
            <site name="tip" pos="0.25 0 0"/>
            <body name="finger" pos="0.2 0 0.04">
              <geom name="finger" type="box" size="0.01 0.01 0.01" mass="0.01"/>
            </body>
          </body>
        </body>
      </body>
    </body>
    <body name="stand" pos="0.3 0.3 0.3">
      <geom name="post" type="sphere" size="0.05"/>
    </body>
    <body name="drone" mocap="true" pos="-0.6 -0.6 0.8">
      <geom name="drone" type="sphere" size="0.04"/>
    </body>
    <body name="door" pos="-0.45 -0.6 0.31">
      <joint name="door_hinge" axis="0 0 1"/>
      <geom name="door" type="box" size="0.25 0.01 0.3" pos="0.25 0 0" mass="1"/>
    </body>
  </worldbody>
  <actuator>
    <position joint="yaw" kp="200" kv="20"/>
    <position joint="shoulder" kp="200" kv="20"/>
    <position joint="elbow" kp="200" kv="20"/>
  </actuator>
</mujoco>"""
"""A three-hinge arm over a floor with a scene: a table (a box on the world body), a post (a sphere on a static
body declared after the arm), a visual-only label, a finger riding on the arm's last link, a mocap drone and a
door on a hinge of its own. At q = 0 the arm points along +x, its last link 7 cm over the table."""

QDOT_MAX = (1.5, 1.5, 1.5)
TABLE_POST = ("table", "post")


@pytest.fixture(scope="module")
def toy_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("scene") / "scene_toy.xml"
    path.write_text(TOY_XML)
    return path


def _spec(path: Path, scene: object = TABLE_POST) -> ArmSpec:
    return ArmSpec(model=str(path), site="tip", qdot_max=QDOT_MAX, scene_obstacles=scene)  # type: ignore[arg-type]


def _names(arm: ArmModel, geoms: tuple[int, ...]) -> list[str]:
    return [arm.model.geom(g).name for g in geoms]


def _obstacle_distances(arm: ArmModel, q: np.ndarray) -> np.ndarray:
    """Every obstacle pair's distance at each configuration of ``q`` [m], (N, pairs)."""
    return pair_distances(arm, obstacle_pairs(arm, arm.obstacle_geoms), q, 1.0)


# --- which geoms ----------------------------------------------------------------------------------------------


def test_named_scene_obstacles_pair_exactly_those_geoms_with_every_moving_arm_geom(toy_path: Path) -> None:
    """Naming the table and the post makes them the arm's obstacle geoms, each paired with every arm geom a joint
    moves, and nothing else (the floor and self pairs are as without them)."""
    arm = load_arm(_spec(toy_path))
    assert _names(arm, arm.obstacle_geoms) == ["table", "post"]
    moving = [g for g in arm_geoms(arm) if arm.model.geom(g).name != "base"]
    pairs = obstacle_pairs(arm, arm.obstacle_geoms)
    assert [(p.geom1, p.geom2) for p in pairs] == [(o, g) for o in arm.obstacle_geoms for g in moving]
    assert {p.label(arm.model) for p in pairs} == {f"{o}-link{i}" for o in TABLE_POST for i in (1, 2, 3)}
    watched, proven = run_pairs(arm, DEFAULT_SAFETY_M)
    obstacle_kind = {p.label(arm.model) for p in (*watched, *(s.pair for s in proven)) if p.kind == "obstacle"}
    assert obstacle_kind == {p.label(arm.model) for p in pairs}
    bare = load_arm(_spec(toy_path, None))
    assert bare.obstacle_geoms == ()
    assert [p for p in run_pairs(bare, DEFAULT_SAFETY_M)[0] if p.kind != "obstacle"] == [
        p for p in watched if p.kind != "obstacle"
    ]


def test_scene_obstacle_ids_are_read_after_the_loader_adds_its_geoms(toy_path: Path) -> None:
    """With a tool rod (on the last link) and an --obstacle (on the world body) added, the post's id shifts by two;
    the arm's obstacle geoms are the added sphere, then the table and the post, by their ids in the compiled model."""
    raw = mujoco.MjModel.from_xml_path(str(toy_path))
    sphere = Obstacle("sphere", (-0.3, 0.3, 0.6), (0.05,))
    arm = load_arm(_spec(toy_path), tip_offset=(0.05, 0.0, 0.0), obstacles=(sphere,))
    post = arm.obstacle_geoms[2]
    assert post == mujoco.mj_name2id(raw, mujoco.mjtObj.mjOBJ_GEOM, "post") + 2
    assert arm.model.geom(post).name == "post"
    assert _names(arm, arm.obstacle_geoms) == ["iiwa_mj_obstacle_0", "table", "post"]
    np.testing.assert_allclose(arm.model.geom_size[post, 0], 0.05)


def test_all_is_every_colliding_geom_off_the_arm_but_the_floor(toy_path: Path) -> None:
    """'all' takes the table, the post, the drone and the door; not the floor (a fixed plane), the visual-only
    label, the finger riding on the arm, the tool rod, the goal marker or an --obstacle already added."""
    arm = load_arm(
        _spec(toy_path, SCENE_OBSTACLES_ALL), tip_offset=(0.05, 0.0, 0.0), obstacles=[["box", 0, 0, 1, 0.1, 0.1, 0.1]]
    )
    model = arm.model
    assert _names(arm, arm.obstacle_geoms) == ["iiwa_mj_obstacle_0", "table", "post", "drone", "door"]
    on_arm = set(arm_geoms(arm)) | {model.geom("finger").id}
    expected = [
        g
        for g in range(model.ngeom)
        if g not in on_arm
        and g not in floor_geoms(model)
        and (model.geom_contype[g] or model.geom_conaffinity[g])
        and int(model.geom_bodyid[g]) != arm.goal_body_id
    ]
    assert sorted(arm.obstacle_geoms) == expected
    # A visual-only geom is taken when named: the user marked it.
    labelled = load_arm(_spec(toy_path, ("label",)))
    assert _names(labelled, labelled.obstacle_geoms) == ["label"]


@pytest.mark.parametrize(
    ("scene", "detail"),
    [
        (("tabel",), "no geom 'tabel'"),
        (("link3",), "geom 'link3' is on the arm"),
        (("finger",), "geom 'finger' rides on the arm"),
        (("floor",), "geom 'floor' is a fixed plane"),
    ],
)
def test_a_name_that_is_no_scene_geom_is_refused_naming_the_field_and_the_scene(
    toy_path: Path, scene: tuple[str, ...], detail: str
) -> None:
    """A name the model lacks, an arm geom, a geom riding on the arm and the floor are refused when the arm is
    loaded (so by RunConfig, before any work), naming 'scene_obstacles' and listing the scene's geoms."""
    with pytest.raises(InvalidInputError) as info:
        load_arm(_spec(toy_path, scene))
    assert info.value.field == "scene_obstacles"
    assert detail in info.value.detail
    assert "accepted: 'all', or geoms of the scene off the arm: ['table', 'label', 'post', 'drone', 'door']" in (
        info.value.detail
    )
    with pytest.raises(InvalidInputError, match="scene_obstacles"):
        RunConfig(goal=(0.4, 0.0, 0.4), arm=_spec(toy_path, scene))


@pytest.mark.parametrize(
    "scene", ["table", ("all", "table"), ("table", "table"), ("table", ""), (1,), 3, {"table": 1}], ids=repr
)
def test_malformed_scene_obstacles_are_refused_by_the_spec(toy_path: Path, scene: object) -> None:
    """A lone name not in a list, 'all' among names, a name twice, an empty name and non-strings are refused by
    ArmSpec, naming 'scene_obstacles' and the accepted forms."""
    with pytest.raises(InvalidInputError) as info:
        _spec(toy_path, scene)
    assert info.value.field == "scene_obstacles"
    assert "accepted:" in info.value.detail


def test_no_scene_obstacles_and_an_empty_list_are_the_same_arm(toy_path: Path) -> None:
    """None, an empty list and the built-in's 'all' (its scene holds only the floor and the goal) add nothing."""
    assert _spec(toy_path, ()) == _spec(toy_path, None)
    assert load_arm(dataclasses.replace(BUILTIN_ARM, scene_obstacles=SCENE_OBSTACLES_ALL)).obstacle_geoms == ()
    with pytest.raises(InvalidInputError, match="goal_marker' is on the goal marker"):
        load_arm(dataclasses.replace(BUILTIN_ARM, scene_obstacles=("goal_marker",)))


# --- moving obstacles -----------------------------------------------------------------------------------------


def test_obstacles_that_move_are_measured_at_every_fill(toy_path: Path) -> None:
    """The drone (mocap) and the door (its own hinge) have no motion bound, so their pairs are never proven apart
    and the rows measure them at every fill: moved within d_i while the arm stands still, their rows act at once
    with mj_geomDistance's distance, and stop when they move away. The table's pairs keep their bound."""
    arm = load_arm(_spec(toy_path, ("drone", "door", "table")))
    model = arm.model
    pairs = obstacle_pairs(arm, arm.obstacle_geoms)
    reasons = {p.label(model): pair_motion(arm, p).reason for p in pairs}
    assert reasons["drone-link3"] == "a geom on a mocap body"
    assert reasons["door-link3"] == "joint door_hinge is not one of the arm's hinges"
    assert reasons["table-link3"] == ""
    watched = {p.label(model) for p in run_pairs(arm, DEFAULT_SAFETY_M)[0]}
    assert {label for label in reasons if not label.startswith("table")} <= watched

    rows = DistanceRows(arm, pairs, safety_m=DEFAULT_SAFETY_M, detect_m=0.1, gain_m=0.002)
    data = mujoco.MjData(model)
    data.qpos[arm.qpos_adr] = (math.pi - 0.05, 0.0, 0.0)  # the arm along -x, far from everything
    mujoco.mj_fwdPosition(model, data)
    assert rows.fill(data) == 0
    index = {p.label(model): i for i, p in enumerate(pairs)}
    link3, drone = model.geom("link3").id, model.geom("drone").id
    mocap = int(model.body_mocapid[model.body("drone").id])
    door_qpos = int(model.jnt_qposadr[model.joint("door_hinge").id])
    for move, label, geom in (
        (lambda: data.mocap_pos.__setitem__(mocap, data.geom_xpos[link3] + (0.0, 0.0, 0.09)), "drone-link3", drone),
        (lambda: data.qpos.__setitem__(door_qpos, math.pi / 2), "door-link3", model.geom("door").id),
    ):
        move()
        mujoco.mj_fwdPosition(model, data)
        assert rows.fill(data) >= 1
        i = index[label]
        assert rows.active[i]
        assert rows.distance[i] == pytest.approx(mujoco.mj_geomDistance(model, data, geom, link3, 1.0, None), abs=1e-9)
        assert rows.distance[i] < 0.1
    data.mocap_pos[mocap] = (-0.6, -0.6, 0.8)
    data.qpos[door_qpos] = 0.0
    mujoco.mj_fwdPosition(model, data)
    assert rows.fill(data) == 0
    assert not rows.active.any()


# --- in the closed loop ---------------------------------------------------------------------------------------


def test_a_goal_inside_the_table_ends_blocked_with_the_arm_at_the_safety_distance(toy_path: Path) -> None:
    """A goal 3 cm inside the table top: with the table named, the run stalls with its nearest pair at d_s and
    ends 'blocked', no obstacle pair ever nearer than d_s - 0.5 mm; without it the arm presses on the table."""
    goal = (0.45, 0.0, 0.17)
    spec = _spec(toy_path)
    arm = load_arm(spec)
    result = simulate(RunConfig(goal=goal, arm=spec, collisions=True), arm)
    s = result.summary
    assert s.status == "blocked" and not s.converged
    assert DEFAULT_SAFETY_M - TOLERANCE_M <= s.min_distance_obstacle_m <= DEFAULT_SAFETY_M + 1e-3
    assert _obstacle_distances(arm, result.record.q).min() >= DEFAULT_SAFETY_M - TOLERANCE_M
    assert s.distance_relaxed_ticks == 0 and s.min_limit_margin_rad >= 0.0
    bare = simulate(RunConfig(goal=goal, arm=_spec(toy_path, None), collisions=True))
    assert bare.summary.status != "blocked" and bare.summary.min_distance_obstacle_m is None
    assert _obstacle_distances(arm, bare.record.q).min() < DEFAULT_SAFETY_M - TOLERANCE_M


def test_the_arm_goes_round_the_post_to_a_goal_behind_it(toy_path: Path) -> None:
    """The post stands on the tip's way from the start to a goal a quarter turn round: with it named the run
    converges with no obstacle pair nearer than d_s - 0.5 mm; without it the last link runs into the post."""
    goal = (0.0, 0.55, 0.3)
    spec = _spec(toy_path)
    arm = load_arm(spec)
    result = simulate(RunConfig(goal=goal, arm=spec, collisions=True), arm)
    assert result.summary.status == "converged"
    assert result.summary.min_distance_obstacle_m < 0.1  # the post's rows acted
    assert _obstacle_distances(arm, result.record.q).min() >= DEFAULT_SAFETY_M - TOLERANCE_M
    bare = simulate(RunConfig(goal=goal, arm=_spec(toy_path, None), collisions=True))
    assert _obstacle_distances(arm, bare.record.q).min() < 0.0


# --- profiles, saved configs, sweeps, the CLI -----------------------------------------------------------------


def _profile(folder: Path, model: Path, obstacles: str) -> Path:
    path = folder / "toy.toml"
    path.write_text(f'model = "{model}"\nsite = "tip"\nqdot_max = [1.5, 1.5, 1.5]\nobstacles = {obstacles}\n')
    return path


@pytest.mark.parametrize(("text", "value"), [('["table", "post"]', TABLE_POST), ('"all"', SCENE_OBSTACLES_ALL)])
def test_the_profile_key_round_trips_through_dicts_json_and_pickle(
    tmp_path: Path, toy_path: Path, text: str, value: object
) -> None:
    """A profile's obstacles become ArmSpec.scene_obstacles and survive to_dict / from_dict (through JSON, as a
    saved run keeps them), pickling (as a sweep sends specs to its workers) and a RunConfig's round trip."""
    spec = load_profile(_profile(tmp_path, toy_path, text))
    assert spec.scene_obstacles == value
    assert ArmSpec.from_dict(json.loads(json.dumps(spec.to_dict()))) == spec
    assert pickle.loads(pickle.dumps(spec)) == spec
    config = RunConfig(goal=(0.4, 0.0, 0.4), arm=spec)
    assert RunConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config
    assert load_arm(pickle.loads(pickle.dumps(spec))).obstacle_geoms == load_arm(spec).obstacle_geoms


@pytest.mark.parametrize("text", ["3", '"post"', '["nope"]'])
def test_a_bad_profile_key_is_refused_naming_the_profile(tmp_path: Path, toy_path: Path, text: str) -> None:
    """A value that is not a list or 'all', or a name the model lacks, is refused naming 'arm' and the profile."""
    path = _profile(tmp_path, toy_path, text)
    with pytest.raises(InvalidInputError) as info:
        RunConfig(goal=(0.4, 0.0, 0.4), arm=load_profile(path))
    assert info.value.field == "arm" and str(path) in info.value.detail


def test_an_arm_without_scene_obstacles_keeps_its_sweep_identity(toy_path: Path) -> None:
    """The new field left at None changes no sweep id (the built-in's identity is the one it had before the field
    existed); naming scene obstacles makes another arm."""
    assert arm_identity(BUILTIN_ARM) == "3c2b4d83219884c6"
    assert arm_identity(_spec(toy_path)) != arm_identity(_spec(toy_path, None))
    assert arm_identity(_spec(toy_path, SCENE_OBSTACLES_ALL)) != arm_identity(_spec(toy_path))


def test_cli_scene_obstacles_are_kept_apart_and_bad_names_exit_2(
    toy_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`run --scene-obstacles table post` keeps them apart (the rows are on by default) and --no-collisions
    leaves them to the physics; a geom on the arm exits 2 with one line naming --scene-obstacles."""
    model = ["--model", str(toy_path), "--site", "tip", "--qdot-max", "1.5", "1.5", "1.5"]
    args = ["run", "--goal", "0.45", "0", "0.17", "--max-time", "1", "--json", *model]
    assert main([*args, "--scene-obstacles", "table", "post"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["min_distance_obstacle_m"] >= DEFAULT_SAFETY_M - TOLERANCE_M
    assert main([*args, "--scene-obstacles", "table", "post", "--no-collisions"]) == 0
    assert json.loads(capsys.readouterr().out)["min_distance_obstacle_m"] is None
    assert main([*args, "--scene-obstacles", "link2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "error: --scene-obstacles: geom 'link2' is on the arm" in err[0]
