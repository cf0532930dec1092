"""Screw-theory kinematics against MuJoCo, against each other and against finite differences."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import scipy.linalg

from iiwa_mj.arm import kinematics as kin
from iiwa_mj.arm.kinematics import screw_chain
from iiwa_mj.arm.loader import load_arm, load_model
from iiwa_mj.arm.model import ArmModel
from iiwa_mj.arm.profile import load_profile
from tests.arms import ARM_PROFILES

N_CONFIGS = 40


def _configs(arm: ArmModel, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(arm.q_lower, arm.q_upper, size=(N_CONFIGS, arm.nq))


def _mujoco_site(arm: ArmModel, q: np.ndarray, site: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Site pose (4x4) and MuJoCo's site Jacobians (jacp, jacr) at q."""
    data = mujoco.MjData(arm.model)
    data.qpos[arm.qpos_adr] = q
    mujoco.mj_kinematics(arm.model, data)
    mujoco.mj_comPos(arm.model, data)
    T = np.eye(4)
    T[:3, :3] = data.site_xmat[site].reshape(3, 3)
    T[:3, 3] = data.site_xpos[site]
    jacp = np.zeros((3, arm.model.nv))
    jacr = np.zeros((3, arm.model.nv))
    mujoco.mj_jacSite(arm.model, data, jacp, jacr, site)
    return T, jacp[:, arm.dof_adr], jacr[:, arm.dof_adr]


@pytest.fixture(
    scope="module",
    params=[(0.0, 0.0, 0.1), (0.04, -0.03, 0.17), *ARM_PROFILES],
    ids=["default-tip", "offset-tip", *(p.stem for p in ARM_PROFILES)],
)
def arm_tip(request: pytest.FixtureRequest) -> ArmModel:
    """The iiwa with two tips, and every test arm (its tip offset in its site's frame) read from its MJCF."""
    if isinstance(request.param, tuple):
        return load_model(tip_offset=request.param)
    return load_arm(load_profile(request.param), (0.03, -0.02, 0.12))


def test_poe_pose_equals_mujoco_site_pose(arm_tip: ArmModel) -> None:
    """Space and body product-of-exponentials FK equal MuJoCo's tip pose to 1e-9."""
    chain = screw_chain(arm_tip)
    for q in _configs(arm_tip, 1):
        T_mj, _, _ = _mujoco_site(arm_tip, q, arm_tip.tip_site_id)
        np.testing.assert_allclose(kin.fk_space(chain, q), T_mj, atol=1e-9)
        np.testing.assert_allclose(kin.fk_body(chain, q), T_mj, atol=1e-9)


def test_mujoco_site_jacobian_is_jv_minus_t_cross_jw(arm_tip: ArmModel) -> None:
    """MuJoCo's Jp equals Jv - [t]x Jw of the screw-theory space Jacobian; its Jr equals Jw."""
    chain = screw_chain(arm_tip)
    for q in _configs(arm_tip, 2):
        T, jacp, jacr = _mujoco_site(arm_tip, q, arm_tip.tip_site_id)
        js = kin.jacobian_space(chain, q)
        np.testing.assert_allclose(jacp, js[3:] - kin.skew(T[:3, 3]) @ js[:3], atol=1e-9)
        np.testing.assert_allclose(kin.point_jacobian(js, T[:3, 3]), jacp, atol=1e-9)
        np.testing.assert_allclose(jacr, js[:3], atol=1e-9)


def _jacobian_body_from_body_screws(chain: kin.ScrewChain, q: np.ndarray) -> np.ndarray:
    """Modern Robotics' JacobianBody: columns from the body screws, right to left."""
    screws = chain.screws_body
    n = len(q)
    jac = np.zeros((6, n))
    T = np.eye(4)
    for i in range(n - 1, -1, -1):
        jac[:, i] = kin.adjoint(T) @ screws[i]
        T = T @ kin.exp_se3(screws[i], -q[i])
    return jac


def test_body_jacobian_is_adjoint_of_space_jacobian(arm_tip: ArmModel) -> None:
    """J_b = Ad(T^-1) J_s equals the body-screw construction and MuJoCo's Jacobians in the tip frame."""
    chain = screw_chain(arm_tip)
    for q in _configs(arm_tip, 3):
        jb = kin.jacobian_body(chain, q)
        np.testing.assert_allclose(jb, _jacobian_body_from_body_screws(chain, q), atol=1e-9)
        T, jacp, jacr = _mujoco_site(arm_tip, q, arm_tip.tip_site_id)
        R = T[:3, :3]
        np.testing.assert_allclose(jb[:3], R.T @ jacr, atol=1e-9)
        np.testing.assert_allclose(jb[3:], R.T @ jacp, atol=1e-9)


def test_jacobians_agree_with_finite_differences(arm_tip: ArmModel) -> None:
    """Central differences of the tip position and rotation match Jp and Jr (MuJoCo and PoE)."""
    chain = screw_chain(arm_tip)
    h = 1e-6
    for q in _configs(arm_tip, 4)[:15]:
        _, jacp, jacr = _mujoco_site(arm_tip, q, arm_tip.tip_site_id)
        n = arm_tip.nq
        fd_p = np.zeros((3, n))
        fd_w = np.zeros((3, n))
        for i in range(n):
            dq = np.zeros(n)
            dq[i] = h
            T_plus, T_minus = kin.fk_space(chain, q + dq), kin.fk_space(chain, q - dq)
            fd_p[:, i] = (T_plus[:3, 3] - T_minus[:3, 3]) / (2 * h)
            # Spatial angular velocity: vee(log(R+ R-^T)) / 2h.
            w_hat = scipy.linalg.logm(T_plus[:3, :3] @ T_minus[:3, :3].T).real
            fd_w[:, i] = np.array([w_hat[2, 1], w_hat[0, 2], w_hat[1, 0]]) / (2 * h)
        np.testing.assert_allclose(jacp, fd_p, atol=1e-7)
        np.testing.assert_allclose(jacr, fd_w, atol=1e-7)


def test_exp_se3_equals_matrix_exponential() -> None:
    """The closed-form exponential equals scipy's expm of [S] theta, rotations and translations."""
    rng = np.random.default_rng(5)
    for _ in range(20):
        w = rng.normal(size=3)
        w /= np.linalg.norm(w)
        screw = kin.revolute_screw(w, rng.normal(size=3))
        theta = rng.uniform(-3, 3)
        np.testing.assert_allclose(
            kin.exp_se3(screw, theta), scipy.linalg.expm(kin.screw_to_se3(screw) * theta), atol=1e-12
        )
    v = np.array([0.0, 0.6, 0.8])
    prismatic = np.concatenate([np.zeros(3), v])
    np.testing.assert_allclose(
        kin.exp_se3(prismatic, 0.5), scipy.linalg.expm(kin.screw_to_se3(prismatic) * 0.5), atol=1e-12
    )


def test_adjoint_is_a_homomorphism_and_inverts() -> None:
    """Ad(T1 T2) = Ad(T1) Ad(T2) and Ad(T^-1) = Ad(T)^-1, and Ad maps twists as T [V] T^-1."""
    rng = np.random.default_rng(6)
    for _ in range(10):
        T1 = kin.exp_se3(kin.revolute_screw(_unit(rng), rng.normal(size=3)), rng.normal())
        T2 = kin.exp_se3(kin.revolute_screw(_unit(rng), rng.normal(size=3)), rng.normal())
        np.testing.assert_allclose(kin.adjoint(T1 @ T2), kin.adjoint(T1) @ kin.adjoint(T2), atol=1e-12)
        np.testing.assert_allclose(kin.adjoint(np.linalg.inv(T1)), np.linalg.inv(kin.adjoint(T1)), atol=1e-12)
        twist = rng.normal(size=6)
        np.testing.assert_allclose(
            kin.screw_to_se3(kin.adjoint(T1) @ twist), T1 @ kin.screw_to_se3(twist) @ np.linalg.inv(T1), atol=1e-12
        )


def test_skew_is_the_cross_product() -> None:
    """[v]x u equals v x u."""
    rng = np.random.default_rng(7)
    v, u = rng.normal(size=3), rng.normal(size=3)
    np.testing.assert_allclose(kin.skew(v) @ u, np.cross(v, u), atol=1e-15)


def test_screw_axes_of_the_zero_pose(arm: ArmModel) -> None:
    """At q = 0, joints 2 and 6 turn about world +y, joint 4 about -y, the others about +z."""
    w = screw_chain(arm).screws_space[:, :3]
    np.testing.assert_allclose(
        w, [[0, 0, 1], [0, 1, 0], [0, 0, 1], [0, -1, 0], [0, 0, 1], [0, 1, 0], [0, 0, 1]], atol=1e-12
    )


def _unit(rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)
