"""Stage 1's tip step: the rows ``Jp S z / f - y = 0`` and the position term ``c_y = g' (t - p) / f``."""

from __future__ import annotations

import math

import numpy as np

from iiwa_mj.control.layout import Scaling


class TipStep:
    """The tip-step rows and the position term's linear part, filled from the tick's Jacobian and tip error.

    ``g' (t - p)`` is the step target, ``g (t - p)`` shortened to at most
    ``max_tip_speed dt`` (docs/controller.md).

    Args:
        jac_entries: The rows' ``z`` entries in the free QP's ``A`` data, a
            (3, n) view: ``Jp S / f`` is written straight into it.
        c_y: The position term's linear part, a (3,) view of ``c``.
        scaling: The variables' scaling.
        gain: The per-tick gain ``g`` in (0, 1].
        max_step_m: The longest tip step a tick asks for [m].
    """

    def __init__(self, jac_entries: np.ndarray, c_y: np.ndarray, scaling: Scaling, gain: float, max_step_m: float):
        self.G = jac_entries
        """``Jp S / f``, (3, n): the tip step per unit of ``z``, in units of ``f`` (a view of ``A``'s data)."""
        self.c_y = c_y
        self._col_scale = scaling.col_scale
        self._inv_f = scaling.inv_f
        self.gain = gain
        self._max_step = max_step_m

    def fill(self, jac_pos: np.ndarray, tip: np.ndarray, goal: np.ndarray) -> tuple[float, float, float]:
        """Writes ``Jp S / f`` and ``c_y`` for this tick; returns the tip error ``t - p`` [m] as floats.

        Args:
            jac_pos: ``Jp`` [m/rad], (3, n).
            tip: The measured tip [m], (3,).
            goal: The goal [m], (3,).
        """
        np.multiply(jac_pos, self._col_scale, out=self.G)
        # Three-vectors in Python floats: a numpy call costs more than its arithmetic.
        ex, ey, ez = tip.tolist()
        gx, gy, gz = goal.tolist()
        ex -= gx
        ey -= gy
        ez -= gz
        gain = self.gain
        step = gain * math.sqrt(ex * ex + ey * ey + ez * ez)
        factor = (gain if step <= self._max_step else gain * self._max_step / step) * self._inv_f
        self.c_y[:] = (ex * factor, ey * factor, ez * factor)
        return ex, ey, ez

    def step(self, z: np.ndarray, out: np.ndarray) -> np.ndarray:
        """The tip step ``Jp S z / f`` that ``z`` makes (in units of ``f``), into ``out`` (3,)."""
        return np.dot(self.G, z, out=out)
