"""An arm's joint limits and reach: read from its model, narrowed by software limits, summed up to check a run by."""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import mujoco
import numpy as np

from iiwa_mj.errors import InvalidInputError
from iiwa_mj.validation import joint_limits

GOAL_REACH_FACTOR = 10.0
"""A goal farther from the shoulder than this many times the arm's reach is bad input, not an unreachable goal:
no arm can mean it (and past ~1e154 m its distance squared is not even a finite number)."""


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


def model_ranges(model: mujoco.MjModel, joint_ids: list[int], ctrl_adr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The joints' ranges in the model [rad], ``(lower, upper)``: the joint's range, narrowed to its servo's ctrlrange.

    Args:
        model: The compiled model.
        joint_ids: The arm joints.
        ctrl_adr: The ctrl index of each joint's position servo.

    Returns:
        New float arrays, (n,) each; -inf or +inf where neither bounds a joint.
    """
    lower = np.full(len(joint_ids), -np.inf)
    upper = np.full(len(joint_ids), np.inf)
    for i, j in enumerate(joint_ids):
        if model.jnt_limited[j]:
            lower[i], upper[i] = model.jnt_range[j]
        a = ctrl_adr[i]
        if model.actuator_ctrllimited[a]:  # the servo cannot be commanded past its ctrlrange
            lower[i] = max(lower[i], model.actuator_ctrlrange[a, 0])
            upper[i] = min(upper[i], model.actuator_ctrlrange[a, 1])
    return lower, upper


def arm_joint_limits(
    lower: np.ndarray,
    upper: np.ndarray,
    names: tuple[str, ...],
    soft_lower: tuple[float, ...] | None,
    soft_upper: tuple[float, ...] | None,
) -> tuple[np.ndarray, np.ndarray]:
    """The limits an arm is driven within: its model's ranges (:func:`model_ranges`), or software limits inside them.

    Args:
        lower: The model's lower limits [rad], (n,).
        upper: The model's upper limits [rad], (n,).
        names: The joints' names, for the errors.
        soft_lower: Software lower limits [rad] (an arm spec's), or None.
        soft_upper: Software upper limits [rad], or None.

    Returns:
        ``(lower, upper)`` [rad], (n,) each, finite, each lower limit below its upper.

    Raises:
        InvalidInputError: Naming 'q_lower' when a joint has no range and no
            software limits are given, or the model's range of a joint is
            empty (its servo's ctrlrange misses its range); 'q_lower' or
            'q_upper' when the software limits are malformed or leave the
            model's ranges (:func:`check_limits_within`).
    """
    unlimited = [names[i] for i in range(len(names)) if not (np.isfinite(lower[i]) and np.isfinite(upper[i]))]
    if unlimited and (soft_lower is None or soft_upper is None):
        raise InvalidInputError(
            "q_lower",
            f"joint {unlimited[0]!r} has no range in the model; accepted: a range in the MJCF, or software limits "
            "(q_lower and q_upper in the arm profile, or --q-lower and --q-upper)",
        )
    if soft_lower is None and soft_upper is None:
        return joint_limits(lower, upper, len(names))
    return check_limits_within(
        lower if soft_lower is None else soft_lower,
        upper if soft_upper is None else soft_upper,
        lower,
        upper,
        names,
    )


class Reach(NamedTuple):
    """How far an arm's tip can get: see ``ArmModel.shoulder`` and ``ArmModel.reach_m``."""

    shoulder: np.ndarray
    """The last point of the chain that never moves, in the world [m], (3,)."""
    reach_m: float
    """Farthest the tip can ever be from the shoulder [m]."""


def chain_reach(
    model: mujoco.MjModel, joint_ids: list[int], tip_site: int, lower: np.ndarray, upper: np.ndarray
) -> Reach:
    """The shoulder point and the reach radius of the chain ``joint_ids`` to ``tip_site``, read at qpos0.

    Successive hinge anchors keep their distance whatever the joints do (each
    anchor is fixed in the previous joint's body), so the chain of anchors
    bounds the tip's distance from any of them. The shoulder is the last
    anchor that lies on the axes of all the hinges before it: no joint moves
    it, and it makes the tightest such sphere. A slide adds its travel.

    Args:
        model: The compiled model.
        joint_ids: The arm joints, base first.
        tip_site: The tool tip's site.
        lower: The joints' lower limits (a slide's travel) [rad or m], (n,).
        upper: Their upper limits, (n,).

    Returns:
        The shoulder (read-only) and the reach [m].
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
    shoulder = anchors[fixed]
    shoulder.setflags(write=False)
    return Reach(shoulder, reach)
