"""Manipulability metrics of a Jacobian: isotropy, condition number, ellipsoid volume and axes."""

from __future__ import annotations

import dataclasses

import numpy as np

from iiwa_mj.sim.record import RunRecord

SINGULAR_RTOL = 100.0 * np.finfo(float).eps
"""``A = J J^T`` counts as singular where ``lambda_min <= SINGULAR_RTOL * lambda_max``.

``eigh`` resolves the eigenvalues of ``A`` only to about ``eps * lambda_max``;
below this bound ``lambda_min`` is rounding noise, so the condition number and
isotropy are reported as ``inf`` and the smallest semi-axes as 0.
"""


@dataclasses.dataclass(frozen=True)
class Manipulability:
    """The manipulability figures of one Jacobian part ``J`` (3 x n), from ``A = J J^T``.

    Attributes:
        isotropy: ``sqrt(lambda_max / lambda_min)`` (1 is isotropic; inf if singular).
        condition_number: ``lambda_max / lambda_min`` (inf if singular).
        volume: Ellipsoid volume measure ``sqrt(det A)`` (0 if singular).
        axes: Ellipsoid axes, the unit eigenvectors of ``A`` as columns,
            largest semi-axis first, a right-handed frame, (3, 3).
        semi_axes: Semi-axis lengths ``sqrt(lambda_i)``, descending, (3,);
            in the units of ``J`` (m/rad for ``Jp``, rad/rad for ``Jr``).
    """

    isotropy: float
    condition_number: float
    volume: float
    axes: np.ndarray
    semi_axes: np.ndarray


@dataclasses.dataclass(frozen=True)
class ManipulabilitySeries:
    """:class:`Manipulability` of a stack of Jacobians, one row per tick.

    Attributes:
        isotropy: (N,).
        condition_number: (N,).
        volume: (N,).
        axes: (N, 3, 3), columns are the axes, largest first.
        semi_axes: (N, 3), descending.
    """

    isotropy: np.ndarray
    condition_number: np.ndarray
    volume: np.ndarray
    axes: np.ndarray
    semi_axes: np.ndarray

    def __len__(self) -> int:
        return len(self.isotropy)

    def at(self, k: int) -> Manipulability:
        """The figures of row ``k``."""
        return Manipulability(
            isotropy=float(self.isotropy[k]),
            condition_number=float(self.condition_number[k]),
            volume=float(self.volume[k]),
            axes=self.axes[k].copy(),
            semi_axes=self.semi_axes[k].copy(),
        )


@dataclasses.dataclass(frozen=True)
class RunMetrics:
    """Per-tick manipulability of a run's tip Jacobians.

    Attributes:
        linear: From ``Jp`` (linear velocity of the tip) [m/rad].
        angular: From ``Jr`` (angular velocity of the tool).
    """

    linear: ManipulabilitySeries
    angular: ManipulabilitySeries


def manipulability_series(jacobians: np.ndarray) -> ManipulabilitySeries:
    """Manipulability of each Jacobian in a stack, in one batched ``eigh``.

    Args:
        jacobians: Jacobian parts, (N, 3, n) (or (3, n) for a single one,
            returned as a series of length 1).

    Returns:
        The figures of every row.

    Raises:
        ValueError: If ``jacobians`` is not (N, 3, n) or holds non-finite values.
    """
    jac = np.asarray(jacobians, dtype=float)
    if jac.ndim == 2:
        jac = jac[np.newaxis]
    if jac.ndim != 3 or jac.shape[1] != 3:
        raise ValueError(f"expected Jacobians of shape (N, 3, n), got {jac.shape}")
    if not np.all(np.isfinite(jac)):
        raise ValueError("Jacobians must be finite")
    gram = jac @ jac.transpose(0, 2, 1)  # (N, 3, 3), A = J J^T
    eigvals, eigvecs = np.linalg.eigh(gram)  # ascending
    eigvals = eigvals[:, ::-1]
    eigvecs = eigvecs[:, :, ::-1]
    lam_max = eigvals[:, 0]
    lam_min = eigvals[:, -1]
    singular = lam_min <= SINGULAR_RTOL * lam_max
    # lam_max == 0 (J = 0) is singular too; every eigenvalue is then noise-free 0.
    singular |= lam_max <= 0.0
    eigvals = np.where(eigvals <= SINGULAR_RTOL * lam_max[:, np.newaxis], 0.0, eigvals)
    safe_min = np.where(singular, 1.0, lam_min)
    condition = np.where(singular, np.inf, lam_max / safe_min)
    semi_axes = np.sqrt(eigvals)
    # eigh's eigenvectors may form a left-handed frame; an ellipsoid does not
    # change when one axis flips, and a rotation matrix is what renderers take.
    flip = np.linalg.det(eigvecs) < 0
    eigvecs[flip, :, 2] *= -1.0
    return ManipulabilitySeries(
        isotropy=np.sqrt(condition),
        condition_number=condition,
        volume=np.prod(semi_axes, axis=1),
        axes=eigvecs,
        semi_axes=semi_axes,
    )


def manipulability(jacobian: np.ndarray) -> Manipulability:
    """Manipulability of one Jacobian part.

    Args:
        jacobian: ``Jp`` or ``Jr``, (3, n).

    Returns:
        Its isotropy, condition number, ellipsoid volume, axes and semi-axes.

    Raises:
        ValueError: If ``jacobian`` is not (3, n) or holds non-finite values.
    """
    jac = np.asarray(jacobian, dtype=float)
    if jac.ndim != 2:
        raise ValueError(f"expected one Jacobian of shape (3, n), got {jac.shape}")
    return manipulability_series(jac).at(0)


def run_metrics(record: RunRecord) -> RunMetrics:
    """Per-tick manipulability of a recorded run.

    Args:
        record: The run; its ``jac_pos`` and ``jac_rot`` (N, 3, 7) are used.

    Returns:
        Linear (from ``jac_pos``) and angular (from ``jac_rot``) series, N rows each.
    """
    return RunMetrics(linear=manipulability_series(record.jac_pos), angular=manipulability_series(record.jac_rot))
