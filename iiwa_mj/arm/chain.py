"""The arm in a compiled model: its joints on the chain to the control site, and each one's position servo.

An arm is the 1-DoF joints (hinge or slide) on the path from the world to the
control site's body, in chain order, or the ones named explicitly. Each must
have a position servo: a ``position`` actuator, or a ``general`` one whose gain
and bias make it one, transmitting to that joint. Everything else in the model
(a gripper, a free object, a second arm) is left as it is.
"""

from __future__ import annotations

from typing import NamedTuple

import mujoco

from iiwa_mj.errors import InvalidInputError

_JOINT_TYPES = {int(mujoco.mjtJoint.mjJNT_HINGE): "hinge", int(mujoco.mjtJoint.mjJNT_SLIDE): "slide"}
_SERVO_HELP = (
    "accepted: a <position> actuator on the joint, or a <general> one with gaintype fixed, "
    "biastype affine, gainprm[0] = kp > 0, biasprm = 0 -kp -kv (kv >= 0), gear 1 and no dynamics"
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


class Servo(NamedTuple):
    """A joint's position servo."""

    ctrl: int
    """Its actuator's index in ``ctrl``."""
    kp: float
    """Its stiffness [N m/rad or N/m]."""
    kv: float
    """Its damping [N m s/rad or N s/m]."""


def position_servo(model: mujoco.MjModel, joint_id: int) -> Servo:
    """The position servo of a joint: its actuator (ctrl) index, ``kp`` and ``kv``.

    Args:
        model: The compiled model.
        joint_id: The joint.

    Returns:
        The first actuator on the joint that is a position servo.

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
            return Servo(a, kp, float(-bias[2]))
    raise InvalidInputError("model", f"joint {model.joint(joint_id).name!r} has no position servo; {_SERVO_HELP}")
