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
from collections.abc import Callable

import mujoco
import numpy as np

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.control.orientation import OrientationGoal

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

POSE_ORIENTATION_SCALE_M = 0.1
"""With a goal orientation, metres a radian of its error counts as in the search: a pose is found when the
orientation is within ``POSE_TOLERANCE_M / POSE_ORIENTATION_SCALE_M`` (1 mrad) as well."""

ROLLOUT_ITERATIONS = 300
"""Steps of :meth:`GoalPoses.reaches_from`'s roll-out."""

ROLLOUT_MAX_STEP_RAD = 0.05
"""Largest joint change [rad] of one roll-out step: small, so that the roll-out follows the QP's way."""

LINE_CHECK_RAD = 0.01
"""Largest joint step [rad] between the points at which :meth:`GoalPoses.line_keeps_tip` checks the tip."""

RELIEF_DAMPING_M2 = 1e-6
"""Damping [m^2] of :meth:`GoalPoses.reaches_nearby`'s steps: light, to close in on a singularity (the
search's 1e-3 stops a millimetre short where the smallest singular value is 0.01 m/rad)."""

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

    def __init__(self, arm: ArmModel, seed: int = 0, orientation: OrientationGoal | None = None) -> None:
        self._arm = arm
        self.orientation = orientation
        """The goal orientation the search takes poses for (the loop turns it with a goal that turns), or None."""
        self._jacr = np.zeros((3, arm.model.nv))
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
        """Projected damped least squares on the tip position from ``q``: the pose and its error [m].

        With a goal orientation, on the tip's pose (:meth:`_descend_pose`).
        """
        if self.orientation is not None:
            return self._descend_pose(q, goal, self.orientation)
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
            q = _projected_step(self._jacp[:, arm.dof_adr].copy(), e, q, lower, upper)
        return q, error

    def _descend_pose(self, q: np.ndarray, goal: np.ndarray, orientation: OrientationGoal) -> tuple[np.ndarray, float]:
        """Projected damped least squares on the position and the orientation (``POSE_ORIENTATION_SCALE_M`` a
        radian): the pose and its error, the larger of the position's [m] and the orientation's in metres."""
        arm, data, model = self._arm, self._data, self._model
        lower, upper = self._lower, self._upper
        q = np.clip(q, lower, upper)
        scale = POSE_ORIENTATION_SCALE_M
        error = math.inf
        e = np.zeros(6)
        for _ in range(POSE_ITERATIONS):
            e[:3] = goal - self.tip(q)
            rotation = orientation.error(data.site_xmat[arm.tip_site_id])
            e[3:] = scale * rotation
            error = max(float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:])))
            if error <= POSE_TOLERANCE_M:
                break
            mujoco.mj_jacSite(model, data, self._jacp, self._jacr, arm.tip_site_id)
            jr = self._jacr[:, arm.dof_adr]
            if not orientation.full:  # the turn about the tool axis is free
                a = data.site_xmat[arm.tip_site_id].reshape(3, 3)[:, 2]
                jr = jr - np.outer(a, a @ jr)
            q = _projected_step(np.vstack([self._jacp[:, arm.dof_adr], scale * jr]), e, q, lower, upper)
        return q, error

    def _clear_of_the_floor(self, q: np.ndarray) -> bool:
        data = self._data
        data.qpos[self._arm.qpos_adr] = q
        mujoco.mj_forward(self._model, data)
        return data.ncon == 0

    def seeds(self, q_now: np.ndarray) -> list[np.ndarray]:
        """The seed poses of a search from ``q_now``: structured ones first, then seeded random ones.

        With a goal orientation, also ``q_now`` with its last joint across its range (the tool's roll the
        other way round) and with the base turned too.
        """
        turned = q_now.copy()
        turned[0] = turned[0] - math.copysign(math.pi, turned[0])
        rng = np.random.default_rng(self._rng_seed)
        randoms = rng.uniform(self._lower, self._upper, size=(RANDOM_SEEDS, len(q_now)))
        structured = [q_now.copy(), turned, self._mid.copy()]
        if self.orientation is not None:
            for base in (q_now, turned):
                rolled = base.copy()
                rolled[-1] = 2.0 * self._mid[-1] - rolled[-1]  # mirrored about its range's centre
                structured.append(rolled)
        return [*structured, *randoms]

    def line_keeps(
        self,
        q_from: np.ndarray,
        q_to: np.ndarray,
        goal: np.ndarray,
        tip_m: float | None = None,
        orientation_rad: float | None = None,
    ) -> bool:
        """Whether the straight joint line between two poses keeps the tip within ``tip_m`` [m] of ``goal`` and
        the orientation within ``orientation_rad`` [rad] of the goal orientation (each when given).

        Checked at steps of at most ``LINE_CHECK_RAD`` in every joint (kinematics only).
        """
        steps = max(2, int(math.ceil(float(np.max(np.abs(q_to - q_from))) / LINE_CHECK_RAD)) + 1)
        orientation, site = self.orientation, self._arm.tip_site_id
        for s in np.linspace(0.0, 1.0, steps):
            tip = self.tip(q_from + s * (q_to - q_from))
            if tip_m is not None and np.linalg.norm(tip - goal) > tip_m:
                return False
            if orientation_rad is not None and orientation is not None:
                if np.linalg.norm(orientation.error(self._data.site_xmat[site])) > orientation_rad:
                    return False
        return True

    def reaches_from(self, goal: np.ndarray, q_now: np.ndarray) -> bool:
        """Whether the local way from ``q_now`` finds the goal pose: a kinematic roll-out of the QP's strict
        priority (the tip's damped least-squares step, the orientation's in what it leaves, inside the joint
        limits), where a joint on a limit stops the orientation as it stops the QP. Needs a goal orientation."""
        orientation = self.orientation
        assert orientation is not None  # the roll-out is a goal orientation's
        arm, data, model = self._arm, self._data, self._model
        lower, upper = arm.q_lower, arm.q_upper
        goal = np.asarray(goal, dtype=float)
        q = np.clip(np.asarray(q_now, dtype=float), lower, upper)
        eye = np.eye(len(q))
        for _ in range(ROLLOUT_ITERATIONS):
            e_p = goal - self.tip(q)
            e_o = orientation.error(data.site_xmat[arm.tip_site_id])
            if np.linalg.norm(e_p) <= POSE_TOLERANCE_M and np.linalg.norm(e_o) * POSE_ORIENTATION_SCALE_M <= (
                POSE_TOLERANCE_M
            ):
                return True
            mujoco.mj_jacSite(model, data, self._jacp, self._jacr, arm.tip_site_id)
            jp, jr = self._jacp[:, arm.dof_adr].copy(), self._jacr[:, arm.dof_adr].copy()
            if not orientation.full:
                a = data.site_xmat[arm.tip_site_id].reshape(3, 3)[:, 2]
                jr -= np.outer(a, a @ jr)
            # Joints on a limit that the step would push on are frozen, as the QP's box holds them.
            free = np.ones(len(q), dtype=bool)
            for _pass in range(2):
                jp_f, jr_f = jp * free, jr * free
                pinv = jp_f.T @ np.linalg.inv(jp_f @ jp_f.T + POSE_DAMPING * np.eye(3))
                step = pinv @ e_p
                null = (eye - pinv @ jp_f) * free
                jn = jr_f @ null
                step += null @ (jn.T @ np.linalg.solve(jn @ jn.T + POSE_DAMPING * np.eye(3), e_o - jr_f @ step))
                pushed = ((q <= lower) & (step < 0)) | ((q >= upper) & (step > 0))
                if not (pushed & free).any():
                    break
                free &= ~pushed
            biggest = float(np.max(np.abs(step)))
            if biggest > ROLLOUT_MAX_STEP_RAD:
                step *= ROLLOUT_MAX_STEP_RAD / biggest
            q = np.clip(q + step, lower, upper)
        return False

    def search(
        self, goal: np.ndarray, q_now: np.ndarray, accept: Callable[[np.ndarray], bool] | None = None
    ) -> GoalPose | None:
        """The pose for ``goal`` [m] the arm reaches soonest from ``q_now`` [rad], or None if no seed found one.

        A pose must put the tip within ``POSE_TOLERANCE_M`` of the goal (with a
        goal orientation, the orientation within 1 mrad too), keep every joint
        inside ``POSE_RANGE_SHARE`` of its range, leave the arm clear of the
        floor, and pass ``accept`` if given.
        """
        found = self.candidates(goal, q_now, accept)
        best = found[0] if found else None
        logger.debug("goal pose search: %s", "none found" if best is None else f"{best.transfer_s:.2f} s away")
        return best

    def candidates(
        self, goal: np.ndarray, q_now: np.ndarray, accept: Callable[[np.ndarray], bool] | None = None
    ) -> list[GoalPose]:
        """Every pose :meth:`search` would take, one a seed that found one, soonest reached first (a stable
        sort: of two as soon, the earlier seed's first)."""
        self.searches += 1
        goal = np.asarray(goal, dtype=float)
        q_now = np.asarray(q_now, dtype=float)
        found: list[GoalPose] = []
        seeds = self.seeds(q_now)
        for q0 in seeds:
            q, error = self._descend(q0, goal)
            if error > POSE_TOLERANCE_M or not self._clear_of_the_floor(q):
                continue
            if accept is not None and not accept(q):
                continue
            transfer_s = float(np.max(np.abs(q - q_now) / self._arm.qdot_max))
            found.append(GoalPose(q, error, transfer_s, len(seeds)))
        found.sort(key=lambda pose: pose.transfer_s)
        return found

    def reaches_nearby(self, target: np.ndarray, q_now: np.ndarray, tolerance_m: float) -> bool:
        """Whether the tip reaches ``target`` [m] from ``q_now`` [rad] inside the joint limits themselves (not
        ``POSE_RANGE_SHARE`` of them): projected least squares, lightly damped (``RELIEF_DAMPING_M2``) so as to
        close in on a singularity, to within ``tolerance_m`` [m]. False: the pose's own branch does not reach
        it (a goal just outside what the arm reaches with a joint on its limit, the others singular)."""
        arm, data = self._arm, self._data
        lower, upper = arm.q_lower, arm.q_upper
        q = np.clip(np.asarray(q_now, dtype=float), lower, upper)
        target = np.asarray(target, dtype=float)
        for _ in range(POSE_ITERATIONS):
            e = target - self.tip(q)
            if float(np.linalg.norm(e)) <= tolerance_m:
                return True
            mujoco.mj_jacSite(self._model, data, self._jacp, None, arm.tip_site_id)
            q = _projected_step(self._jacp[:, arm.dof_adr].copy(), e, q, lower, upper, RELIEF_DAMPING_M2)
        return bool(np.linalg.norm(target - self.tip(q)) <= tolerance_m)


def _projected_step(
    jac: np.ndarray,
    e: np.ndarray,
    q: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    damping: float = POSE_DAMPING,
) -> np.ndarray:
    """One damped least-squares step of the error ``e`` through ``jac`` (overwritten) from ``q``, in the box.

    Joints on a bound that the step pushes outward are frozen (a projected step); the step is shortened to
    ``POSE_MAX_STEP_RAD`` in its largest joint.
    """
    for _pass in range(2):
        step = jac.T @ np.linalg.solve(jac @ jac.T + damping * np.eye(len(e)), e)
        blocked = ((q <= lower) & (step < 0)) | ((q >= upper) & (step > 0))
        if not blocked.any():
            break
        jac[:, blocked] = 0.0
    biggest = float(np.max(np.abs(step)))
    if biggest > POSE_MAX_STEP_RAD:
        step *= POSE_MAX_STEP_RAD / biggest
    return np.clip(q + step, lower, upper)
