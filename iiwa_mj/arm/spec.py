"""Which arm to drive, ``ArmSpec``, checked once here, and the built-in iiwa 14's names and figures.

``ArmSpec`` is the boundary for an arm's inputs: every value is checked and
normalised when one is made; what only the model can tell (counts, names of
joints, sites and geoms) is checked when it is loaded (:mod:`iiwa_mj.arm.loader`).
MJCF has no joint speed limits, so they are an input for every model but the
built-in one (report Table 2 for the iiwa 14).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sized
from pathlib import Path
from typing import Any

import numpy as np

from iiwa_mj.errors import InvalidInputError
from iiwa_mj.validation import finite_vector, positive_vector

JOINT_NAMES: tuple[str, ...] = tuple(f"joint{i}" for i in range(1, 8))
"""The iiwa 14's hinge joints, base to flange."""

# Report Table 2 / KUKA data sheet, converted from deg/s. MJCF has no joint
# speed attribute, so the table lives here, next to the spec.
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
"""``ArmSpec.scene_obstacles`` naming every colliding geom of the scene off the arm
(:func:`iiwa_mj.arm.scene.scene_obstacle_geoms`)."""

_SCENE_ACCEPTED = (
    f"accepted: {SCENE_OBSTACLES_ALL!r} (every colliding geom off the arm but the floor), "
    "or a list of geom names of the model"
)


def check_tip_offset(tip_offset: object) -> np.ndarray:
    """The tool tip offset, checked: 3 finite numbers [m] within ``MAX_TIP_OFFSET_M`` of the site.

    Args:
        tip_offset: The offset in the control site's frame [m], 3 numbers.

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
            the fixed planes, :func:`iiwa_mj.arm.scene.scene_obstacle_geoms`);
            None: none.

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
        """The tip offset a run gets when it names none [m] (checked: the spec's own, or a constant)."""
        if self.tip_offset is not None:
            return self.tip_offset
        return DEFAULT_TIP_OFFSET if self.builtin else SITE_TIP_OFFSET

    def to_dict(self) -> dict[str, object]:
        """JSON-ready builtins (what a saved run records of its arm)."""
        return {f.name: _listed(getattr(self, f.name)) for f in dataclasses.fields(self)}

    @classmethod
    def from_dict(cls, values: dict[str, object]) -> ArmSpec:
        """The inverse of :meth:`to_dict`: keys it does not know are ignored, values are checked as the constructor's.

        Raises:
            InvalidInputError: As the constructor.
        """
        known = {f.name for f in dataclasses.fields(cls)}
        # Read JSON: whatever its values are, the constructor checks them.
        fields: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in values.items() if k in known}
        return cls(**fields)


BUILTIN_ARM = ArmSpec()
"""The built-in iiwa 14 (``models/scene.xml``), the default everywhere."""


def _listed(value: object) -> object:
    return list(value) if isinstance(value, tuple) else value


def _number_tuple(value: object, field: str, unit: str) -> tuple[float, ...]:
    detail = f"expected numbers, got {value!r}; accepted: finite numbers [{unit}]"
    if isinstance(value, str | bytes) or not isinstance(value, Sized):
        raise InvalidInputError(field, detail)
    try:
        size = len(value)
    except TypeError as err:  # a 0-d array has __len__ but no length
        raise InvalidInputError(field, detail) from err
    return tuple(float(x) for x in finite_vector(value, field, size, unit))
