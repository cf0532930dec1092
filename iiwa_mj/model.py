"""The iiwa 14 MJCF model: loading it with a chosen tool tip, and its limits."""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

import mujoco
import numpy as np

from iiwa_mj.errors import InvalidInputError
from iiwa_mj.kinematics import ScrewChain, revolute_screw
from iiwa_mj.validation import finite_vector, joint_limits, positive_vector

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

REACH_JOINTS: tuple[str, str, str] = ("joint2", "joint4", "joint6")
"""Shoulder, elbow and wrist: the joints whose anchors split the arm into
segments of fixed length (each next anchor lies on the axis of the joint
between them), so that the tip is never farther from the shoulder than the
sum of the segments and the wrist-to-tip distance."""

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
        shoulder: The shoulder point (joint 2's anchor, on joint 1's axis) in
            the world [m], (3,): it never moves.
        reach_m: Farthest the tip can ever be from the shoulder [m]:
            shoulder-elbow + elbow-wrist + wrist-tip (0.42 + 0.40 + 0.226 m
            with the default tip). A goal farther than this is unreachable.

    Raises:
        InvalidInputError: If the limits are malformed: not ``nq`` finite
            numbers each, a lower limit not below its upper limit, or a speed
            limit not positive.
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
    shoulder: np.ndarray
    reach_m: float

    def __post_init__(self) -> None:
        n = len(self.qpos_adr)
        joint_limits(self.q_lower, self.q_upper, n)
        positive_vector(self.qdot_max, "qdot_max", n, "rad/s")

    def with_limits(self, q_lower: object, q_upper: object) -> ArmModel:
        """This arm with narrower joint position limits (software limits inside the model's ranges).

        Args:
            q_lower: Lower limits [rad], 7 numbers, each at or above the model's.
            q_upper: Upper limits [rad], 7 numbers, each at or below the model's.

        Returns:
            A copy whose ``q_lower`` and ``q_upper`` are the given ones.

        Raises:
            InvalidInputError: If they are malformed, a lower limit is not
                below its upper limit, or either leaves the model's ranges.
        """
        lower, upper = check_limits_within(q_lower, q_upper, self.q_lower, self.q_upper)
        return dataclasses.replace(self, q_lower=_readonly(lower), q_upper=_readonly(upper))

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
    offset = check_tip_offset(tip_offset)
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
        **_reach(model),
    )


def _reach(model: mujoco.MjModel) -> dict[str, object]:
    """The shoulder point and the reach radius (see ``ArmModel``), read at q = 0."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    anchors = [data.xanchor[model.joint(name).id].copy() for name in REACH_JOINTS]
    tip = data.site_xpos[model.site(TIP_SITE).id]
    points = [*anchors, tip]
    reach = sum(float(np.linalg.norm(b - a)) for a, b in zip(points[:-1], points[1:], strict=True))
    return {"shoulder": _readonly(anchors[0]), "reach_m": reach}


@functools.lru_cache(maxsize=1)
def _model_ranges() -> tuple[tuple[float, ...], tuple[float, ...]]:
    arm = load_model(scene=False)
    return tuple(arm.q_lower.tolist()), tuple(arm.q_upper.tolist())


def model_joint_ranges() -> tuple[np.ndarray, np.ndarray]:
    """The model's joint position ranges [rad], ``(lower, upper)``, (7,) each (Table 1 of the report).

    Read once from ``iiwa14.xml`` and cached: for checking inputs before a model is loaded.
    """
    lower, upper = _model_ranges()
    return np.array(lower), np.array(upper)


def check_limits_within(
    q_lower: object, q_upper: object, model_lower: np.ndarray, model_upper: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Custom joint limits, checked well formed and inside the model's ranges.

    Args:
        q_lower: Lower limits [rad], 7 numbers.
        q_upper: Upper limits [rad], 7 numbers.
        model_lower: The model's lower limits [rad], (7,).
        model_upper: The model's upper limits [rad], (7,).

    Returns:
        ``(lower, upper)`` as new float arrays.

    Raises:
        InvalidInputError: Naming 'q_lower' or 'q_upper' and the accepted range.
    """
    n = len(model_lower)
    lower, upper = joint_limits(q_lower, q_upper, n)
    for field, values, outside in (
        ("q_lower", lower, lower < model_lower - 1e-12),
        ("q_upper", upper, upper > model_upper + 1e-12),
    ):
        if outside.any():
            i = int(np.flatnonzero(outside)[0])
            raise InvalidInputError(
                field,
                f"joint{i + 1}: {values[i]:.6g} rad is outside the model's range; accepted: "
                f"[{model_lower[i]:.6g}, {model_upper[i]:.6g}] rad (custom limits may only narrow it)",
            )
    return lower, upper


def check_tip_offset(tip_offset: object) -> np.ndarray:
    """The tool tip offset, checked: 3 finite numbers [m] within ``MAX_TIP_OFFSET_M`` of the flange.

    Returns:
        The offset as a new float array, (3,).

    Raises:
        InvalidInputError: Naming 'tip_offset' and the accepted length.
    """
    offset = finite_vector(tip_offset, "tip_offset", 3, "m")
    length = float(np.linalg.norm(offset))
    if length > MAX_TIP_OFFSET_M:
        raise InvalidInputError(
            "tip_offset",
            f"the tool is {length:.3f} m long; accepted: 3 numbers [m] at most {MAX_TIP_OFFSET_M} m from the flange",
        )
    return offset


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
