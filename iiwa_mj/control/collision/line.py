"""Certified joint lines: a straight joint-space line on which no watched pair comes nearer than a clearance.

Along the line ``q(s) = q0 + s (q1 - q0)``, ``s`` in [0, 1], a pair's distance
changes at most ``sum_j L_j |q1_j - q0_j|`` per unit of ``s``
(:class:`~iiwa_mj.control.collision.pairs.PairMotion`'s Lipschitz bound). So
from a point where the pair is ``d`` apart, a step of ``(d - c) / rate`` in
``s`` cannot bring it nearer than ``c``. :meth:`LineCertifier.certify` walks
the line by the smallest such step over the pairs, measuring them afresh
(``mj_geomDistance``) at every point it stops: a line it certifies is clear by
``c`` everywhere on it, not only where it looked. A pair already nearer than
``c``, or one whose steps shrink below ``MIN_STEP`` (the line grazes it),
fails the line.

The clearance is one number for every pair, or one per pair. Per pair is what
a move that starts too near needs: an arm parked at the safety distance by the
rows, or pushed inside it, fails every line at one clearance, even one that
leaves. :meth:`LineCertifier.thresholds` lowers each pair's threshold to what
it is at the start (less a little), so that such a pair may stay or move away,
never come nearer; the planner (:mod:`iiwa_mj.control.planner`) checks its
states (:meth:`LineCertifier.clear`) and its edges against the same numbers.
"""

from __future__ import annotations

import mujoco
import numpy as np

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.control.collision.pairs import CollisionPair, pair_motion
from iiwa_mj.errors import InvalidInputError

MIN_STEP = 1e-4
"""Smallest step in ``s`` the walk takes: a line whose certified steps shrink below it is refused."""

MAX_STEPS = 2000
"""Most points the walk measures before it refuses the line."""

BELOW_M = 5e-4
"""How far below its distance at the start :meth:`LineCertifier.thresholds` sets a near pair's threshold [m]:
room for the walk's steps, which shrink to nothing at a threshold the pair already sits on."""

DISTMAX_M = 1.0
"""Farthest distance :meth:`LineCertifier.distances` measures by default [m]; farther pairs read it."""


class LineCertifier:
    """Certifies straight joint lines of ``arm`` against ``pairs`` (module docstring), on its own ``MjData``.

    Pairs the arm's hinges do not move alone (no Lipschitz bound: a mocap body's, say) are left out:
    :attr:`pairs` are the ones kept, :attr:`kept` their indices among the given ``pairs``, and per-pair
    thresholds follow :attr:`pairs`' order.

    Args:
        arm: The arm (its model is only read).
        pairs: The watched pairs.
    """

    def __init__(self, arm: ArmModel, pairs: tuple[CollisionPair, ...]) -> None:
        self._arm = arm
        self._data = mujoco.MjData(arm.model)
        self._pairs: list[tuple[CollisionPair, np.ndarray, np.ndarray]] = []
        kept = []
        for index, pair in enumerate(pairs):
            motion = pair_motion(arm, pair)
            if motion.reason:
                continue
            kept.append(index)
            self._pairs.append((pair, np.array(motion.joints, dtype=int), np.array(motion.lipschitz)))
        self.kept: tuple[int, ...] = tuple(kept)
        """Index, among the pairs given, of each pair kept (:attr:`pairs`' order)."""
        self.pairs: tuple[CollisionPair, ...] = tuple(p for p, _, _ in self._pairs)
        """The pairs certified: those given that have a Lipschitz bound, in the given order."""
        self.checks = 0
        """Lines checked so far."""

    def certify(self, q0: np.ndarray, q1: np.ndarray, clearance_m: float | np.ndarray) -> bool:
        """Whether every pair stays at least its clearance apart on the line from ``q0`` to ``q1`` [rad].

        Args:
            q0: Where the line starts [rad], (n,).
            q1: Where it ends [rad], (n,).
            clearance_m: The clearance [m]: one for every pair, or one per pair (:attr:`pairs`' order;
                :meth:`thresholds` makes them).

        Returns:
            True only if no pair comes nearer than its clearance anywhere on the line.

        Raises:
            InvalidInputError: Naming 'clearance_m' when an array of it is not one number per pair, or holds NaN.
        """
        self.checks += 1
        arm, model, data = self._arm, self._arm.model, self._data
        clearances = self._clearances(clearance_m)
        q0 = np.asarray(q0, dtype=float)
        dq = np.asarray(q1, dtype=float) - q0
        span = np.abs(dq)
        rates = [float(lip @ span[joints]) for _, joints, lip in self._pairs]
        distmax = max(clearances, default=0.0) + 1.0
        s = 0.0
        for _ in range(MAX_STEPS):
            data.qpos[arm.qpos_adr] = q0 + s * dq
            mujoco.mj_kinematics(model, data)
            step = 1.0
            for (pair, _, _), rate, clearance in zip(self._pairs, rates, clearances, strict=True):
                d = mujoco.mj_geomDistance(model, data, pair.geom1, pair.geom2, distmax, None)
                if d < clearance:
                    return False
                if rate > 0.0:
                    step = min(step, (d - clearance) / rate)
            if s >= 1.0:
                return True
            if step < MIN_STEP:
                return False
            s = min(1.0, s + step)
        return False

    def distances(self, q: np.ndarray, distmax_m: float = DISTMAX_M) -> np.ndarray:
        """Each pair's signed distance at ``q`` [m] (:attr:`pairs`' order; ``mj_geomDistance``).

        Args:
            q: The arm's joints [rad], (n,).
            distmax_m: Farthest distance measured [m]: a pair farther apart reads exactly this.

        Returns:
            Distances [m], (len(pairs),); negative where the geoms overlap.
        """
        model, data = self._arm.model, self._pose(q)
        return np.array(
            [mujoco.mj_geomDistance(model, data, p.geom1, p.geom2, distmax_m, None) for p, _, _ in self._pairs],
            dtype=float,
        )

    def thresholds(self, q: np.ndarray, clearance_m: float, below_m: float = BELOW_M) -> np.ndarray:
        """Per-pair clearances for moves that start at ``q``: ``min(clearance_m, d_i(q) - below_m)``.

        A pair at least ``clearance_m`` (plus ``below_m``) apart at ``q`` keeps ``clearance_m``; a nearer one
        (the arm parked at the safety distance, or inside it) may go on at no less than it started, less
        ``below_m``, so that a line leaving it certifies and one closing on it does not.

        Args:
            q: Where the moves start [rad], (n,).
            clearance_m: The clearance wanted [m].
            below_m: How far below its distance at ``q`` a near pair's threshold goes [m] (``BELOW_M``).

        Returns:
            Thresholds [m], (len(pairs),), for :meth:`certify` and :meth:`clear`; ``q`` itself is clear by them.
        """
        return np.minimum(float(clearance_m), self.distances(q, float(clearance_m) + 1.0) - float(below_m))

    def clear(self, q: np.ndarray, thresholds: float | np.ndarray) -> bool:
        """Whether every pair is at least its threshold apart at ``q`` [rad]: a point, not a line.

        Args:
            q: The arm's joints [rad], (n,).
            thresholds: The clearance [m], one for every pair or one per pair (as :meth:`certify` takes).

        Returns:
            True when no pair is nearer than its threshold.

        Raises:
            InvalidInputError: Naming 'clearance_m' when an array of them is not one number per pair, or holds NaN.
        """
        clearances = self._clearances(thresholds)
        model, data = self._arm.model, self._pose(q)
        distmax = max(clearances, default=0.0) + 1.0
        for (pair, _, _), clearance in zip(self._pairs, clearances, strict=True):
            if mujoco.mj_geomDistance(model, data, pair.geom1, pair.geom2, distmax, None) < clearance:
                return False
        return True

    def _pose(self, q: np.ndarray) -> mujoco.MjData:
        """The certifier's data with the arm at ``q`` and its kinematics done."""
        self._data.qpos[self._arm.qpos_adr] = np.asarray(q, dtype=float)
        mujoco.mj_kinematics(self._arm.model, self._data)
        return self._data

    def _clearances(self, clearance_m: float | np.ndarray) -> list[float]:
        """One clearance per pair [m], as Python floats (the walk's inner loop is scalar)."""
        if np.ndim(clearance_m) == 0:
            return [float(clearance_m)] * len(self._pairs)
        values = np.asarray(clearance_m, dtype=float)
        if values.shape != (len(self._pairs),) or np.any(np.isnan(values)):
            raise InvalidInputError(
                "clearance_m",
                f"an array of shape {values.shape}{', with NaN' if np.any(np.isnan(values)) else ''}; accepted: one"
                f" number, or one per certified pair, shape ({len(self._pairs)},), none NaN",
            )
        return values.tolist()
