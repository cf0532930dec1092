"""The iiwa 14 MJCF model: loading it with a chosen tool tip, and its limits."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import mujoco
import numpy as np

from iiwa_mj.errors import InvalidInputError
from iiwa_mj.kinematics import ScrewChain, revolute_screw
from iiwa_mj.validation import finite_vector

JOINT_NAMES: tuple[str, ...] = tuple(f"joint{i}" for i in range(1, 8))
"""The arm's hinge joints, base to flange."""

# Report Table 2 / KUKA data sheet, converted from deg/s. MJCF has no joint
# speed attribute, so the table lives here, next to the loader.
QDOT_MAX: np.ndarray = np.deg2rad([85.0, 85.0, 100.0, 75.0, 130.0, 135.0, 135.0])
"""Rated joint speed limits [rad/s], shape (7,)."""
QDOT_MAX.setflags(write=False)

Q0: np.ndarray = np.array([0.0, 0.0, 0.0, np.pi / 2, 0.0, -np.pi / 2, 0.0])
"""The report's start pose [rad], shape (7,)."""
Q0.setflags(write=False)

DEFAULT_TIP_OFFSET: tuple[float, float, float] = (0.0, 0.0, 0.1)
"""Tool tip offset from the flange, in the flange frame [m]."""

MAX_TIP_OFFSET_M = 0.5
"""Largest accepted tool length [m]: beyond this the 'tool' outweighs the arm."""

FLANGE_SITE = "flange"
TIP_SITE = "tool_tip"
GOAL_BODY = "goal"


def models_dir() -> Path:
    """The folder holding iiwa14.xml and scene.xml.

    Installed wheels carry it inside the package (``iiwa_mj/models``); a source
    checkout or editable install has it at the repository root (``models/``).
    """
    here = Path(__file__).resolve().parent
    for candidate in (here / "models", here.parent / "models"):
        if (candidate / "scene.xml").is_file():
            return candidate
    raise FileNotFoundError(f"iiwa_mj models not found next to {here}")


@dataclasses.dataclass(frozen=True)
class ArmModel:
    """A compiled scene plus the ids and limits the controller needs.

    Attributes:
        model: The compiled MuJoCo model (arm, floor, goal marker).
        tip_offset: Tool tip offset from the flange, flange frame [m], (3,).
        tip_site_id: Site id of the tool tip.
        flange_site_id: Site id of the flange.
        qpos_adr: qpos addresses of joint1..joint7, (7,).
        dof_adr: dof addresses of joint1..joint7, (7,).
        q_lower: Joint position lower limits [rad], (7,).
        q_upper: Joint position upper limits [rad], (7,).
        qdot_max: Joint speed limits [rad/s], (7,).
        goal_mocap_id: Mocap index of the goal marker body.
        servo_lag_s: Time constant of the position servos, ``kv / kp`` [s]:
            how long a joint takes to close most of a step in its command
            when its inertia is small against ``kv``.
    """

    model: mujoco.MjModel
    tip_offset: np.ndarray
    tip_site_id: int
    flange_site_id: int
    qpos_adr: np.ndarray
    dof_adr: np.ndarray
    q_lower: np.ndarray
    q_upper: np.ndarray
    qdot_max: np.ndarray
    goal_mocap_id: int
    servo_lag_s: float

    @property
    def nq(self) -> int:
        """Number of arm joints (7)."""
        return len(self.qpos_adr)


def load_model(
    tip_offset: object = DEFAULT_TIP_OFFSET,
    scene: bool = True,
) -> ArmModel:
    """Compiles the iiwa 14 with its tool tip at ``tip_offset`` from the flange.

    Args:
        tip_offset: Tip position in the flange frame [m], 3 numbers, each
            within ``MAX_TIP_OFFSET_M`` of the flange.
        scene: Load ``scene.xml`` (floor, lights, camera, goal) rather than the
            bare arm.

    Returns:
        The compiled model with ids and limits.

    Raises:
        InvalidInputError: If ``tip_offset`` is not 3 finite numbers within
            ``MAX_TIP_OFFSET_M`` of the flange.
    """
    offset = finite_vector(tip_offset, "tip_offset", 3)
    if np.linalg.norm(offset) > MAX_TIP_OFFSET_M:
        raise InvalidInputError(
            "tip_offset",
            f"|offset| = {np.linalg.norm(offset):.3f} m; accepted: at most {MAX_TIP_OFFSET_M} m",
        )
    path = models_dir() / ("scene.xml" if scene else "iiwa14.xml")
    spec = mujoco.MjSpec.from_file(str(path))
    flange = spec.site(FLANGE_SITE)
    # The flange frame shares link7's orientation (iiwa14.xml), so the offset
    # in the flange frame adds to the flange position in link7's frame.
    tip_pos = np.asarray(flange.pos, dtype=float) + offset
    spec.site(TIP_SITE).pos = tip_pos
    tool = spec.geom("tool")
    tool.fromto = np.concatenate([flange.pos, tip_pos])
    model = spec.compile()

    joint_ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in JOINT_NAMES]
    ranges = model.jnt_range[joint_ids]
    goal_mocap = -1
    if scene:
        goal_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, GOAL_BODY)
        goal_mocap = int(model.body_mocapid[goal_body])
    return ArmModel(
        model=model,
        tip_offset=_readonly(offset),
        tip_site_id=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, TIP_SITE),
        flange_site_id=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, FLANGE_SITE),
        qpos_adr=_readonly(model.jnt_qposadr[joint_ids].copy()),
        dof_adr=_readonly(model.jnt_dofadr[joint_ids].copy()),
        q_lower=_readonly(ranges[:, 0].copy()),
        q_upper=_readonly(ranges[:, 1].copy()),
        qdot_max=QDOT_MAX,
        goal_mocap_id=goal_mocap,
        # Position actuators: biasprm = (0, -kp, -kv).
        servo_lag_s=float(np.max(model.actuator_biasprm[:, 2] / model.actuator_biasprm[:, 1])),
    )


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr.setflags(write=False)
    return arr


def screw_chain(arm: ArmModel, site_id: int | None = None) -> ScrewChain:
    """The arm as a product-of-exponentials chain, read from the model at q = 0.

    Each joint's world axis and anchor at the zero pose give its space screw
    axis; the home pose is the site's pose at q = 0.

    Args:
        arm: The loaded model.
        site_id: End frame site; the tool tip by default.

    Returns:
        The chain, for :mod:`iiwa_mj.kinematics`.
    """
    site = arm.tip_site_id if site_id is None else site_id
    data = mujoco.MjData(arm.model)
    data.qpos[:] = 0.0
    mujoco.mj_kinematics(arm.model, data)
    joint_ids = [mujoco.mj_name2id(arm.model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in JOINT_NAMES]
    screws = np.array([revolute_screw(data.xaxis[j], data.xanchor[j]) for j in joint_ids])
    home = np.eye(4)
    home[:3, :3] = data.site_xmat[site].reshape(3, 3)
    home[:3, 3] = data.site_xpos[site]
    return ScrewChain(home=home, screws_space=screws)
