"""What the controller sees each tick, read from the simulation state as sensors would give it."""

from __future__ import annotations

import dataclasses
import functools

import mujoco
import numpy as np

from iiwa_mj.arm.model import ArmModel, contiguous_slice, readonly


@dataclasses.dataclass(frozen=True)
class Measurement:
    """One tick's measured state, valid until the simulation next steps.

    ``q``, ``qdot`` and ``tool_axis`` are read-only views into ``MjData``
    (where the model lays the arm out contiguously) and ``tip``, ``jac_pos``
    and ``jac_rot`` the sensor's own buffers, refilled by each read: copy what
    you keep. ``tip`` is the sensor's copy where noise is to be added to it
    (``Sensor(copy_tip=True)``), else a read-only view of the simulation's.

    Attributes:
        q: Joint angles [rad], (7,).
        qdot: Joint speeds [rad/s], (7,).
        tip: Tool tip position in the world [m], (3,).
        tool_axis: Tool axis ``R z`` in the world, unit, (3,).
        jac_pos: Tip linear-velocity Jacobian ``Jp`` [m/rad], (3, 7).
        jac_rot: Tip angular-velocity Jacobian ``Jr`` [1], (3, 7).
        tip_matrix: The tip frame's rotation in the world, MuJoCo's row-major (9,)
            (a read-only view of ``site_xmat``), or None where not read.
    """

    q: np.ndarray
    qdot: np.ndarray
    tip: np.ndarray
    tool_axis: np.ndarray
    jac_pos: np.ndarray
    jac_rot: np.ndarray
    tip_matrix: np.ndarray | None = None


class Sensor:
    """Reads a :class:`Measurement` from ``MjData``, copying as little as it can.

    The data's position-dependent quantities must be current for its qpos
    (after ``mj_step1``, ``mj_forward`` or ``mj_kinematics`` + ``mj_comPos``).
    The measurement of the last ``MjData`` read is kept and refreshed.

    Args:
        arm: The loaded model.
        copy_tip: Whether the measurement's ``tip`` is a copy (to add noise to
            it) or, when False, a read-only view of the simulation's own.
    """

    _measurement: Measurement
    """:attr:`measurement` once bound (every read binds first): what the reads return."""

    def __init__(self, arm: ArmModel, copy_tip: bool = True) -> None:
        self._arm = arm
        self._copy_tip = copy_tip
        n = arm.nq
        nv = arm.model.nv
        dofs = np.asarray(arm.dof_adr)
        # The arm's joints are the model's first dofs: the Jacobian buffers
        # can then be the measurement's own (no copy). Otherwise copy columns.
        self._direct = nv == n and bool(np.all(dofs == np.arange(n)))
        self._qpos_slice = contiguous_slice(np.asarray(arm.qpos_adr))
        self._dof_slice = contiguous_slice(dofs)
        self._jacp_full = np.zeros((3, nv))
        self._jacr_full = np.zeros((3, nv))
        self._jac_pos = self._jacp_full if self._direct else np.zeros((3, n))
        self._jac_rot = self._jacr_full if self._direct else np.zeros((3, n))
        self._tip = np.zeros(3)
        self._data: mujoco.MjData | None = None
        self.measurement: Measurement | None = None
        """The last measurement read (None before the first read)."""

    def _bind(self, data: mujoco.MjData) -> None:
        arm = self._arm
        self._data = data
        self._q = readonly(data.qpos[self._qpos_slice]) if self._qpos_slice is not None else np.zeros(arm.nq)
        self._qdot = readonly(data.qvel[self._dof_slice]) if self._dof_slice is not None else np.zeros(arm.nq)
        self._tip_src = data.site_xpos[arm.tip_site_id]
        tip = self._tip if self._copy_tip else readonly(data.site_xpos[arm.tip_site_id])
        # Column z of the row-major 3x3 site rotation: entries 2, 5, 8.
        axis = readonly(data.site_xmat[arm.tip_site_id][2::3])
        matrix = readonly(data.site_xmat[arm.tip_site_id])
        self.measurement = self._measurement = Measurement(
            self._q, self._qdot, tip, axis, self._jac_pos, self._jac_rot, matrix
        )
        # mj_jacSite with its arguments bound: one C call a read.
        self._jac_site = functools.partial(
            mujoco.mj_jacSite, arm.model, data, self._jacp_full, self._jacr_full, arm.tip_site_id
        )

    def read(self, data: mujoco.MjData) -> Measurement:
        """Fills and returns the measurement from ``data``: state, then Jacobians."""
        self.read_state(data)
        return self.read_jacobians(data)

    def read_state(self, data: mujoco.MjData) -> Measurement:
        """Refreshes the joint state, tip and tool axis (not the Jacobians)."""
        if data is not self._data:
            self._bind(data)
        if self._qpos_slice is None:
            np.take(data.qpos, self._arm.qpos_adr, out=self._q)
        if self._dof_slice is None:
            np.take(data.qvel, self._arm.dof_adr, out=self._qdot)
        if self._copy_tip:
            self._tip[:] = self._tip_src
        return self._measurement

    def read_jacobians(self, data: mujoco.MjData) -> Measurement:
        """Fills the tip Jacobians ``Jp`` and ``Jr`` (``mj_jacSite``)."""
        if data is not self._data:
            self._bind(data)
        self._jac_site()
        if not self._direct:
            arm = self._arm
            np.take(self._jacp_full, arm.dof_adr, axis=1, out=self._jac_pos)
            np.take(self._jacr_full, arm.dof_adr, axis=1, out=self._jac_rot)
        return self._measurement
