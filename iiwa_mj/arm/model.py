"""The loaded arm, ``ArmModel``: a compiled model plus the ids, servos and limits the controller needs.

An ``ArmModel`` is made by :mod:`iiwa_mj.arm.loader` from a checked
:class:`~iiwa_mj.arm.spec.ArmSpec` and trusts what it is given; its copies
(other limits, another physics step, obstacles) are made by its ``with_*``
methods, which keep or renew its memos as the copy needs.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Callable
from typing import TypeVar, cast

import mujoco
import numpy as np

from iiwa_mj.arm.limits import check_limits_within
from iiwa_mj.arm.obstacles import Obstacle
from iiwa_mj.arm.spec import BUILTIN_ARM, ArmSpec

T = TypeVar("T")


def readonly(arr: np.ndarray) -> np.ndarray:
    """``arr`` itself, made read-only (what every array of an ``ArmModel`` is)."""
    arr.setflags(write=False)
    return arr


def contiguous_slice(index: np.ndarray) -> slice | None:
    """The contiguous range ``index`` covers (a view of it then costs no copy), or None; None for no index."""
    if len(index) == 0:
        return None
    lo = int(index[0])
    if np.array_equal(index, np.arange(lo, lo + len(index))):
        return slice(lo, lo + len(index))
    return None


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
            ``spec.scene_obstacles`` names (:func:`iiwa_mj.arm.scene.scene_obstacle_geoms`).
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
    """What :meth:`memo` keeps: set-up derived from this arm once (the model's digest that
    :mod:`iiwa_mj.control.collision` keeps its work under)."""

    def memo(self, key: tuple[object, ...], make: Callable[[], T]) -> T:
        """Set-up derived from this arm once: the value kept under ``key``, made by ``make()`` the first time.

        The memo is shared with the copies that keep this arm's model and
        obstacles (:meth:`with_limits`, :meth:`with_timestep`: a proof over
        the model's ranges holds for narrower limits) and made afresh for
        another model or set of obstacles (:meth:`with_model`,
        :meth:`with_obstacles`).

        Args:
            key: What the value is, e.g. ``("digest",)``.
            make: Makes the value; called at most once per key and memo.

        Returns:
            The value ``make`` made for ``key`` (now or before).
        """
        if key not in self._setup:
            self._setup[key] = make()
        return cast(T, self._setup[key])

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
        return dataclasses.replace(self, q_lower=readonly(lower), q_upper=readonly(upper), _variants={})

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

    def with_obstacles(self, obstacles: tuple[Obstacle, ...], obstacle_geoms: tuple[int, ...]) -> ArmModel:
        """This arm knowing the obstacles its model holds: the added ones and the geoms kept from.

        Another set of obstacles is another set of pairs: the copy's memo
        (:meth:`memo`) starts empty.

        Args:
            obstacles: The obstacles added to the model (``--obstacle``).
            obstacle_geoms: The geoms the collision rows keep the arm from, as ``ArmModel.obstacle_geoms``.
        """
        return dataclasses.replace(self, obstacles=obstacles, obstacle_geoms=obstacle_geoms, _variants={}, _setup={})

    def with_model(self, model: mujoco.MjModel) -> ArmModel:
        """This arm on another compiled copy of its model (the same ids; other options or colours, say).

        The copy has its own physics-step copies and memo (:meth:`memo`).
        """
        return dataclasses.replace(self, model=model, _variants={}, _setup={})

    @property
    def nq(self) -> int:
        """Number of arm joints."""
        return len(self.qpos_adr)

    @property
    def name(self) -> str:
        """The arm's short name."""
        return self.spec.name
