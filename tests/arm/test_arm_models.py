"""The arm models of models/arms/ and their profiles, checked with plain MuJoCo and numpy.

Forward kinematics is checked against the published DH tables, computed here in numpy:
standard DH for the UR5e (T_i = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)) and modified (Craig)
DH for the Panda (T_i = Rx(alpha_i) Tx(a_i) Rz(q_i) Tz(d_i), with Franka's row-i values).
In every model the world frame is the DH base frame and the control site's frame is the
DH flange frame, except panda_gripper's tcp = flange * Rz(-pi/4) * Tz(0.1034) (the Franka
Hand's mounting and its default end-effector frame).
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import mujoco
import numpy as np
import pytest

ARMS_DIR = Path(__file__).resolve().parents[2] / "models" / "arms"
ARMS = ("ur5e_like", "panda_like", "panda_gripper", "ur5e_behind_box")
PROFILE_KEYS = {"name", "model", "site", "joints", "qdot_max", "q0", "tip"}

# UR5e, standard DH: rows (d, a, alpha).
UR5E_DH = (
    (0.1625, 0.0, math.pi / 2),
    (0.0, -0.425, 0.0),
    (0.0, -0.3922, 0.0),
    (0.1333, 0.0, math.pi / 2),
    (0.0997, 0.0, -math.pi / 2),
    (0.0996, 0.0, 0.0),
)
# Panda, modified DH: rows (a, d, alpha), then the flange's fixed row.
PANDA_DH = (
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -math.pi / 2),
    (0.0, 0.316, math.pi / 2),
    (0.0825, 0.0, math.pi / 2),
    (-0.0825, 0.384, -math.pi / 2),
    (0.0, 0.0, math.pi / 2),
    (0.088, 0.0, math.pi / 2),
)
PANDA_FLANGE_D = 0.107
# panda_gripper's tcp in the flange frame: the hand is turned by -pi/4 about the flange z,
# the tcp is 0.1034 m along it.
HAND_YAW = -math.pi / 4
TCP_OFFSET = 0.1034

# The box of ur5e_behind_box: free joint first, so the arm's qpos starts at 7, dofs at 6.
BOX_QPOS = (0.8, 0.0, 0.05, 1.0, 0.0, 0.0, 0.0)


def _rot_x(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _rot_z(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _trans(x: float, y: float, z: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def ur5e_flange(q: np.ndarray) -> np.ndarray:
    """The UR5e flange pose in the base frame by standard DH."""
    T = np.eye(4)
    for qi, (d, a, alpha) in zip(q, UR5E_DH, strict=True):
        T = T @ _rot_z(qi) @ _trans(0, 0, d) @ _trans(a, 0, 0) @ _rot_x(alpha)
    return T


def panda_flange(q: np.ndarray) -> np.ndarray:
    """The Panda flange pose in the base frame by modified (Craig) DH."""
    T = np.eye(4)
    for qi, (a, d, alpha) in zip(q, PANDA_DH, strict=True):
        T = T @ _rot_x(alpha) @ _trans(a, 0, 0) @ _rot_z(qi) @ _trans(0, 0, d)
    return T @ _trans(0, 0, PANDA_FLANGE_D)


def panda_tcp(q: np.ndarray) -> np.ndarray:
    """The gripper's tcp: the Panda flange turned by the hand's yaw, then along z."""
    return panda_flange(q) @ _rot_z(HAND_YAW) @ _trans(0, 0, TCP_OFFSET)


REFERENCE_FK = {
    "ur5e_like": ur5e_flange,
    "ur5e_behind_box": ur5e_flange,
    "panda_like": panda_flange,
    "panda_gripper": panda_tcp,
}


def load_profile(arm: str) -> dict:
    with open(ARMS_DIR / f"{arm}.toml", "rb") as fh:
        return tomllib.load(fh)


def load_arm(arm: str) -> tuple[mujoco.MjModel, dict]:
    profile = load_profile(arm)
    model = mujoco.MjModel.from_xml_path(str((ARMS_DIR / profile["model"]).resolve()))
    return model, profile


def joint_ids(model: mujoco.MjModel, profile: dict) -> list[int]:
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name) for name in profile["joints"]]
    assert all(i >= 0 for i in ids), f"missing joints in {profile['joints']}"
    return ids


def arm_actuator_ids(model: mujoco.MjModel, jids: list[int]) -> list[int]:
    """For each arm joint, the one actuator transmitting to it (asserted unique)."""
    out = []
    for j in jids:
        acts = [
            a
            for a in range(model.nu)
            if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT and model.actuator_trnid[a, 0] == j
        ]
        assert len(acts) == 1, f"joint {j} has actuators {acts}"
        out.append(acts[0])
    return out


def site_path_joints(model: mujoco.MjModel, site: int) -> list[int]:
    """The joints on the body path from the world to the site's body, in chain order."""
    joints: list[int] = []
    body = int(model.site_bodyid[site])
    while body != 0:
        start, count = int(model.body_jntadr[body]), int(model.body_jntnum[body])
        joints[:0] = range(start, start + count)
        body = int(model.body_parentid[body])
    return joints


@pytest.fixture(scope="module", params=ARMS)
def arm(request: pytest.FixtureRequest) -> tuple[str, mujoco.MjModel, dict]:
    model, profile = load_arm(request.param)
    return request.param, model, profile


def test_each_arm_model_has_a_profile_of_the_same_stem():
    """models/arms holds the four arm models, each beside a profile of the same stem."""
    stems = {p.stem for p in ARMS_DIR.glob("*.toml")}
    assert set(ARMS) <= stems
    assert all((ARMS_DIR / f"{arm}.xml").is_file() for arm in ARMS)


def test_model_compiles_alone_with_primitive_geometry(arm):
    """Each model compiles alone, with primitive geometry only, no camera, at 1 ms implicitfast."""
    _, model, _ = arm
    assert model.nmesh == 0
    assert model.ngeom > 0
    assert model.opt.timestep == pytest.approx(0.001)
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert model.ncam == 0  # the product frames a model without a camera


def test_profile_has_exactly_the_expected_keys_and_types(arm):
    """Each profile has exactly the seven keys, with the right types and lengths."""
    name, model, profile = arm
    assert set(profile) == PROFILE_KEYS
    assert isinstance(profile["name"], str) and profile["name"]
    assert (ARMS_DIR / profile["model"]).resolve() == (ARMS_DIR / f"{name}.xml").resolve()
    assert (ARMS_DIR / profile["model"]).is_file()
    n = len(profile["joints"])
    assert n in (6, 7)
    assert len(profile["qdot_max"]) == n and all(v > 0 for v in profile["qdot_max"])
    assert len(profile["q0"]) == n
    assert len(profile["tip"]) == 3 and all(isinstance(v, float) for v in profile["tip"])
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, profile["site"]) >= 0


def test_profile_joints_are_the_hinge_chain_to_the_site(arm):
    """The profile's joints are hinges and are exactly the joints from the world to the site, in order."""
    _, model, profile = arm
    jids = joint_ids(model, profile)
    assert all(model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE for j in jids)
    assert all(model.jnt_limited[j] for j in jids)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, profile["site"])
    assert site_path_joints(model, site) == jids


def test_profile_q0_is_inside_the_joint_ranges_and_is_the_home_keyframe(arm):
    """q0 lies strictly inside the joint ranges, and keyframe home holds it in qpos and ctrl."""
    _, model, profile = arm
    jids = joint_ids(model, profile)
    q0 = np.array(profile["q0"])
    lo, hi = model.jnt_range[jids].T
    assert np.all(q0 > lo) and np.all(q0 < hi)
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
    assert key >= 0
    qadr = model.jnt_qposadr[jids]
    np.testing.assert_allclose(model.key_qpos[key, qadr], q0, atol=1e-12)
    acts = arm_actuator_ids(model, jids)
    np.testing.assert_allclose(model.key_ctrl[key, acts], q0, atol=1e-12)


def test_profile_speed_limits_are_the_rated_ones(arm):
    """qdot_max is the rated joint speed: pi rad/s for the UR5e, Franka's figures for the Panda."""
    name, _, profile = arm
    expected = [3.1416] * 6 if name.startswith("ur5e") else [2.175] * 4 + [2.61] * 3
    np.testing.assert_allclose(profile["qdot_max"], expected, atol=1e-4)


@pytest.mark.parametrize("name", ARMS)
def test_site_pose_matches_the_published_dh_table(name):
    """At 50 seeded random configurations the site's pose equals the DH flange (or tcp) pose to 1e-9."""
    model, profile = load_arm(name)
    data = mujoco.MjData(model)
    jids = joint_ids(model, profile)
    qadr = model.jnt_qposadr[jids]
    lo, hi = model.jnt_range[jids].T
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, profile["site"])
    fk = REFERENCE_FK[name]
    rng = np.random.default_rng(20240611)
    for _ in range(50):
        q = rng.uniform(lo, hi)
        mujoco.mj_resetData(model, data)
        data.qpos[qadr] = q
        mujoco.mj_kinematics(model, data)
        T = fk(q)
        np.testing.assert_allclose(data.site_xpos[site], T[:3, 3], rtol=0, atol=1e-9)
        np.testing.assert_allclose(data.site_xmat[site].reshape(3, 3), T[:3, :3], rtol=0, atol=1e-9)


def test_dh_reference_moves_with_the_joints_and_gives_the_known_zero_poses():
    """The DH references move the flange with every joint but the last, and give the known zero poses."""
    for fk, n in ((ur5e_flange, 6), (panda_flange, 7)):
        base = fk(np.full(n, 0.3))[:3, 3]
        for i in range(n - 1):
            q = np.full(n, 0.3)
            q[i] += 0.5
            assert np.linalg.norm(fk(q)[:3, 3] - base) > 1e-3
    # At zero the UR5e stretches out along -x at shoulder height, the Panda stands up with its offsets.
    np.testing.assert_allclose(ur5e_flange(np.zeros(6))[:3, 3], [-0.8172, -0.2329, 0.0628], atol=1e-12)
    np.testing.assert_allclose(panda_flange(np.zeros(7))[:3, 3], [0.088, 0.0, 0.926], atol=1e-12)


def test_behind_box_arm_addresses_start_after_the_free_joint():
    """In ur5e_behind_box the box's free joint comes first: arm qpos at 7..12 and dofs at 6..11."""
    model, profile = load_arm("ur5e_behind_box")
    jids = joint_ids(model, profile)
    assert model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    assert list(model.jnt_qposadr[jids]) == list(range(7, 13))
    assert list(model.jnt_dofadr[jids]) == list(range(6, 12))
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
    np.testing.assert_allclose(model.key_qpos[key, :7], BOX_QPOS)


def test_each_arm_joint_has_one_position_servo(arm):
    """Every arm joint has exactly one gear-1 position servo with kp > 0, kv > 0 and ctrlrange = joint range."""
    _, model, profile = arm
    jids = joint_ids(model, profile)
    acts = arm_actuator_ids(model, jids)
    for j, a in zip(jids, acts, strict=True):
        kp = model.actuator_gainprm[a, 0]
        kv = -model.actuator_biasprm[a, 2]
        assert model.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_FIXED
        assert model.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_AFFINE
        assert kp > 0 and kv > 0
        np.testing.assert_allclose(model.actuator_biasprm[a, :3], [0.0, -kp, -kv])
        assert kv / kp == pytest.approx(0.1)
        np.testing.assert_allclose(model.actuator_gear[a], [1, 0, 0, 0, 0, 0])
        assert model.actuator_ctrllimited[a] and model.actuator_forcelimited[a]
        np.testing.assert_allclose(model.actuator_ctrlrange[a], model.jnt_range[j])
        lo, hi = model.actuator_forcerange[a]
        assert hi > 0 and lo == -hi


def test_servo_torque_limits_are_the_published_ones(arm):
    """The servos' force ranges are the rated torques: UR5e 150/28 N m, Panda 87/12 N m."""
    name, model, profile = arm
    acts = arm_actuator_ids(model, joint_ids(model, profile))
    expected = [150] * 3 + [28] * 3 if name.startswith("ur5e") else [87] * 4 + [12] * 3
    np.testing.assert_allclose(model.actuator_forcerange[acts, 1], expected)


def test_only_the_gripper_model_has_a_non_arm_actuator(arm):
    """panda_gripper has one extra actuator, in the middle of the list, driving no arm joint; the others have none."""
    name, model, profile = arm
    jids = joint_ids(model, profile)
    acts = arm_actuator_ids(model, jids)
    extra = sorted(set(range(model.nu)) - set(acts))
    if name != "panda_gripper":
        assert extra == []
        return
    assert extra == [4]
    gripper = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, "gripper")
    assert gripper == 4
    assert model.actuator_trntype[gripper] == mujoco.mjtTrn.mjTRN_TENDON
    tendon = model.actuator_trnid[gripper, 0]
    first, num = model.tendon_adr[tendon], model.tendon_num[tendon]
    fingers = {int(model.wrap_objid[w]) for w in range(first, first + num)}
    names = {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in fingers}
    assert names == {"finger_left", "finger_right"}
    assert not fingers & set(jids)
    for j in fingers:
        assert model.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE
        np.testing.assert_allclose(model.jnt_range[j], [0.0, 0.04])
    assert model.neq == 1 and model.eq_type[0] == mujoco.mjtEq.mjEQ_JOINT


def _warnings(data: mujoco.MjData) -> list[int]:
    return [int(w.number) for w in data.warning]


def test_servos_hold_the_home_pose_under_gravity(arm):
    """Holding ctrl at keyframe home for 2 s: no warnings, joints within 0.05 rad of command and at rest."""
    _, model, profile = arm
    data = mujoco.MjData(model)
    jids = joint_ids(model, profile)
    acts = arm_actuator_ids(model, jids)
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
    mujoco.mj_resetDataKeyframe(model, data, key)
    ctrl = model.key_ctrl[key].copy()
    for _ in range(2000):
        data.ctrl[:] = ctrl
        mujoco.mj_step(model, data)
    assert _warnings(data) == [0] * len(data.warning)
    q = data.qpos[model.jnt_qposadr[jids]]
    qdot = data.qvel[model.jnt_dofadr[jids]]
    assert np.max(np.abs(q - ctrl[acts])) < 0.05
    assert np.max(np.abs(qdot)) < 1e-3
    assert np.max(np.abs(q - ctrl[acts])) > 0  # gravity does load the servos


def test_first_joint_step_response_settles_without_overshoot(arm):
    """A +0.2 rad step on joint 1 from home settles within 0.01 rad in 1.5 s, overshooting by at most 0.02 rad."""
    _, model, profile = arm
    data = mujoco.MjData(model)
    jids = joint_ids(model, profile)
    acts = arm_actuator_ids(model, jids)
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
    mujoco.mj_resetDataKeyframe(model, data, key)
    ctrl = model.key_ctrl[key].copy()
    target = ctrl[acts[0]] + 0.2
    ctrl[acts[0]] = target
    qadr = model.jnt_qposadr[jids[0]]
    trace = []
    for _ in range(1500):
        data.ctrl[:] = ctrl
        mujoco.mj_step(model, data)
        trace.append(data.qpos[qadr])
    trace = np.array(trace)
    assert _warnings(data) == [0] * len(data.warning)
    assert abs(trace[-1] - target) < 0.01
    assert trace.max() - target <= 0.02
    assert trace[0] < target - 0.15  # it starts from home, not at the target
