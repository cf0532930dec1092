"""Recovery from a stall: a pose that puts the tip on the goal, found by kinematics alone, to move to in joint space.

The per-tick QP is greedy: it takes the best tip step from where the arm is.
From some starts that leads to a pose where no step helps: a joint on its
limit holds the tip back (the base at +-170 degrees with the goal round the
other side), or the free joints are singular in the one direction the error
needs (the wrist straight, with the base on its limit). The QP cannot leave
such a pose; it takes a move that first goes away from the goal.

When the recovery's own stall watch sees half a second with too little
progress (under 30 % of what the command law asks, :mod:`iiwa_mj.sim.stop`),
:class:`GoalPoses` looks for a pose whose tip is on the goal, with kinematics
only (``mj_kinematics``, ``mj_comPos``, ``mj_jacSite`` on its own ``MjData``):
position-only damped least squares, projected onto the joint box shrunk to
``POSE_RANGE_SHARE`` of every range, from a few seeds (the pose now, the pose
now with the base turned half a turn, the ranges' centres, and seeded random
poses). Of the poses found, clear of the floor, it takes the one the arm
reaches soonest at its speed limits. The controller then moves there along the
straight line in joint space (inside the box, as a box is convex) at the
speed limits (:meth:`~iiwa_mj.control.controller.Controller.start_transfer`), and hands
back to the QP, which finishes the approach. No QP is solved on a transfer
tick; a search costs some milliseconds, once a stall, off the normal path.
"""

from __future__ import annotations

import dataclasses
import logging
import math

import mujoco
import numpy as np

from iiwa_mj.arm.model import ArmModel

logger = logging.getLogger(__name__)

POSE_RANGE_SHARE = 0.9
"""Share of each joint range, about its centre, that a goal pose keeps to."""

POSE_TOLERANCE_M = 1e-4
"""A goal pose puts the tip this close to the goal [m] (the QP does the rest)."""

POSE_ITERATIONS = 150
"""Damped least-squares iterations per seed."""

POSE_DAMPING = 1e-3
"""Damping [m^2] of the least-squares steps."""

POSE_MAX_STEP_RAD = 0.3
"""Largest joint change [rad] of one least-squares step."""

RANDOM_SEEDS = 8
"""Random seed poses tried after the structured ones."""

MAX_RECOVERIES = 2
"""Recoveries a run may make."""

RECOVERY_WINDOW_S = 0.5
"""The window of the recovery's stall watch [s]: one such window with too little
progress (:data:`RECOVERY_PROGRESS_RATIO`) starts a recovery. Shorter than the
stall rule's two 1 s windows, so that a transfer still has time to finish
within a 10 s run."""

RECOVERY_PROGRESS_RATIO = 0.3
"""A recovery window whose error fell by less than this share of the asked-for
progress (:func:`iiwa_mj.sim.stop.asked_progress`) starts a recovery: higher than
the stall rule's 10 %, because a tip that creeps along a limit (measured: 10 to
20 % of the asked progress each half second, 40 mm out) runs out of time as
surely as one that stops. Measured on the any-start yardstick (200 pairs, r = 1):
98.5 % converged with 10 %, 100 % with 30 %; r = 0 unchanged."""


@dataclasses.dataclass(frozen=True)
class GoalPose:
    """A pose found for the goal.

    Attributes:
        q: The pose [rad], (n,), inside ``POSE_RANGE_SHARE`` of every range.
        error_m: Its tip's distance to the goal [m].
        transfer_s: Time to reach it from the pose asked from at the speed limits [s].
        seeds_tried: Seeds the search ran from.
    """

    q: np.ndarray
    error_m: float
    transfer_s: float
    seeds_tried: int


class GoalPoses:
    """Finds poses whose tip is on a goal (module docstring).

    Args:
        arm: The arm (its model is only read; the search has its own ``MjData``).
        seed: Seed of the random seed poses (a search is deterministic).
    """

    def __init__(self, arm: ArmModel, seed: int = 0) -> None:
        self._arm = arm
        self._model = arm.model
        self._data = mujoco.MjData(arm.model)
        self._rng_seed = seed
        mid = 0.5 * (arm.q_lower + arm.q_upper)
        half = 0.5 * (arm.q_upper - arm.q_lower) * POSE_RANGE_SHARE
        self._lower, self._upper = mid - half, mid + half
        self._mid = mid
        self._jacp = np.zeros((3, arm.model.nv))
        self.searches = 0
        """Searches run."""

    def tip(self, q: np.ndarray) -> np.ndarray:
        """The tip [m] at the pose ``q`` [rad] (kinematics only; a view of the search's own data)."""
        data, arm = self._data, self._arm
        data.qpos[arm.qpos_adr] = q
        mujoco.mj_kinematics(self._model, data)
        mujoco.mj_comPos(self._model, data)
        return data.site_xpos[arm.tip_site_id]

    def _descend(self, q: np.ndarray, goal: np.ndarray) -> tuple[np.ndarray, float]:
        """Projected damped least squares on the tip position from ``q``: the pose and its error [m]."""
        arm, data = self._arm, self._data
        lower, upper = self._lower, self._upper
        q = np.clip(q, lower, upper)
        error = math.inf
        for _ in range(POSE_ITERATIONS):
            e = goal - self.tip(q)
            error = float(np.linalg.norm(e))
            if error <= POSE_TOLERANCE_M:
                break
            mujoco.mj_jacSite(self._model, data, self._jacp, None, arm.tip_site_id)
            jac = self._jacp[:, arm.dof_adr].copy()
            # Joints on a bound of the shrunk box that the step pushes outward are frozen (projected step).
            for _pass in range(2):
                step = jac.T @ np.linalg.solve(jac @ jac.T + POSE_DAMPING * np.eye(3), e)
                blocked = ((q <= lower) & (step < 0)) | ((q >= upper) & (step > 0))
                if not blocked.any():
                    break
                jac[:, blocked] = 0.0
            biggest = float(np.max(np.abs(step)))
            if biggest > POSE_MAX_STEP_RAD:
                step *= POSE_MAX_STEP_RAD / biggest
            q = np.clip(q + step, lower, upper)
        return q, error

    def _clear_of_the_floor(self, q: np.ndarray) -> bool:
        data = self._data
        data.qpos[self._arm.qpos_adr] = q
        mujoco.mj_forward(self._model, data)
        return data.ncon == 0

    def seeds(self, q_now: np.ndarray) -> list[np.ndarray]:
        """The seed poses of a search from ``q_now``: structured ones first, then seeded random ones."""
        turned = q_now.copy()
        turned[0] = turned[0] - math.copysign(math.pi, turned[0])
        rng = np.random.default_rng(self._rng_seed)
        randoms = rng.uniform(self._lower, self._upper, size=(RANDOM_SEEDS, len(q_now)))
        return [q_now.copy(), turned, self._mid.copy(), *randoms]

    def search(self, goal: np.ndarray, q_now: np.ndarray) -> GoalPose | None:
        """The pose for ``goal`` [m] the arm reaches soonest from ``q_now`` [rad], or None if no seed found one.

        A pose must put the tip within ``POSE_TOLERANCE_M`` of the goal, keep
        every joint inside ``POSE_RANGE_SHARE`` of its range, and leave the arm
        clear of the floor.
        """
        self.searches += 1
        goal = np.asarray(goal, dtype=float)
        q_now = np.asarray(q_now, dtype=float)
        best: GoalPose | None = None
        seeds = self.seeds(q_now)
        for q0 in seeds:
            q, error = self._descend(q0, goal)
            if error > POSE_TOLERANCE_M or not self._clear_of_the_floor(q):
                continue
            transfer_s = float(np.max(np.abs(q - q_now) / self._arm.qdot_max))
            if best is None or transfer_s < best.transfer_s:
                best = GoalPose(q, error, transfer_s, len(seeds))
        logger.debug("goal pose search: %s", "none found" if best is None else f"{best.transfer_s:.2f} s away")
        return best
