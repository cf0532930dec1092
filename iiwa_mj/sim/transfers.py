"""A position goal's checked recovery with collision rows on: clear goal poses, certified lines, and plans.

The recovery's transfer (:mod:`iiwa_mj.control.recovery`) leaves the QP for a
straight joint-space line to a goal pose. With the collision rows on, that
line used to be dropped as soon as a row acted, and the arm, parked by the
greedy QP at the safety distance ``d_s`` (its joints on their limits above
the floor), ended its transfer on the first tick with radians still to go.
Issue 23 measured it: most of the failures of reachable goals were that
rule, and in six of seven the line was clear all the way. So here:

- **Checked poses.** A goal pose is taken only if every watched pair (floor,
  self, obstacles, the tool among the arm's geoms) is at least
  ``d_s + LINE_MARGIN_M`` apart there.
- **Certified lines.** The line from where the arm is to a pose is certified
  (:class:`~iiwa_mj.control.collision.line.LineCertifier`, exact on the
  whole line) at the same clearance, but for a pair already nearer at the
  start (the arm parked at ``d_s``, or a start inside it), which may go no
  nearer than it is (:meth:`~iiwa_mj.control.collision.line.LineCertifier.thresholds`).
  Poses are tried soonest first.
- **Plans.** Where no pose's line certifies, RRT-Connect
  (:mod:`iiwa_mj.control.planner`, OMPL) looks for a path to the poses
  found in ``PLAN_BUDGET_S``: first one with ``PLAN_ROOM_M`` more room, then
  one on the certificate's clearance. None found: the run ends ``no_path``.

The route is found for the arm as it is (its measured angles, at rest at a
stall) and commanded as the servo commands that hold each of its corners
under gravity (:func:`~iiwa_mj.sim.physics.holding_command`), the first of
them the arm's own pose: the arm's position servos sag below their command by
``tau_g / kp`` (measured: 5 to 30 mm at the tip), so that a line commanded to
the pose itself ended that far from the goal and crawled there at the
transfer's slowed speed; and the QP's integrated command, stalled against a
row, leads the arm by more (0.018 rad measured), which a line commanded from
it carries off the certified one (8 mm nearer an obstacle measured, where the
rows then held it). So the command first unwinds to what holds the arm where
it is, and then follows the certified route. The
controller follows the commands as a guarded transfer
(:meth:`~iiwa_mj.control.controller.Controller.start_transfer`): to its end,
with the distance rows still on (the global/local split). The figures (lines,
plans, their times and lengths) go to the run's summary.
"""

from __future__ import annotations

import dataclasses
import logging

import mujoco
import numpy as np

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.control.collision.line import LineCertifier
from iiwa_mj.control.collision.pairs import CollisionPair
from iiwa_mj.control.planner import JointPlanner, PlanResult
from iiwa_mj.control.recovery import GoalPoses
from iiwa_mj.sim.physics import holding_command

logger = logging.getLogger(__name__)

LINE_MARGIN_M = 5e-3
"""Transfer lines, paths and goal poses are certified clear by the safety distance plus this [m] (issue 23's
probe's margin: its nearest pair on any path was 13 mm away with d_s 10 mm)."""

PLAN_BUDGET_S = 1.0
"""Wall time [s] a plan may take (the probe's plans: 0.5 to 40 ms)."""

PLAN_ROOM_M = 0.02
"""A plan first keeps this much more room [m] than the certificate's clearance (35 mm from every pair with d_s
10 mm; none nearer than it starts): the rows stay on while the path is followed, and near a pair their damper
lets the arm close in at a crawl (a path 15 mm from an obstacle took 8.3 s to follow where it asked 5.6 s).
Where no such path is found, the plan is made again at the certificate's clearance."""

PLAN_GOALS = 4
"""Goal poses, soonest reached first, a plan may end at."""

NO_PATH = "no_path"
"""How a run ends whose recovery found goal poses but no collision-free path to any."""


@dataclasses.dataclass(frozen=True)
class Route:
    """Where a checked recovery goes.

    Attributes:
        target: The command that holds the goal pose it ends at [rad], (n,).
        waypoints: The commands that hold the arm's pose at the start, then a plan's corners, before it.
        plan: The plan that found it, or None for a line.
    """

    target: np.ndarray
    waypoints: tuple[np.ndarray, ...]
    plan: PlanResult | None = None


class CheckedRecovery:
    """Finds a position goal's checked transfers (module docstring) and keeps their figures.

    Args:
        arm: The arm (its model is only read).
        pairs: The run's watched pairs.
        safety_m: The safety distance ``d_s`` [m].
        seed: The run's seed: each plan's is drawn from it, so that a run is repeatable.
    """

    def __init__(self, arm: ArmModel, pairs: tuple[CollisionPair, ...], safety_m: float, seed: int) -> None:
        self._arm = arm
        self._data = mujoco.MjData(arm.model)  # the holding commands' gravity torques
        self.certifier = LineCertifier(arm, pairs)
        self.planner = JointPlanner(arm, self.certifier)
        self.clearance_m = safety_m + LINE_MARGIN_M
        self._seed = seed
        self.lines = 0
        """Transfers taken on a certified straight line."""
        self.plan_times_s: list[float] = []
        """Wall time of each plan [s], solved or not."""
        self.path_length_rad = 0.0
        """Joint-space length of the planned paths taken [rad]."""
        self.failed_plan: PlanResult | None = None
        """The plan that found no path (the run then ends ``no_path``), or None."""

    def route(self, poses: GoalPoses, goal: np.ndarray, q_now: np.ndarray) -> Route | None:
        """The route of a recovery from the arm's angles ``q_now`` [rad] to a checked pose for ``goal`` [m],
        as the commands that hold its corners, or None.

        None: no checked pose was found (the stall rules go on), or a plan found no path to any
        (:attr:`failed_plan` is set: the run ends ``no_path``).
        """
        certifier, clearance = self.certifier, self.clearance_m
        found = poses.candidates(goal, q_now, accept=lambda q: certifier.clear(q, clearance))
        if not found:
            logger.debug("checked recovery: no goal pose %.1f mm clear", 1e3 * clearance)
            return None
        from_here = certifier.thresholds(q_now, clearance)
        for pose in found:
            if certifier.certify(q_now, pose.q, from_here):
                self.lines += 1
                return Route(self._holding(pose.q), (self._holding(q_now),))
        goals = [pose.q for pose in found[:PLAN_GOALS]]
        for room in (PLAN_ROOM_M, 0.0):  # a path with room first, the certificate's clearance failing that
            thresholds = certifier.thresholds(q_now, clearance + room) if room else from_here
            # Every pose's straight line failed above (with room it would fail too): the planner searches at once.
            plan = self.planner.plan(
                q_now, goals, thresholds, PLAN_BUDGET_S, seed=self._seed + len(self.plan_times_s), lines_first=False
            )
            self.plan_times_s.append(plan.plan_time_s)
            if plan.solved:
                break
        if not plan.solved or plan.path is None:
            self.failed_plan = plan
            logger.info("checked recovery: no path (%s) after %.1f ms", plan.reason, 1e3 * plan.plan_time_s)
            return None
        self.path_length_rad += plan.length_rad
        path = plan.path
        logger.debug("checked recovery: a plan of %d segments in %.1f ms", len(path) - 1, 1e3 * plan.plan_time_s)
        corners = tuple(self._holding(q) for q in path[:-1])  # from where the arm is: the command unwound first
        return Route(self._holding(path[-1]), corners, plan)

    def _holding(self, q: np.ndarray) -> np.ndarray:
        return holding_command(self._arm, self._data, q)

    def figures(self) -> dict[str, object]:
        """The summary's figures: ``lines``, ``plans``, ``plan_time_total_s``, ``plan_time_max_s``,
        ``path_length_rad``."""
        times = self.plan_times_s
        return {
            "lines": self.lines,
            "plans": len(times),
            "plan_time_total_s": float(sum(times)),
            "plan_time_max_s": float(max(times)) if times else 0.0,
            "path_length_rad": self.path_length_rad,
        }
