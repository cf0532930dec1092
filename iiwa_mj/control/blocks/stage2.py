"""Stage 2: the tool axis and the posture term, among the increments that keep stage 1's tip step.

Over ``x2 = (z, alpha)`` (docs/controller.md, "Strict priority"):

    min  1/2 z'(Ga'Ga + D^2 + Wp) z - (Wp z_post)'z + 1/2 |y1|^2 alpha^2 + (y1 . c_y) alpha
    s.t. the joint box,   Jp S z / f - alpha y1 = 0,   alpha_min <= alpha <= 1

with ``Ga = sqrt(r) (-[a]x Jr) S / f`` and ``y1`` stage 1's tip step. ``P2``'s
``z`` block is the dense upper triangle when ``r > 0``, its diagonal when not.
"""

from __future__ import annotations

import numpy as np

from iiwa_mj.control.blocks.faces import FixtureFaces
from iiwa_mj.control.blocks.tip import TipStep
from iiwa_mj.control.layout import CscPattern, Scaling
from iiwa_mj.control.weights import ObjectiveWeights

POSTURE_FADE_M = 0.05
"""Tip error [m] below which the posture request fades in proportion (``k`` times
``min(1, e / POSTURE_FADE_M)``), so that the arm comes to rest at the goal
rather than drift in its null space (which also turns the tool at r > 0)."""

POSTURE_BAND = 0.8
"""Fraction of each joint's half range, about its centre, inside which the
posture term leaves the joint alone (``beta``, docs/controller.md)."""

TIP_STEP_MIN_SHARE = 0.5
"""With the axis term, the least share ``alpha_min`` of stage 1's tip step stage 2 keeps (docs/controller.md)."""

ALPHA_MIN_CURVATURE = 1e-12
"""Floor on alpha's Hessian entry (``|y1|^2``, units of f^2), which is 0 at rest: keeps P2 positive definite."""

POSTURE_WEIGHT = 1.0
"""Weight [m^2/rad^2] of a joint's posture request at its limit (docs/controller.md)."""

_max = np.maximum.reduce


def tip_ray(
    tip: TipStep, z1: np.ndarray, out: np.ndarray, faces: FixtureFaces | None, min_share: float
) -> tuple[float, float, float, float, float, float]:
    """Stage 1's tip step ``y1`` for its answer ``z1`` (into ``out``) and alpha's terms on the ray ``alpha y1``.

    alpha's cost is the position term on the ray, ``1/2 ||alpha y1 + c_y||^2``: its curvature ``|y1|^2``
    (floored at ``ALPHA_MIN_CURVATURE``) and linear term ``y1 . c_y``. The tip step may be shortened (never
    turned) to ``min_share`` only with the faces off; while they act it is kept whole.

    Returns:
        ``y1`` (units of ``f``), the curvature, the linear term and alpha's lower bound, as floats.
    """
    y0, y1_, y2 = tip.G.dot(z1, out=out).tolist()
    cx, cy, cz = tip.c_y.tolist()
    yy = y0 * y0 + y1_ * y1_ + y2 * y2
    curvature = yy if yy > ALPHA_MIN_CURVATURE else ALPHA_MIN_CURVATURE
    alpha_min = min_share if faces is None or not faces.on else 1.0
    return y0, y1_, y2, curvature, y0 * cx + y1_ * cy + y2 * cz, alpha_min


def _p2_pattern(n: int, axis: bool) -> tuple[np.ndarray, np.ndarray]:
    """``P2``'s ``z`` block, column by column: the upper triangle with the axis term, else the diagonal."""
    if not axis:
        return np.arange(n), np.arange(n)
    rows, cols = np.triu_indices(n)
    order = np.lexsort((rows, cols))
    return rows[order], cols[order]


class SecondaryStage:
    """Stage 2's QP in its own buffers: the axis term, the posture term and alpha's ray (module docstring).

    The buffers exist for every problem (the joint box writes stage 2's bounds
    first); stage 2 runs only when :attr:`active` (``r > 0``, or a joint past
    the posture band this tick).

    Args:
        weights: The objective's weights.
        dt: The control period [s].
        q_lower, q_upper: The joint limits [rad], (n,).
        scaling: The variables' scaling.
        damping_diag: ``D^2``'s diagonal, (n,).
        free_A: Stage 1's free ``A``: stage 2's ``z`` columns are its first ``n``.
        tip: Stage 1's tip step (its ``Jp S / f`` and ``c_y``).
        faces: The fixture's faces, or None: with faces acting the tip step is kept whole.
    """

    has_orientation = False
    """No goal orientation here (:class:`~iiwa_mj.control.blocks.pose.PoseStage` has one)."""
    after_full = False
    """Skipped after a stage 1 that needed the full QP: no tick solves more than two QPs."""

    def __init__(
        self,
        weights: ObjectiveWeights,
        dt: float,
        q_lower: np.ndarray,
        q_upper: np.ndarray,
        scaling: Scaling,
        damping_diag: np.ndarray,
        free_A: CscPattern,
        tip: TipStep,
        faces: FixtureFaces | None,
    ) -> None:
        n = len(q_lower)
        self._n = n
        self._axis = self.has_axis = weights.r > 0.0
        self._posture = self.has_posture = weights.posture_gain_per_s > 0.0
        self.exists = self._axis or self._posture
        """Whether stage 2 exists (``r > 0`` or a posture term)."""
        self.active = self._axis
        """Whether stage 2 is to run after this tick's stage 1."""
        self._tip, self._faces = tip, faces
        self._free_A_z_flat = free_A.data[: 4 * n]
        self._init_P(n, damping_diag)
        self._init_constraints(n, free_A)
        self._min_share = TIP_STEP_MIN_SHARE if self._axis else 1.0
        self._step = np.zeros(3)
        self._init_axis(n, weights, scaling)
        self._init_posture(n, weights, dt, q_lower, q_upper, scaling)

    def _init_P(self, n: int, damping_diag: np.ndarray) -> None:
        s_rows, s_cols = _p2_pattern(n, self._axis)
        self._triu_flat = s_rows * n + s_cols
        self._diag = np.flatnonzero(s_rows == s_cols)  # where the z diagonal sits in P2's data
        counts = np.bincount(s_cols, minlength=n).tolist() + [1]
        self.P = CscPattern(
            np.concatenate([s_rows, [n]]).astype(np.int32),
            np.concatenate([[0], np.cumsum(counts)]).astype(np.int32),
            np.zeros(len(s_rows) + 1),
        )
        """``P2``: the ``z`` block, then alpha's diagonal entry."""
        self._P_z = self.P.data[: len(s_rows)]
        self._P_z[self._diag] = damping_diag
        self.P.data[-1] = 1.0
        self._damping_diag = damping_diag

    def _init_constraints(self, n: int, free_A: CscPattern) -> None:
        # A2: z_j: box row j, tip-step rows n..n+2 (stage 1's z columns); alpha: the tip-step rows (-y1), its bound row.
        self.A = CscPattern(
            np.concatenate([free_A.indices[: 4 * n], np.arange(n, n + 4)]).astype(np.int32),
            np.concatenate([free_A.indptr[: n + 1], [4 * n + 4]]).astype(np.int32),
            np.zeros(4 * n + 4),
        )
        """``A2`` (n + 4, n + 1): the box, the tip-step rows, alpha's bound."""
        self.A.data[-1] = 1.0
        self._A_z = self.A.data[: 4 * n]
        self._A_alpha = self.A.data[4 * n : 4 * n + 3]
        self.c = np.zeros(n + 1)
        """``c2``."""
        self._c_z = self.c[:n]
        self.nx, self.m = n + 1, n + 4
        self.lower = np.zeros(n + 4)
        """Stage 2's lower bounds: the box, the tip-step rows, alpha's."""
        self.upper = np.zeros(n + 4)
        """Stage 2's upper bounds."""
        self.upper[n + 3] = 1.0

    def _init_axis(self, n: int, weights: ObjectiveWeights, scaling: Scaling) -> None:
        if not self._axis:
            return
        self._G_rest = np.zeros((3 + n, n))  # [Ga; D]
        self._G_rest[3:] = np.diag(np.sqrt(weights.damping) * scaling.col_scale)
        self._G_axis = self._G_rest[:3]
        self._axis_scale = np.tile(np.sqrt(weights.r) * scaling.col_scale, (3, 1))
        self._neg_skew_a = np.zeros((3, 3))
        self._H = np.zeros((n, n))
        self._H_flat = self._H.reshape(-1)

    def _init_posture(
        self,
        n: int,
        weights: ObjectiveWeights,
        dt: float,
        q_lower: np.ndarray,
        q_upper: np.ndarray,
        scaling: Scaling,
    ) -> None:
        # The joints' centres and inverse half ranges, and what joint i's request costs: dq_post_i / s_i per unit x_i.
        half = 0.5 * (q_upper - q_lower)
        self._mid = 0.5 * (q_lower + q_upper)
        self._inv_half = 1.0 / half
        self._posture_was_on = False
        self._post_z_per_x = weights.posture_gain_per_s * dt * half * scaling.inv_scale
        self._post_w_per_x2 = POSTURE_WEIGHT / (1.0 - POSTURE_BAND) ** 2 * scaling.col_scale**2
        self._scale = scaling.scale
        self._col_scale = scaling.col_scale
        self._rho = np.zeros(n)
        self._x_post = np.zeros(n)
        self._w_post = np.zeros(n)

    def fill_axis(self, tool_axis: np.ndarray, jac_rot: np.ndarray) -> None:
        """Writes the axis term ``Ga'Ga + D^2`` into ``P2`` (call only with ``r > 0``: :attr:`has_axis`)."""
        # Ga = sqrt(r) (-[a]x Jr) S / f, since (Jr dq) x a = -[a]x Jr dq.
        a0, a1, a2 = tool_axis.tolist()
        k = self._neg_skew_a
        k[0, 1], k[0, 2] = a2, -a1
        k[1, 0], k[1, 2] = -a2, a0
        k[2, 0], k[2, 1] = a1, -a0
        # np.dot, a full-shape scale and the array's own take (its 'clip' mode
        # writes straight into out): each a fraction of the cost of matmul, a
        # broadcast and np.take's Python layer on arrays this small.
        np.dot(k, jac_rot, out=self._G_axis)
        np.multiply(self._G_axis, self._axis_scale, out=self._G_axis)
        np.dot(self._G_rest.T, self._G_rest, out=self._H)
        self._H_flat.take(self._triu_flat, out=self._P_z, mode="clip")

    def fill_posture(self, q_cmd: np.ndarray, error_m: float) -> None:
        """Writes the posture term for the command ``q_cmd`` [rad] and the tip error [m]; decides :attr:`active`.

        ``rho = (q_cmd - mid) / half``, ``x = max(0, |rho| - beta)``: a joint past
        the band is asked back at the posture gain, with a weight growing from 0
        at the band to ``POSTURE_WEIGHT`` at the limit (docs/controller.md).
        Call only with a posture term (:attr:`has_posture`).
        """
        rho, x = self._rho, self._x_post
        np.subtract(q_cmd, self._mid, out=rho)
        np.multiply(rho, self._inv_half, out=rho)
        np.abs(rho, out=x)
        x -= POSTURE_BAND
        past = float(_max(x)) > 0.0
        if past:
            np.maximum(x, 0.0, out=x)
            w = self._w_post
            np.multiply(x, x, out=w)
            w *= self._post_w_per_x2  # w S^2 / f^2: the diagonal of Wp
            # c2 = -Wp z_post with z_post = -sign(rho) k dt half x / s.
            c = self._c_z
            fade = min(1.0, error_m / POSTURE_FADE_M)
            np.multiply(x, self._post_z_per_x * fade, out=c)
            np.copysign(c, rho, out=c)
            c *= w
        elif self._posture_was_on:
            self._w_post.fill(0.0)
            self._c_z.fill(0.0)
        if past or self._posture_was_on:
            diag = self._P_z[self._diag] if self._axis else self._damping_diag
            self._P_z[self._diag] = diag + self._w_post
        self._posture_was_on = past
        self.active = self._axis or past

    def posture(self) -> tuple[np.ndarray, np.ndarray]:
        """This tick's posture term: the weights ``w`` [m^2/rad^2] and the request ``dq_post`` [rad], (n,) each.

        Zeros where a joint is inside the band, and everywhere without a posture term.
        """
        if not self._posture or not self._posture_was_on:
            return np.zeros(self._n), np.zeros(self._n)
        weights = self._w_post / self._col_scale**2
        request = -np.sign(self._rho) * self._x_post * self._post_z_per_x * self._scale
        return weights, request

    def fix_tip_step(self, z1: np.ndarray) -> tuple[float, float, float, float]:
        """Fills stage 2's tick data for stage 1's answer ``z1`` (scaled, (n,)): its tip step ``y1``, alpha's range.

        ``z1`` must lie in stage 1's box (the solver's checked answer, clipped
        onto it): then ``(z1, 1)`` is feasible in stage 2, which is therefore
        never infeasible.

        Returns:
            ``y1`` in units of ``f`` and alpha's lower bound, as floats (for the solver's check).
        """
        n = self._n
        y0, y1_, y2, curvature, linear, alpha_min = tip_ray(self._tip, z1, self._step, self._faces, self._min_share)
        self._A_z[:] = self._free_A_z_flat
        self._A_alpha[:] = (-y0, -y1_, -y2)
        self.P.data[-1] = curvature
        self.c[n] = linear
        self.lower[n + 3] = alpha_min
        return y0, y1_, y2, alpha_min

    @property
    def fixed_tip_step(self) -> np.ndarray:
        """The tip step stage 2 is held to (:meth:`fix_tip_step`), in units of ``f``, (3,) (read-only view)."""
        view = self._step.view()
        view.setflags(write=False)
        return view
