"""The MJCF model against the iiwa 14's published numbers."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from iiwa_mj.arm.loader import load_model, models_dir
from iiwa_mj.arm.model import ArmModel
from iiwa_mj.arm.spec import JOINT_NAMES, Q0, QDOT_MAX
from iiwa_mj.errors import InvalidInputError

TABLE1_RANGE_DEG = np.array([170, 120, 170, 120, 170, 120, 175], dtype=float)
TABLE2_SPEED_DEG_S = np.array([85, 85, 100, 75, 130, 135, 135], dtype=float)
TORQUE_LIMITS_NM = np.array([320, 320, 176, 176, 110, 40, 40], dtype=float)
LINK_MASSES_KG = {
    "base": 5.0,
    "link1": 5.76,
    "link2": 6.35,
    "link3": 3.5,
    "link4": 3.5,
    "link5": 3.5,
    "link6": 1.8,
    "link7": 1.2,
}


def _site_pose(arm: ArmModel, q: np.ndarray, site: int) -> tuple[np.ndarray, np.ndarray]:
    data = mujoco.MjData(arm.model)
    data.qpos[arm.qpos_adr] = q
    mujoco.mj_kinematics(arm.model, data)
    return data.site_xpos[site].copy(), data.site_xmat[site].reshape(3, 3).copy()


def test_flange_at_zero_pose_is_straight_up_with_identity_rotation(arm: ArmModel) -> None:
    """At q = 0 the flange is at (0, 0, 1.306) with the world's orientation."""
    pos, rot = _site_pose(arm, np.zeros(7), arm.flange_site_id)
    np.testing.assert_allclose(pos, [0.0, 0.0, 1.306], atol=1e-12)
    np.testing.assert_allclose(rot, np.eye(3), atol=1e-12)


def test_tip_at_q0_is_where_the_report_puts_it(arm: ArmModel) -> None:
    """At q0 the default tip is at (-0.4, 0, 0.554) and the tool points straight down."""
    pos, rot = _site_pose(arm, Q0, arm.tip_site_id)
    np.testing.assert_allclose(pos, [-0.4, 0.0, 0.554], atol=1e-12)
    np.testing.assert_allclose(rot, np.diag([-1.0, 1.0, -1.0]), atol=1e-12)


def test_joint_ranges_equal_table_1(arm: ArmModel) -> None:
    """Joint ranges are +-Table 1 (degrees) to 1e-5 rad, in model order joint1..joint7."""
    expected = np.deg2rad(TABLE1_RANGE_DEG)
    np.testing.assert_allclose(arm.q_upper, expected, atol=1e-5)
    np.testing.assert_allclose(arm.q_lower, -expected, atol=1e-5)
    names = [mujoco.mj_id2name(arm.model, mujoco.mjtObj.mjOBJ_JOINT, i) for i in range(arm.model.njnt)]
    assert names == list(JOINT_NAMES)


def test_speed_limits_equal_table_2() -> None:
    """The joint speed limits are Table 2 converted to rad/s."""
    np.testing.assert_allclose(QDOT_MAX, np.deg2rad(TABLE2_SPEED_DEG_S), rtol=1e-15)


def test_actuators_are_position_servos_with_rated_torque_limits(arm: ArmModel) -> None:
    """Each joint has a position actuator kp 2000, kv 200, force-limited to its rated torque."""
    m = arm.model
    assert m.nu == 7
    for i in range(7):
        assert m.actuator_trnid[i, 0] == i
        assert m.actuator_gainprm[i, 0] == pytest.approx(2000.0)
        np.testing.assert_allclose(m.actuator_biasprm[i, :3], [0.0, -2000.0, -200.0])
        assert m.actuator_forcelimited[i]
        np.testing.assert_allclose(m.actuator_forcerange[i], [-TORQUE_LIMITS_NM[i], TORQUE_LIMITS_NM[i]])
        np.testing.assert_allclose(m.actuator_ctrlrange[i], m.jnt_range[i])


def test_link_masses_match_the_facts(arm: ArmModel) -> None:
    """Every body carries the mass of the published inertials."""
    for name, mass in LINK_MASSES_KG.items():
        assert arm.model.body(name).mass[0] == pytest.approx(mass)


def test_tip_offset_is_set_at_load_time(arm: ArmModel) -> None:
    """A user tip offset puts the tip at flange + R_flange offset, and the tool rod ends there."""
    offset = np.array([0.03, -0.02, 0.2])
    custom = load_model(tip_offset=offset)
    rng = np.random.default_rng(3)
    q = rng.uniform(custom.q_lower, custom.q_upper)
    flange, rot = _site_pose(custom, q, custom.flange_site_id)
    tip, _ = _site_pose(custom, q, custom.tip_site_id)
    np.testing.assert_allclose(tip, flange + rot @ offset, atol=1e-12)
    tool = custom.model.geom("tool")
    np.testing.assert_allclose(
        custom.model.site_pos[custom.tip_site_id], custom.model.site_pos[custom.flange_site_id] + offset, atol=1e-12
    )
    assert tool.size[1] * 2 == pytest.approx(np.linalg.norm(offset), rel=1e-9)


@pytest.mark.parametrize("bad", [(0.0, 0.0), (0.0, 0.0, float("nan")), (0.0, 0.0, 0.9), "abc"])
def test_bad_tip_offset_names_the_field(bad: object) -> None:
    """A tip offset of the wrong length, non-finite, too long or not numbers is refused by name."""
    with pytest.raises(InvalidInputError, match="tip_offset"):
        load_model(tip_offset=bad)


def test_scene_has_floor_camera_goal_marker_and_3mm_sphere(arm: ArmModel) -> None:
    """The scene adds a floor, a camera, a mocap goal and a see-through 3 mm sphere that never collides."""
    m = arm.model
    assert m.geom("floor").type == mujoco.mjtGeom.mjGEOM_PLANE
    assert m.ncam >= 1 and m.camera("workspace") is not None
    assert arm.goal_mocap_id >= 0
    sphere = m.geom("goal_sphere")
    assert sphere.size[0] == pytest.approx(0.003)
    assert 0.0 < sphere.rgba[3] < 1.0
    for name in ("goal_sphere", "goal_marker"):
        assert m.geom(name).contype == 0 and m.geom(name).conaffinity == 0
        assert m.body(int(m.geom(name).bodyid[0])).mocapid[0] == arm.goal_mocap_id


def test_scene_is_plain_mjcf() -> None:
    """scene.xml compiles straight from the file, as mujoco.viewer --mjcf would load it."""
    model = mujoco.MjModel.from_xml_path(str(models_dir() / "scene.xml"))
    assert model.njnt == 7 and model.nmocap == 1
