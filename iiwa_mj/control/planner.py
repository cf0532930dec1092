"""A joint-space path round what the straight line cannot pass: RRT-Connect (OMPL) on certified lines.

The recovery moves the arm to a goal pose along a straight joint line
(:mod:`iiwa_mj.control.recovery`); with an obstacle across that line the line
fails its certificate (:class:`~iiwa_mj.control.collision.line.LineCertifier`)
and the arm cannot go. :class:`JointPlanner` finds a path of straight segments
instead: OMPL's RRT-Connect in the arm's joint box, with a state valid when the
certifier finds every pair at its threshold there (:meth:`LineCertifier.clear`)
and a motion valid when the certifier certifies the segment
(:meth:`LineCertifier.certify`, a custom ``MotionValidator``). The certificate
holds on the whole segment, not at sampled points, so there is no collision
checking resolution to pick: a path whose every segment certifies is clear by
the thresholds everywhere on it.

The path found is simplified (``PathSimplifier.reduceVertices`` and
``partialShortcutPath``, a fixed number of rounds, so that the outcome does
not depend on the clock), never interpolated, and every segment of it is
certified once more before it is handed back; should the simplified one fail,
the path as found is tried, and failing that the plan is not solved.
``simplifyMax`` and ``simplify`` are not used: both end in ``smoothBSpline``,
which subdivides the path into many short segments, and ``simplify`` stops on
a clock.

Determinism. Every OMPL ``RNG`` takes its seed, when it is made, from one
process-wide seed generator. ``RNG.setSeed`` re-seeds that generator (after the
first RNG it logs an error saying sampling will not be deterministic, but it
does re-seed it), so :meth:`JointPlanner.plan` seeds it first, then makes every
OMPL object of the plan (space, sampler, planner, simplifier) afresh, all under
one lock: the plan's samplers get the same seeds in the same order whatever ran
before in the process. Measured (tests/control/test_planner.py): the same
inputs and seed give the same path bit for bit twice in one process and in a
fresh process. What stays outside it: a plan that solves near its budget may
solve on a fast machine and run out on a slow one (the budget is wall time).

OMPL logs through its own handler (information to stdout, errors to stderr;
the level is LOG_DEBUG by default in these bindings); each plan silences it
(``noOutputHandler``, rather than a process-wide ``setLogLevel``), puts the
handler back after, and reports through :mod:`logging` instead. Every OMPL
object of a plan is a local of it and goes with it: OMPL objects still alive
at interpreter exit make nanobind print leak warnings.

RRT-Connect keeps OMPL's own range (a fifth of the joint box's diagonal, about
2.8 rad on the iiwa): long edges, each one certified line.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import threading
import time
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.control.collision.line import LineCertifier
from iiwa_mj.errors import InvalidInputError

logger = logging.getLogger(__name__)

PLAN_BUDGET_S = 0.5
"""Wall time a plan's search may take by default [s]; one that runs out is not solved."""

BOUNDS_MARGIN_RAD = 1e-6
"""The planner's joint box is the arm's limits shrunk by this much [rad] (a start inside the margin widens it
back to the start), so that no state OMPL interpolates leaves the limits by rounding."""

SIMPLIFY_ROUNDS = 3
"""Rounds of ``reduceVertices`` and ``partialShortcutPath`` on a path found (fewer when a round changes
nothing): a count, not a time, so that the path does not depend on the clock."""

SHORTCUT_STEPS = 30
"""Shortcuts ``partialShortcutPath`` tries a round (its default, the path's vertex count, is a handful here:
RRT-Connect's long edges make short paths); each is a certified line, about a millisecond."""

SHORTCUT_EMPTY_STEPS = 10
"""Failed shortcuts in a row after which a round's ``partialShortcutPath`` stops."""

_SEED_MODULUS = 2**31 - 1
"""OMPL ignores a seed of 0 once sampling has started: a plan's seed is mapped to 1 .. 2^31 - 1."""

_OMPL_LOCK = threading.Lock()
"""OMPL's seed generator and output handler are process-wide: one plan at a time holds them."""


@dataclasses.dataclass(frozen=True)
class PlanResult:
    """The outcome of one plan.

    Attributes:
        path: The waypoints [rad], each (n,), from the start to the goal reached, both included; None when
            not solved. Every segment between two of them certifies at the plan's thresholds.
        solved: Whether a certified path was found.
        plan_time_s: Wall time the whole plan took [s]: checks, search, simplification, re-certification.
        length_rad: The path's length in joint space [rad]: the sum of its segments' Euclidean lengths
            (0.0 when not solved).
        states: Vertices of the planner's trees when the search ended (0 when no search ran: the straight
            line to a goal certified, or the start or every goal was refused).
        reason: Why it is not solved ('' when it is): 'start outside the joint limits', 'start not clear',
            'no goal clear', 'no path within the budget', 'the path failed re-certification'.
        goal_index: Which of the candidate goals the path reaches (-1 when not solved).
    """

    path: tuple[np.ndarray, ...] | None
    solved: bool
    plan_time_s: float
    length_rad: float
    states: int
    reason: str = ""
    goal_index: int = -1


class _CertifiedMotion(ob.MotionValidator):
    """OMPL's motion check done by the certifier: a segment is valid when it certifies at the thresholds."""

    def __init__(
        self, si: ob.SpaceInformation, certifier: LineCertifier, thresholds: float | list[float], n: int
    ) -> None:
        super().__init__(si)
        self._certifier = certifier
        self._thresholds = thresholds
        self._n = n

    def checkMotion(self, s1: ob.State, s2: ob.State) -> bool:
        return self._certifier.certify(_joints(s1, self._n), _joints(s2, self._n), self._thresholds)


def _joints(state: ob.State, n: int) -> np.ndarray:
    """A real-vector state's values as an array [rad], (n,)."""
    return np.array([state[i] for i in range(n)], dtype=float)


def path_length(path: Sequence[np.ndarray]) -> float:
    """The sum of the Euclidean joint-space lengths of a path's segments [rad]."""
    points = np.asarray(path, dtype=float)
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum()) if len(points) > 1 else 0.0


class JointPlanner:
    """Plans certified joint-space paths for ``arm`` with RRT-Connect (module docstring).

    Args:
        arm: The arm: its joint limits bound the search.
        certifier: Checks the states and segments; its pairs' order is the thresholds' order.
    """

    def __init__(self, arm: ArmModel, certifier: LineCertifier) -> None:
        self._arm = arm
        self._certifier = certifier

    def plan(
        self,
        q_start: np.ndarray,
        goals: Sequence[np.ndarray],
        thresholds: float | np.ndarray,
        budget_s: float = PLAN_BUDGET_S,
        seed: int = 0,
        lines_first: bool = True,
    ) -> PlanResult:
        """A path from ``q_start`` to one of ``goals`` on which no pair comes nearer than its threshold.

        The straight line to each goal clear of the thresholds is tried first, in the given order (unless
        ``lines_first`` is False: a caller that has tried them already); failing those, RRT-Connect searches
        towards all of them at once for what is left of ``budget_s``.

        Args:
            q_start: Where the arm is [rad], (n,), within its joint limits.
            goals: Candidate goal poses [rad], each (n,); those outside the limits or not clear are dropped.
            thresholds: The clearance [m], one for every pair or one per certifier pair
                (:meth:`LineCertifier.thresholds` makes them for a start nearer than the clearance).
            budget_s: Wall time the checks and the search may take [s] (``PLAN_BUDGET_S``); the
                simplification of a path found comes on top (a fixed number of rounds).
            seed: Seeds OMPL's random numbers: the same inputs and seed give the same path.

        Returns:
            The plan (:class:`PlanResult`); not solved, with its reason, when no path was found.

        Raises:
            InvalidInputError: Naming the argument that is malformed (wrong shape, not finite, no goals, a
                budget not above 0, a seed not a whole number >= 0; 'clearance_m' for thresholds that are
                not one per certifier pair).
        """
        began = time.perf_counter()
        q_start, candidates = self._checked_poses(q_start, goals)
        budget_s, seed = _checked_budget(budget_s), _checked_seed(seed)
        certifier, lower, upper = self._certifier, self._arm.q_lower, self._arm.q_upper
        if np.any(q_start < lower) or np.any(q_start > upper):
            return _unsolved(began, "start outside the joint limits")
        if not certifier.clear(q_start, thresholds):
            return _unsolved(began, "start not clear")
        inside = [(i, g) for i, g in enumerate(candidates) if np.all(g >= lower) and np.all(g <= upper)]
        clear = [(i, g) for i, g in inside if certifier.clear(g, thresholds)]
        if not clear:
            return _unsolved(began, "no goal clear")
        for index, goal in clear if lines_first else ():
            if certifier.certify(q_start, goal, thresholds):
                return _solved(began, (q_start, goal), 0, index)
        left_s = budget_s - (time.perf_counter() - began)
        search = self._search(q_start, clear, _as_thresholds(thresholds), left_s, seed)
        if search.found is None:
            return _unsolved(began, "no path within the budget", search.states)
        for path in (self._pulled(search.simplified, thresholds), search.found):
            if self._certified(path, thresholds):
                return _solved(began, path, search.states, search.goal_index)
            logger.warning("plan: a path of %d waypoints failed its re-certification", len(path))
        return _unsolved(began, "the path failed re-certification", search.states)

    def _checked_poses(self, q_start: np.ndarray, goals: Sequence[np.ndarray]) -> tuple[np.ndarray, list[np.ndarray]]:
        """The start and the goals as float arrays, checked for shape and finiteness."""
        n = self._arm.nq
        start = np.asarray(q_start, dtype=float)
        if start.shape != (n,) or not np.all(np.isfinite(start)):
            raise InvalidInputError("q_start", f"shape {start.shape}; accepted: {n} finite joint values [rad]")
        candidates = [np.asarray(g, dtype=float) for g in goals]
        if not candidates or any(g.shape != (n,) or not np.all(np.isfinite(g)) for g in candidates):
            raise InvalidInputError("goals", f"accepted: a list of one or more poses of {n} finite joint values [rad]")
        return start, candidates

    def _search(
        self,
        q_start: np.ndarray,
        goals: list[tuple[int, np.ndarray]],
        thresholds: float | list[float],
        budget_s: float,
        seed: int,
    ) -> _Search:
        """RRT-Connect from the start to the goals (indices and poses), then the simplification."""
        n, arm, certifier = self._arm.nq, self._arm, self._certifier
        with _OMPL_LOCK:
            ou.noOutputHandler()
            try:
                # The seed first, then every OMPL object of the plan: their RNGs draw their seeds in this order.
                ou.RNG.setSeed(1 + seed % _SEED_MODULUS)
                space = ob.RealVectorStateSpace(n)
                bounds = ob.RealVectorBounds(n)
                for j in range(n):
                    bounds.setLow(j, min(float(arm.q_lower[j]) + BOUNDS_MARGIN_RAD, float(q_start[j])))
                    bounds.setHigh(j, max(float(arm.q_upper[j]) - BOUNDS_MARGIN_RAD, float(q_start[j])))
                space.setBounds(bounds)
                si = ob.SpaceInformation(space)
                si.setStateValidityChecker(lambda state: certifier.clear(_joints(state, n), thresholds))
                si.setMotionValidator(_CertifiedMotion(si, certifier, thresholds, n))
                si.setup()
                pdef = ob.ProblemDefinition(si)
                pdef.addStartState(_state(si, q_start))
                goal_states = ob.GoalStates(si)
                for _, goal in goals:
                    goal_states.addState(_state(si, goal))
                pdef.setGoal(goal_states)
                planner = og.RRTConnect(si)
                planner.setProblemDefinition(pdef)
                planner.setup()
                planner.solve(max(budget_s, 1e-6))
                data = ob.PlannerData(si)
                planner.getPlannerData(data)
                states = int(data.numVertices())
                if not pdef.hasExactSolution():
                    return _Search(None, None, states, -1)
                path = pdef.getSolutionPath()
                found = tuple(_joints(s, n) for s in path.getStates())
                simplifier = og.PathSimplifier(si)
                for _ in range(SIMPLIFY_ROUNDS):
                    reduced = simplifier.reduceVertices(path)
                    shortened = simplifier.partialShortcutPath(path, SHORTCUT_STEPS, SHORTCUT_EMPTY_STEPS)
                    if not (reduced or shortened):
                        break
                simplifier.reduceVertices(path)
                simplified = tuple(_joints(s, n) for s in path.getStates())
            finally:
                ou.restorePreviousOutputHandler()
        # RRT-Connect roots its goal tree at copies of the goal states: the path ends on one exactly.
        index = min(goals, key=lambda goal: float(np.linalg.norm(goal[1] - found[-1])))[0]
        return _Search(self._inside(simplified), self._inside(found), states, index)

    def _pulled(self, path: tuple[np.ndarray, ...] | None, thresholds: float | np.ndarray) -> tuple[np.ndarray, ...]:
        """``path`` with every corner it can do without: from each kept corner, the farthest later one its
        straight line to certifies (a deterministic pass after OMPL's random shortcuts, which left 7 to 8
        segments on paths round an obstacle; each corner costs the transfer a stop)."""
        assert path is not None
        kept, i = [path[0]], 0
        while i < len(path) - 1:
            j = len(path) - 1
            while j > i + 1 and not self._certifier.certify(path[i], path[j], thresholds):
                j -= 1
            kept.append(path[j])
            i = j
        return tuple(kept)

    def _inside(self, path: tuple[np.ndarray, ...]) -> tuple[np.ndarray, ...]:
        """The path's waypoints clipped to the joint limits (a rounding's worth at most; certified after)."""
        return tuple(np.clip(q, self._arm.q_lower, self._arm.q_upper) for q in path)

    def _certified(self, path: tuple[np.ndarray, ...], thresholds: float | np.ndarray) -> bool:
        """Whether every segment of ``path`` certifies at ``thresholds``."""
        return all(self._certifier.certify(a, b, thresholds) for a, b in zip(path[:-1], path[1:], strict=True))


class _Search(NamedTuple):
    """What a search gave: the path simplified and as found (None when the budget ran out), the trees'
    vertices, and the index of the goal reached."""

    simplified: tuple[np.ndarray, ...] | None
    found: tuple[np.ndarray, ...] | None
    states: int
    goal_index: int


def _checked_budget(budget_s: float) -> float:
    if isinstance(budget_s, bool) or not isinstance(budget_s, int | float) or not 0.0 < budget_s < math.inf:
        raise InvalidInputError("budget_s", f"{budget_s!r}; accepted: seconds above 0, finite")
    return float(budget_s)


def _checked_seed(seed: int) -> int:
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise InvalidInputError("seed", f"{seed!r}; accepted: a whole number >= 0")
    return int(seed)


def _as_thresholds(thresholds: float | np.ndarray) -> float | list[float]:
    """The thresholds as the certifier's walk reads them fastest: a float, or a list of floats."""
    return float(thresholds) if np.ndim(thresholds) == 0 else np.asarray(thresholds, dtype=float).tolist()


def _solved(began: float, path: tuple[np.ndarray, ...], states: int, goal_index: int) -> PlanResult:
    path = tuple(np.array(q, dtype=float) for q in path)
    result = PlanResult(path, True, time.perf_counter() - began, path_length(path), states, "", goal_index)
    logger.debug("plan: %d waypoints, %.3f rad, %.3f s", len(path), result.length_rad, result.plan_time_s)
    return result


def _unsolved(began: float, reason: str, states: int = 0) -> PlanResult:
    logger.debug("plan: not solved: %s", reason)
    return PlanResult(None, False, time.perf_counter() - began, 0.0, states, reason)


def _state(si: ob.SpaceInformation, q: np.ndarray) -> ob.State:
    """A state of ``si``'s space holding ``q`` (``si.allocState``: the space's own leaks its values)."""
    state = si.allocState()
    for i, value in enumerate(q):
        state[i] = float(value)
    return state
