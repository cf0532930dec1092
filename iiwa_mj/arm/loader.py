"""Loading an arm: the built-in iiwa 14, or any MuJoCo arm read from its MJCF, compiled into an ``ArmModel``.

The tool tip is a site added at a chosen offset in the control site's frame,
and the goal a mocap body added to the world; the obstacles of a run are
geoms added to the world body (:mod:`iiwa_mj.arm.obstacles`). Everything else
in the model is left as it is: its actuators are never written by the loop.

:func:`load_arm` and :func:`load_model` check their tip offset and obstacles;
:func:`compile_arm` trusts a checked spec, offset and obstacles (a
``RunConfig``'s) and checks only what the model alone can tell.
"""

from __future__ import annotations

import functools
from pathlib import Path

import mujoco
import numpy as np

from iiwa_mj.arm.chain import chain_joints, position_servo
from iiwa_mj.arm.limits import ArmLimits, arm_joint_limits, chain_reach, model_ranges
from iiwa_mj.arm.model import ArmModel, readonly
from iiwa_mj.arm.obstacles import OBSTACLE_GEOM_PREFIX, Obstacle, add_to_spec, parse_obstacles
from iiwa_mj.arm.scene import scene_obstacle_geoms
from iiwa_mj.arm.spec import (
    ADDED_GOAL_BODY,
    ADDED_TIP_SITE,
    ADDED_TOOL_GEOM,
    BUILTIN_ARM,
    DEFAULT_TIP_OFFSET,
    FLANGE_SITE,
    GOAL_BODY,
    JOINT_NAMES,
    MIN_DRAWN_TOOL_M,
    Q0,
    QDOT_MAX,
    SITE_TIP_OFFSET,
    TIP_SITE,
    TOOL_GEOM,
    WORKSPACE_CAMERA,
    ArmSpec,
    check_tip_offset,
)
from iiwa_mj.errors import InvalidInputError
from iiwa_mj.validation import wrong_count


def models_dir() -> Path:
    """The folder holding iiwa14.xml and scene.xml.

    Installed wheels carry it inside the package (``iiwa_mj/models``); a source
    checkout or editable install has it at the repository root (``models/``).
    """
    package = Path(__file__).resolve().parents[1]
    for candidate in (package / "models", package.parent / "models"):
        if (candidate / "scene.xml").is_file():
            return candidate
    raise FileNotFoundError(f"iiwa_mj models not found next to {package}")


def load_model(
    tip_offset: object = DEFAULT_TIP_OFFSET,
    scene: bool = True,
    obstacles: object = (),
) -> ArmModel:
    """Compiles the built-in iiwa 14 with its tool tip at ``tip_offset`` from the flange.

    Args:
        tip_offset: Tip position in the flange frame [m], 3 numbers, each
            within ``MAX_TIP_OFFSET_M`` of the flange.
        scene: Load ``scene.xml`` (floor, lights, camera, goal) rather than the
            bare arm.
        obstacles: Obstacles to add to the scene, as :func:`load_arm` takes
            them (:func:`parse_obstacles`).

    Returns:
        The compiled model with ids and limits.

    Raises:
        InvalidInputError: If ``tip_offset`` is not 3 finite numbers within
            ``MAX_TIP_OFFSET_M`` of the flange, or the obstacles are malformed.
    """
    return _builtin_arm(BUILTIN_ARM, check_tip_offset(tip_offset), parse_obstacles(obstacles), scene)


def load_arm(spec: ArmSpec = BUILTIN_ARM, tip_offset: object = None, obstacles: object = ()) -> ArmModel:
    """Compiles the arm ``spec`` names, with its tool tip at ``tip_offset`` in the control site's frame.

    Args:
        spec: The arm; the built-in iiwa 14 by default.
        tip_offset: Tip offset [m], 3 numbers within ``MAX_TIP_OFFSET_M``;
            None: ``spec.default_tip_offset()``.
        obstacles: Obstacles to add to the scene: :class:`Obstacle` s, their
            command-line words or dicts (:func:`parse_obstacles`).

    Returns:
        The compiled arm.

    Raises:
        InvalidInputError: If the tip offset or the obstacles are malformed,
            or as :func:`compile_arm`.
    """
    offset = spec.default_tip_offset() if tip_offset is None else check_tip_offset(tip_offset)
    return compile_arm(spec, np.asarray(offset, dtype=float), parse_obstacles(obstacles))


def compile_arm(spec: ArmSpec, tip_offset: np.ndarray, obstacles: tuple[Obstacle, ...] = ()) -> ArmModel:
    """Compiles a checked spec's arm with a checked tip offset and obstacles (:func:`load_arm` checks them first).

    Args:
        spec: The arm.
        tip_offset: Tip offset in the control site's frame [m], (3,), checked
            (``check_tip_offset``, or a ``RunConfig``'s).
        obstacles: Obstacles to add to the scene.

    Returns:
        The compiled arm.

    Raises:
        InvalidInputError: If the model cannot be read or compiled (MuJoCo's
            message kept), the site does not exist (the sites that do are
            listed), a named joint does not exist or does not move the site, a
            joint is not hinge or slide, has no position servo or no range
            (and no software limits), a count does not match the joints, or
            a scene obstacle is not a geom of the scene ('scene_obstacles',
            :func:`scene_obstacle_geoms`). From a profile, the error names
            the profile ('arm').
    """
    if spec.builtin:
        _check_builtin(spec)
        return _with_scene_obstacles(_builtin_arm(spec, tip_offset, obstacles), "the built-in iiwa 14's scene")
    try:
        return _file_arm(spec, tip_offset, obstacles)
    except InvalidInputError as err:
        if spec.profile is None:
            raise
        raise InvalidInputError("arm", f"{spec.profile}: {err}") from err


def _check_builtin(spec: ArmSpec) -> None:
    """What a spec may change of the built-in iiwa: its speed limits, start pose and software limits, 7 each."""
    if spec.site != FLANGE_SITE or (spec.joints is not None and spec.joints != JOINT_NAMES):
        raise InvalidInputError(
            "site",
            f"the built-in iiwa 14 is driven from its flange by joint1..joint7; give --model to choose {spec.site!r}",
        )
    for field, unit in (("qdot_max", "rad/s"), ("q0", "rad")):
        value = getattr(spec, field)
        if value is not None and len(value) != len(JOINT_NAMES):
            raise wrong_count(field, len(JOINT_NAMES), len(value), unit)


def _builtin_arm(spec: ArmSpec, offset: np.ndarray, obstacles: tuple[Obstacle, ...], scene: bool = True) -> ArmModel:
    """The built-in iiwa 14 compiled with its tip at ``offset`` and ``obstacles``, the spec's limits and start."""
    path = models_dir() / ("scene.xml" if scene else "iiwa14.xml")
    mj_spec = mujoco.MjSpec.from_file(str(path))
    flange = mj_spec.site(FLANGE_SITE)
    # The flange frame shares link7's orientation (iiwa14.xml), so the offset
    # in the flange frame adds to the flange position in link7's frame.
    tip_pos = np.asarray(flange.pos, dtype=float) + offset
    mj_spec.site(TIP_SITE).pos = tip_pos
    tool = mj_spec.geom(TOOL_GEOM)
    if np.linalg.norm(offset) >= MIN_DRAWN_TOOL_M:
        tool.fromto = np.concatenate([flange.pos, tip_pos])
    else:
        mj_spec.delete(tool)  # visual only (contype 0, link7 has its own inertial)
    add_to_spec(mj_spec, obstacles)
    model = mj_spec.compile()
    arm = _arm_model(
        model,
        spec,
        offset,
        mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, TIP_SITE),
        mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, FLANGE_SITE),
        [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in JOINT_NAMES],
        QDOT_MAX if spec.qdot_max is None else np.array(spec.qdot_max),
        mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, GOAL_BODY) if scene else -1,
        q_start=Q0 if spec.q0 is None else np.array(spec.q0),
        keyframe=None,
        camera=WORKSPACE_CAMERA if scene else None,
    )
    return _with_obstacles(arm, obstacles)


def _file_arm(spec: ArmSpec, offset: np.ndarray, obstacles: tuple[Obstacle, ...]) -> ArmModel:
    """The arm of a model file: its chain read, the tip, goal and obstacles added, and compiled again."""
    path = _shown(str(spec.model))
    try:
        mj_spec = mujoco.MjSpec.from_file(str(spec.model))
        first = mj_spec.compile()
    except ValueError as err:
        raise InvalidInputError(
            "model", f"{path}: MuJoCo refused it: {_one_line(err)}; accepted: an MJCF file MuJoCo compiles"
        ) from err
    site_id = mujoco.mj_name2id(first, mujoco.mjtObj.mjOBJ_SITE, spec.site)
    if site_id < 0:
        names = [first.site(i).name for i in range(first.nsite) if first.site(i).name]
        raise InvalidInputError("site", f"no site {spec.site!r} in {path}; accepted: one of {names}")
    joint_ids = chain_joints(first, site_id, spec.joints)
    names = [first.joint(j).name for j in joint_ids]
    for field, unit in (("qdot_max", "rad/s"), ("q0", "rad"), ("q_lower", "rad"), ("q_upper", "rad")):
        _check_count(getattr(spec, field), field, names, unit)
    for kind, name in ((mujoco.mjtObj.mjOBJ_SITE, ADDED_TIP_SITE), (mujoco.mjtObj.mjOBJ_BODY, ADDED_GOAL_BODY)):
        if mujoco.mj_name2id(first, kind, name) >= 0:
            raise InvalidInputError("model", f"{path} already has an element named {name!r}, which iiwa_mj adds")
    _add_tip_and_goal(mj_spec, first, site_id, offset)
    add_to_spec(mj_spec, obstacles)
    try:
        model = mj_spec.compile()
    except ValueError as err:
        raise InvalidInputError(
            "model", f"{path}: MuJoCo refused it with the tip and goal added: {_one_line(err)}"
        ) from err

    joint_ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name) for name in names]
    keyframe = 0 if model.nkey > 0 else None
    qpos = model.key_qpos[0] if keyframe is not None else model.qpos0
    q_start = np.array([qpos[model.jnt_qposadr[j]] for j in joint_ids]) if spec.q0 is None else np.array(spec.q0)
    cameras = [model.camera(i).name for i in range(model.ncam)]
    arm = _arm_model(
        model,
        spec,
        offset,
        mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, ADDED_TIP_SITE),
        mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, spec.site),
        joint_ids,
        np.array(spec.qdot_max),  # required of a model file (ArmSpec)
        mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, ADDED_GOAL_BODY),
        q_start=q_start,
        keyframe=keyframe,
        camera=cameras[0] if cameras and cameras[0] else None,
    )
    return _with_scene_obstacles(_with_obstacles(arm, obstacles), path)


def _add_tip_and_goal(mj_spec: mujoco.MjSpec, first: mujoco.MjModel, site_id: int, offset: np.ndarray) -> None:
    """Adds the tip (a site in the control site's body, at the offset in its frame), the tool rod and the goal."""
    body_id = int(first.site_bodyid[site_id])
    site_pos = first.site_pos[site_id].copy()
    site_quat = first.site_quat[site_id].copy()
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, site_quat)
    tip_pos = site_pos + rot.reshape(3, 3) @ offset
    body = mj_spec.body(first.body(body_id).name) if body_id else mj_spec.worldbody
    body.add_site(name=ADDED_TIP_SITE, pos=tip_pos, quat=site_quat, size=[0.004, 0, 0], rgba=[0.1, 0.3, 1, 1])
    if np.linalg.norm(offset) >= MIN_DRAWN_TOOL_M:
        body.add_geom(
            name=ADDED_TOOL_GEOM,
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            fromto=np.concatenate([site_pos, tip_pos]),
            size=[0.006, 0, 0],
            contype=0,
            conaffinity=0,
            density=0.0,
            rgba=[0.15, 0.15, 0.15, 1],
        )
    goal = mj_spec.worldbody.add_body(name=ADDED_GOAL_BODY, mocap=True, pos=[0, 0, 0])
    goal.add_geom(
        type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.0015, 0, 0], rgba=[0.85, 0.1, 0.1, 1], contype=0, conaffinity=0
    )
    goal.add_geom(
        type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.003, 0, 0], rgba=[0.1, 0.8, 0.2, 0.3], contype=0, conaffinity=0
    )


def _arm_model(
    model: mujoco.MjModel,
    spec: ArmSpec,
    offset: np.ndarray,
    tip_site: int,
    control_site: int,
    joint_ids: list[int],
    qdot_max: np.ndarray,
    goal_body: int,
    *,
    q_start: np.ndarray,
    keyframe: int | None,
    camera: str | None,
) -> ArmModel:
    """Reads the servos and limits of ``joint_ids`` (with ``spec``'s software limits) and puts the arm together."""
    servos = [position_servo(model, j) for j in joint_ids]
    ctrl_adr = np.array([s.ctrl for s in servos])
    kp = np.array([s.kp for s in servos])
    kv = np.array([s.kv for s in servos])
    names = tuple(model.joint(j).name for j in joint_ids)
    lower, upper = arm_joint_limits(*model_ranges(model, joint_ids, ctrl_adr), names, spec.q_lower, spec.q_upper)
    shoulder, reach_m = chain_reach(model, joint_ids, tip_site, lower, upper)
    return ArmModel(
        model=model,
        tip_offset=readonly(np.array(offset, dtype=float)),
        tip_site_id=tip_site,
        flange_site_id=control_site,
        qpos_adr=readonly(model.jnt_qposadr[joint_ids].copy()),
        dof_adr=readonly(model.jnt_dofadr[joint_ids].copy()),
        q_lower=readonly(np.array(lower, dtype=float)),
        q_upper=readonly(np.array(upper, dtype=float)),
        qdot_max=readonly(np.array(qdot_max, dtype=float)),
        goal_mocap_id=int(model.body_mocapid[goal_body]) if goal_body >= 0 else -1,
        servo_lag_s=float(np.max(kv / kp)),
        shoulder=shoulder,
        reach_m=reach_m,
        joint_names=names,
        joint_ids=readonly(np.array(joint_ids)),
        ctrl_adr=readonly(ctrl_adr),
        kp=readonly(kp),
        kv=readonly(kv),
        push_body_id=int(model.site_bodyid[control_site]),
        goal_body_id=goal_body,
        q_start=readonly(np.array(q_start, dtype=float)),
        keyframe=keyframe,
        camera=camera,
        spec=spec,
    )


def _with_obstacles(arm: ArmModel, obstacles: tuple[Obstacle, ...]) -> ArmModel:
    """``arm`` knowing the obstacles its model was compiled with, and their geom ids."""
    if not obstacles:
        return arm
    geoms = tuple(
        mujoco.mj_name2id(arm.model, mujoco.mjtObj.mjOBJ_GEOM, f"{OBSTACLE_GEOM_PREFIX}{i}")
        for i in range(len(obstacles))
    )
    return arm.with_obstacles(tuple(obstacles), geoms)


def _with_scene_obstacles(arm: ArmModel, where: str) -> ArmModel:
    """``arm`` with the scene obstacles its spec names joined to its ``obstacle_geoms``."""
    geoms = scene_obstacle_geoms(
        arm.model, arm.tip_site_id, arm.goal_body_id, arm.spec.scene_obstacles, arm.obstacle_geoms, where
    )
    if not geoms:
        return arm
    return arm.with_obstacles(arm.obstacles, arm.obstacle_geoms + geoms)


def _check_count(value: tuple[float, ...] | None, field: str, names: list[str], unit: str) -> None:
    n = len(names)
    if value is not None and len(value) != n:
        raise InvalidInputError(
            field, f"expected {n} numbers (one per arm joint {names}), got {len(value)}; accepted: {n} numbers [{unit}]"
        )


def _one_line(err: Exception) -> str:
    return " ".join(str(err).split())


def _shown(path: str) -> str:
    """A path as errors show it: relative to the working folder when inside it."""
    try:
        return str(Path(path).relative_to(Path.cwd()))
    except ValueError:
        return path


@functools.lru_cache(maxsize=32)
def arm_limits(spec: ArmSpec) -> ArmLimits:
    """The joint names, limits and start pose of ``spec``'s arm, loaded once per spec and cached.

    Args:
        spec: The arm (checked: an ``ArmSpec``).

    Returns:
        Its joints, limits, start pose and reach, without a tool.

    Raises:
        InvalidInputError: As :func:`compile_arm`.
    """
    site = np.array(SITE_TIP_OFFSET)
    arm = _builtin_arm(spec, site, (), scene=False) if spec == BUILTIN_ARM else compile_arm(spec, site)
    return ArmLimits(
        arm.joint_names,
        tuple(arm.q_lower.tolist()),
        tuple(arm.q_upper.tolist()),
        tuple(arm.q_start.tolist()),
        tuple(arm.shoulder.tolist()),
        arm.reach_m,
    )


@functools.lru_cache(maxsize=1)
def _model_ranges() -> tuple[tuple[float, ...], tuple[float, ...]]:
    arm = _builtin_arm(BUILTIN_ARM, np.array(DEFAULT_TIP_OFFSET), (), scene=False)
    return tuple(arm.q_lower.tolist()), tuple(arm.q_upper.tolist())


def model_joint_ranges() -> tuple[np.ndarray, np.ndarray]:
    """The built-in iiwa's joint position ranges [rad], ``(lower, upper)``, (7,) each (Table 1 of the report).

    Read once from ``iiwa14.xml`` and cached: for checking inputs before a model is loaded.
    """
    lower, upper = _model_ranges()
    return np.array(lower), np.array(upper)
