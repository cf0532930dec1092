"""The controller: measurement in, joint position command out, one tick at a time.

Each tick builds and solves the increment QP (:mod:`iiwa_mj.control.problem`,
:mod:`iiwa_mj.control.solver`) and integrates a valid increment into the
command, ``q_cmd <- q_cmd + dq``: the integrated command keeps moving until
the *measured* tip is at the goal, so the servos' sag under gravity leaves no
steady-state error (the other law, ``q_measured + dq``, is kept for
``scripts/studies/command_laws.py``). A held answer leaves the command where
it was. A transfer (:meth:`Controller.start_transfer`, the loop's recovery
from a stall) replaces the QP for a while: the command moves along a straight
joint-space line to a given pose on a speed trapezoid, then the QP takes over
again. The command law and the transfer, with the reasons for their numbers:
docs/controller.md.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

import numpy as np

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.arm.sensor import Measurement
from iiwa_mj.control.fixture import CAPTURE_RADIUS_M, SphereFixture
from iiwa_mj.control.orientation import OrientationGoal
from iiwa_mj.control.problem import IncrementProblem
from iiwa_mj.control.recovery import POSE_ORIENTATION_SCALE_M
from iiwa_mj.control.solution import AnswerFault, Solution, TickStatus
from iiwa_mj.control.solver import IncrementSolver
from iiwa_mj.control.weights import ObjectiveWeights
from iiwa_mj.errors import InvalidInputError
from iiwa_mj.validation import finite_vector, within_limits

TRANSFER_RAMP_S = 0.3
"""Time a transfer takes to reach full speed, and to stop from it [s] (about three servo lags)."""

TRANSFER_SLOW_M = 0.1
"""Within this distance of the goal [m] (of where the tip is headed, ``t + tau Jp qdot``) a transfer slows
in proportion ..."""

TRANSFER_MIN_SHARE = 0.02
"""... down to this share of its speed, so that the servos' lag carries the tip no more than a few mm."""

GUARD_WAIT_S = TRANSFER_RAMP_S
"""How long [s] a guarded transfer lets the QP take the ticks where a row asks a pair headed inside ``d_s`` to
open and no share of the step does (the arm still moving in as the line starts, the QP having brought it near
``d_s``): the QP opens the pair, pulling the command back, and the transfer goes on from there; the lag dies out
in about three servo lags. Rows that still ask it after the wait hand the transfer to the QP."""

CRAWL_SHARE = 0.01
"""A guarded transfer whose steps have stayed below this share of full speed for ``GUARD_WAIT_S`` of ticks
(the rows holding them back, or the ramp restarting after ticks given to the QP) hands over to the QP: the arm
has come off its certified line toward a pair (measured: it crawled toward d_s for the rest of a run), and the
stop rules, resumed, judge what the QP makes of it."""

CORNER_MIN_SHARE = 0.1
"""The least share of full speed a path's transfer passes a corner at (a turn of 90 degrees or more): the
servos' lag (0.1 s on the iiwa) cuts a corner by about ``tau v``, and the certificate's margin is 5 mm."""

TRANSFER_HANDOVER_M = CAPTURE_RADIUS_M
"""A transfer whose tip comes this close to the goal [m] (the 3 mm sphere) hands over to the QP at
once: slowly, inside the sphere, where the fixture captures the tip and keeps it."""

_SOLVED_TICK = TickStatus.SOLVED
_AT_REST = np.zeros(3)
_clock = time.perf_counter_ns

COMMAND_LAWS = ("integrated", "measured")
"""Accepted command laws: ``q_cmd += dq`` (the default) or ``q_cmd = q_measured + dq``."""

try:  # The ufunc under np.clip: np.clip's Python layer costs four times the clip of 7 numbers.
    from numpy._core.umath import clip as _clip
except ImportError:  # pragma: no cover - a numpy that keeps it elsewhere
    _clip = np.clip


class Controller:
    """Holds the command, the problem and its solver for one run.

    Args:
        arm: The loaded model (limits).
        dt: Control period [s].
        weights: Objective weights.
        goal: Tip goal in the world [m], (3,).
        q_cmd0: Initial command [rad], (n,), inside the joint limits.
        first: The measurement at the first tick, used to set the solver up.
        fixture: The 3 mm virtual fixture's polytope, or None.
        solver_settings: Overrides of the OSQP settings.
        solver_fault: For fault-injection tests: a replacement of OSQP's raw
            answer each tick (:data:`iiwa_mj.control.solver.AnswerFault`); None in use.
        secondary_fault: The same for stage 2's raw answers.
        distance_rows: Distance-row slots of the QP (:mod:`iiwa_mj.control.collision`,
            set each tick by a :class:`~iiwa_mj.control.collision.CollisionGuard`); 0: none.
        command_law: 'integrated' (``q_cmd += dq``) or 'measured'
            (``q_cmd = q_measured + dq``, the QP's position limits then taken
            from the measured angles).
        command: Where the command is kept and integrated, (n,) float64: the
            arm's actuator inputs (a view of ``MjData.ctrl``), so that nothing
            is copied to them each tick; a new array when None. It is set to
            ``q_cmd0``.
        orientation: The goal orientation, or None for a position goal: its
            stage 2 drives it (:mod:`iiwa_mj.control.blocks.pose`).

    Raises:
        InvalidInputError: If ``goal`` is not 3 finite numbers (field 'goal'),
            ``q_cmd0`` is not n finite numbers inside the joint limits
            (field 'q_cmd0'), or the command law is unknown.
    """

    def __init__(
        self,
        arm: ArmModel,
        dt: float,
        weights: ObjectiveWeights,
        goal: np.ndarray,
        q_cmd0: np.ndarray,
        first: Measurement,
        fixture: SphereFixture | None = None,
        solver_settings: dict[str, object] | None = None,
        solver_fault: AnswerFault | None = None,
        command_law: str = "integrated",
        secondary_fault: AnswerFault | None = None,
        distance_rows: int = 0,
        command: np.ndarray | None = None,
        orientation: OrientationGoal | None = None,
    ) -> None:
        if command_law not in COMMAND_LAWS:
            raise InvalidInputError("command_law", f"{command_law!r}; accepted: one of {list(COMMAND_LAWS)}")
        if command_law != "integrated":  # instance attributes: the default law keeps its plain methods
            self.build = self._build_measured  # type: ignore[method-assign]
            self.apply = self._apply_measured  # type: ignore[method-assign]
        elif orientation is not None:
            self.build = self._build_oriented  # type: ignore[method-assign]
        goal = finite_vector(goal, "goal", 3, "m")
        q_cmd0 = finite_vector(q_cmd0, "q_cmd0", arm.nq, "rad")
        within_limits(q_cmd0, arm.q_lower, arm.q_upper, "q_cmd0", arm.joint_names)
        self.goal = goal
        if command is None:
            self._q_cmd = q_cmd0.copy()
        else:  # the actuators' own inputs: the command reaches them as it is integrated
            command[:] = q_cmd0
            self._q_cmd = command
        self._q_cmd_view = self._q_cmd.view()
        self._q_cmd_view.setflags(write=False)
        self.problem = IncrementProblem(
            arm.q_lower,
            arm.q_upper,
            arm.qdot_max,
            dt,
            weights,
            fixture,
            arm.servo_lag_s,
            distance_rows,
            orientation,
        )
        self.orientation = orientation
        self._q_lower, self._q_upper = self.problem.q_lower, self.problem.q_upper
        self._jump_sq = (fixture.radius if fixture is not None else CAPTURE_RADIUS_M) ** 2
        self._box = self.problem.box
        self._base = self._q_cmd  # what the increment is added to: the command, or the measured angles
        self.build(first)
        self.solver = IncrementSolver(self.problem, solver_settings, solver_fault, secondary_fault)
        self._transfer: np.ndarray | None = None
        self._waypoints: list[np.ndarray] = []  # a path's corners still ahead of the segment under way, in order
        self._corner_speeds: list[float] = [0.0]  # the speed share at each segment's end (the last: 0)
        self._transfer_tick = 0
        self._hold_tip = False
        self._certified = False
        self._guarded = False
        self._departing = False
        self.guarded_holds = 0
        """Ticks at which a guarded transfer's rows asked more than a shorter step gives (a pair headed inside
        d_s): the QP took the tick (``GUARD_WAIT_S`` of them in a row at most, then the rest of the transfer)."""
        self._ramp_ticks = max(1.0, TRANSFER_RAMP_S / dt)
        self._hold_ticks = int(round(GUARD_WAIT_S / dt))
        self._held = 0
        self._crawl = 0
        self._qp_tick = False
        self._settling = -1  # ticks a guarded transfer's command has rested at its end; -1: not there yet
        self._no_step = np.zeros(len(self._q_cmd))  # what a settling tick commands (read-only)
        self._no_step.setflags(write=False)
        self._step_max = self.problem.scale
        self.transfer_ticks = 0
        """Ticks commanded by a transfer so far."""
        self.stamps = [0] * 6
        """Where :meth:`step` stamps ``perf_counter_ns`` before the build (3), after it (4) and after OSQP (5):
        the loop hands in its list of phase stamps (:mod:`iiwa_mj.sim.phases`); this one serves a controller
        stepped alone."""

    @property
    def q_cmd(self) -> np.ndarray:
        """The position commanded now [rad], (n,), read-only view."""
        return self._q_cmd_view

    def set_goal(self, goal: np.ndarray) -> None:
        """Moves the goal to a point at rest; a jump (:meth:`follow`) sends the fixture back to its approach rows.

        Raises:
            InvalidInputError: If ``goal`` is not 3 finite numbers; the old goal is kept.
        """
        new = finite_vector(goal, "goal", 3, "m")
        self.follow(new, _AT_REST, _AT_REST)

    def follow(self, position: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray) -> None:
        """Moves the goal to ``position`` [m], moving at ``velocity`` [m/s] with ``acceleration`` [m/s^2] (3 each).

        The builds from now on lead the tip step by the goal's motion and judge
        the fixture on the tip's motion relative to it
        (:meth:`~iiwa_mj.control.problem.IncrementProblem.set_goal_motion`). A
        move of more than the fixture's radius in one call is a jump: the
        fixture goes back to its approach rows; a goal that moves on
        continuously keeps its capture. The values are trusted (a goal
        source's, checked there).
        """
        goal = self.goal
        gx, gy, gz = goal.tolist()
        px, py, pz = position.tolist()
        dx, dy, dz = px - gx, py - gy, pz - gz
        if dx * dx + dy * dy + dz * dz > self._jump_sq:
            self.problem.reset_capture()
        goal[:] = position
        self.problem.set_goal_motion(velocity, acceleration)

    def set_orientation(self, orientation: OrientationGoal) -> bool:
        """Turns the goal orientation (a goal source that carries one); a turn past the cone's radius is a jump.

        Returns:
            Whether it was a jump (the cone starts afresh).

        Raises:
            InvalidInputError: If the controller has no goal orientation, or ``orientation`` is of another
                kind (field 'orientation').
        """
        if self.orientation is None or orientation.kind != self.orientation.kind:
            have = "none" if self.orientation is None else repr(self.orientation.kind)
            raise InvalidInputError(
                "orientation",
                f"a {orientation.kind!r} goal orientation for a run with {have}; accepted: one of the run's kind "
                "(a run given goal_quat turns to quaternions, one given goal_axis to axes)",
            )
        self.orientation = orientation
        return self.problem.stage2.set_goal(orientation)  # type: ignore[union-attr]

    def build(self, meas: Measurement) -> None:
        """Builds this tick's QP from the measurement and the current command."""
        # within_a_step: the command moves only through apply(), by at most a step.
        self.problem.build(
            meas.tip, meas.tool_axis, meas.jac_pos, meas.jac_rot, self.goal, self._q_cmd, meas.qdot, True
        )

    def _build_oriented(self, meas: Measurement) -> None:
        """:meth:`build` with a goal orientation: the tip frame's rotation too."""
        self.problem.build(
            meas.tip,
            meas.tool_axis,
            meas.jac_pos,
            meas.jac_rot,
            self.goal,
            self._q_cmd,
            meas.qdot,
            True,
            meas.tip_matrix,
        )

    def _build_measured(self, meas: Measurement) -> None:
        """:meth:`build` under the measured law: the limits are taken from the measured angles."""
        self._base = np.clip(meas.q, self._q_lower, self._q_upper)
        self.problem.build(
            meas.tip,
            meas.tool_axis,
            meas.jac_pos,
            meas.jac_rot,
            self.goal,
            self._base,
            meas.qdot,
            False,
            meas.tip_matrix,
        )

    def apply(self, solution: Solution) -> Solution:
        """Integrates a valid increment into the command; a held answer leaves it.

        Returns:
            ``solution``, for chaining.
        """
        if solution.status == _SOLVED_TICK:  # Solution.ok, without a property's call on the tick
            q_cmd = self._q_cmd
            q_cmd += solution.dq
            if not self._box.roomy:
                # The answer was clipped onto the bounds in z; this keeps rounding in s * z from stepping past a
                # limit by an ulp. With more than a step of room everywhere no increment in the box can.
                _clip(q_cmd, self._q_lower, self._q_upper, out=q_cmd)
        return solution

    def _apply_measured(self, solution: Solution) -> Solution:
        """:meth:`apply` under the measured law: the command is the measured angles plus the increment."""
        if solution.ok:
            q_cmd = self._q_cmd
            q_cmd[:] = self._base
            q_cmd += solution.dq
            _clip(q_cmd, self._q_lower, self._q_upper, out=q_cmd)
        return solution

    def step(self, meas: Measurement) -> Solution:
        """Builds and solves this tick's QP and integrates a valid increment (or steps a transfer).

        An answer that is not solved, not finite or out of bounds leaves the
        command where it was (a hold).

        Args:
            meas: This tick's measurement.

        Returns:
            The checked solution; its ``dq`` is what was added to the command.
        """
        if self._transfer is not None:
            tip, goal = meas.tip.tolist(), self.goal.tolist()
            error = math.dist(tip, goal)
            turn = 0.0  # a goal orientation's transfer judges the pose: its angle counts too, in metres
            if self.orientation is not None and not self._hold_tip:
                turn = POSE_ORIENTATION_SCALE_M * math.radians(self.orientation.error_deg(meas.tip_matrix))
            if self._departing and error > TRANSFER_SLOW_M:
                self._departing = False  # the tip has left the goal: handed over and slowed as any transfer
            if self._hold_tip or self._waypoints or self._departing:
                # The tip stays, or a corner of a path comes first, or the tip has yet to leave the goal: full
                # speed, to the segment's end.
                solution = self._transfer_step(TRANSFER_SLOW_M)
                if solution is not None:
                    stamps = self.stamps
                    stamps[3] = stamps[4] = stamps[5] = _clock()
                    return solution
            elif error > TRANSFER_HANDOVER_M or turn > TRANSFER_HANDOVER_M:
                # Where the tip is headed: the servos' lag carries it tau Jp qdot further.
                ahead = (meas.jac_pos @ meas.qdot) * self.problem.servo_lag_s + meas.tip
                solution = self._transfer_step(max(math.dist(ahead.tolist(), goal), turn))
                if solution is not None:
                    stamps = self.stamps  # no build, no QP: those phases take no time this tick
                    stamps[3] = stamps[4] = stamps[5] = _clock()
                    return solution
            if self._qp_tick:  # a guarded transfer's row asks the pair to open: this tick the QP's, then on
                self._qp_tick = False
                self.problem.forget_box()  # the command moved without builds
            else:
                self._end_transfer()  # inside the fixture's sphere, or at a distance row: the QP takes over now
        stamps = self.stamps
        stamps[3] = _clock()
        self.build(meas)
        stamps[4] = _clock()
        solver = self.solver  # IncrementSolver.solve's three calls, with the OSQP phase stamped after the run
        solver.update()
        solver.run()
        stamps[5] = _clock()
        return self.apply(solver.check())

    @property
    def certified_transfer(self) -> bool:
        """Whether a transfer on a certified line is under way (followed where distance rows act)."""
        return self._transfer is not None and self._certified

    def drop_certificate(self) -> None:
        """The transfer's line no longer counts as certified: the QP takes over at the next acting row."""
        self._certified = False

    @property
    def transferring(self) -> bool:
        """Whether a transfer is under way (module docstring)."""
        return self._transfer is not None

    def start_transfer(
        self,
        q_target: np.ndarray,
        hold_tip: bool = False,
        certified: bool = False,
        *,
        waypoints: Sequence[np.ndarray] = (),
        guarded: bool = False,
        depart: bool = False,
    ) -> None:
        """Moves the command to ``q_target`` [rad] along a straight line in joint space, then hands back to the QP.

        ``hold_tip``: the line keeps the tip at the goal (a goal orientation's
        recovery, checked by its caller), or starts there (the last
        millimetre's, :mod:`iiwa_mj.sim.loop`): it runs to its end at full
        speed, not handed over or slowed near the goal. Otherwise, with a goal
        orientation, the transfer is handed over and slowed by the pose: the
        tip's distance or the orientation's angle (``POSE_ORIENTATION_SCALE_M`` a
        radian), the larger, so that a tip near the goal with the tool still to
        turn does not crawl, nor hand over with it unturned.

        ``certified``: the line is certified clear of every watched pair
        (:mod:`iiwa_mj.control.collision.line`): it is followed where a
        distance row acts; otherwise the QP takes over there.

        ``waypoints``: a path's corners before ``q_target`` (a plan,
        :mod:`iiwa_mj.control.planner`): the command runs the straight line to
        each in turn, through each corner at a share of full speed that falls
        with the turn there (``max(CORNER_MIN_SHARE, cos(turn))``, the turn
        measured between the segments in steps of each joint; braked for on
        the same ramp as a stop), so that no tick's increment leaves the path:
        a tick that reaches a corner goes on along the next segment with what
        is left of its step. The last segment is slowed and handed over near
        the goal as a single line is.

        ``guarded``: on a certified path the distance rows stay on (the
        global/local split): where a row acts, the step along the line is
        shortened to the largest share of itself that every acting row allows
        (:meth:`~iiwa_mj.control.blocks.distance.DistanceSlots.share`), and
        the speed ramps up again from there. A
        row that no share allows (a pair headed inside ``d_s``) gives the QP
        the tick (it opens the pair), and the transfer goes on from where that
        leaves the command; ``GUARD_WAIT_S`` of such ticks in a row hand the
        rest of the transfer to the QP.

        A guarded transfer whose command has reached its end waits there
        (``GUARD_WAIT_S`` at most) until the measured tip is within
        ``TRANSFER_HANDOVER_M`` of the goal: the arm a servo lag behind, moving
        still, the QP taking over at once drove it through the sphere and 6 mm
        out (measured).

        ``depart``: the transfer starts with the tip at the goal (the last
        millimetre's, :mod:`iiwa_mj.sim.loop`): it is not handed over or
        slowed near the goal until the tip has first gone ``TRANSFER_SLOW_M``
        from it; a transfer that never does runs to its end at full speed.

        Raises:
            InvalidInputError: If ``q_target`` or a waypoint is not n finite numbers inside the
                joint limits (field 'q_target', 'waypoints').
        """
        n = len(self._q_cmd)
        q_target = finite_vector(q_target, "q_target", n, "rad")
        within_limits(q_target, self._q_lower, self._q_upper, "q_target")
        corners = [finite_vector(w, "waypoints", n, "rad") for w in waypoints]
        for corner in corners:
            within_limits(corner, self._q_lower, self._q_upper, "waypoints")
        corners.append(q_target.copy())
        self._corner_speeds = self._corner_speed_limits(corners)
        self._transfer = corners.pop(0)
        self._waypoints = corners
        self._transfer_tick = 0
        self._hold_tip = bool(hold_tip)
        self._certified = bool(certified)
        self._guarded = bool(guarded) and self._certified
        self._departing = bool(depart)
        self._held = 0
        self._crawl = 0
        self._qp_tick = False
        self._settling = -1

    def _corner_speed_limits(self, corners: list[np.ndarray]) -> list[float]:
        """The speed share (of full speed) a path may pass each of ``corners`` at: 0 at its end; at a corner,
        ``max(CORNER_MIN_SHARE, cos(turn))``, lowered where the segment after it is too short to brake in
        (``v_i <= sqrt(v_{i+1}^2 + 2 L_{i+1} / ramp)``, ``L`` in ticks at full speed)."""
        points = [self._q_cmd.copy(), *corners]
        steps = [(b - a) / self._step_max for a, b in zip(points[:-1], points[1:], strict=True)]
        lengths = [float(np.max(np.abs(d))) for d in steps]
        speeds = [0.0] * len(corners)
        for i in range(len(corners) - 2, -1, -1):
            a, b = steps[i], steps[i + 1]
            norms = float(np.linalg.norm(a) * np.linalg.norm(b))
            cosine = float(a @ b) / norms if norms > 0.0 else 1.0
            turn = max(CORNER_MIN_SHARE, min(1.0, cosine))
            speeds[i] = min(turn, math.sqrt(speeds[i + 1] ** 2 + 2.0 * lengths[i + 1] / self._ramp_ticks))
        return speeds

    def _end_transfer(self) -> None:
        self._transfer = None
        self._waypoints = []
        self.problem.forget_box()  # the command moved without builds

    def _transfer_step(self, error_m: float) -> Solution | None:
        """The transfer's next command; None where the QP is to take the tick (nothing commanded here).

        An unguarded transfer hands over at the first acting distance row (the line ignores them); a guarded
        one follows its line on the rows' terms (:meth:`start_transfer`).
        """
        acting = self.problem.distance_count
        if acting and not self._certified:
            return None
        if self._settling >= 0:  # a guarded transfer's command at its end: the arm catches up, then the QP
            self._settling += 1
            if self._settling > self._hold_ticks:
                return None
            self.transfer_ticks += 1
            return Solution(TickStatus.SOLVED, self._no_step, "joint transfer", 0, 0.0)
        target = self._transfer
        assert target is not None
        q_cmd = self._q_cmd
        dq = target - q_cmd
        ratio = float(np.max(np.abs(dq) / self._step_max))  # ticks left to the corner at full speed
        self._transfer_tick += 1
        ramp = self._ramp_ticks
        through = self._corner_speeds[-len(self._waypoints) - 1]  # the speed share at the segment's end
        speed = min(1.0, self._transfer_tick / ramp, math.sqrt(through * through + 2.0 * ratio / ramp))
        slow = max(TRANSFER_MIN_SHARE, min(1.0, error_m / TRANSFER_SLOW_M))
        # A guarded transfer ends where the servos hold the arm on the goal pose: its ramp down and the slowing
        # near the goal are for one stop, the slower of the two; any other's line may pass the goal: both.
        speed = min(speed, slow) if self._guarded else speed * slow
        arrives = ratio <= speed
        binding = acting and self._guarded
        moved = speed  # the share of full speed this tick's step takes
        if not arrives:
            dq *= speed / ratio  # every joint arrives together; the fastest moves speed steps
        elif self._waypoints and not binding:  # through the corner: the rest of the step along the next segment
            left = speed - ratio
            corner = self._waypoints[0]
            beyond = corner - target
            span = float(np.max(np.abs(beyond) / self._step_max))
            if span > left:
                dq += beyond * (left / span)
                self._transfer = self._waypoints.pop(0)
                self._transfer_tick = min(self._transfer_tick, through * ramp)
                arrives = False
        if binding:
            share = self.problem.distance.share(dq * self.problem.scaling.inv_scale)
            if share < 0.0:  # a pair headed inside d_s that no share of the step opens: the QP's tick, then on
                self.guarded_holds += 1
                self._held += 1
                self._transfer_tick = 0
                self._qp_tick = self._held <= self._hold_ticks  # past the wait: the QP takes the rest over
                return None
            if share < 1.0:
                dq *= share
                arrives = False
                moved = share * speed
                # The ramp goes on from the speed the rows allowed, not from where it was.
                self._transfer_tick = min(self._transfer_tick, max(0.0, share * min(speed, ratio)) * ramp)
        # Ticks given to the QP and ticks that crawl count on until a tick moves at a real share of full speed
        # (a held tick restarts the ramp, so that its next steps crawl): neither can go on without end.
        if self._guarded and moved < CRAWL_SHARE:
            self._crawl += 1
            if self._crawl > self._hold_ticks:  # held on its line by the rows: the QP's from here
                return None
        elif self._guarded:
            self._held = self._crawl = 0
        if arrives:
            if self._waypoints:  # at a corner: on along the next segment
                self._transfer = self._waypoints.pop(0)
                self._transfer_tick = min(self._transfer_tick, through * ramp)
            elif self._guarded:
                self._settling = 0  # there: the arm, a servo lag behind, catches up first
            else:
                self._end_transfer()  # there: the next tick builds the QP afresh
        q_cmd += dq
        _clip(q_cmd, self._q_lower, self._q_upper, out=q_cmd)
        self.transfer_ticks += 1
        return Solution(TickStatus.SOLVED, dq, "joint transfer", 0, 0.0)
