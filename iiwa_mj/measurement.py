"""What the controller sees each tick, read from the simulation state as sensors would give it."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from iiwa_mj.model import ArmModel


@dataclasses.dataclass(frozen=True)
class Measurement:
    """One tick's measured state. The arrays are the sensor's buffers:
    valid until its next :meth:`Sensor.read`; copy what you keep.

    Attributes:
        q: Joint angles [rad], (7,).
        qdot: Joint speeds [rad/s], (7,).
        tip: Tool tip position in the world [m], (3,).
        tool_axis: Tool axis ``R z`` in the world, unit, (3,).
        jac_pos: Tip linear-velocity Jacobian ``Jp`` [m/rad], (3, 7).
        jac_rot: Tip angular-velocity Jacobian ``Jr`` [1], (3, 7).
    """

    q: np.ndarray
    qdot: np.ndarray
    tip: np.ndarray
    tool_axis: np.ndarray
    jac_pos: np.ndarray
    jac_rot: np.ndarray


class Sensor:
    """Reads a :class:`Measurement` from ``MjData`` into reused buffers.

    The data's position-dependent quantities must be current for its qpos
    (after ``mj_step1``, ``mj_forward`` or ``mj_kinematics`` + ``mj_comPos``).

    Args:
        arm: The loaded model.
    """

    def __init__(self, arm: ArmModel) -> None:
        self._arm = arm
        nv = arm.model.nv
        self._jacp_full = np.zeros((3, nv))
        self._jacr_full = np.zeros((3, nv))
        self._dofs = np.asarray(arm.dof_adr)
        self._contiguous = bool(np.all(self._dofs == np.arange(self._dofs[0], self._dofs[0] + arm.nq)))
        n = arm.nq
        self.measurement = Measurement(
            q=np.zeros(n),
            qdot=np.zeros(n),
            tip=np.zeros(3),
            tool_axis=np.zeros(3),
            jac_pos=np.zeros((3, n)),
            jac_rot=np.zeros((3, n)),
        )

    def read(self, data: mujoco.MjData) -> Measurement:
        """Fills and returns the measurement from ``data``."""
        arm, m = self._arm, self.measurement
        np.take(data.qpos, arm.qpos_adr, out=m.q)
        np.take(data.qvel, arm.dof_adr, out=m.qdot)
        site = arm.tip_site_id
        m.tip[:] = data.site_xpos[site]
        xmat = data.site_xmat[site]
        m.tool_axis[0], m.tool_axis[1], m.tool_axis[2] = xmat[2], xmat[5], xmat[8]
        mujoco.mj_jacSite(arm.model, data, self._jacp_full, self._jacr_full, site)
        if self._contiguous:
            lo = self._dofs[0]
            m.jac_pos[:] = self._jacp_full[:, lo : lo + arm.nq]
            m.jac_rot[:] = self._jacr_full[:, lo : lo + arm.nq]
        else:
            np.take(self._jacp_full, self._dofs, axis=1, out=m.jac_pos)
            np.take(self._jacr_full, self._dofs, axis=1, out=m.jac_rot)
        return m
