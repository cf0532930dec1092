"""The loop's collision guard: measures the pairs each tick and writes the QP's distance rows."""

from __future__ import annotations

from typing import Protocol

import mujoco
import numpy as np

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.control.collision.pairs import PAIR_KINDS, CollisionPair
from iiwa_mj.control.collision.rows import DistanceRows
from iiwa_mj.validation import finite_number

DEFAULT_SAFETY_M = 0.01
"""``d_s``: the distance the controller keeps every pair at [m]."""

DEFAULT_DETECT_M = 0.12
"""``d_i``: the distance at which a floor or obstacle pair's row starts to act [m].

The servos lag their command by ``tau`` (about 0.1 s on the iiwa): a geom
closing at the tip speed cap, 0.5 m/s, covers some 50 mm after its command
stops; the rows must act before that, from ``d_s + 50 mm`` and a margin on.
"""

SELF_DETECT_M = 0.05
"""``d_i`` of the arm's own pairs [m] (at most ``detect_m``): two links close on each other more slowly than
a link closes on the floor, and the links next but one to each other are always within some 0.1 m (the wrist's
two capsules 15 to 45 mm apart): a larger ``d_i`` would keep their rows acting all the time for nothing."""

DEFAULT_APPROACH_SPEED = 0.25
"""The fastest a pair may close at ``d_i`` [m/s]: ``xi = DEFAULT_APPROACH_SPEED * dt`` a tick, half the
tip speed cap (at 0.5 m/s, from random starts, the servos' lag carried a geom up to 5.7 mm inside ``d_s``)."""

HEADED_LAGS = 2.0
"""How far ahead a pair's distance is taken, in servo lags: ``d' = d + HEADED_LAGS tau ddot``. One lag is where a
first-order servo coasts to; position servos of finite stiffness under a load that grows as the arm descends
(a folded arm swinging out over the floor) sag on past it, at up to 1.7 times the commanded speed in the
collision study, and one lag let such arms reach 1.2 mm inside ``d_s``."""

RECOVERY_S = 0.01
"""Headed inside ``d_s``, a pair's row asks it to open by ``(dt / RECOVERY_S) (d_s - d')`` a tick, ``d'`` where it
is headed: a fifth of the way back a tick at 500 Hz. The damper's own slope, ``xi / (d_i - d_s)`` (a 0.4 s time
constant), let a folded arm swinging out over the floor sag 7 mm inside ``d_s`` while its servos took up the
growing load; 0.1 s still let one sink 4 mm, 0.02 s 1 mm; at 0.01 s the 520 runs of the collision study all stay
within 0.5 mm of ``d_s``."""

RECOVERY_MAX_SHARE = 0.5
"""At most this share of the way back a tick (at 200 Hz and below): a whole share would ask for the
penetration and the servo lag's worth in one tick."""

DISTANCE_SLOTS = 8
"""Distance rows the QP takes in a tick: the nearest acting pairs, where more act."""

BLOCKED_MARGIN_M = 2e-3
"""A run that stalls with a pair within ``d_s`` plus this [m] ends ``blocked``."""


class DistanceSink(Protocol):
    """Where the guard writes a tick's rows: the QP's distance slots (``blocks.distance.DistanceSlots``)."""

    slots: int
    """How many rows a tick may set."""
    count: int
    """Rows set this tick."""

    def set_rows(self, coeffs: np.ndarray, lower_m: np.ndarray | list[float]) -> None:
        """Sets this tick's rows ``coeffs @ dq >= lower_m`` [m/rad, m] in the first slots; the others stay empty."""


class CollisionGuard:
    """The loop's collision rows: measures the pairs each tick and sets the QP's distance rows.

    Each :meth:`update` fills the pairs' rows (:class:`DistanceRows`), takes
    the nearest acting ones (at most the sink's slots) and writes them into
    the QP's slots with their bounds taken where the arm is headed: the servos
    lag the command by ``tau`` (``servo_lag_s``), so a pair closing at
    ``ddot = n . (J_b - J_a) qdot`` is, in effect, nearer than it is, and the
    bound is ``-xi (d' - d_s) / (d_i - d_s)`` with ``d' = d + HEADED_LAGS tau
    ddot``, as the fixture takes the tip where it is headed. Headed inside
    ``d_s`` (``d' < d_s``) the bound is the steeper ``(dt /
    RECOVERY_S) (d_s - d')``: position servos of finite stiffness sag further
    as the load on them grows (a folded arm swinging out over the floor), and
    the damper's own slope let such an arm sink 7 mm inside ``d_s`` before its
    command had opened the gap far enough for the servos to hold it.

    It also keeps the run's figures: the smallest distance of each kind, the
    ticks a row acted, and the ticks a commanded answer broke a row (its
    slack gave, :meth:`count`).

    Args:
        arm: The loaded arm (its model holds any obstacles).
        pairs: The pairs to keep apart.
        slots: The QP's distance slots, written each tick.
        dt: The control period [s].
        safety_m, detect_m, approach_speed: ``d_s`` [m], ``d_i`` [m], and the
            closing speed allowed at ``d_i`` [m/s].
        separated: The proofs of the pairs left out of ``pairs``
            (``separation.run_pairs``), kept for the run's figures.
    """

    def __init__(
        self,
        arm: ArmModel,
        pairs: tuple[CollisionPair, ...],
        slots: DistanceSink,
        dt: float,
        *,
        safety_m: float = DEFAULT_SAFETY_M,
        detect_m: float = DEFAULT_DETECT_M,
        approach_speed: float = DEFAULT_APPROACH_SPEED,
        separated: tuple[object, ...] = (),
    ) -> None:
        self.separated = tuple(separated)
        """The pairs left out because they are proven to stay ``d_s`` apart (``collision.separation``)."""
        approach_speed = finite_number(approach_speed, "approach_speed", minimum=0.0, strict=True, unit="m/s")
        self.rows = DistanceRows(
            arm,
            pairs,
            safety_m=safety_m,
            detect_m=detect_m,
            gain_m=approach_speed * dt,
            self_detect_m=min(detect_m, SELF_DETECT_M) if min(detect_m, SELF_DETECT_M) > safety_m else detect_m,
        )
        self.sink = slots
        """The QP's distance slots this guard writes."""
        n = arm.nq
        self._slots = slots.slots
        self._lag = HEADED_LAGS * float(arm.servo_lag_s)
        self._coeffs = np.zeros((self._slots, n))
        self._lower = np.zeros(self._slots)
        # The first c slots' buffers for each count c, views made once.
        self._coeffs_views = [self._coeffs[:c] for c in range(self._slots + 1)]
        self._lower_views = [self._lower[:c] for c in range(self._slots + 1)]
        self._lag_scale = (self.rows.scale * self._lag).tolist()  # xi HEADED_LAGS tau / (d_i - d_s) of each pair
        # Inside d_s the bound is min(RECOVERY_MAX_SHARE, dt / RECOVERY_S) (d_s - d'): the damper's slope times this.
        self._recovery = np.maximum(1.0, min(RECOVERY_MAX_SHARE, dt / RECOVERY_S) / self.rows.scale).tolist()
        self._safety = self.rows.safety_m
        self.min_m = list(self.rows.minima_start)  # what the first fill (every pair measured) reads at the most
        """The smallest distance of each kind over the run [m] (``PAIR_KINDS`` order; ``d_i`` where never nearer)."""
        self.active_ticks = 0
        """Ticks at which a distance row acted."""
        self.relaxed_ticks = 0
        """Ticks whose commanded answer broke a distance row (its slack gave)."""
        self._kinds_present = {p.kind for p in pairs}

    def update(self, data: mujoco.MjData, qdot: np.ndarray) -> int:
        """Measures the pairs in ``data`` and writes this tick's distance rows; returns how many were set."""
        rows = self.rows
        acting = rows.fill(data)
        if rows.within:  # else every kind reads d_i (or nothing was measured): no minimum moves
            minima, best = rows.kind_minima, self.min_m
            for k in range(len(best)):
                if minima[k] < best[k]:
                    best[k] = minima[k]
        sink = self.sink
        if acting == 0:
            if sink.count:
                sink.set_rows(self._coeffs_views[0], self._lower_views[0])
            return 0
        self.active_ticks += 1
        chosen = rows.acting
        distance = rows.distance_floats
        if acting > self._slots:
            chosen = sorted(chosen, key=distance.__getitem__)[: self._slots]
        count = len(chosen)
        coeffs, lower = self._coeffs_views[count], self._lower_views[count]
        rows.coeffs.take(chosen, axis=0, out=coeffs, mode="clip")
        # d' = d + HEADED_LAGS tau ddot: where the arm is headed. The fill's bound is -xi (d - d_s) / (d_i - d_s);
        # this one's is that less xi HEADED_LAGS tau ddot / (d_i - d_s), ddot = coeffs @ qdot.
        coeffs.dot(qdot, out=lower)
        lag_scale, fill_lower, recovery = self._lag_scale, rows.lower_floats, self._recovery
        bounds = lower.tolist()  # the rates ddot, then the bounds, in Python floats
        for slot in range(count):
            i = chosen[slot]
            bound = fill_lower[i] - lag_scale[i] * bounds[slot]
            # Headed inside d_s: open at the recovery rate, not the damper's slope (RECOVERY_S).
            bounds[slot] = bound * recovery[i] if bound > 0.0 else bound
        sink.set_rows(coeffs, bounds)
        return count

    def count(self, relaxed: bool) -> None:
        """Counts a tick's commanded answer (``Solution.distance_relaxed``)."""
        if relaxed:
            self.relaxed_ticks += 1

    @property
    def nearest_now_m(self) -> float:
        """The smallest distance of any pair at the last update [m]: the nearest acting row's, else ``d_i``."""
        rows = self.rows
        distance = rows.distance_floats
        return float(min((distance[i] for i in rows.acting), default=rows.detect_m))

    @property
    def blocked(self) -> bool:
        """Whether a pair is now within ``d_s + BLOCKED_MARGIN_M`` (a stall here is the geometry's doing)."""
        return self.nearest_now_m <= self._safety + BLOCKED_MARGIN_M

    def minima(self) -> dict[str, float | None]:
        """The run's smallest distance of each kind [m]; None for a kind with no pairs."""
        return {kind: (self.min_m[k] if kind in self._kinds_present else None) for k, kind in enumerate(PAIR_KINDS)}
