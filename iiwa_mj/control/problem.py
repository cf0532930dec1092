"""The per-tick increment problem: two QPs in the joint increment, assembled from row blocks, built not solved.

Stage 1 (the tip) is ``min ||Jp dq + g (t - p)||^2 + lambda ||dq||^2`` over
the joint box, with the fixture's faces and the distance rows; stage 2 (the
tool axis and the posture, in strict priority below the tip) keeps stage 1's
tip step. Both are in OSQP form over scaled variables, with sparsity patterns
fixed at set-up and buffers refilled in place each tick by the blocks of
:mod:`iiwa_mj.control.blocks`. The maths, the scaling and why it is arranged
so: docs/controller.md.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import scipy.sparse as sp

from iiwa_mj.arm.spec import MAX_JOINT_SPEED, MIN_JOINT_SPEED
from iiwa_mj.control.blocks.box import JointBox
from iiwa_mj.control.blocks.distance import MAX_DISTANCE_ROWS, DistanceSlots
from iiwa_mj.control.blocks.faces import FixtureFaces
from iiwa_mj.control.blocks.pose import PoseStage
from iiwa_mj.control.blocks.stage2 import SecondaryStage
from iiwa_mj.control.blocks.tip import TipStep
from iiwa_mj.control.fixture import SphereFixture, cone_fixture
from iiwa_mj.control.layout import INFINITY, Layout, Scaling, free_A, stage_one_A, stage_one_P
from iiwa_mj.control.orientation import OrientationGoal
from iiwa_mj.control.weights import ObjectiveWeights
from iiwa_mj.errors import InvalidInputError
from iiwa_mj.validation import finite_number, joint_limits, positive_vector, whole_number


@dataclasses.dataclass(frozen=True)
class QuadraticProgram:
    """One tick's QP in OSQP form: stage 1 in ``(dq / s, y[, sigma / f][, tau / f])``, stage 2 in ``(dq / s, alpha)``.

    :meth:`variables` and :meth:`objective` are stage 1's; their ``slack`` is
    ``x``'s first slack (the fixture's, or else the first distance slot's).

    Copies, safe to keep: for inspection and tests.

    Attributes:
        P: Objective Hessian, upper triangle, (nx, nx) CSC.
        c: Objective linear term, (nx,).
        A: Constraint matrix, (m, nx) CSC: the joint box, the tip-step rows,
            then (with a fixture) the slack's bound and the faces, then
            (with distance slots) one row a slot.
        lower: Constraint lower bounds, (m,).
        upper: Constraint upper bounds, (m,).
        scale: ``s``, the increment per unit of ``z`` [rad], (n,).
    """

    P: sp.csc_matrix
    c: np.ndarray
    A: sp.csc_matrix
    lower: np.ndarray
    upper: np.ndarray
    scale: np.ndarray

    def variables(self, dq: np.ndarray, slack: float = 0.0) -> np.ndarray:
        """Stage 1's variables for increment ``dq`` [rad]: ``z``, the tip step ``y`` it makes, and the slack."""
        n = len(dq)
        x = np.zeros(self.P.shape[0])
        x[:n] = dq / self.scale
        x[n : n + 3] = self.A[n : n + 3, :n] @ x[:n]
        if len(x) > n + 3:
            x[n + 3] = slack
        return x

    def objective(self, dq: np.ndarray, slack: float = 0.0) -> float:
        """The objective ``1/2 x'Px + c'x`` at increment ``dq`` [rad] (full P, not the triangle)."""
        x = self.variables(dq, slack)
        P_full = self.P + sp.triu(self.P, k=1).T
        return float(0.5 * x @ (P_full @ x) + self.c @ x)

    def feasible(self, x: np.ndarray, tol: float = 1e-12) -> bool:
        """Whether ``x`` satisfies every row to ``tol``."""
        rows = self.A @ x
        return bool(np.all(rows >= self.lower - tol) and np.all(rows <= self.upper + tol))


class IncrementProblem:
    """Builds the QP of a tick into fixed buffers, with a fixed sparsity pattern, from its row blocks.

    The blocks: :attr:`box` (the joint box), :attr:`tip` (the tip step),
    :attr:`faces` (the fixture's faces, or None), :attr:`distance` (the
    distance slots) and :attr:`stage2` (the tool axis and the posture). Each
    owns views of its entries in the buffers below and fills them every tick.

    Args:
        q_lower: Joint lower limits [rad], (n,).
        q_upper: Joint upper limits [rad], (n,).
        qdot_max: Joint speed limits [rad/s], (n,).
        dt: Control period [s].
        weights: Objective weights.
        fixture: The virtual fixture's polytope, or None for none.
        servo_lag_s: The servos' time constant ``tau`` [s], for the fixture.
        distance_rows: Distance-row slots of the full QP; 0: none.
        orientation: The goal orientation, or None for a position goal: its
            stage 2 is then a :class:`~iiwa_mj.control.blocks.pose.PoseStage`.
        cone: The orientation fixture's polytope (:func:`~iiwa_mj.control.fixture.cone_fixture`
            by default), with an orientation.

    Raises:
        InvalidInputError: If the limits are not ``n`` finite numbers each, a
            lower limit is not below its upper limit, a speed limit is not
            positive, ``dt`` is not a positive finite period, the per-tick
            gain ``gain_per_s * dt`` leaves (0, 1], or ``distance_rows`` is
            not a whole number in ``[0, MAX_DISTANCE_ROWS]``.
    """

    def __init__(
        self,
        q_lower: np.ndarray,
        q_upper: np.ndarray,
        qdot_max: np.ndarray,
        dt: float,
        weights: ObjectiveWeights,
        fixture: SphereFixture | None = None,
        servo_lag_s: float = 0.0,
        distance_rows: int = 0,
        orientation: OrientationGoal | None = None,
        cone: SphereFixture | None = None,
    ) -> None:
        n = int(np.size(q_lower))
        if n < 1:
            raise InvalidInputError("q_lower", "no joints; accepted: one finite number [rad] per joint")
        self.n = n
        self.dt = finite_number(dt, "dt", minimum=0.0, strict=True, maximum=1.0, unit="s")
        self.weights = weights
        self.gain = weights.gain_per_s * self.dt
        if not 0.0 < self.gain <= 1.0:
            raise InvalidInputError(
                "gain_per_s",
                f"gain_per_s * dt = {self.gain:g} must lie in (0, 1]; "
                f"accepted gain_per_s at this rate: (0, {1.0 / self.dt:g}]",
            )
        self.q_lower, self.q_upper = joint_limits(q_lower, q_upper, n)
        qdot_max = positive_vector(qdot_max, "qdot_max", n, "rad/s", MAX_JOINT_SPEED, MIN_JOINT_SPEED)
        self.servo_lag_s = float(finite_number(servo_lag_s, "servo_lag_s", minimum=0.0, unit="s"))
        slots = whole_number(distance_rows, "distance_rows", minimum=0, maximum=MAX_DISTANCE_ROWS)
        self.fixture = fixture
        self.orientation = orientation
        self._cone = cone if cone is not None or orientation is None else cone_fixture()
        self.scaling = scaling = Scaling.of(qdot_max, self.dt)
        self.scale = scaling.scale
        """``s = qdot_max dt``, the increment per unit of ``z`` [rad], (n,)."""
        self.layout = layout = Layout(n, 0 if fixture is None else fixture.rows, slots, fixture is not None)
        self._init_buffers(layout, weights.damping * scaling.col_scale**2)
        self._init_blocks(layout, scaling, weights)
        self._captured_without_fixture = False
        self._motion: tuple[float, ...] | None = None  # the goal's velocity and acceleration, or None at rest
        self._jac_last: np.ndarray | None = None  # the last build's Jp while the goal moves: _jac_buffer, or None
        self._jac_buffer = np.zeros((3, n))
        self._jac_change = np.zeros((3, n))
        self._jac_change_qdot = np.zeros(3)

    def _init_buffers(self, layout: Layout, damping_diag: np.ndarray) -> None:
        """Stage 1's matrices and vectors; the free QP's are prefixes or views of them."""
        n = layout.n
        self.has_full = layout.has_full
        """Whether there is a full QP beside the free one (a fixture, or distance rows)."""
        self.nx, self.m, self.free_nx = layout.nx, layout.m, layout.free_nx
        self.slack_index = layout.slack_index
        """Index of the fixture's slack in ``x`` (-1 without a fixture)."""
        self.tau_index = layout.tau_index
        """Index in ``x`` of the first slot's slack; slot ``k``'s (from 0) is ``tau_index + k`` (-1 without slots)."""
        directions = None if self.fixture is None else self.fixture.directions
        P, A = stage_one_P(layout, damping_diag), stage_one_A(layout, directions)
        free = free_A(layout, A)
        self._damping_diag = damping_diag
        self.P_indices, self.P_indptr, self.P_data = P.indices, P.indptr, P.data
        self.A_indices, self.A_indptr, self.A_data = A.indices, A.indptr, A.data
        self.free_A_indices, self.free_A_indptr, self.free_A_data = free.indices, free.indptr, free.data
        self._free_A = free
        self.c = np.zeros(layout.nx)
        self.lower = np.zeros(layout.m)
        self.upper = np.zeros(layout.m)
        # The free QP's vectors: views, made once (OSQP reads them every tick).
        self.free_P_data = self.P_data[: len(self.P_data) - (layout.nx - layout.free_nx)]
        """``P``'s data without the slacks' entries (a view)."""
        self.free_c = self.c[: layout.free_nx]
        """``c`` without the slacks (a view)."""
        self.free_lower = self.lower[: layout.free_nx]
        """Lower bounds of the joint box and tip-step rows (a view)."""
        self.free_upper = self.upper[: layout.free_nx]
        """Upper bounds of the joint box and tip-step rows (a view)."""
        z_block = self.A_data[: (4 + layout.slots) * n].reshape(n, 4 + layout.slots)
        self._A_z_block = z_block[:, :4]  # the full A's box and tip-step entries of the z columns
        self._A_dist_t = z_block[:, 4:]  # its distance-row entries, (n, slots): (C S / f)'
        self._free_A_z_block = self.free_A_data[: 4 * n].reshape(n, 4)

    def _init_blocks(self, layout: Layout, scaling: Scaling, weights: ObjectiveWeights) -> None:
        n, slots, k = layout.n, layout.slots, layout.faces
        # The tip-step entries Jp S / f of the z columns, as a (3, n) view of the free A's data.
        max_step = weights.max_tip_speed * self.dt
        self.tip = TipStep(self._free_A_z_block[:, 1:].T, self.c, n, scaling, self.gain, max_step)
        self.faces: FixtureFaces | None = None
        if self.fixture is not None:
            row0 = layout.face_row0
            self.lower[row0 : row0 + k] = -INFINITY
            self.faces = FixtureFaces(
                self.fixture,
                scaling,
                self.servo_lag_s,
                self.tip.G,
                self.upper[row0 : row0 + k],
                self.upper,
                layout.slack_index,
            )
        row0 = layout.dist_row0
        if slots:
            self.lower[row0:] = -INFINITY
            self.upper[row0:] = INFINITY
        self.distance = DistanceSlots(slots, n, scaling, self._A_dist_t, self.lower[row0 : row0 + slots])
        self.stage2: SecondaryStage | PoseStage
        if self.orientation is not None:
            assert self._cone is not None  # made with the orientation
            self.stage2 = PoseStage(
                self.orientation,
                weights,
                self.dt,
                self.q_lower,
                self.q_upper,
                scaling,
                self._damping_diag,
                self._free_A,
                self.tip,
                self.faces,
                self.distance,
                self._cone,
                self.servo_lag_s,
            )
        else:
            self.stage2 = SecondaryStage(
                weights,
                self.dt,
                self.q_lower,
                self.q_upper,
                scaling,
                self._damping_diag,
                self._free_A,
                self.tip,
                self.faces,
            )
        self.box = JointBox(
            self.q_lower,
            self.q_upper,
            scaling,
            self.lower[:n],
            self.upper[:n],
            self.stage2.lower[:n],
            self.stage2.upper[:n],
        )
        stage2 = self.stage2
        self.has_secondary = stage2.exists
        """Whether stage 2 exists (``r > 0`` or a posture term)."""
        self.sec_nx, self.sec_m = stage2.nx, stage2.m
        self.sec_P_indices, self.sec_P_indptr, self.sec_P_data = stage2.P.indices, stage2.P.indptr, stage2.P.data
        self.sec_A_indices, self.sec_A_indptr, self.sec_A_data = stage2.A.indices, stage2.A.indptr, stage2.A.data
        self.sec_c, self.sec_lower, self.sec_upper = stage2.c, stage2.lower, stage2.upper

    # --- per tick -------------------------------------------------------------------------------

    def build(
        self,
        tip: np.ndarray,
        tool_axis: np.ndarray,
        jac_pos: np.ndarray,
        jac_rot: np.ndarray,
        goal: np.ndarray,
        q_cmd: np.ndarray,
        qdot: np.ndarray | None = None,
        within_a_step: bool = False,
        tip_matrix: np.ndarray | None = None,
    ) -> None:
        """Fills the buffers ``P_data``, ``c``, ``A_data``, ``lower``, ``upper`` (and stage 2's) for one tick.

        Every array is float64 numpy (the sensor's buffers, say): for speed, nothing is converted.

        Args:
            tip: Measured tip position [m], (3,).
            tool_axis: Measured tool axis, unit, (3,).
            jac_pos: Tip linear Jacobian ``Jp`` [m/rad], (3, n).
            jac_rot: Tip angular Jacobian ``Jr`` [1], (3, n).
            goal: Goal position [m], (3,).
            q_cmd: Position commanded now [rad], (n,).
            qdot: Measured joint speeds [rad/s], (n,); needed with a fixture.
            within_a_step: The caller's promise that ``q_cmd`` is within one
                step (``qdot_max dt`` a joint) of the last build's, as a
                :class:`~iiwa_mj.control.controller.Controller`'s commands are:
                the joint box is then refilled only near a limit
                (:class:`~iiwa_mj.control.blocks.box.JointBox`).
            tip_matrix: The tip frame's rotation, row-major (9,) or (3, 3): needed with a goal orientation.
        """
        if self._motion is not None:
            self._lead(jac_pos, qdot)
        ex, ey, ez = self.tip.fill(jac_pos, tip, goal)
        if self.has_secondary:
            stage2 = self.stage2
            if stage2.has_axis:
                stage2.fill_axis(tool_axis, jac_rot)  # type: ignore[union-attr]
            if stage2.has_posture:
                stage2.fill_posture(q_cmd, math.sqrt(ex * ex + ey * ey + ez * ez))  # type: ignore[union-attr]
            if stage2.has_orientation:
                if tip_matrix is None:
                    raise ValueError("tip_matrix is needed to build a goal orientation's stage 2")
                stage2.fill_orientation(  # type: ignore[union-attr]
                    tip_matrix, jac_rot, qdot, q_cmd, math.sqrt(ex * ex + ey * ey + ez * ez)
                )
        box = self.box
        if within_a_step and box.builds_left > 0:
            # At the box's last fill every joint had room for this build's step and more, and each build since
            # moved it at most a step: the box is still the speed box [-1, 1], and every joint still has more
            # than a step of room (speed and roomy, as that fill found them: it counted builds only with two
            # steps of room).
            box.builds_left -= 1
        else:
            box.fill(q_cmd)
        faces = self.faces
        if faces is not None:
            if qdot is None:
                raise ValueError("qdot is needed to build the fixture rows")
            faces.fill(jac_pos, qdot, ex, ey, ez)

    def sync_full(self) -> None:
        """Completes the full QP of this tick: the tip-step entries of A, the face bounds, the distance rows."""
        if self.has_full:
            np.copyto(self._A_z_block, self._free_A_z_block)
            if self.faces is not None:
                self.faces.bounds()
            self.distance.sync()

    def forget_box(self) -> None:
        """Makes the next build fill the joint box afresh (after the command moved without builds).

        A moving goal's ``Jdot qdot`` starts afresh too: the last Jacobian is from before the transfer.
        """
        self.box.forget()
        self._jac_last = None

    def reset_capture(self) -> None:
        """Back to the approach rows (for a new goal); a goal orientation's cone too."""
        self.captured = False
        if self.orientation is not None:
            self.stage2.reset_capture()  # type: ignore[union-attr]

    def set_goal_motion(self, velocity: np.ndarray, acceleration: np.ndarray) -> None:
        """The goal's velocity [m/s] and acceleration [m/s^2], (3,) each, for the builds from now on.

        Stage 1's tip step then aims at ``w + g (p - t)`` with the feedforward
        ``w = (v + tau (a - Jdot qdot)) dt`` (:meth:`_lead`, docs/controller.md),
        and the fixture's faces judge the tip's motion relative to the goal's
        (:class:`~iiwa_mj.control.blocks.faces.FixtureFaces`). Both zero (a goal at
        rest) leave the builds as they are without a goal motion.
        """
        vx, vy, vz = velocity.tolist()
        ax, ay, az = acceleration.tolist()
        if not (vx or vy or vz or ax or ay or az):
            self._motion = None
            self._jac_last = None
            self.tip.feedforward = None
            if self.faces is not None:
                self.faces.goal_motion = None
            return
        self._motion = (vx, vy, vz, ax, ay, az)

    def _lead(self, jac_pos: np.ndarray, qdot: np.ndarray | None) -> None:
        """This tick's feedforward ``w`` (:meth:`set_goal_motion`), into the tip step and the faces.

        The servos follow the command ``tau`` late: the command's rate ``qdot + tau qddot`` is what
        the tip step must ask for, and ``Jp qddot = a - Jdot qdot``. ``Jdot qdot dt`` is the change of
        ``Jp`` since the last build times ``qdot`` (none at the first build of a motion).
        """
        vx, vy, vz, ax, ay, az = self._motion  # type: ignore[misc]
        dt, tau, inv_f = self.dt, self.servo_lag_s, self.scaling.inv_f
        wx, wy, wz = (vx + tau * ax) * dt, (vy + tau * ay) * dt, (vz + tau * az) * dt
        last = self._jac_last
        if qdot is not None:
            if last is not None:
                np.subtract(jac_pos, last, out=self._jac_change)
                cx, cy, cz = self._jac_change.dot(qdot, out=self._jac_change_qdot).tolist()
                wx, wy, wz = wx - tau * cx, wy - tau * cy, wz - tau * cz
                last[:] = jac_pos
            else:
                self._jac_buffer[:] = jac_pos
                self._jac_last = self._jac_buffer
        self.tip.feedforward = (wx * inv_f, wy * inv_f, wz * inv_f)
        if self.faces is not None:
            self.faces.goal_motion = (tau * vx + wx, tau * vy + wy, tau * vz + wz)

    @property
    def captured(self) -> bool:
        """Whether the fixture has captured the tip (:class:`~iiwa_mj.control.blocks.faces.FixtureFaces`)."""
        return self.faces.captured if self.faces is not None else self._captured_without_fixture

    @captured.setter
    def captured(self, value: bool) -> None:
        if self.faces is not None:
            self.faces.captured = value
        else:
            self._captured_without_fixture = value

    # --- what the solver and the loop ask ---------------------------------------------------------

    @property
    def faces_on(self) -> bool:
        """Whether this tick's face rows act (approach or captured); False without a fixture."""
        return self.faces is not None and self.faces.on

    def face_excess(self, z: np.ndarray) -> float:
        """How far ``z`` (scaled, (n,)) breaks this tick's worst face, in units of ``f`` (``FixtureFaces.excess``)."""
        return self.faces.excess(z) if self.faces is not None else -np.inf

    @property
    def distance_count(self) -> int:
        """Distance rows set this tick (:meth:`set_distance_rows`); slots past it have no bound."""
        return self.distance.count

    def set_distance_rows(self, coeffs: np.ndarray, lower_m: np.ndarray | list[float]) -> None:
        """Sets this tick's distance rows ``coeffs @ dq >= lower_m`` (:meth:`DistanceSlots.set_rows`)."""
        self.distance.set_rows(coeffs, lower_m)

    def distance_excess(self, z: np.ndarray) -> float:
        """How far ``z`` (scaled, (n,)) breaks the worst distance row, in units of ``f`` (``DistanceSlots.excess``)."""
        return self.distance.excess(z)

    def posture(self) -> tuple[np.ndarray, np.ndarray]:
        """This tick's posture weights [m^2/rad^2] and request [rad] (:meth:`SecondaryStage.posture`)."""
        return self.stage2.posture()

    def fix_tip_step(self, z1: np.ndarray) -> tuple[float, float, float, float]:
        """Fills stage 2's tick data for stage 1's answer ``z1`` (:meth:`SecondaryStage.fix_tip_step`)."""
        return self.stage2.fix_tip_step(z1)

    @property
    def fixed_tip_step(self) -> np.ndarray:
        """The tip step stage 2 is held to, in units of ``f``, (3,) (read-only view)."""
        return self.stage2.fixed_tip_step

    def tip_step(self, z: np.ndarray, out: np.ndarray) -> np.ndarray:
        """The tip step ``Jp S z / f`` that ``z`` makes (in units of ``f``), into ``out`` (3,)."""
        return self.tip.step(z, out)

    @property
    def fixture_scale(self) -> float:
        """Metres per unit of the tip step, a fixture row and the slack: ``f``."""
        return self.scaling.f

    # --- for inspection -------------------------------------------------------------------------

    def P_matrix(self, free: bool = False) -> sp.csc_matrix:
        """The current ``P`` (upper triangle) as a new CSC matrix; ``free``: without the slacks."""
        if free:
            nx = self.free_nx
            return sp.csc_matrix(
                (self.free_P_data.copy(), self.P_indices[: len(self.free_P_data)], self.P_indptr[: nx + 1]),
                shape=(nx, nx),
            )
        return sp.csc_matrix((self.P_data.copy(), self.P_indices, self.P_indptr), shape=(self.nx, self.nx))

    def A_matrix(self, free: bool = False) -> sp.csc_matrix:
        """The current constraint matrix ``A`` (m, nx) as a new CSC matrix; ``free``: the free QP's."""
        if free:
            nx = self.free_nx
            return sp.csc_matrix((self.free_A_data.copy(), self.free_A_indices, self.free_A_indptr), shape=(nx, nx))
        self.sync_full()
        return sp.csc_matrix((self.A_data.copy(), self.A_indices, self.A_indptr), shape=(self.m, self.nx))

    def secondary_P_matrix(self) -> sp.csc_matrix:
        """Stage 2's current ``P2`` (upper triangle), (n + 1, n + 1), as a new CSC matrix."""
        nx = self.sec_nx
        return sp.csc_matrix((self.sec_P_data.copy(), self.sec_P_indices, self.sec_P_indptr), shape=(nx, nx))

    def secondary_A_matrix(self) -> sp.csc_matrix:
        """Stage 2's current constraint matrix ``A2`` (n + 4, n + 1): the box, the tip-step rows, alpha's bound."""
        return sp.csc_matrix(
            (self.sec_A_data.copy(), self.sec_A_indices, self.sec_A_indptr), shape=(self.sec_m, self.sec_nx)
        )

    def secondary_snapshot(self) -> QuadraticProgram:
        """A copy of stage 2's QP as last built and fixed (:meth:`fix_tip_step`), in ``x = z``, for inspection."""
        return QuadraticProgram(
            P=self.secondary_P_matrix(),
            c=self.sec_c.copy(),
            A=self.secondary_A_matrix(),
            lower=self.sec_lower.copy(),
            upper=self.sec_upper.copy(),
            scale=self.scale.copy(),
        )

    def snapshot(self) -> QuadraticProgram:
        """A copy of the QP last built, for inspection."""
        self.sync_full()
        return QuadraticProgram(
            P=self.P_matrix(),
            c=self.c.copy(),
            A=self.A_matrix(),
            lower=self.lower.copy(),
            upper=self.upper.copy(),
            scale=self.scale.copy(),
        )
