"""Goal orientations: the full pose of the tip frame (a quaternion, w first) or the tool axis alone (roll free).

The orientation error is a rotation vector in the world frame:

- the full pose: ``log(R_goal R_tip^T)``, the SO(3) log, the rotation that
  takes the tip frame onto the goal's (its angle in ``[0, pi]``);
- the tool axis (a 5-D goal): ``theta (a x a_goal) / |a x a_goal|``, the
  shortest rotation that takes the tool axis ``a`` (the tip frame's z axis)
  onto ``a_goal``; the roll about the axis is free.

The tip frame turns at ``w = Jr qdot``, so an increment ``dq`` changes the
error by ``-Jr dq`` to first order (for the axis, by ``-(I - a a') Jr dq``):
what stage 2 drives to zero (:mod:`iiwa_mj.control.blocks.pose`).
"""

from __future__ import annotations

import dataclasses
import functools
import math

import mujoco
import numpy as np

from iiwa_mj.errors import InvalidInputError
from iiwa_mj.validation import finite_number, finite_vector

ORIENTATION_KINDS = ("pose", "axis")
"""The kinds of orientation goal: the full pose, or the tool axis direction."""

DEFAULT_ORIENTATION_TOLERANCE_DEG = 0.1
"""Default orientation convergence tolerance [deg]."""

MAX_ORIENTATION_TOLERANCE_DEG = 10.0
"""Largest accepted orientation tolerance [deg]."""

CONE_RADIUS_DEG = 1.0
"""The orientation fixture's radius [deg]: once inside it the orientation is kept there, as the sphere keeps
the tip within 3 mm."""

_NORM_FLOOR = 1e-9
"""A quaternion or axis shorter than this is taken for zero (no direction)."""


def _unit(v: np.ndarray, norm: float) -> np.ndarray:
    """``v / norm``; ``v`` itself when already unit to rounding, so that normalising twice changes nothing."""
    return v if abs(norm - 1.0) <= 1e-15 else v / norm


def check_quaternion(value: object, field: str = "goal_quat") -> tuple[float, float, float, float]:
    """``value`` as a unit quaternion ``(w, x, y, z)``, normalised.

    Raises:
        InvalidInputError: If it is not 4 finite numbers, or is (near) zero.
    """
    q = finite_vector(value, field, 4)
    norm = float(np.linalg.norm(q))
    if not norm > _NORM_FLOOR:
        raise InvalidInputError(
            field, f"{q.tolist()} is zero; accepted: 4 finite numbers W X Y Z, not all zero (normalised here)"
        )
    w, x, y, z = _unit(q, norm).tolist()
    return (w, x, y, z)


def check_axis(value: object, field: str = "goal_axis") -> tuple[float, float, float]:
    """``value`` as a unit direction in the world, normalised.

    Raises:
        InvalidInputError: If it is not 3 finite numbers, or is (near) zero.
    """
    a = finite_vector(value, field, 3)
    norm = float(np.linalg.norm(a))
    if not norm > _NORM_FLOOR:
        raise InvalidInputError(
            field, f"{a.tolist()} is zero; accepted: 3 finite numbers AX AY AZ, not all zero (normalised here)"
        )
    x, y, z = _unit(a, norm).tolist()
    return (x, y, z)


def check_tolerance_deg(value: object, field: str = "orientation_tolerance_deg") -> float:
    """The orientation tolerance [deg] in ``(0, MAX_ORIENTATION_TOLERANCE_DEG]``."""
    return finite_number(value, field, minimum=0.0, strict=True, maximum=MAX_ORIENTATION_TOLERANCE_DEG, unit="deg")


def quat_to_matrix(quat: tuple[float, ...] | np.ndarray) -> np.ndarray:
    """The rotation matrix (3, 3) of a unit quaternion ``(w, x, y, z)`` (MuJoCo's ``mju_quat2Mat``)."""
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat, dtype=float))
    return mat.reshape(3, 3)


def matrix_to_quat(mat: np.ndarray) -> tuple[float, float, float, float]:
    """The unit quaternion ``(w, x, y, z)`` of a rotation matrix, with ``w >= 0`` (MuJoCo's ``mju_mat2Quat``)."""
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(mat, dtype=float).reshape(9))
    if quat[0] < 0.0:
        quat = -quat
    w, x, y, z = quat.tolist()
    return (w, x, y, z)


def rotation_log(mat: np.ndarray) -> np.ndarray:
    """The SO(3) log of a rotation matrix: its rotation vector [rad], (3,), angle in ``[0, pi]``.

    Through the quaternion with ``w >= 0``: ``2 atan2(|v|, w) v / |v|``, exact at small angles and near pi.
    """
    w, x, y, z = matrix_to_quat(mat)
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-300:
        return np.zeros(3)
    angle = 2.0 * math.atan2(s, w)
    return np.array([x, y, z]) * (angle / s)


def _any_perpendicular(a: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to the unit vector ``a``."""
    other = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    p = np.cross(a, other)
    return p / np.linalg.norm(p)


def axis_error(axis: np.ndarray, goal_axis: np.ndarray) -> np.ndarray:
    """The shortest rotation vector [rad] that turns the unit ``axis`` onto the unit ``goal_axis``, (3,).

    Perpendicular to ``axis``; for opposite axes, a half turn about a direction perpendicular to it.
    """
    c = np.cross(axis, goal_axis)
    s = float(np.linalg.norm(c))
    cos = float(np.dot(axis, goal_axis))
    if s > 1e-12:
        return c * (math.atan2(s, cos) / s)
    if cos > 0.0:
        return np.zeros(3)
    return math.pi * _any_perpendicular(np.asarray(axis, dtype=float))


@dataclasses.dataclass(frozen=True)
class OrientationGoal:
    """What the tip frame's orientation should be: the full pose or the tool axis (module docstring).

    Build with :meth:`pose` or :meth:`tool_axis` (their inputs checked and normalised).

    Attributes:
        kind: 'pose' or 'axis'.
        quat: The goal frame's orientation ``(w, x, y, z)`` in the world (for 'pose'), or None.
        axis: The goal tool axis, unit, in the world: for 'pose' the goal frame's z axis.
    """

    kind: str
    quat: tuple[float, float, float, float] | None
    axis: tuple[float, float, float]

    @classmethod
    def pose(cls, quat: object, field: str = "goal_quat") -> OrientationGoal:
        """The full pose: the tip frame's orientation, a quaternion ``(w, x, y, z)`` (normalised here)."""
        q = check_quaternion(quat, field)
        zx, zy, zz = quat_to_matrix(q)[:, 2].tolist()
        return cls("pose", q, (zx, zy, zz))

    @classmethod
    def tool_axis(cls, axis: object, field: str = "goal_axis") -> OrientationGoal:
        """The tool axis direction alone (roll free), normalised here."""
        return cls("axis", None, check_axis(axis, field))

    @property
    def full(self) -> bool:
        """Whether it is the full pose (3 rotational degrees of freedom) rather than the axis (2)."""
        return self.kind == "pose"

    @property
    def matrix(self) -> np.ndarray:
        """The goal frame's rotation matrix (3, 3), a new array: the pose's; for an axis goal, a frame whose z
        is the axis."""
        return self._matrix.copy()

    @functools.cached_property
    def _matrix(self) -> np.ndarray:
        if self.quat is not None:
            return quat_to_matrix(self.quat)
        z = np.asarray(self.axis)
        x = _any_perpendicular(z)
        return np.column_stack([x, np.cross(z, x), z])

    @functools.cached_property
    def _axis_array(self) -> np.ndarray:
        return np.asarray(self.axis, dtype=float)

    def error(self, tip_matrix: np.ndarray) -> np.ndarray:
        """The orientation error [rad], a world rotation vector (module docstring), of the tip frame ``tip_matrix``.

        Args:
            tip_matrix: The tip frame's rotation in the world, (3, 3) or MuJoCo's row-major (9,).
        """
        tip = np.asarray(tip_matrix, dtype=float).reshape(3, 3)
        if self.quat is not None:
            return rotation_log(self._matrix @ tip.T)
        return axis_error(tip[:, 2], self._axis_array)

    def error_deg(self, tip_matrix: np.ndarray) -> float:
        """The orientation error's angle [deg] (:meth:`error`)."""
        return math.degrees(float(np.linalg.norm(self.error(tip_matrix))))

    def to_dict(self) -> dict[str, object]:
        """The goal as JSON-ready builtins: its kind and its quaternion or axis."""
        if self.quat is not None:
            return {"kind": self.kind, "quat": list(self.quat)}
        return {"kind": self.kind, "axis": list(self.axis)}
