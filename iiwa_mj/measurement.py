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
    Views into the last ``MjData`` read are kept, so that a tick copies
    without slicing anew.

    Args:
        arm: The loaded model.
    """

    def __init__(self, arm: ArmModel) -> None:
        self._arm = arm
        n = arm.nq
        nv = arm.model.nv
        dofs = np.asarray(arm.dof_adr)
        qpos = np.asarray(arm.qpos_adr)
        # The arm's joints are the model's first dofs: the Jacobian buffers
        # can then be the measurement's own (no copy). Otherwise copy columns.
        self._direct = nv == n and bool(np.all(dofs == np.arange(n)))
        self._qpos_slice = _as_slice(qpos)
        self._dof_slice = _as_slice(dofs)
        jac_pos = np.zeros((3, nv))
        jac_rot = np.zeros((3, nv))
        self._jacp_full, self._jacr_full = jac_pos, jac_rot
        self.measurement = Measurement(
            q=np.zeros(n),
            qdot=np.zeros(n),
            tip=np.zeros(3),
            tool_axis=np.zeros(3),
            jac_pos=jac_pos if self._direct else np.zeros((3, n)),
            jac_rot=jac_rot if self._direct else np.zeros((3, n)),
        )
        self._data: mujoco.MjData | None = None

    def _bind(self, data: mujoco.MjData) -> None:
        arm = self._arm
        self._data = data
        self._q_src = data.qpos[self._qpos_slice] if self._qpos_slice is not None else None
        self._qdot_src = data.qvel[self._dof_slice] if self._dof_slice is not None else None
        self._tip_src = data.site_xpos[arm.tip_site_id]
        # Column z of the row-major 3x3 site rotation: entries 2, 5, 8.
        self._axis_src = data.site_xmat[arm.tip_site_id][2::3]

    def read(self, data: mujoco.MjData) -> Measurement:
        """Fills and returns the measurement from ``data``: state, then Jacobians."""
        self.read_state(data)
        return self.read_jacobians(data)

    def read_state(self, data: mujoco.MjData) -> Measurement:
        """Fills the joint state, tip and tool axis (not the Jacobians)."""
        if data is not self._data:
            self._bind(data)
        arm, m = self._arm, self.measurement
        if self._q_src is not None:
            np.copyto(m.q, self._q_src)
        else:
            np.take(data.qpos, arm.qpos_adr, out=m.q)
        if self._qdot_src is not None:
            np.copyto(m.qdot, self._qdot_src)
        else:
            np.take(data.qvel, arm.dof_adr, out=m.qdot)
        np.copyto(m.tip, self._tip_src)
        np.copyto(m.tool_axis, self._axis_src)
        return m

    def read_jacobians(self, data: mujoco.MjData) -> Measurement:
        """Fills the tip Jacobians ``Jp`` and ``Jr`` (``mj_jacSite``)."""
        arm, m = self._arm, self.measurement
        mujoco.mj_jacSite(arm.model, data, self._jacp_full, self._jacr_full, arm.tip_site_id)
        if not self._direct:
            np.take(self._jacp_full, arm.dof_adr, axis=1, out=m.jac_pos)
            np.take(self._jacr_full, arm.dof_adr, axis=1, out=m.jac_rot)
        return m


def _as_slice(index: np.ndarray) -> slice | None:
    """The contiguous range ``index`` covers, or None."""
    lo = int(index[0])
    if np.array_equal(index, np.arange(lo, lo + len(index))):
        return slice(lo, lo + len(index))
    return None
