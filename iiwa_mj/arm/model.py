"""The arm model: any MuJoCo arm read from its MJCF and a control site, the iiwa 14 built in.

An arm is the 1-DoF joints (hinge or slide) on the path from the world to the
control site's body, in chain order, or the ones named explicitly. For each
the loader reads its range, its position servo (a ``position`` actuator, or a
``general`` one whose gain and bias make it one, transmitting to that joint),
and that servo's ctrl index, ``kp`` and ``kv``. The tool tip is a site added at
a chosen offset in the control site's frame, and the goal a mocap body added
to the world. Everything else in the model (a gripper, a free object, a second
arm) is left as it is: its actuators are never written by the loop.

MJCF has no joint speed limits, so they are an input for every model but the
built-in one (report Table 2 for the iiwa 14).
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import logging
import math
from pathlib import Path

import mujoco
import numpy as np

from iiwa_mj.arm.kinematics import ScrewChain, revolute_screw
from iiwa_mj.arm.obstacles import OBSTACLE_GEOM_PREFIX, Obstacle, add_to_spec, parse_obstacles
from iiwa_mj.errors import InvalidInputError
from iiwa_mj.validation import finite_vector, joint_limits, positive_vector

logger = logging.getLogger(__name__)

JOINT_NAMES: tuple[str, ...] = tuple(f"joint{i}" for i in range(1, 8))
"""The iiwa 14's hinge joints, base to flange."""

# Report Table 2 / KUKA data sheet, converted from deg/s. MJCF has no joint
# speed attribute, so the table lives here, next to the loader.
QDOT_MAX: np.ndarray = np.deg2rad([85.0, 85.0, 100.0, 75.0, 130.0, 135.0, 135.0])
"""The iiwa 14's rated joint speed limits [rad/s], shape (7,)."""
QDOT_MAX.setflags(write=False)

Q0: np.ndarray = np.array([0.0, 0.0, 0.0, np.pi / 2, 0.0, -np.pi / 2, 0.0])
"""The report's start pose [rad], shape (7,)."""
Q0.setflags(write=False)

DEFAULT_TIP_OFFSET: tuple[float, float, float] = (0.0, 0.0, 0.1)
"""The iiwa 14's tool tip offset from the flange, in the flange frame [m]."""

SITE_TIP_OFFSET: tuple[float, float, float] = (0.0, 0.0, 0.0)
"""The tip offset of a model given by file: the control site itself."""

MIN_JOINT_SPEED = 1e-4
"""Smallest accepted joint speed limit [rad/s, or m/s for a slide]: 0.006 deg/s; below it a step rounds away."""
MAX_JOINT_SPEED = 100.0
"""Largest accepted joint speed limit [rad/s, or m/s for a slide]: fifteen turns a second, far past any arm's."""

MAX_TIP_OFFSET_M = 0.5
"""Largest accepted tool length [m]: beyond this the 'tool' outweighs the arm."""

MIN_DRAWN_TOOL_M = 1e-3
"""A tool shorter than this [m] is not drawn: it would hide inside the flange,
and MuJoCo refuses a rod of (near) zero length."""

FLANGE_SITE = "flange"
TIP_SITE = "tool_tip"
GOAL_BODY = "goal"
WORKSPACE_CAMERA = "workspace"

TOOL_GEOM = "tool"
"""The built-in iiwa's tool rod: a capsule from the flange to the tip."""

ADDED_TIP_SITE = "iiwa_mj_tip"
ADDED_TOOL_GEOM = "iiwa_mj_tool"
ADDED_GOAL_BODY = "iiwa_mj_goal"
"""Names of the elements the loader adds to a model given by file."""

BUILTIN_NAME = "iiwa14"

SCENE_OBSTACLES_ALL = "all"
"""``ArmSpec.scene_obstacles`` naming every colliding geom of the scene off the arm (:func:`scene_obstacle_geoms`)."""

_JOINT_TYPES = {int(mujoco.mjtJoint.mjJNT_HINGE): "hinge", int(mujoco.mjtJoint.mjJNT_SLIDE): "slide"}
_SERVO_HELP = (
    "accepted: a <position> actuator on the joint, or a <general> one with gaintype fixed, "
    "biastype affine, gainprm[0] = kp > 0, biasprm = 0 -kp -kv (kv >= 0), gear 1 and no dynamics"
)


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


_SCENE_ACCEPTED = (
    f"accepted: {SCENE_OBSTACLES_ALL!r} (every colliding geom off the arm but the floor), "
    "or a list of geom names of the model"
)


def _scene_selection(value: object) -> tuple[str, ...] | str | None:
    """``scene_obstacles`` checked and normalised: None for none (an empty list too), ``'all'``, or a tuple of names."""
    if value is None:
        return None
    if isinstance(value, str):
        if value == SCENE_OBSTACLES_ALL:
            return value
        raise InvalidInputError("scene_obstacles", f"{value!r}; {_SCENE_ACCEPTED} (one name: a list of one)")
    if not isinstance(value, list | tuple) or not all(isinstance(v, str) and v for v in value):
        raise InvalidInputError("scene_obstacles", f"{value!r}; {_SCENE_ACCEPTED}")
    names = tuple(value)
    if not names:
        return None
    if SCENE_OBSTACLES_ALL in names:
        if len(names) == 1:
            return SCENE_OBSTACLES_ALL
        raise InvalidInputError(
            "scene_obstacles", f"{list(names)}: {SCENE_OBSTACLES_ALL!r} with other names; {_SCENE_ACCEPTED}"
        )
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise InvalidInputError("scene_obstacles", f"{twice[0]!r} is named twice; accepted: each geom once")
    return names


@dataclasses.dataclass(frozen=True)
class ArmSpec:
    """Which arm to drive: the built-in iiwa 14, or a model file and its control site.

    What an arm profile (:mod:`iiwa_mj.arm.profile`) or the ``--model`` flags
    say. Hashable and picklable: a run's config carries it.

    Attributes:
        model: Path of the MJCF file, or None for the built-in iiwa 14.
        site: The control site: the tip is offset from it in its frame.
        joints: The arm joints by name, in chain order; None: the 1-DoF
            joints on the path from the world to the site's body.
        qdot_max: Joint speed limits [rad/s], one per joint; required for a
            model file (None for the built-in: report Table 2).
        q0: Start pose [rad]; None: the model's first keyframe, else its qpos0
            (the report's q0 for the built-in).
        tip_offset: Default tool tip offset in the site's frame [m]; None:
            (0, 0, 0.1) for the built-in, the site itself for a model file.
        q_lower: Software lower joint limits [rad] (inside the model's
            ranges; required where a joint has none), or None.
        q_upper: Software upper joint limits [rad], likewise.
        name: A short name for tables and captions.
        profile: The profile file this came from, to name it in errors.
        scene_obstacles: Geoms of the model's scene the collision rows keep
            the arm from, as ``--obstacle`` ones: their names, or ``'all'``
            (:data:`SCENE_OBSTACLES_ALL`: every colliding geom off the arm but
            the fixed planes, :func:`scene_obstacle_geoms`); None: none.

    Raises:
        InvalidInputError: Naming 'model', 'site', 'joints', 'qdot_max',
            'q0', 'tip_offset', 'q_lower', 'q_upper' or 'scene_obstacles' when
            one is malformed (counts and geom names are checked against the
            model when it is loaded).
    """

    model: str | None = None
    site: str = FLANGE_SITE
    joints: tuple[str, ...] | None = None
    qdot_max: tuple[float, ...] | None = None
    q0: tuple[float, ...] | None = None
    tip_offset: tuple[float, ...] | None = None
    q_lower: tuple[float, ...] | None = None
    q_upper: tuple[float, ...] | None = None
    name: str = BUILTIN_NAME
    profile: str | None = None
    scene_obstacles: tuple[str, ...] | str | None = None

    def __post_init__(self) -> None:
        put = functools.partial(object.__setattr__, self)
        if self.model is not None:
            path = Path(self.model).expanduser()
            if not path.is_file():
                raise InvalidInputError(
                    "model", f"{self.model} is not a file; accepted: the path of an MJCF (.xml) model"
                )
            put("model", str(path.resolve()))
            if self.qdot_max is None:
                raise InvalidInputError(
                    "qdot_max",
                    "required for a model other than the built-in iiwa 14 (MJCF carries no speed limits); "
                    "accepted: one speed limit > 0 [rad/s] per arm joint",
                )
        if not isinstance(self.site, str) or not self.site:
            raise InvalidInputError("site", f"{self.site!r}; accepted: the name of a site of the model")
        if self.joints is not None:
            if isinstance(self.joints, str) or not all(isinstance(j, str) and j for j in self.joints):
                raise InvalidInputError("joints", f"{self.joints!r}; accepted: a list of joint names")
            if not self.joints:
                raise InvalidInputError("joints", "empty; accepted: one or more joint names, or none to read the chain")
            put("joints", tuple(self.joints))
        for field, unit in (("qdot_max", "rad/s"), ("q0", "rad"), ("q_lower", "rad"), ("q_upper", "rad")):
            value = getattr(self, field)
            if value is not None:
                put(field, _number_tuple(value, field, unit))
        if self.qdot_max is not None:
            positive_vector(self.qdot_max, "qdot_max", len(self.qdot_max), "rad/s", MAX_JOINT_SPEED, MIN_JOINT_SPEED)
        if self.tip_offset is not None:
            put("tip_offset", tuple(float(x) for x in check_tip_offset(self.tip_offset)))
        put("scene_obstacles", _scene_selection(self.scene_obstacles))

    @property
    def builtin(self) -> bool:
        """Whether this is the built-in iiwa 14."""
        return self.model is None

    def default_tip_offset(self) -> tuple[float, ...]:
        """The tip offset a run gets when it names none [m]."""
        if self.tip_offset is not None:
            return self.tip_offset
        return DEFAULT_TIP_OFFSET if self.builtin else SITE_TIP_OFFSET

    def to_dict(self) -> dict[str, object]:
        """JSON-ready builtins (what a saved run records of its arm)."""
        return {f.name: _listed(getattr(self, f.name)) for f in dataclasses.fields(self)}

    @classmethod
    def from_dict(cls, values: dict[str, object]) -> ArmSpec:
        """The inverse of :meth:`to_dict`."""
        known = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in values.items() if k in known})  # type: ignore[arg-type]


BUILTIN_ARM = ArmSpec()
"""The built-in iiwa 14 (``models/scene.xml``), the default everywhere."""


def _listed(value: object) -> object:
    return list(value) if isinstance(value, tuple) else value


def _number_tuple(value: object, field: str, unit: str) -> tuple[float, ...]:
    if isinstance(value, str | bytes):
        raise InvalidInputError(field, f"expected numbers, got {value!r}; accepted: finite numbers [{unit}]")
    try:
        size = len(value)  # type: ignore[arg-type]
    except TypeError as err:
        raise InvalidInputError(field, f"expected numbers, got {value!r}; accepted: finite numbers [{unit}]") from err
    return tuple(float(x) for x in finite_vector(value, field, size, unit))


@dataclasses.dataclass(frozen=True)
class ArmModel:
    """A compiled model plus the ids, addresses, servos and limits the controller needs.

    Attributes:
        model: The compiled MuJoCo model (arm, scene, goal marker).
        tip_offset: Tool tip offset from the control site, in its frame [m], (3,).
        tip_site_id: Site id of the tool tip.
        flange_site_id: Site id of the control site (the iiwa's flange).
        qpos_adr: qpos addresses of the arm joints, (n,); need not be contiguous.
        dof_adr: dof addresses of the arm joints, (n,).
        q_lower: Joint position lower limits [rad], (n,).
        q_upper: Joint position upper limits [rad], (n,).
        qdot_max: Joint speed limits [rad/s], (n,).
        goal_mocap_id: Mocap index of the goal marker body (-1: none).
        servo_lag_s: Time constant of the position servos, the largest
            ``kv / kp`` [s]: how long a joint takes to close most of a step in
            its command when its inertia is small against ``kv``.
        shoulder: The last point of the chain that never moves (the iiwa's
            joint 2 anchor, on joint 1's axis) in the world [m], (3,).
        reach_m: Farthest the tip can ever be from the shoulder [m]: the sum
            of the distances between successive joint anchors and from the
            last to the tip (plus any slide's travel). A goal farther than
            this is unreachable.
        joint_names: The arm joints, in chain order.
        joint_ids: Their joint ids, (n,).
        ctrl_adr: The ctrl index of each joint's position servo, (n,).
        kp: The servos' stiffness [N m/rad or N/m], (n,).
        kv: The servos' damping, (n,).
        push_body_id: The body a push acts on (the control site's body).
        goal_body_id: The goal marker's body (-1: none).
        q_start: The arm's start pose [rad], (n,).
        keyframe: The keyframe a run starts the whole model from (its other
            bodies and actuators), or None for the model's qpos0.
        camera: The model camera that frames the workspace, or None (then
            renders frame the model from its extent).
        spec: What was loaded.
        obstacles: The obstacles added to the scene (``--obstacle``).
        obstacle_geoms: The geoms the collision rows keep the arm from as
            obstacles: the added ones' (in order), then the scene's own that
            ``spec.scene_obstacles`` names (:func:`scene_obstacle_geoms`).

    Raises:
        InvalidInputError: If the limits are malformed: not ``n`` finite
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
    joint_names: tuple[str, ...]
    joint_ids: np.ndarray
    ctrl_adr: np.ndarray
    kp: np.ndarray
    kv: np.ndarray
    push_body_id: int
    goal_body_id: int
    q_start: np.ndarray
    keyframe: int | None = None
    camera: str | None = None
    spec: ArmSpec = BUILTIN_ARM
    obstacles: tuple[Obstacle, ...] = ()
    obstacle_geoms: tuple[int, ...] = ()
    _variants: dict[float, ArmModel] = dataclasses.field(default_factory=dict, compare=False, repr=False)
    _setup: dict[tuple[object, ...], object] = dataclasses.field(default_factory=dict, compare=False, repr=False)
    """Set-up derived from this arm once (the model's digest that :mod:`iiwa_mj.control.collision` keeps its work
    under); shared with the copies that keep this model and its obstacles (another time step, narrower software
    limits: the proofs cover the model's ranges), made afresh for another set of obstacles."""

    def __post_init__(self) -> None:
        n = len(self.qpos_adr)
        joint_limits(self.q_lower, self.q_upper, n)
        positive_vector(self.qdot_max, "qdot_max", n, "rad/s", MAX_JOINT_SPEED, MIN_JOINT_SPEED)
        for field in ("dof_adr", "joint_ids", "ctrl_adr", "kp", "kv", "q_start"):
            if len(getattr(self, field)) != n:
                raise InvalidInputError(field, f"{len(getattr(self, field))} entries for {n} joints")

    def with_limits(self, q_lower: object, q_upper: object) -> ArmModel:
        """This arm with narrower joint position limits (software limits inside the model's ranges).

        Args:
            q_lower: Lower limits [rad], n numbers, each at or above the arm's.
            q_upper: Upper limits [rad], n numbers, each at or below the arm's.

        Returns:
            A copy whose ``q_lower`` and ``q_upper`` are the given ones.

        Raises:
            InvalidInputError: If they are malformed, a lower limit is not
                below its upper limit, or either leaves the arm's ranges.
        """
        lower, upper = check_limits_within(q_lower, q_upper, self.q_lower, self.q_upper, self.joint_names)
        return dataclasses.replace(self, q_lower=_readonly(lower), q_upper=_readonly(upper), _variants={})

    def with_timestep(self, timestep_s: float) -> ArmModel:
        """This arm on a model whose physics step is ``timestep_s`` [s]; itself when it already is.

        The shared model is never changed: another step gets a copy, made
        once per arm and step and kept.
        """
        if self.model.opt.timestep == timestep_s:
            return self
        variant = self._variants.get(timestep_s)
        if variant is None:
            model = copy.copy(self.model)
            model.opt.timestep = timestep_s
            variant = dataclasses.replace(self, model=model, _variants={})
            self._variants[timestep_s] = variant
        return variant

    @property
    def nq(self) -> int:
        """Number of arm joints."""
        return len(self.qpos_adr)

    @property
    def name(self) -> str:
        """The arm's short name."""
        return self.spec.name


def load_model(
    tip_offset: object = DEFAULT_TIP_OFFSET,
    scene: bool = True,
    obstacles: tuple[Obstacle, ...] = (),
) -> ArmModel:
    """Compiles the built-in iiwa 14 with its tool tip at ``tip_offset`` from the flange.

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
    tool = spec.geom(TOOL_GEOM)
    if np.linalg.norm(offset) >= MIN_DRAWN_TOOL_M:
        tool.fromto = np.concatenate([flange.pos, tip_pos])
    else:
        spec.delete(tool)  # visual only (contype 0, link7 has its own inertial)
    add_to_spec(spec, obstacles)
    model = spec.compile()

    goal_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, GOAL_BODY) if scene else -1
    tip_site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, TIP_SITE)
    joint_ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in JOINT_NAMES]
    arm = _arm_model(
        model,
        BUILTIN_ARM,
        offset,
        tip_site,
        mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, FLANGE_SITE),
        joint_ids,
        QDOT_MAX,
        None,
        None,
        goal_body,
        q_start=Q0,
        keyframe=None,
        camera=WORKSPACE_CAMERA if scene else None,
    )
    return _with_obstacles(arm, obstacles)


def _with_obstacles(arm: ArmModel, obstacles: tuple[Obstacle, ...]) -> ArmModel:
    """``arm`` knowing the obstacles its model was compiled with, and their geom ids."""
    if not obstacles:
        return arm
    geoms = tuple(
        mujoco.mj_name2id(arm.model, mujoco.mjtObj.mjOBJ_GEOM, f"{OBSTACLE_GEOM_PREFIX}{i}")
        for i in range(len(obstacles))
    )
    # Another set of obstacles is another set of pairs: none of the collision set-up made for ``arm`` carries over.
    return dataclasses.replace(arm, obstacles=tuple(obstacles), obstacle_geoms=geoms, _variants={}, _setup={})


_PLANE = int(mujoco.mjtGeom.mjGEOM_PLANE)


def _hanging_from(model: mujoco.MjModel, roots: set[int]) -> set[int]:
    """The bodies in ``roots`` and every body below one of them."""
    below: set[int] = set()
    for body in range(1, model.nbody):  # a parent's id is always below its children's
        if body in roots or int(model.body_parentid[body]) in below:
            below.add(body)
    return below


def scene_obstacle_geoms(
    model: mujoco.MjModel,
    tip_site_id: int,
    goal_body_id: int,
    selection: tuple[str, ...] | str | None,
    added: tuple[int, ...] = (),
    where: str = "the model",
) -> tuple[int, ...]:
    """The geom ids of the scene obstacles ``selection`` names, in the compiled ``model``.

    A scene geom is one that is not on the arm (the bodies from the world to
    the tip's body, and every body hanging from them: a gripper's fingers
    ride with the arm), not on the goal marker's body, not a plane welded to
    the world (the floor rows keep the arm from those already) and not an
    obstacle iiwa_mj added (``added``). Such a geom may move (a mocap body, a
    free or jointed body): the collision rows then measure its pairs every
    tick (``collision.pair_motion``).

    Args:
        model: The compiled model, the iiwa_mj additions in: ids are read
            from it, so they are right however the additions shifted them.
        tip_site_id: The tool tip's site.
        goal_body_id: The goal marker's body (-1: none).
        selection: ``'all'`` (every scene geom that collides: ``contype`` or
            ``conaffinity`` nonzero), geom names (any scene geom, a
            visual-only one too: the user marked it), or None (none).
        added: Geom ids of the obstacles iiwa_mj added.
        where: How errors name the model.

    Returns:
        Geom ids, in the model's order for ``'all'``, in the given order for names.

    Raises:
        InvalidInputError: Naming 'scene_obstacles' and the accepted names
            when a name is not a geom of the model, or names a geom on the
            arm, on the goal marker or a fixed plane.
    """
    if not selection:
        return ()
    tip_body = int(model.site_bodyid[tip_site_id])
    path = set()
    body = tip_body
    while body > 0:
        path.add(body)
        body = int(model.body_parentid[body])
    on_arm = _hanging_from(model, path)
    on_goal = _hanging_from(model, {goal_body_id}) if goal_body_id > 0 else set()
    skip = set(added)

    def why_not(geom: int) -> str:
        body = int(model.geom_bodyid[geom])
        name = repr(model.body(body).name or body)
        if body in path:
            return f"is on the arm (its body {name})"
        if body in on_arm:
            return f"rides on the arm (body {name} hangs from it)"
        if body in on_goal:
            return "is on the goal marker"
        if int(model.geom_type[geom]) == _PLANE and int(model.body_weldid[body]) == 0:
            return "is a fixed plane (the floor rows keep the arm from it already)"
        if geom in skip:
            return "is an obstacle iiwa_mj added (--obstacle)"
        return ""

    scene = [g for g in range(model.ngeom) if not why_not(g)]
    if selection == SCENE_OBSTACLES_ALL:
        found = tuple(g for g in scene if model.geom_contype[g] or model.geom_conaffinity[g])
        logger.debug("scene obstacles 'all': %d geoms", len(found))
        return found
    names = [model.geom(g).name for g in scene if model.geom(g).name]
    accepted = (
        f"accepted: {SCENE_OBSTACLES_ALL!r}, or geoms of the scene off the arm: {names}"
        if names
        else f"accepted: {SCENE_OBSTACLES_ALL!r} (the scene has no named geom off the arm)"
    )
    geoms = []
    for name in selection:
        geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
        if geom < 0:
            raise InvalidInputError("scene_obstacles", f"no geom {name!r} in {where}; {accepted}")
        reason = why_not(geom)
        if reason:
            raise InvalidInputError("scene_obstacles", f"geom {name!r} {reason}; {accepted}")
        geoms.append(geom)
    return tuple(geoms)


def _with_scene_obstacles(arm: ArmModel, where: str) -> ArmModel:
    """``arm`` with the scene obstacles its spec names joined to its ``obstacle_geoms``."""
    geoms = scene_obstacle_geoms(
        arm.model, arm.tip_site_id, arm.goal_body_id, arm.spec.scene_obstacles, arm.obstacle_geoms, where
    )
    if not geoms:
        return arm
    return dataclasses.replace(arm, obstacle_geoms=arm.obstacle_geoms + geoms, _variants={}, _setup={})


def load_arm(spec: ArmSpec = BUILTIN_ARM, tip_offset: object = None, obstacles: object = ()) -> ArmModel:
    """Compiles the arm ``spec`` names, with its tool tip at ``tip_offset`` in the control site's frame.

    Args:
        spec: The arm; the built-in iiwa 14 by default.
        tip_offset: Tip offset [m], 3 numbers within ``MAX_TIP_OFFSET_M``;
            None: ``spec.default_tip_offset()``.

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
    offset = check_tip_offset(spec.default_tip_offset() if tip_offset is None else tip_offset)
    obstacles = parse_obstacles(obstacles)
    if spec.builtin:
        arm = load_model(offset, obstacles=obstacles)
        if spec != BUILTIN_ARM:
            arm = _customised_builtin(arm, spec)
        return _with_scene_obstacles(arm, "the built-in iiwa 14's scene")
    try:
        return _load_file_arm(spec, offset, obstacles)
    except InvalidInputError as err:
        if spec.profile is None:
            raise
        raise InvalidInputError("arm", f"{spec.profile}: {err}") from err


def _customised_builtin(arm: ArmModel, spec: ArmSpec) -> ArmModel:
    """The built-in iiwa with a spec's speed limits, start pose or software limits (its site and joints fixed)."""
    if spec.site != FLANGE_SITE or (spec.joints is not None and spec.joints != JOINT_NAMES):
        raise InvalidInputError(
            "site",
            f"the built-in iiwa 14 is driven from its flange by joint1..joint7; give --model to choose {spec.site!r}",
        )
    changes: dict[str, object] = {"spec": spec, "_variants": {}}
    if spec.qdot_max is not None:
        changes["qdot_max"] = _readonly(
            positive_vector(spec.qdot_max, "qdot_max", arm.nq, "rad/s", MAX_JOINT_SPEED, MIN_JOINT_SPEED)
        )
    if spec.q0 is not None:
        changes["q_start"] = _readonly(finite_vector(spec.q0, "q0", arm.nq, "rad"))
    arm = dataclasses.replace(arm, **changes)  # type: ignore[arg-type]
    if spec.q_lower is not None or spec.q_upper is not None:
        arm = arm.with_limits(
            arm.q_lower if spec.q_lower is None else spec.q_lower, arm.q_upper if spec.q_upper is None else spec.q_upper
        )
        arm = dataclasses.replace(arm, spec=spec)
    return arm


def _shown(path: str) -> str:
    """A path as errors show it: relative to the working folder when inside it."""
    try:
        return str(Path(path).relative_to(Path.cwd()))
    except ValueError:
        return path


def _load_file_arm(spec: ArmSpec, offset: np.ndarray, obstacles: tuple[Obstacle, ...] = ()) -> ArmModel:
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
    n = len(joint_ids)
    _check_count(spec.qdot_max, "qdot_max", n, first, joint_ids, "rad/s")
    for field in ("q0", "q_lower", "q_upper"):
        _check_count(getattr(spec, field), field, n, first, joint_ids, "rad")

    # The tip: a site in the control site's body, at the offset in the site's frame.
    body_id = int(first.site_bodyid[site_id])
    site_pos = first.site_pos[site_id].copy()
    site_quat = first.site_quat[site_id].copy()
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, site_quat)
    tip_pos = site_pos + rot.reshape(3, 3) @ offset
    for kind, name in ((mujoco.mjtObj.mjOBJ_SITE, ADDED_TIP_SITE), (mujoco.mjtObj.mjOBJ_BODY, ADDED_GOAL_BODY)):
        if mujoco.mj_name2id(first, kind, name) >= 0:
            raise InvalidInputError("model", f"{path} already has an element named {name!r}, which iiwa_mj adds")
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
    add_to_spec(mj_spec, obstacles)
    try:
        model = mj_spec.compile()
    except ValueError as err:
        raise InvalidInputError(
            "model", f"{path}: MuJoCo refused it with the tip and goal added: {_one_line(err)}"
        ) from err

    joint_ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, first.joint(j).name) for j in joint_ids]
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
        np.array(spec.qdot_max),
        spec.q_lower,
        spec.q_upper,
        mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, ADDED_GOAL_BODY),
        q_start=q_start,
        keyframe=keyframe,
        camera=cameras[0] if cameras and cameras[0] else None,
    )
    return _with_scene_obstacles(_with_obstacles(arm, obstacles), path)


def _one_line(err: Exception) -> str:
    return " ".join(str(err).split())


def _check_count(
    value: tuple[float, ...] | None, field: str, n: int, model: mujoco.MjModel, joint_ids: list[int], unit: str
) -> None:
    if value is not None and len(value) != n:
        names = [model.joint(j).name for j in joint_ids]
        raise InvalidInputError(
            field, f"expected {n} numbers (one per arm joint {names}), got {len(value)}; accepted: {n} numbers [{unit}]"
        )


def chain_joints(model: mujoco.MjModel, site_id: int, names: tuple[str, ...] | None = None) -> list[int]:
    """The arm's joint ids: the 1-DoF joints from the world to the site's body in chain order, or those named.

    Args:
        model: The compiled model.
        site_id: The control site.
        names: Joint names, or None to read the chain.

    Returns:
        Joint ids, base first.

    Raises:
        InvalidInputError: Naming 'joints' (a name that is not a joint, a joint
            not on the chain, one given twice, or none found) or 'model' (a
            ball or free joint on the chain when the joints were not named).
    """
    path: list[int] = []  # joint ids on the chain, world first
    body = int(model.site_bodyid[site_id])
    while body > 0:
        start, count = int(model.body_jntadr[body]), int(model.body_jntnum[body])
        path[:0] = range(start, start + count) if start >= 0 else []
        body = int(model.body_parentid[body])
    site = model.site(site_id).name
    if names is None:
        odd = [j for j in path if int(model.jnt_type[j]) not in _JOINT_TYPES]
        if odd:
            kind = mujoco.mjtJoint(int(model.jnt_type[odd[0]])).name
            raise InvalidInputError(
                "model",
                f"joint {model.joint(odd[0]).name!r} ({kind}) moves site {site!r} and is not hinge or slide; "
                "accepted: a chain of hinge and slide joints, or the arm joints named (--joints)",
            )
        if not path:
            raise InvalidInputError("joints", f"no joint moves site {site!r}; accepted: a site on a jointed chain")
        return path
    ids = []
    for name in names:
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if j < 0:
            raise InvalidInputError(
                "joints", f"no joint {name!r}; accepted: joints on the chain of site {site!r}: {_names(model, path)}"
            )
        if j not in path:
            raise InvalidInputError(
                "joints", f"joint {name!r} does not move site {site!r}; accepted: {_names(model, path)}"
            )
        if int(model.jnt_type[j]) not in _JOINT_TYPES:
            raise InvalidInputError("joints", f"joint {name!r} is not hinge or slide; accepted: 1-DoF joints")
        if j in ids:
            raise InvalidInputError("joints", f"joint {name!r} is named twice; accepted: each joint once")
        ids.append(j)
    return sorted(ids, key=path.index)


def _names(model: mujoco.MjModel, ids: list[int]) -> list[str]:
    return [model.joint(j).name for j in ids if int(model.jnt_type[j]) in _JOINT_TYPES]


def position_servo(model: mujoco.MjModel, joint_id: int) -> tuple[int, float, float]:
    """The position servo of a joint: its actuator (ctrl) index, ``kp`` and ``kv``.

    Raises:
        InvalidInputError: Naming 'model' and the joint when it has none.
    """
    for a in range(model.nu):
        if int(model.actuator_trntype[a]) != mujoco.mjtTrn.mjTRN_JOINT or int(model.actuator_trnid[a, 0]) != joint_id:
            continue
        kp = float(model.actuator_gainprm[a, 0])
        bias = model.actuator_biasprm[a]
        if (
            int(model.actuator_dyntype[a]) == mujoco.mjtDyn.mjDYN_NONE
            and int(model.actuator_gaintype[a]) == mujoco.mjtGain.mjGAIN_FIXED
            and int(model.actuator_biastype[a]) == mujoco.mjtBias.mjBIAS_AFFINE
            and kp > 0.0
            and bias[0] == 0.0
            and bias[1] == -kp
            and bias[2] <= 0.0
            and model.actuator_gear[a, 0] == 1.0
        ):
            return a, kp, float(-bias[2])
    raise InvalidInputError("model", f"joint {model.joint(joint_id).name!r} has no position servo; {_SERVO_HELP}")


def _arm_model(
    model: mujoco.MjModel,
    spec: ArmSpec,
    offset: np.ndarray,
    tip_site: int,
    control_site: int,
    joint_ids: list[int],
    qdot_max: np.ndarray,
    soft_lower: tuple[float, ...] | None,
    soft_upper: tuple[float, ...] | None,
    goal_body: int,
    *,
    q_start: np.ndarray,
    keyframe: int | None,
    camera: str | None,
) -> ArmModel:
    """Reads limits and servos of ``joint_ids`` and puts the arm together."""
    servos = [position_servo(model, j) for j in joint_ids]
    ctrl_adr = np.array([a for a, _, _ in servos])
    kp = np.array([k for _, k, _ in servos])
    kv = np.array([k for _, _, k in servos])
    lower = np.full(len(joint_ids), -np.inf)
    upper = np.full(len(joint_ids), np.inf)
    for i, j in enumerate(joint_ids):
        if model.jnt_limited[j]:
            lower[i], upper[i] = model.jnt_range[j]
        a = ctrl_adr[i]
        if model.actuator_ctrllimited[a]:  # the servo cannot be commanded past its ctrlrange
            lower[i] = max(lower[i], model.actuator_ctrlrange[a, 0])
            upper[i] = min(upper[i], model.actuator_ctrlrange[a, 1])
    names = tuple(model.joint(j).name for j in joint_ids)
    unlimited = [names[i] for i in range(len(names)) if not (np.isfinite(lower[i]) and np.isfinite(upper[i]))]
    if unlimited and (soft_lower is None or soft_upper is None):
        raise InvalidInputError(
            "q_lower",
            f"joint {unlimited[0]!r} has no range in the model; accepted: a range in the MJCF, or software limits "
            "(q_lower and q_upper in the arm profile, or --q-lower and --q-upper)",
        )
    if soft_lower is not None or soft_upper is not None:
        lower, upper = check_limits_within(
            lower if soft_lower is None else soft_lower,
            upper if soft_upper is None else soft_upper,
            lower,
            upper,
            names,
        )
    goal_mocap = int(model.body_mocapid[goal_body]) if goal_body >= 0 else -1
    push_body = int(model.site_bodyid[control_site])
    return ArmModel(
        model=model,
        tip_offset=_readonly(np.array(offset, dtype=float)),
        tip_site_id=tip_site,
        flange_site_id=control_site,
        qpos_adr=_readonly(model.jnt_qposadr[joint_ids].copy()),
        dof_adr=_readonly(model.jnt_dofadr[joint_ids].copy()),
        q_lower=_readonly(np.array(lower, dtype=float)),
        q_upper=_readonly(np.array(upper, dtype=float)),
        qdot_max=_readonly(np.array(qdot_max, dtype=float)),
        goal_mocap_id=goal_mocap,
        servo_lag_s=float(np.max(kv / kp)),
        joint_names=names,
        joint_ids=_readonly(np.array(joint_ids)),
        ctrl_adr=_readonly(ctrl_adr),
        kp=_readonly(kp),
        kv=_readonly(kv),
        push_body_id=push_body,
        goal_body_id=goal_body,
        q_start=_readonly(np.array(q_start, dtype=float)),
        keyframe=keyframe,
        camera=camera,
        spec=spec,
        **_reach(model, joint_ids, tip_site, lower, upper),
    )


def _reach(
    model: mujoco.MjModel, joint_ids: list[int], tip_site: int, lower: np.ndarray, upper: np.ndarray
) -> dict[str, object]:
    """The shoulder point and the reach radius (see ``ArmModel``), read at qpos0.

    Successive hinge anchors keep their distance whatever the joints do (each
    anchor is fixed in the previous joint's body), so the chain of anchors
    bounds the tip's distance from any of them. The shoulder is the last
    anchor that lies on the axes of all the hinges before it: no joint moves
    it, and it makes the tightest such sphere.
    """
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    anchors = [data.xanchor[j].copy() for j in joint_ids]
    hinge = [int(model.jnt_type[j]) == mujoco.mjtJoint.mjJNT_HINGE for j in joint_ids]
    fixed = 0
    for k in range(1, len(joint_ids)):
        on_axes = all(
            hinge[i] and np.linalg.norm(np.cross(anchors[k] - anchors[i], data.xaxis[joint_ids[i]])) < 1e-9
            for i in range(k)
        )
        if not on_axes:
            break
        fixed = k
    points = [*anchors[fixed:], data.site_xpos[tip_site].copy()]
    reach = sum(float(np.linalg.norm(b - a)) for a, b in zip(points[:-1], points[1:], strict=True))
    for i in range(fixed, len(joint_ids)):
        if not hinge[i]:
            reach += float(max(abs(lower[i]), abs(upper[i])))
    return {"shoulder": _readonly(anchors[fixed]), "reach_m": reach}


@functools.lru_cache(maxsize=1)
def _model_ranges() -> tuple[tuple[float, ...], tuple[float, ...]]:
    arm = load_model(scene=False)
    return tuple(arm.q_lower.tolist()), tuple(arm.q_upper.tolist())


def model_joint_ranges() -> tuple[np.ndarray, np.ndarray]:
    """The built-in iiwa's joint position ranges [rad], ``(lower, upper)``, (7,) each (Table 1 of the report).

    Read once from ``iiwa14.xml`` and cached: for checking inputs before a model is loaded.
    """
    lower, upper = _model_ranges()
    return np.array(lower), np.array(upper)


@dataclasses.dataclass(frozen=True)
class ArmLimits:
    """What a run's inputs are checked against before any work: an arm's joints, limits, start and reach.

    Attributes:
        joint_names: The arm joints.
        q_lower: Lower limits [rad].
        q_upper: Upper limits [rad].
        q_start: Start pose [rad].
        shoulder: The arm's fixed shoulder point [m] (``ArmModel.shoulder``).
        reach_m: The reach of the control site itself [m] (no tool): a tool
            of length L reaches at most L farther.
    """

    joint_names: tuple[str, ...]
    q_lower: tuple[float, ...]
    q_upper: tuple[float, ...]
    q_start: tuple[float, ...]
    shoulder: tuple[float, ...]
    reach_m: float

    def farthest_goal_m(self, tip_offset: object) -> float:
        """How far from the shoulder a goal may lie [m] with this tool: ``GOAL_REACH_FACTOR`` times the reach."""
        return GOAL_REACH_FACTOR * (self.reach_m + math.hypot(*np.asarray(tip_offset, dtype=float)))


GOAL_REACH_FACTOR = 10.0
"""A goal farther from the shoulder than this many times the arm's reach is bad input, not an unreachable goal:
no arm can mean it (and past ~1e154 m its distance squared is not even a finite number)."""


@functools.lru_cache(maxsize=32)
def arm_limits(spec: ArmSpec) -> ArmLimits:
    """The joint names, limits and start pose of ``spec``'s arm, loaded once per spec and cached.

    Raises:
        InvalidInputError: As :func:`load_arm`.
    """
    arm = load_model(SITE_TIP_OFFSET, scene=False) if spec == BUILTIN_ARM else load_arm(spec, SITE_TIP_OFFSET)
    return ArmLimits(
        arm.joint_names,
        tuple(arm.q_lower.tolist()),
        tuple(arm.q_upper.tolist()),
        tuple(arm.q_start.tolist()),
        tuple(arm.shoulder.tolist()),
        arm.reach_m,
    )


def check_limits_within(
    q_lower: object,
    q_upper: object,
    model_lower: np.ndarray,
    model_upper: np.ndarray,
    names: tuple[str, ...] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Custom joint limits, checked well formed and inside the model's ranges.

    Args:
        q_lower: Lower limits [rad], n numbers.
        q_upper: Upper limits [rad], n numbers.
        model_lower: The model's lower limits [rad], (n,) (-inf: none).
        model_upper: The model's upper limits [rad], (n,) (+inf: none).
        names: The joints' names, for the error; joint1.. by default.

    Returns:
        ``(lower, upper)`` as new float arrays.

    Raises:
        InvalidInputError: Naming 'q_lower' or 'q_upper' and the accepted range.
    """
    n = len(model_lower)
    model_lower = np.asarray(model_lower, dtype=float)
    model_upper = np.asarray(model_upper, dtype=float)
    lower, upper = joint_limits(q_lower, q_upper, n)
    for field, values, outside in (
        ("q_lower", lower, lower < model_lower - 1e-12),
        ("q_upper", upper, upper > model_upper + 1e-12),
    ):
        if outside.any():
            i = int(np.flatnonzero(outside)[0])
            name = f"joint{i + 1}" if names is None else names[i]
            raise InvalidInputError(
                field,
                f"{name}: {values[i]:.6g} rad is outside the model's range; accepted: "
                f"[{model_lower[i]:.6g}, {model_upper[i]:.6g}] rad (custom limits may only narrow it)",
            )
    return lower, upper


def check_tip_offset(tip_offset: object) -> np.ndarray:
    """The tool tip offset, checked: 3 finite numbers [m] within ``MAX_TIP_OFFSET_M`` of the site.

    Returns:
        The offset as a new float array, (3,).

    Raises:
        InvalidInputError: Naming 'tip_offset' and the accepted length.
    """
    offset = finite_vector(tip_offset, "tip_offset", 3, "m")
    length = math.hypot(*offset)  # scaled: no overflow warning for a huge offset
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
    axis; the home pose is the site's pose at q = 0 (every other joint of the
    model at its qpos0).

    Args:
        arm: The loaded model (hinge joints only).
        site_id: End frame site; the tool tip by default.

    Returns:
        The chain, for :mod:`iiwa_mj.arm.kinematics`.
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
