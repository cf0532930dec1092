"""Where everything sits in stage 1's QP: the variables' scaling, the rows and columns, and the fixed CSC patterns.

Stage 1 is solved over ``x = (z, y[, sigma / f], tau_1 / f, ..., tau_K / f)``
(docs/controller.md, "Scaling"): ``z = dq / s`` with ``s = qdot_max dt``, the
tip step ``y`` in units of ``f = sqrt(mean(s^2))`` metres, the fixture's slack
``sigma`` and the distance slots' slacks ``tau_i``. Its rows, in order: the
joint box (one a joint), the three tip-step rows, with a fixture the slack's
bound and one row a face, then one row a distance slot. The patterns built
here never change; each row block (:mod:`iiwa_mj.control.blocks`) gets views
of its own entries.
"""

from __future__ import annotations

import dataclasses

import numpy as np

SLACK_WEIGHT = 1e8
"""Cost ``W`` of the fixture's slack (``W sigma^2 / 2`` in the scaled objective,
where a residual of one step, ``f`` metres, costs about 1): the fixture gives
only where it must. No linear term: it would set the scale of OSQP's relative
dual tolerance far above the joints' terms and stop it early."""

DISTANCE_SLACK_WEIGHT = 1e8
"""Cost ``V`` of each distance row's slack ``tau_i`` (as ``SLACK_WEIGHT``): a
distance row gives only where the joint limits leave it no other way."""

INFINITY = 1e30
"""OSQP's infinity (OSQP_INFTY): an absent bound."""


@dataclasses.dataclass(frozen=True)
class Scaling:
    """How stage 1's variables are scaled (module docstring).

    Attributes:
        scale: ``s = qdot_max dt``, the increment per unit of ``z`` [rad], (n,).
        inv_scale: ``1 / s``, (n,).
        f: Metres per unit of the tip step ``y``, of ``sigma`` and of each ``tau``.
        inv_f: ``1 / f``.
        col_scale: ``s / f``: what turns a row in ``dq`` [m/rad] into one in ``z`` (units of ``f``), (n,).
    """

    scale: np.ndarray
    inv_scale: np.ndarray
    f: float
    inv_f: float
    col_scale: np.ndarray

    @classmethod
    def of(cls, qdot_max: np.ndarray, dt: float) -> Scaling:
        """The scaling for speed limits ``qdot_max`` [rad/s] and period ``dt`` [s]."""
        scale = qdot_max * dt
        f = float(np.sqrt(np.mean(scale**2)))
        return cls(scale=scale, inv_scale=1.0 / scale, f=f, inv_f=1.0 / f, col_scale=scale / f)


@dataclasses.dataclass(frozen=True)
class Layout:
    """Stage 1's indices: how many variables and rows, and where each block's start.

    Attributes:
        n: Joints.
        faces: The fixture's face rows (0 without a fixture).
        slots: Distance-row slots (0 without).
        has_slack: Whether there is a fixture, and so its slack ``sigma``.
    """

    n: int
    faces: int
    slots: int
    has_slack: bool

    @property
    def nx(self) -> int:
        """Variables of the full QP."""
        return self.n + 3 + int(self.has_slack) + self.slots

    @property
    def free_nx(self) -> int:
        """Variables (and rows) of the free QP: ``z`` and ``y``."""
        return self.n + 3

    @property
    def m(self) -> int:
        """Rows of the full QP."""
        return self.n + 3 + (1 + self.faces if self.has_slack else 0) + self.slots

    @property
    def slack_index(self) -> int:
        """Index of ``sigma`` in ``x`` and of its bound row (-1 without a fixture)."""
        return self.n + 3 if self.has_slack else -1

    @property
    def tau_index(self) -> int:
        """Index in ``x`` of the first slot's slack (-1 without slots)."""
        return self.n + 3 + int(self.has_slack) if self.slots else -1

    @property
    def face_row0(self) -> int:
        """First face row (with a fixture)."""
        return self.n + 4

    @property
    def dist_row0(self) -> int:
        """First distance row."""
        return self.n + 3 + (1 + self.faces if self.has_slack else 0)

    @property
    def has_full(self) -> bool:
        """Whether there is a full QP beside the free one (a fixture, or distance slots)."""
        return self.has_slack or self.slots > 0


@dataclasses.dataclass(frozen=True)
class CscPattern:
    """A CSC matrix's fixed pattern and its data buffer (refilled in place)."""

    indices: np.ndarray
    indptr: np.ndarray
    data: np.ndarray


def stage_one_P(layout: Layout, damping_diag: np.ndarray) -> CscPattern:
    """Stage 1's diagonal ``P = blockdiag(D^2, I[, W], V I_K)``: constant, the damping's ``D^2`` first."""
    n, nx = layout.n, layout.nx
    data = np.zeros(nx)
    data[:n] = damping_diag
    data[n : n + 3] = 1.0
    if layout.has_slack:
        data[layout.slack_index] = SLACK_WEIGHT
    if layout.slots:
        data[layout.tau_index :] = DISTANCE_SLACK_WEIGHT
    return CscPattern(np.arange(nx, dtype=np.int32), np.arange(nx + 1, dtype=np.int32), data)


def stage_one_A(layout: Layout, directions: np.ndarray | None) -> CscPattern:
    """Stage 1's full ``A``, column by column.

    ``z_j``: its box row, the three tip-step rows, then one entry a distance
    row; ``y_i``: its tip-step row (-1) and the faces (``u_k``); ``sigma``: its
    bound row and the faces (-1); ``tau_i``: its distance row alone (+1).
    """
    n, slots, k = layout.n, layout.slots, layout.faces
    face_rows = np.arange(layout.face_row0, layout.face_row0 + k)
    dist_rows = np.arange(layout.dist_row0, layout.dist_row0 + slots)
    indices = [np.concatenate([[j, n, n + 1, n + 2], dist_rows]) for j in range(n)]
    data = [np.concatenate([[1.0, 0.0, 0.0, 0.0], np.zeros(slots)]) for _ in range(n)]
    for i in range(3):
        indices.append(np.concatenate([[n + i], face_rows]))
        data.append(np.concatenate([[-1.0], directions[:, i] if directions is not None else []]))
    if layout.has_slack:
        indices.append(np.concatenate([[n + 3], face_rows]))
        data.append(np.concatenate([[1.0], -np.ones(k)]))
    for row in dist_rows:
        indices.append(np.array([row]))
        data.append(np.ones(1))
    return CscPattern(
        np.concatenate(indices).astype(np.int32),
        np.concatenate([[0], np.cumsum([len(i) for i in indices])]).astype(np.int32),
        np.concatenate(data),
    )


def free_A(layout: Layout, full: CscPattern) -> CscPattern:
    """The free QP's ``A`` (no faces, no slacks): the box and the tip-step rows.

    It holds the per-tick tip-step entries ``Jp S / f`` that the full QP copies
    when it runs; without a full QP it is the full one.
    """
    if not layout.has_full:
        return full
    n = layout.n
    cols = [np.array([j, n, n + 1, n + 2]) for j in range(n)] + [np.array([n + i]) for i in range(3)]
    return CscPattern(
        np.concatenate(cols).astype(np.int32),
        np.concatenate([[0], np.cumsum([len(c) for c in cols])]).astype(np.int32),
        np.concatenate([np.tile([1.0, 0.0, 0.0, 0.0], n), -np.ones(3)]),
    )
