"""Goal sources: where the tip should be, and how the goal moves, read by the loop every tick.

A source gives the goal's position ``p`` [m], velocity ``v`` [m/s] and
acceleration ``a`` [m/s^2] now, (3,) each; a fixed goal has ``v = a = 0``
exactly. The loop asks :meth:`GoalSource.update` every tick of a source that
is not ``static``; when it says the goal moved, the loop hands ``p, v, a`` to
the controller (its feedforward and the fixture's tube,
:meth:`~iiwa_mj.control.controller.Controller.follow`).

- :class:`GoalSource`: a fixed goal.
- :class:`SteppedGoal`: jumps to a new point every period, at rest between.
- :class:`TrajectoryGoal`: a trajectory known ahead
  (:mod:`iiwa_mj.sim.trajectory`: waypoints, named paths), whose clock the
  loop may slow (``scale``) so that the step it asks for fits the joint
  speed limits.
- :class:`MocapGoal`: follows a mocap body of the model (the goal marker a
  viewer drags); its velocity and acceleration are estimated by
  :class:`MotionFilter`.

``settled`` says the goal is at rest and will stay so until it next moves on
its own: the stop rules judge convergence and stalls only then.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import mujoco
import numpy as np

from iiwa_mj.control.fixture import CAPTURE_RADIUS_M
from iiwa_mj.control.orientation import OrientationGoal, matrix_to_quat, quat_to_matrix
from iiwa_mj.errors import InvalidInputError
from iiwa_mj.sim.trajectory import Trajectory
from iiwa_mj.validation import finite_number, finite_vector

MAX_GOAL_COORDINATE_M = 1e6
"""Largest goal coordinate a goal source takes [m]: far past any arm, and far from overflowing a distance."""

DEFAULT_FILTER_BANDWIDTH = 20.0
""":class:`MotionFilter`'s default bandwidth ``w`` [rad/s]: its three poles at ``-w`` settle in about 0.3 s."""

MOCAP_TURN_STEP = 1e-12
"""The step [m] a turn of the marker counts as, when its position stays: a move smaller than any jump."""

MOCAP_SETTLE_S = 0.2
"""A mocap goal that has not moved for this long [s] is settled (at rest, velocity and acceleration 0)."""


def _goal(value: object) -> np.ndarray:
    goal = finite_vector(value, "goal", 3, "m")
    if np.max(np.abs(goal)) > MAX_GOAL_COORDINATE_M:
        raise InvalidInputError(
            "goal",
            f"{goal.tolist()} is not a point an arm can mean; accepted: coordinates within {MAX_GOAL_COORDINATE_M:g} m",
        )
    return goal


class GoalSource:
    """Where the tip should be: read by the loop every tick (module docstring).

    This base class is a fixed goal (the one a run gets when it names none).

    Attributes:
        position: The goal now [m], (3,).
        velocity: Its velocity now [m/s], (3,).
        acceleration: Its acceleration now [m/s^2], (3,).
        static: True for a source that never moves: it is not asked again after the first tick.
        end_s: When a trajectory known ahead ends [s of its own clock], or None.

    Args:
        position: The goal [m], 3 finite numbers.

    Raises:
        InvalidInputError: If ``position`` is not 3 finite numbers within
            ``MAX_GOAL_COORDINATE_M`` (field 'goal').
    """

    static = True
    end_s: float | None = None

    def __init__(self, position: object) -> None:
        self.position = _goal(position)
        self.velocity = np.zeros(3)
        self.acceleration = np.zeros(3)
        self.orientation: OrientationGoal | None = None
        """The goal orientation now: the loop sets it to the run's before :meth:`start` (None for a position
        goal); a source that turns it (a marker turned in the viewer, a streamed quaternion) puts a new
        :class:`~iiwa_mj.control.orientation.OrientationGoal` here, of the same kind, and says it moved."""

    @property
    def settled(self) -> bool:
        """Whether the goal is at rest and stays so (the stop rules judge the run only then)."""
        return True

    def start(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Called by the loop once, before the first tick, with the simulation it runs (a mocap source reads it)."""

    def update(self, tick: int, t: float) -> bool:
        """Moves the goal to tick ``tick`` at time ``t`` [s]; returns True when it moved (or came to rest)."""
        return False


class SteppedGoal(GoalSource):
    """A goal that jumps to a new point every ``period_ticks`` ticks (at rest in between).

    Args:
        first: The first goal [m].
        next_goal: Returns the next goal [m] each period.
        period_ticks: Ticks between jumps, >= 1.
    """

    static = False

    def __init__(self, first: object, next_goal: Callable[[], object], period_ticks: int) -> None:
        super().__init__(first)
        self._next = next_goal
        self._period = max(1, int(period_ticks))
        self.jumps = 0
        """Jumps so far."""

    def update(self, tick: int, t: float) -> bool:
        if tick and tick % self._period == 0:
            self.position = _goal(self._next())
            self.jumps += 1
            return True
        return False


class TrajectoryGoal(GoalSource):
    """A goal on a trajectory known ahead, its clock advanced ``scale dt`` a tick.

    At tick ``k`` the goal is the trajectory at its clock ``s_k``, with
    ``s_0 = 0`` and ``s_k = s_(k-1) + scale (t_k - t_(k-1))``. ``scale`` in
    (0, 1] is 1 unless the loop slows the clock (:meth:`set_scale`); the
    goal's velocity is then ``scale v(s)`` and its acceleration
    ``scale^2 a(s)``, the trajectory's own at that clock (``nominal_*``)
    scaled. Once the clock reaches the trajectory's end the goal rests there,
    ``settled``.

    Args:
        trajectory: The trajectory (:mod:`iiwa_mj.sim.trajectory`).
    """

    static = False

    def __init__(self, trajectory: Trajectory) -> None:
        super().__init__(trajectory.start)
        self.trajectory = trajectory
        self.end_s = trajectory.duration_s
        self.clock_s = 0.0
        """The trajectory's own time at this tick [s]."""
        self.scale = 1.0
        """The clock's rate this tick, in (0, 1]."""
        self.scale_min = 1.0
        """The smallest ``scale`` so far."""
        self.nominal_velocity = np.zeros(3)
        """The trajectory's velocity at ``clock_s`` [m/s], before scaling."""
        self.nominal_acceleration = np.zeros(3)
        """The trajectory's acceleration at ``clock_s`` [m/s^2], before scaling."""
        self.delay_s = 0.0
        """How far the clock has fallen behind the run's time [s]: what the slowing cost."""
        self._t_last: float | None = None
        self._settled = False
        self._sample()

    @property
    def settled(self) -> bool:
        return self._settled

    def _sample(self) -> None:
        self.trajectory.sample(self.clock_s, self.position, self.nominal_velocity, self.nominal_acceleration)
        self.velocity[:] = self.nominal_velocity
        self.acceleration[:] = self.nominal_acceleration
        if self.scale != 1.0:
            self.velocity *= self.scale
            self.acceleration *= self.scale * self.scale

    def update(self, tick: int, t: float) -> bool:
        if self._settled:
            return False
        if self._t_last is not None:
            step = t - self._t_last
            self.clock_s += self.scale * step
            self.delay_s += (1.0 - self.scale) * step
        self._t_last = t
        if self.clock_s >= self.trajectory.duration_s:
            self.clock_s = self.trajectory.duration_s
            self._settled = True  # the last move: the goal rests at the end
        self._sample()
        return True

    def set_scale(self, scale: float) -> None:
        """Sets the clock's rate from this tick on (the loop's time scaling); rescales this tick's ``v`` and ``a``."""
        self.scale = scale
        self.scale_min = min(self.scale_min, scale)
        np.multiply(self.nominal_velocity, scale, out=self.velocity)
        np.multiply(self.nominal_acceleration, scale * scale, out=self.acceleration)


class MotionFilter:
    """Estimates velocity and acceleration from positions alone: a third-order tracking filter.

    The state ``(p, v, a)`` follows the measured position ``y`` through

        e = y - p,   p' = v + 3 w e,   v' = a + 3 w^2 e,   a' = w^3 e

    whose error obeys ``(s + w)^3 e = s^3 y``: its three poles sit at ``-w``,
    and once it has settled (about ``10 / w``) it follows a goal of constant
    acceleration with no error in ``p``, ``v`` or ``a``. The price of
    following accelerations: a step's estimate overshoots, by ``e^-2``
    (13.5 %) at ``w t = 2``, its error being ``(1 - 2wt + (wt)^2 / 2) e^-wt``.
    Stepped at each new sample as an alpha-beta-gamma filter: the state is
    carried ``dt`` ahead at constant acceleration, then corrected by the
    error to the sample with the gains ``3 w dt``, ``3 w^2 dt`` and
    ``w^3 dt`` (exact for constant acceleration, so no lag of a tick).

    Args:
        position: The first position [m], (3,): the state starts there, at rest.
        bandwidth: ``w`` [rad/s], > 0.
    """

    def __init__(self, position: np.ndarray, bandwidth: float = DEFAULT_FILTER_BANDWIDTH) -> None:
        self.bandwidth = finite_number(bandwidth, "filter_bandwidth", minimum=0.0, strict=True, unit="rad/s")
        self.position = np.array(position, dtype=float)
        self.velocity = np.zeros(3)
        self.acceleration = np.zeros(3)
        self._e = np.zeros(3)

    def reset(self, position: np.ndarray) -> None:
        """Starts afresh at ``position``, at rest."""
        self.position[:] = position
        self.velocity[:] = 0.0
        self.acceleration[:] = 0.0

    def step(self, measured: np.ndarray, dt: float) -> None:
        """Takes the position ``measured`` [m] ``dt`` [s] after the last."""
        w = self.bandwidth
        h = min(dt, 0.5 / w)  # a long gap is taken in steps the filter is stable at
        steps = max(1, int(math.ceil(dt / h)))
        h = dt / steps
        p, v, a, e = self.position, self.velocity, self.acceleration, self._e
        for _ in range(steps):
            p += h * v + (0.5 * h * h) * a  # carried ahead at constant acceleration
            v += h * a
            np.subtract(measured, p, out=e)
            p += (3.0 * w * h) * e
            v += (3.0 * w * w * h) * e
            a += (w * w * w * h) * e


class MocapGoal(GoalSource):
    """A goal that follows a mocap body of the model (the goal marker a viewer drags, say).

    The goal is the body's position as the simulation holds it at each tick;
    its velocity and acceleration are :class:`MotionFilter`'s estimates. A
    move of more than ``jump_m`` in one tick is a jump: the filter starts
    afresh there, at rest. A body that has not moved for ``MOCAP_SETTLE_S``
    is settled, at rest (velocity and acceleration exactly 0).

    Args:
        body: The mocap body's name.
        bandwidth: The filter's bandwidth [rad/s].
        jump_m: The largest move in one tick that is not a jump [m].
    """

    static = False

    def __init__(
        self, body: str, bandwidth: float = DEFAULT_FILTER_BANDWIDTH, jump_m: float = CAPTURE_RADIUS_M
    ) -> None:
        super().__init__((0.0, 0.0, 0.0))
        self.body = body
        self.jump_m = finite_number(jump_m, "jump_m", minimum=0.0, strict=True, unit="m")
        self.filter = MotionFilter(self.position, bandwidth)
        self._data: mujoco.MjData | None = None
        self._mocap_id = -1
        self._t_last = 0.0
        self._still_since = 0.0
        self._settled = True
        self.jumps = 0
        """Jumps so far."""

    @property
    def settled(self) -> bool:
        return self._settled

    def _turn(self, quat: np.ndarray) -> None:
        """Takes the body's new orientation as the goal's: the frame itself, or its z axis for an axis goal."""
        self._quat = np.array(quat, dtype=float)
        assert self.orientation is not None  # turned only with a goal orientation
        if self.orientation.full:
            self.orientation = OrientationGoal.pose(self._quat)
        else:
            self.orientation = OrientationGoal.tool_axis(quat_to_matrix(self._quat)[:, 2])

    def start(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Finds the body and takes its position as the goal (and, with a goal orientation, turns the body to it).

        Raises:
            InvalidInputError: If the model has no mocap body of that name (field 'mocap_body').
        """
        body_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, self.body)
        mocap_id = int(model.body_mocapid[body_id]) if body_id >= 0 else -1
        if mocap_id < 0:
            names = [
                mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b)
                for b in range(model.nbody)
                if model.body_mocapid[b] >= 0
            ]
            raise InvalidInputError("mocap_body", f"{self.body!r}; accepted: a mocap body of the model: {names}")
        self._data, self._mocap_id = data, mocap_id
        self.position = _goal(data.mocap_pos[mocap_id])
        self.filter.reset(self.position)
        self._t_last = self._still_since = float(data.time)
        if self.orientation is not None:  # the body turned to the goal orientation: turning it turns the goal
            data.mocap_quat[mocap_id] = matrix_to_quat(self.orientation.matrix)
            self._quat = data.mocap_quat[mocap_id].copy()

    def update(self, tick: int, t: float) -> bool:
        data = self._data
        if data is None:
            return False
        measured = data.mocap_pos[self._mocap_id]
        step = float(np.linalg.norm(measured - self.position))
        if self.orientation is not None and not np.array_equal(data.mocap_quat[self._mocap_id], self._quat):
            self._turn(data.mocap_quat[self._mocap_id])
            step = max(step, MOCAP_TURN_STEP)  # a turn is a move: the goal is not settled
        dt, self._t_last = t - self._t_last, t
        if step > self.jump_m:
            self.position = _goal(measured)
            self.filter.reset(self.position)
            self.jumps += 1
        elif step > 0.0:
            self.position = _goal(measured)
            if dt > 0.0:
                self.filter.step(self.position, dt)
        elif self._settled:
            return False
        elif dt > 0.0:
            self.filter.step(self.position, dt)
        if step > 0.0:
            self._still_since = t
            self._settled = False
        if not self._settled and t - self._still_since >= MOCAP_SETTLE_S:
            self._settled = True
            self.velocity[:] = 0.0
            self.acceleration[:] = 0.0
            self.filter.reset(self.position)
            return True
        self.velocity[:] = self.filter.velocity
        self.acceleration[:] = self.filter.acceleration
        return True
