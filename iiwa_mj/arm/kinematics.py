"""Screw-theory kinematics (product of exponentials), and an arm read as such a chain.

The maths is independent of MuJoCo: :func:`screw_chain` alone reads a loaded
arm's joint axes to build the chain, so that tests can check MuJoCo's
Jacobians against an independent computation. Conventions follow Lynch &
Park, *Modern Robotics*: a twist or screw axis is ``[w; v]`` (angular first),
the space Jacobian's rows are ``[Jw; Jv]``, and ``v`` is the velocity of the
body point passing through the space origin. The report's helper functions
(adjointMatrix, screw_axis_to_se3, FK_space, J_space, J_body) map to
:func:`adjoint`, :func:`screw_to_se3`, :func:`fk_space`, :func:`jacobian_space`
and :func:`jacobian_body`.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from iiwa_mj.arm.model import ArmModel


def skew(v: np.ndarray) -> np.ndarray:
    """The 3x3 matrix ``[v]x`` with ``[v]x u = v x u``."""
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def adjoint(T: np.ndarray) -> np.ndarray:
    """The 6x6 adjoint ``Ad_T`` of a homogeneous transform ``T`` (4x4).

    ``Ad_T = [[R, 0], [[p]x R, R]]`` maps twists ``[w; v]`` between frames.
    """
    R, p = T[:3, :3], T[:3, 3]
    ad = np.zeros((6, 6))
    ad[:3, :3] = R
    ad[3:, :3] = skew(p) @ R
    ad[3:, 3:] = R
    return ad


def screw_to_se3(screw: np.ndarray) -> np.ndarray:
    """The 4x4 se(3) matrix ``[S] = [[[w]x, v], [0, 0]]`` of a screw ``[w; v]``."""
    mat = np.zeros((4, 4))
    mat[:3, :3] = skew(screw[:3])
    mat[:3, 3] = screw[3:]
    return mat


def exp_se3(screw: np.ndarray, theta: float) -> np.ndarray:
    """``exp([S] theta)`` for a unit screw axis (``|w| = 1``, or ``w = 0`` and ``|v| = 1``).

    Closed form (Rodrigues for the rotation, Modern Robotics eq. 3.88 for the
    translation), so the result is exact to rounding.
    """
    w, v = screw[:3], screw[3:]
    T = np.eye(4)
    if np.allclose(w, 0.0):
        T[:3, 3] = v * theta
        return T
    W = skew(w)
    W2 = W @ W
    s, c = np.sin(theta), np.cos(theta)
    T[:3, :3] = np.eye(3) + s * W + (1.0 - c) * W2
    T[:3, 3] = (theta * np.eye(3) + (1.0 - c) * W + (theta - s) * W2) @ v
    return T


@dataclasses.dataclass(frozen=True)
class ScrewChain:
    """A serial chain in product-of-exponentials form.

    Attributes:
        home: Pose of the end frame at ``q = 0`` in the space frame, (4, 4).
        screws_space: Joint screw axes in the space frame at ``q = 0``, (n, 6),
            rows ``[w; v]`` with ``v = -w x p`` for a point ``p`` on the axis.
    """

    home: np.ndarray
    screws_space: np.ndarray

    @property
    def screws_body(self) -> np.ndarray:
        """Joint screw axes in the end frame at ``q = 0``, (n, 6)."""
        return (adjoint(np.linalg.inv(self.home)) @ self.screws_space.T).T


def revolute_screw(axis: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Screw axis ``[w; -w x p]`` of a revolute joint about unit ``axis`` through ``point``."""
    w = np.asarray(axis, dtype=float)
    return np.concatenate([w, -np.cross(w, point)])


def fk_space(chain: ScrewChain, q: np.ndarray) -> np.ndarray:
    """End pose ``T = exp([S1] q1) ... exp([Sn] qn) M`` (4x4)."""
    T = np.eye(4)
    for screw, theta in zip(chain.screws_space, q, strict=True):
        T = T @ exp_se3(screw, theta)
    return T @ chain.home


def fk_body(chain: ScrewChain, q: np.ndarray) -> np.ndarray:
    """End pose ``T = M exp([B1] q1) ... exp([Bn] qn)`` (4x4); equals :func:`fk_space`."""
    T = chain.home.copy()
    for screw, theta in zip(chain.screws_body, q, strict=True):
        T = T @ exp_se3(screw, theta)
    return T


def jacobian_space(chain: ScrewChain, q: np.ndarray) -> np.ndarray:
    """Space Jacobian ``J_s`` (6, n): column i is ``Ad(e^[S1]q1 ... e^[S(i-1)]q(i-1)) S_i``."""
    n = len(q)
    jac = np.zeros((6, n))
    T = np.eye(4)
    for i in range(n):
        jac[:, i] = adjoint(T) @ chain.screws_space[i]
        T = T @ exp_se3(chain.screws_space[i], q[i])
    return jac


def jacobian_body(chain: ScrewChain, q: np.ndarray) -> np.ndarray:
    """Body Jacobian ``J_b = Ad(T^-1) J_s`` (6, n), twists in the end frame."""
    T = fk_space(chain, q)
    return adjoint(np.linalg.inv(T)) @ jacobian_space(chain, q)


def point_jacobian(jac_space: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Linear-velocity Jacobian (3, n) of the world point ``point`` fixed to the end link.

    The report's ``alpha x t + eps`` with ``alpha = Jw dq``, ``eps = Jv dq``:
    ``Jp = Jv - [t]x Jw``.
    """
    return jac_space[3:] - skew(point) @ jac_space[:3]


def screw_chain(arm: ArmModel, site_id: int | None = None) -> ScrewChain:
    """The arm as a product-of-exponentials chain, read from the model at q = 0.

    Each joint's world axis and anchor at the zero pose give its space screw
    axis; the home pose is the site's pose at q = 0 (every other joint of the
    model at its qpos0).

    Args:
        arm: The loaded model (hinge joints only).
        site_id: End frame site; the tool tip by default.

    Returns:
        The chain, for the functions above.
    """
    site = arm.tip_site_id if site_id is None else site_id
    data = mujoco.MjData(arm.model)
    data.qpos[arm.qpos_adr] = 0.0
    mujoco.mj_kinematics(arm.model, data)
    screws = np.array([revolute_screw(data.xaxis[j], data.xanchor[j]) for j in arm.joint_ids])
    home = np.eye(4)
    home[:3, :3] = data.site_xmat[site].reshape(3, 3)
    home[:3, 3] = data.site_xpos[site]
    return ScrewChain(home=home, screws_space=screws)


def tip_at(arm: ArmModel, q: object) -> np.ndarray:
    """Where the arm's tool tip is at the joint angles ``q`` [rad] [m], (3,): MuJoCo's forward kinematics.

    The rest of the model is where a run starts it (its keyframe, else ``qpos0``).
    """
    data = mujoco.MjData(arm.model)
    if arm.keyframe is not None:
        mujoco.mj_resetDataKeyframe(arm.model, data, arm.keyframe)
    data.qpos[arm.qpos_adr] = np.asarray(q, dtype=float)
    mujoco.mj_kinematics(arm.model, data)
    return data.site_xpos[arm.tip_site_id].copy()
