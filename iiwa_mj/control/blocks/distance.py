"""The distance slots: rows ``c_i . dq >= l_i`` that keep collision pairs apart, each with a slack of its own."""

from __future__ import annotations

import math

import numpy as np

from iiwa_mj.control.layout import INFINITY, Scaling

MAX_DISTANCE_ROWS = 32
"""Most distance-row slots a problem accepts (the full QP's extra rows)."""


class DistanceSlots:
    """A fixed number of distance rows in the full QP, set each tick by the collision guard.

    Slot ``i`` is ``(c_i S / f) z + tau_i / f >= l_i / f`` with its own slack
    ``tau_i`` at the cost ``V (tau_i / f)^2 / 2`` (docs/controller.md,
    "Distance rows"). Slots past this tick's rows have zero entries and no
    bound, so the pattern never changes. Like the faces, the rows reach
    ``A`` and ``l`` only when the full QP runs (:meth:`sync`); :meth:`excess`
    measures an answer against them.

    Args:
        slots: How many slots, in ``[0, MAX_DISTANCE_ROWS]``.
        n: Joints.
        scaling: The variables' scaling.
        entries: The slots' ``z`` entries in the full QP's ``A`` data, an (n, slots) view.
        lower: The slots' lower bounds, a (slots,) view of ``l``.
    """

    def __init__(self, slots: int, n: int, scaling: Scaling, entries: np.ndarray, lower: np.ndarray) -> None:
        self.slots = slots
        """Distance-row slots of the full QP; 0: none."""
        self.count = 0
        """Rows set this tick (:meth:`set_rows`); slots past it have no bound."""
        # S / f a row at a time: a product of same-shape arrays is numpy's fast path, a broadcast is not.
        self._col_scale = np.tile(scaling.col_scale, (slots, 1))
        self._inv_f = scaling.inv_f
        self._entries = entries  # (C S / f)'
        self._lower = lower
        self._rows = np.zeros((slots, n))  # C S / f, row by row (a copy of A's entries, for the checks)
        self._bound = [0.0] * slots  # the rows' bounds / f, set rows first (Python floats)
        self._value = np.zeros(slots)
        self._stale = False  # the rows changed since they were last written into A and l
        # The first c rows of the buffers for each count c, views made once.
        self._rows_views = [self._rows[:c] for c in range(slots + 1)]
        self._scale_views = [self._col_scale[:c] for c in range(slots + 1)]
        self._value_views = [self._value[:c] for c in range(slots + 1)]
        self._written = 0  # rows with a bound in l

    @property
    def rows(self) -> np.ndarray:
        """The rows ``C S / f`` per unit of ``z``, (slots, n): the first :attr:`count` set this tick, the rest zero."""
        return self._rows

    @property
    def bounds(self) -> list[float]:
        """The rows' bounds in units of ``f``: the first :attr:`count` entries are this tick's."""
        return self._bound

    def set_rows(self, coeffs: np.ndarray, lower_m: np.ndarray | list[float]) -> None:
        """Sets this tick's rows ``coeffs @ dq >= lower_m`` in the first slots.

        Args:
            coeffs: The rows ``n . (J_b - J_a)`` [m/rad], (count, n), count at most :attr:`slots`.
            lower_m: Their bounds [m], (count,): an array, or a list of floats.
        """
        count, before = len(lower_m), self.count
        if count > self.slots:
            raise ValueError(f"{count} distance rows for {self.slots} slots")
        if count == 0 and before == 0:
            return
        rows = self._rows
        np.multiply(coeffs, self._scale_views[count], out=self._rows_views[count])  # c S / f: per unit of z
        bound, inv_f = self._bound, self._inv_f
        for j, value in enumerate(lower_m if isinstance(lower_m, list) else lower_m.tolist()):
            bound[j] = value * inv_f  # a few rows: Python floats, the same products
        if before > count:
            rows[count:before] = 0.0
        self.count = count
        self._stale = True  # A's entries and the bounds follow in sync, if the full QP runs

    def excess(self, z: np.ndarray) -> float:
        """How far the joint step ``z`` (scaled, (n,)) breaks the worst row, in units of ``f``.

        > 0: the worst row's shortfall; <= 0: every row holds (its margin); ``-inf`` with no rows set.
        """
        count = self.count
        if count == 0:
            return -math.inf
        # bound - c . z a row, their maximum; a NaN is the answer once met, as numpy's maximum has it. In Python
        # floats after the one product: cheaper than numpy's calls for a few rows, the same subtractions.
        worst = -math.inf
        values = self._rows_views[count].dot(z, out=self._value_views[count]).tolist()
        for bound, value in zip(self._bound, values, strict=False):  # the first count bounds
            shortfall = bound - value
            if shortfall > worst or shortfall != shortfall:
                worst = shortfall
                if worst != worst:
                    break
        return worst

    def share(self, z: np.ndarray) -> float:
        """The largest ``t`` in [0, 1] for which the step ``t z`` (scaled, (n,)) keeps every row set this tick.

        A row ``v t >= b`` (``v = c . z``) with ``b <= 0`` (a pair outside ``d_s``) bounds ``t`` from above
        where the step closes the pair, ``t <= b / v``; one with ``b > 0`` (a pair inside ``d_s``, to be opened)
        needs ``t >= b / v`` from a step that opens it. Returns -1 where no ``t`` in [0, 1] keeps them all (a
        pair inside that the step does not open, or opens too little); 1 with no rows set.
        """
        count = self.count
        if count == 0:
            return 1.0
        low, high = 0.0, 1.0
        values = self._rows_views[count].dot(z, out=self._value_views[count]).tolist()
        for bound, value in zip(self._bound, values, strict=False):  # the first count bounds
            if value >= bound and bound <= 0.0:
                continue  # kept by every t in [0, 1]
            if value == 0.0 or value != value:
                return -1.0  # b > 0 and the step does not open the pair, or not a number
            t = bound / value
            if value > 0.0:
                low = max(low, t)
            else:
                high = min(high, t)
        return high if low <= high else -1.0

    def sync(self) -> None:
        """Writes the rows set since the last sync into ``A`` and ``l`` (for the full QP)."""
        if not self._stale:
            return
        count, before = self.count, self._written
        self._entries[:] = self._rows.T
        self._lower[:count] = self._bound[:count]  # a list's first count floats
        if before > count:
            self._lower[count:before] = -INFINITY
        self._written = count
        self._stale = False
