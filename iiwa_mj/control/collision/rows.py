"""The velocity-damper distance rows of a fixed list of pairs, filled in place each tick."""

from __future__ import annotations

import functools
import heapq
import logging
import math
from operator import add as _add
from operator import mul as _mul
from operator import sub as _sub
from typing import NamedTuple

import mujoco
import numpy as np

from iiwa_mj.arm.model import ArmModel, contiguous_slice
from iiwa_mj.control.collision.pairs import PAIR_KINDS, CollisionPair, pair_motion
from iiwa_mj.errors import InvalidInputError
from iiwa_mj.validation import finite_number

logger = logging.getLogger(__name__)

_PLANE = int(mujoco.mjtGeom.mjGEOM_PLANE)

FAR_M = 1.0
"""How far a pair's distance is measured [m] (``distmax``): a pair farther reads this; the farther a pair is
known to be, the longer the motion bound lets it go unasked."""

MAX_DETECT_M = 1.0
"""Largest accepted detection distance ``d_i`` [m]: an arm's whole length; beyond it every row always acts."""

INERT_ROW = 1e-9
"""A row whose every coefficient is below this [m/rad] moves with no joint: it is measured, not set."""

NORMAL_MIN_M = 1e-9
"""Witness points closer than this [m] give no normal of their own: their difference is rounding."""


class ClassMinima(NamedTuple):
    """The smallest signed distance of each kind of pair at one fill [m].

    A kind whose pairs are all at least ``d_i`` apart reads ``d_i`` (they were
    not measured farther); a kind with no pairs reads ``inf``.
    """

    floor_m: float
    self_m: float
    obstacle_m: float


class DistanceRows:
    """The velocity-damper rows of a fixed list of pairs, preallocated and refilled in place (docs/collisions.md).

    Each :meth:`fill` asks ``mj_geomDistance`` only for the pairs that may be
    within ``d_i``, and gives each pair within it the Jacobians of its
    witness points (``mj_jac``) and its row. Which pairs may be: a pair's
    distance changes by at most ``sum_j L_j |dq_j|`` when the joints move by
    ``dq`` (:class:`PairMotion`), so with ``L_j`` the largest over the pairs,
    a pair measured at ``d >= d_i`` cannot be within ``d_i`` until the joints
    have travelled ``sum_j L_j |dq_j| >= d - d_i`` (summed over fills) since.
    Until then it reads ``d_i``, as ``mj_geomDistance`` with ``distmax = d_i``
    would read it; a pair within ``d_i`` is asked at every fill, and a pair
    that something besides the arm's hinges moves (``PairMotion.reason``) too.
    Distances are asked up to ``FAR_M``. A fill where no pair can be within
    ``d_i`` costs one product of ``L`` with the step
    (``scripts/costs/distance_rows_cost.py`` times fills; docs/collisions.md,
    "The cost", the tick's cost with the rows). ``coeffs``, ``normal`` and ``witness`` are the
    evaluator's own, rewritten in place by each fill: copy what you keep; ``distance``, ``lower`` and
    ``active`` are new arrays at each read. Row ``i`` is pair ``i``; ``k = len(pairs)``, ``n`` the arm's
    joints.

    Attributes:
        pairs: The pairs, in row order.
        coeffs: ``n . (J_b - J_a)`` over the arm's joints [m/rad], (k, n);
            all zeros while the row does not act.
        lower: The rows' bounds ``-xi (d - d_s) / (d_i - d_s)`` [m], (k,):
            ``coeffs @ dq >= lower``; ``-inf`` while the row does not act.
        distance: Signed distance of each pair [m], (k,); ``d_i`` where the
            pair is at least that far apart.
        active: Whether each row acts (``d < d_i``), (k,).
        normal: Unit normal from geom 1 to geom 2, (k, 3); zeros while the
            row does not act.
        witness: Witness points ``a`` then ``b`` in the world [m], (k, 6);
            zeros while the row does not act.
        unresolved: Rows so far left without a bound for want of a normal
            (touching geoms with coinciding centres).

    Args:
        arm: The loaded model.
        pairs: The pairs (``default_pairs``, ``obstacle_pairs``), each once.
        safety_m: ``d_s``, the distance a pair is kept at [m], >= 0.
        detect_m: ``d_i``, the distance at which a pair's row starts to act
            [m], in ``(d_s, MAX_DETECT_M]``.
        gain_m: ``xi``, the most a pair may close in one increment at
            ``d_i`` [m], > 0.

    Raises:
        InvalidInputError: Naming 'safety_m', 'detect_m' or 'gain_m' when out
            of range, or 'pairs' when one is not a :class:`CollisionPair`,
            names a geom the model lacks, or comes twice.
    """

    def __init__(
        self,
        arm: ArmModel,
        pairs: tuple[CollisionPair, ...],
        *,
        safety_m: float,
        detect_m: float,
        gain_m: float,
        self_detect_m: float | None = None,
    ) -> None:
        self.safety_m = finite_number(safety_m, "safety_m", minimum=0.0, unit="m")
        self.detect_m = finite_number(
            detect_m, "detect_m", minimum=self.safety_m, maximum=MAX_DETECT_M, strict=True, unit="m"
        )
        self.self_detect_m = (
            self.detect_m
            if self_detect_m is None
            else finite_number(
                self_detect_m, "self_detect_m", minimum=self.safety_m, maximum=MAX_DETECT_M, strict=True, unit="m"
            )
        )
        self.gain_m = finite_number(gain_m, "gain_m", minimum=0.0, strict=True, unit="m")
        self.pairs = _checked_pairs(arm.model, pairs)
        self._model = arm.model
        self._init_rows(arm)
        self._init_pair_values(arm.model)
        self._init_motion(arm)
        self._init_buffers(arm)
        # What a fill reads, bound once (its lists are written in place, never rebound).
        self._fill_state = (
            self._model, self._geoms, self._witness_rows, self._detect, self._always, self._kind,
            self.distance_floats, self._active, self.lower_floats, self._scale_list, self.safety_m, self._probe,
        )  # fmt: skip

    def _init_rows(self, arm: ArmModel) -> None:
        """The public arrays (class docstring) and their Python-float twins."""
        pairs, k = self.pairs, len(self.pairs)
        self.coeffs = np.zeros((k, arm.nq))
        # d_i of each pair: the self pairs' own, the others' detect_m.
        self._detect = [self.self_detect_m if p.kind == "self" else self.detect_m for p in pairs]
        self._detect_arr = np.array(self._detect, dtype=float)
        self.distance_floats = self._detect_arr.tolist()
        """Each pair's distance (:attr:`distance`) as Python floats, written by each fill."""
        self._active = [False] * k  # whether each row acts (:attr:`active`)
        self.normal = np.zeros((k, 3))
        self.witness = np.zeros((k, 6))
        self.unresolved = 0
        self.kind_minima = [math.inf] * len(PAIR_KINDS)
        """The smallest distance of each kind at the last fill [m] (``PAIR_KINDS`` order; ``d_i`` where farther)."""
        # A fill starts each kind at d_i (what 'farther' reads), a kind without pairs at inf.
        kinds = {p.kind for p in pairs}
        self.minima_start = [
            (self.self_detect_m if kind == "self" else self.detect_m) if kind in kinds else math.inf
            for kind in PAIR_KINDS
        ]
        """What a fill's ``kind_minima`` start at: ``d_i`` of each kind with pairs, ``inf`` of the others."""
        self.scale = self.gain_m / (self._detect_arr - self.safety_m)
        """Each row's ``xi / (d_i - d_s)`` [1], (k,)."""
        self._scale_list = self.scale.tolist()
        self.lower_floats = [-math.inf] * k
        """Each row's bound (:attr:`lower`) as Python floats, written by each fill."""
        self.acting: list[int] = []
        """The rows the last fill set with a bound, in pair order."""
        self.measured: list[int] = []
        """The pairs the last fill measured (the others were known farther than ``d_i``)."""
        self.within = False
        """Whether the last fill found a pair within ``d_i`` (else its ``kind_minima`` are ``minima_start``)."""
        # Row views made once: a view costs more than the few numbers written through it.
        self._witness_rows = [self.witness[i] for i in range(k)]
        self._normal_rows = [self.normal[i] for i in range(k)]
        self._coeff_rows = [self.coeffs[i] for i in range(k)]
        self._points = [(self.witness[i, :3], self.witness[i, 3:]) for i in range(k)]

    def _init_pair_values(self, model: mujoco.MjModel) -> None:
        """Per pair, as plain Python values for the fill's loop."""
        pairs = self.pairs
        self._geoms = [(p.geom1, p.geom2) for p in pairs]
        self._bodies = [(int(model.geom_bodyid[p.geom1]), int(model.geom_bodyid[p.geom2])) for p in pairs]
        # A body welded to the world has a zero Jacobian: no call for it.
        self._moves = [(bool(model.body_weldid[b1]), bool(model.body_weldid[b2])) for b1, b2 in self._bodies]
        self._kind = [PAIR_KINDS.index(p.kind) for p in pairs]
        self._planes = [
            (int(model.geom_type[p.geom1]) == _PLANE, int(model.geom_type[p.geom2]) == _PLANE) for p in pairs
        ]

    def _init_motion(self, arm: ArmModel) -> None:
        """The motion bound (class docstring): ``L_j`` of each joint, the largest over the pairs it bounds."""
        k, n = len(self.pairs), arm.nq
        self._always = [False] * k
        self._lipschitz = np.zeros(n)
        for i, pair in enumerate(self.pairs):
            motion = pair_motion(arm, pair)
            if motion.reason:
                self._always[i] = True
                continue
            for j, bound in zip(motion.joints, motion.lipschitz, strict=True):
                self._lipschitz[j] = max(self._lipschitz[j], bound)
        self._lipschitz_list = self._lipschitz.tolist()
        # (travel at which it may be within d_i, row) of each pair known farther than d_i; the others are asked.
        self._schedule: list[tuple[float, int]] = []
        self._asked = list(range(k))  # the pairs the next fill asks whatever the travel: within d_i, or always
        self._travel = 0.0
        self._q_last: list[float] | None = None

    def _init_buffers(self, arm: ArmModel) -> None:
        """Where the arm's joints sit in ``qpos`` and the dofs, and the scratch of the Jacobian calls."""
        n, nv = arm.nq, arm.model.nv
        adr = np.asarray(arm.qpos_adr)
        self._q_slice = contiguous_slice(adr)
        self._qpos_adr = adr
        self._data: mujoco.MjData | None = None
        self._q_view: np.ndarray | None = None
        dofs = np.asarray(arm.dof_adr)
        # The arm's joints are the model's only dofs: rows are then written straight into coeffs.
        self._direct = nv == n and bool(np.array_equal(dofs, np.arange(n)))
        self._dofs = dofs
        # Rows 0-2: J_a, rows 3-5: J_b; the row is (-n, n) . that, a static side's n zeroed.
        self._jac = np.zeros((6, nv))
        self._jac_a, self._jac_b = self._jac[:3], self._jac[3:]
        self._n6 = np.zeros(6)
        self._n3 = np.zeros(3)
        self._row_nv = np.zeros(nv)
        self._scratch_witness = np.zeros(6)
        self._probe = np.zeros(6)  # a pair's witness points while it does not act
        self._scratch_jac = np.zeros((3, nv))

    def queries_alone(self, data: mujoco.MjData) -> None:
        """MuJoCo's own work of the last :meth:`fill`, again, into scratch buffers (the benchmark's floor).

        One ``mj_geomDistance`` for each pair the motion bound left to ask and
        one ``mj_jac`` for each moving side of each acting pair: what no
        implementation of these rows can avoid; the rest of a fill is ours.
        """
        model = self._model
        geom_distance, jac = mujoco.mj_geomDistance, mujoco.mj_jac
        witness, scratch = self._scratch_witness, self._scratch_jac
        for i in self.measured:
            g1, g2 = self._geoms[i]
            geom_distance(model, data, g1, g2, FAR_M, witness)
        for i in self.acting:
            (body1, body2), (moves1, moves2) = self._bodies[i], self._moves[i]
            point_a, point_b = self._points[i]
            if moves1:
                jac(model, data, scratch, None, point_a, body1)
            if moves2:
                jac(model, data, scratch, None, point_b, body2)

    @property
    def distance(self) -> np.ndarray:
        """Signed distance of each pair [m], (k,); ``d_i`` where the pair is at least that far apart (a new array)."""
        return np.array(self.distance_floats)

    @property
    def lower(self) -> np.ndarray:
        """The rows' bounds [m], (k,): ``coeffs @ dq >= lower``; ``-inf`` while a row does not act (a new array)."""
        return np.array(self.lower_floats)

    @property
    def active(self) -> np.ndarray:
        """Whether each row acts (``d < d_i``), (k,) (a new array)."""
        return np.array(self._active, dtype=bool)

    @property
    def minima(self) -> ClassMinima:
        """The smallest distance of each kind of pair at the last fill (``inf`` before the first)."""
        return ClassMinima(*self.kind_minima)

    def fill(self, data: mujoco.MjData) -> int:
        """Measures the pairs in ``data`` that may be within ``d_i`` and rewrites their rows in place.

        Args:
            data: The model's data, its positions current: ``mj_kinematics``
                and ``mj_comPos`` (or ``mj_fwdPosition``, ``mj_step1``) run
                for its ``qpos``, as :class:`~iiwa_mj.arm.sensor.Sensor`
                needs.

        Returns:
            How many rows act: pairs closer than ``d_i`` whose distance the
            arm's joints can change (``INERT_ROW``), with a normal.
        """
        # The joints' travel since the last fill, sum_j L_j |dq_j|, added to the run's.
        if data is not self._data:  # a view of the arm's qpos, made once per data
            self._data = data
            self._q_view = data.qpos[self._q_slice] if self._q_slice is not None else None
        view = self._q_view
        q = (view if view is not None else data.qpos[self._qpos_adr]).tolist()
        last, travel = self._q_last, self._travel
        if last is not None:
            # travel + L_0 |dq_0| + L_1 |dq_1| + ..., added left to right as a loop would, iterated in C (cheaper
            # than numpy's calls, or a Python loop, for a few joints).
            travel = functools.reduce(_add, map(_mul, self._lipschitz_list, map(abs, map(_sub, q, last))), travel)
            if not travel < math.inf:  # a joint angle not finite: no bound holds, so ask every pair from here on
                travel = 0.0
                self._schedule.clear()
                self._asked = list(range(len(self.pairs)))
        self._q_last, self._travel = q, travel
        schedule, asked = self._schedule, self._asked
        if not asked and (not schedule or travel < schedule[0][0]):  # no pair can be within d_i yet
            self.measured = asked  # (none; the last fill found none within d_i, so minima and acting stand)
            return 0
        candidates = asked
        while schedule and schedule[0][0] <= travel:
            candidates.append(heapq.heappop(schedule)[1])
        self.measured = candidates
        if not asked and self._still_far(data, candidates, travel):
            return 0
        asked = self._asked = []
        minima = self.kind_minima
        minima[:] = self.minima_start
        # What the loop reads, bound once at set-up (fixed objects, filled in place): one load, not twelve.
        (
            model, geoms, witness_rows, detect, always, kinds, distance_floats,
            active, lower_floats, scale, safety, probe,
        ) = self._fill_state  # fmt: skip
        geom_distance = mujoco.mj_geomDistance
        acting: list[int] = []
        within = False
        for i in candidates:
            g1, g2 = geoms[i]
            detect_i = detect[i]
            # An acting pair's witness points go straight into its row; another's into a probe, which reaches the
            # row only if the pair comes within d_i (a row that does not act stays zero).
            was_active = active[i]
            d = geom_distance(model, data, g1, g2, FAR_M, witness_rows[i] if was_active else probe)
            if d >= detect_i:
                if always[i]:
                    asked.append(i)
                else:  # the joints must travel d - d_i before it can be within d_i
                    heapq.heappush(schedule, (travel + (d - detect_i), i))
                if was_active:
                    self._clear(i)
                continue
            asked.append(i)
            within = True
            distance_floats[i] = d
            kind = kinds[i]
            if d < minima[kind]:
                minima[kind] = d
            if not was_active:
                witness_rows[i][:] = probe
                active[i] = True
            normal = self._set_normal(i, data, d)
            if normal is not None:
                row = self._set_row(i, data, normal)
                lower_floats[i] = scale[i] * (safety - d)
                values = row.tolist()
                if max(values) >= INERT_ROW or min(values) <= -INERT_ROW:  # max |c_j| >= INERT_ROW
                    acting.append(i)
                # else: no motion of the arm's joints changes this distance (link 1 over the floor: it only
                # turns about the vertical), so the row is no constraint and takes no slot.
            else:
                self.coeffs[i] = 0.0
                lower_floats[i] = -math.inf
                self.unresolved += 1
                logger.debug("%s: touching with no normal; row left without a bound", self.pairs[i].label(model))
        self.acting = acting
        self.within = within
        return len(acting)

    def _still_far(self, data: mujoco.MjData, candidates: list[int], travel: float) -> bool:
        """Where only the schedule let pairs out (no pair was within ``d_i``, none is asked always): whether all
        are still farther than ``d_i``; if so, puts them back as the full fill would and ends the fill there.

        The common case kept short: no row, minimum or witness point changes. Else nothing is changed and the
        full fill measures the pairs again.
        """
        model, geom_distance, geoms, detect, probe = (
            self._model, mujoco.mj_geomDistance, self._geoms, self._detect, self._probe,
        )  # fmt: skip
        found = []
        for i in candidates:
            g1, g2 = geoms[i]
            d = geom_distance(model, data, g1, g2, FAR_M, probe)
            if d < detect[i]:
                return False
            found.append(d)
        schedule = self._schedule
        for i, d in zip(candidates, found, strict=False):  # one distance a candidate
            heapq.heappush(schedule, (travel + (d - detect[i]), i))  # the joints must travel d - d_i first
        self._asked = []  # the candidates were appended to it; none is asked next time
        return True  # the last fill found no pair within d_i either: its minima, acting and within stand

    def _clear(self, i: int) -> None:
        self._active[i] = False
        self.distance_floats[i] = self._detect[i]
        self.coeffs[i] = 0.0
        self.lower_floats[i] = -math.inf
        self.normal[i] = 0.0
        self.witness[i] = 0.0

    def _set_normal(self, i: int, data: mujoco.MjData, d: float) -> tuple[float, float, float] | None:
        """Writes ``normal[i]`` and returns it; None where there is none."""
        ax, ay, az, bx, by, bz = self._witness_rows[i].tolist()
        nx, ny, nz = bx - ax, by - ay, bz - az
        length = math.sqrt(nx * nx + ny * ny + nz * nz)
        if length >= NORMAL_MIN_M:
            scale = (1.0 if d > 0.0 else -1.0) / length  # b - a = d n
            nx, ny, nz = nx * scale, ny * scale, nz * scale
            row = self._normal_rows[i]
            row[0], row[1], row[2] = nx, ny, nz
            return nx, ny, nz
        g1, g2 = self._geoms[i]
        plane1, plane2 = self._planes[i]
        if plane1 or plane2:  # the plane's own z axis, turned to point from geom 1 to geom 2
            axis = data.geom_xmat[g1 if plane1 else g2][2::3]
            self.normal[i] = axis if plane1 else -axis
        else:
            centres = data.geom_xpos[g2] - data.geom_xpos[g1]
            length = float(np.linalg.norm(centres))
            if length < NORMAL_MIN_M:
                self.normal[i] = 0.0
                return None
            self.normal[i] = centres / length
        nx, ny, nz = self.normal[i].tolist()
        return nx, ny, nz

    def _set_row(self, i: int, data: mujoco.MjData, normal: tuple[float, float, float]) -> np.ndarray:
        """Writes and returns ``coeffs[i] = normal . (J_b - J_a)`` over the arm's joints."""
        model = self._model
        body1, body2 = self._bodies[i]
        moves1, moves2 = self._moves[i]
        point_a, point_b = self._points[i]
        out = self._coeff_rows[i] if self._direct else self._row_nv
        if moves1 and moves2:
            nx, ny, nz = normal
            self._n6[:] = (-nx, -ny, -nz, nx, ny, nz)
            mujoco.mj_jac(model, data, self._jac_a, None, point_a, body1)
            mujoco.mj_jac(model, data, self._jac_b, None, point_b, body2)
            self._n6.dot(self._jac, out=out)
        elif moves2:  # geom 1 is fixed (the floor, an obstacle): n . J_b, n as normal[i] holds it
            mujoco.mj_jac(model, data, self._jac_b, None, point_b, body2)
            self._normal_rows[i].dot(self._jac_b, out=out)
        else:  # geom 2 fixed: -n . J_a
            nx, ny, nz = normal
            self._n3[:] = (-nx, -ny, -nz)
            mujoco.mj_jac(model, data, self._jac_a, None, point_a, body1)
            self._n3.dot(self._jac_a, out=out)
        if self._direct:
            return out
        return np.take(self._row_nv, self._dofs, out=self._coeff_rows[i])


def _checked_pairs(model: mujoco.MjModel, pairs: tuple[CollisionPair, ...]) -> tuple[CollisionPair, ...]:
    """``pairs`` as a tuple, each a :class:`CollisionPair` of the model's geoms, each once.

    Raises:
        InvalidInputError: Naming 'pairs' and what is wrong.
    """
    pairs = tuple(pairs)
    seen: set[frozenset[int]] = set()
    for pair in pairs:
        if not isinstance(pair, CollisionPair):
            raise InvalidInputError("pairs", f"{pair!r}; accepted: CollisionPair items")
        if max(pair.geom1, pair.geom2) >= model.ngeom:
            raise InvalidInputError(
                "pairs", f"{pair} names a geom the model lacks; accepted: geom ids in [0, {model.ngeom})"
            )
        key = frozenset((pair.geom1, pair.geom2))
        if key in seen:
            raise InvalidInputError("pairs", f"{pair.label(model)} comes twice; accepted: each pair once")
        seen.add(key)
    return pairs
