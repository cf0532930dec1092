"""Stage 1's tip step: the rows ``Jp S z / f - y = 0`` and the position term ``c_y = (g' (t - p) - w) / f``.

``w = (v + tau a) dt`` is the feedforward of a moving goal (its velocity ``v``
and acceleration ``a``, the servos' lag ``tau``): the step the goal takes
this tick, led by the lag. A fixed goal has none, and its term is the same
floating-point number as before there was one.
"""

from __future__ import annotations

import math
from operator import sub as _sub

import numpy as np

from iiwa_mj.control.layout import Scaling

_sqrt = math.sqrt


class TipStep:
    """The tip-step rows and the position term's linear part, filled from the tick's Jacobian and tip error.

    ``g' (t - p)`` is the step target, ``g (t - p)`` shortened to at most
    ``max_tip_speed dt`` (docs/controller.md).

    Args:
        jac_entries: The rows' ``z`` entries in the free QP's ``A`` data, a
            (3, n) strided view: ``Jp S / f`` is copied into it each tick.
        c: Stage 1's linear term, whose entries ``y_index`` to ``y_index + 2`` are ``c_y``.
        y_index: Where ``y`` starts in ``x`` (``n``).
        scaling: The variables' scaling.
        gain: The per-tick gain ``g`` in (0, 1].
        max_step_m: The longest tip step a tick asks for [m].
    """

    def __init__(
        self, jac_entries: np.ndarray, c: np.ndarray, y_index: int, scaling: Scaling, gain: float, max_step_m: float
    ) -> None:
        n = jac_entries.shape[1]
        self.G = np.zeros((3, n))
        """``Jp S / f``, (3, n): the tip step per unit of ``z``, in units of ``f`` (contiguous; ``A`` holds a copy)."""
        self.c_y = c[y_index : y_index + 3]
        """``c_y``, a (3,) view of ``c``."""
        self._entries = jac_entries
        self._c = c
        self._iy = y_index
        # S / f in the Jacobian's shape: a product of two contiguous (3, n) arrays is numpy's fast path.
        self._col_scale = np.tile(scaling.col_scale, (3, 1))
        self._inv_f = scaling.inv_f
        self.gain = gain
        self._max_step = max_step_m
        self.feedforward: tuple[float, float, float] | None = None
        """``w / f`` (module docstring), or None for a goal at rest."""

    def fill(self, jac_pos: np.ndarray, tip: np.ndarray, goal: np.ndarray) -> tuple[float, float, float]:
        """Writes ``Jp S / f`` and ``c_y`` (with the feedforward) for this tick; returns ``t - p`` [m] as floats.

        Args:
            jac_pos: ``Jp`` [m/rad], (3, n).
            tip: The measured tip [m], (3,).
            goal: The goal [m], (3,).
        """
        G = self.G
        np.multiply(jac_pos, self._col_scale, out=G)
        self._entries[...] = G
        # Three-vectors in Python floats: a numpy call costs more than its arithmetic.
        ex, ey, ez = map(_sub, tip.tolist(), goal.tolist())
        gain = self.gain
        step = gain * _sqrt(ex * ex + ey * ey + ez * ez)
        factor = (gain if step <= self._max_step else gain * self._max_step / step) * self._inv_f
        c, iy, ff = self._c, self._iy, self.feedforward
        if ff is None:
            c[iy] = ex * factor
            c[iy + 1] = ey * factor
            c[iy + 2] = ez * factor
        else:
            c[iy] = ex * factor - ff[0]
            c[iy + 1] = ey * factor - ff[1]
            c[iy + 2] = ez * factor - ff[2]
        return ex, ey, ez

    def step(self, z: np.ndarray, out: np.ndarray) -> np.ndarray:
        """The tip step ``Jp S z / f`` that ``z`` makes (in units of ``f``), into ``out`` (3,)."""
        return self.G.dot(z, out=out)
