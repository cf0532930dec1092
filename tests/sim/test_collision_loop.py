"""Collision-free motion in the closed loop: the distance rows in the QP, 'blocked', obstacles."""

from __future__ import annotations

import mujoco
import numpy as np
import osqp
import pytest

from iiwa_mj.arm.loader import load_arm
from iiwa_mj.arm.model import ArmModel
from iiwa_mj.arm.obstacles import Obstacle, parse_obstacles
from iiwa_mj.arm.spec import QDOT_MAX
from iiwa_mj.control.collision.guard import DEFAULT_SAFETY_M
from iiwa_mj.control.collision.pairs import arm_geoms, default_pairs, floor_geoms, obstacle_pairs, pair_distances
from iiwa_mj.control.collision.separation import RANGE_MARGIN_RAD
from iiwa_mj.control.problem import IncrementProblem
from iiwa_mj.control.solution import DISTANCE_TOLERANCE_M
from iiwa_mj.control.solver import IncrementSolver
from iiwa_mj.control.weights import ObjectiveWeights
from iiwa_mj.errors import InvalidInputError
from iiwa_mj.sim.config import RunConfig
from iiwa_mj.sim.loop import ClosedLoop
from iiwa_mj.sim.simulate import simulate
from tests.ticks import Q_LOWER, Q_UPPER, random_tick

TOLERANCE_M = 0.5e-3
"""No controlled pair may come closer than d_s minus this (the issue's tolerance)."""

SPHERE = Obstacle("sphere", (-0.45, 0.02, 0.33), (0.06,))
"""A sphere across the straight path of A-close's tip (from (-0.4, 0, 0.554) to (-0.5, 0, 0.1))."""


class ContactWatch:
    """Counts the ticks with a physics contact between an arm geom and the floor or an obstacle.

    The tool rod does not collide in the physics (contype and conaffinity 0):
    its distances are the collision rows' own measurement, checked apart.
    """

    def __init__(self, arm: ArmModel) -> None:
        self.arm_geoms = set(arm_geoms(arm))
        self.others = set(floor_geoms(arm.model)) | set(arm.obstacle_geoms)
        self.ticks = 0
        self.q: list[np.ndarray] = []
        """The joint angles after every tick's physics, for an audit of the distances apart from the rows."""

    def start(self, loop: ClosedLoop) -> None:
        pass

    def tick(self, loop: ClosedLoop, k: int, solution: object) -> None:
        self.q.append(loop.meas.q.copy())
        data = loop.data
        for i in range(data.ncon):
            g1, g2 = int(data.contact.geom1[i]), int(data.contact.geom2[i])
            if (g1 in self.arm_geoms and g2 in self.others) or (g2 in self.arm_geoms and g1 in self.others):
                self.ticks += 1
                return

    def finish(self, loop: ClosedLoop) -> None:
        pass


def _run(config: RunConfig) -> tuple[object, ContactWatch]:
    arm = config.load_arm()
    watch = ContactWatch(arm)
    loop = ClosedLoop(config, arm, observers=[watch])
    end = loop.run()
    return (end, loop), watch


def _assert_kept_apart(summary: object, safety_m: float = DEFAULT_SAFETY_M) -> None:
    for value in (summary.min_distance_floor_m, summary.min_distance_self_m, summary.min_distance_obstacle_m):
        assert value is None or value >= safety_m - TOLERANCE_M
    assert summary.min_limit_margin_rad >= 0.0
    assert summary.max_speed_ratio <= 1.0 + 1e-9


def test_a_goal_under_the_floor_ends_blocked_with_the_arm_held_at_the_safety_distance(arm: ArmModel) -> None:
    """5 cm under the floor: the tip stops above it with the nearest floor pair at d_s, and the run says 'blocked'."""
    result = simulate(RunConfig(goal=(-0.5, 0.0, -0.05), collisions=True), arm)
    s = result.summary
    assert s.status == "blocked" and not s.converged
    assert DEFAULT_SAFETY_M - TOLERANCE_M <= s.min_distance_floor_m <= DEFAULT_SAFETY_M + 1e-3
    tip_z = result.record.tip[-1, 2]
    assert 0.0 < tip_z < 0.05  # held just above the floor, not in it
    assert s.final_error_m == pytest.approx(s.best_error_m, abs=1e-3)
    _assert_kept_apart(s)


def test_a_goal_inside_link_1_ends_blocked(arm: ArmModel) -> None:
    """A goal inside the arm's own first link: the tool is held at d_s from it and the run says 'blocked'."""
    s = simulate(RunConfig(goal=(0.05, 0.0, 0.2), collisions=True), arm).summary
    assert s.status == "blocked"
    assert s.min_distance_self_m == pytest.approx(DEFAULT_SAFETY_M, abs=TOLERANCE_M)
    _assert_kept_apart(s)


def test_without_collisions_the_same_goal_goes_into_the_floor(arm: ArmModel) -> None:
    """The bare controller (--no-collisions) drives the tip under the floor plane: the rows stop it."""
    result = simulate(RunConfig(goal=(-0.5, 0.0, -0.05), max_time_s=5.0, collisions=False), arm)
    assert result.record.tip[:, 2].min() < 0.0
    assert result.summary.min_distance_floor_m is None


def test_the_tip_goes_round_a_sphere_across_its_path_and_converges() -> None:
    """With a sphere across A-close's straight path, the run converges, never nearer it than d_s, nor touching it."""
    start, goal = np.array([-0.4, 0.0, 0.554]), np.array([-0.5, 0.0, 0.1])
    s_along = np.clip(np.dot(np.array(SPHERE.center) - start, goal - start) / np.sum((goal - start) ** 2), 0, 1)
    assert np.linalg.norm(start + s_along * (goal - start) - SPHERE.center) < SPHERE.size[0]  # the path crosses it
    (end, loop), watch = _run(RunConfig(goal=tuple(goal), obstacles=(SPHERE,), collisions=True))
    assert end.status == "converged"
    guard = loop.guard
    assert guard.minima()["obstacle"] >= DEFAULT_SAFETY_M - TOLERANCE_M
    assert watch.ticks == 0


@pytest.mark.parametrize(("goal", "r", "acts"), [((-0.5, 0.0, 0.1), 0.0, True), ((0.3, 0.5, 0.7), 1.0, False)])
def test_scenarios_are_unchanged_where_no_row_binds(arm: ArmModel, goal: tuple, r: float, acts: bool) -> None:
    """A-close and B-far with the collision rows on move bit for bit as without them.

    At A-close's goal the tool is within d_i of the floor: its row acts and
    never binds. B-far's only near pairs are the wrist's, proven apart
    (``separation``): no row acts at all.
    """
    on = simulate(RunConfig(goal=goal, r=r, collisions=True), arm)
    off = simulate(RunConfig(goal=goal, r=r, collisions=False), arm)
    for field in ("t", "q", "q_cmd", "dq", "tip", "error"):
        np.testing.assert_array_equal(getattr(on.record, field), getattr(off.record, field))
    assert (on.summary.distance_active_ticks > 0) == acts
    assert on.summary.distance_relaxed_ticks == 0
    assert on.summary.separated_pairs > 0


def test_random_goals_and_starts_never_bring_a_pair_closer_than_the_safety_distance(arm: ArmModel) -> None:
    """Seeded random starts (central 90 % of every range) and goals (anywhere near the arm, under the floor too),
    r = 0 and 1, some with a sphere in the way: no pair of any controlled kind nearer than d_s - 0.5 mm at any
    tick (every pair measured apart from the rows, those proven apart too), no contact in the physics, no row
    relaxed, no limit broken."""
    rng = np.random.default_rng(7)
    mid, half = 0.5 * (arm.q_lower + arm.q_upper), 0.45 * (arm.q_upper - arm.q_lower)
    checked = 0
    for i in range(24):
        q0 = rng.uniform(mid - half, mid + half)
        goal = tuple(rng.uniform([-0.7, -0.7, -0.1], [0.7, 0.7, 0.9]))
        obstacles = (Obstacle("sphere", tuple(rng.uniform([-0.5, -0.5, 0.2], [0.5, 0.5, 0.7])), (0.05,)),)
        config = RunConfig(
            goal=goal,
            q0=tuple(q0),
            r=float(i % 2),
            max_time_s=3.0,
            obstacles=obstacles if i % 3 else (),
            collisions=True,
        )
        loaded = config.load_arm()
        pairs = default_pairs(loaded) + obstacle_pairs(loaded, loaded.obstacle_geoms)
        if pair_distances(loaded, pairs, q0[None], 1.0).min() < DEFAULT_SAFETY_M:
            continue  # a start already inside d_s is pushed out, not held: not this test's case
        (end, loop), watch = _run(config)
        audit = pair_distances(loaded, pairs, np.array(watch.q), 1.0).min()
        assert audit >= DEFAULT_SAFETY_M - TOLERANCE_M, (i, audit)
        assert watch.ticks == 0, i
        assert loop.guard.relaxed_ticks == 0, i
        # The measured angles overshoot a commanded limit by a few mrad at most: within the margin the proofs
        # of the pairs left unwatched hold over (separation.RANGE_MARGIN_RAD).
        q = np.array(watch.q)
        assert np.all(q >= loaded.q_lower - RANGE_MARGIN_RAD) and np.all(q <= loaded.q_upper + RANGE_MARGIN_RAD), i
        checked += 1
    assert checked >= 16


def _built_problem(rng: np.random.Generator, slots: int) -> tuple[IncrementProblem, dict]:
    """An increment problem with ``slots`` distance slots, built for a random tick at 500 Hz, no fixture; the tick."""
    tick = random_tick(rng)
    problem = IncrementProblem(Q_LOWER, Q_UPPER, QDOT_MAX, 1 / 500, ObjectiveWeights(), None, 0.1, distance_rows=slots)
    problem.build(tick["tip"], tick["tool_axis"], tick["jac_pos"], tick["jac_rot"], tick["goal"], tick["q_cmd"])
    return problem, tick


def test_the_full_qp_answer_keeps_every_distance_row() -> None:
    """With rows that the free answer breaks, the commanded answer keeps every row (to DISTANCE_TOLERANCE_M),
    stays in the box, and equals an independent solve of the same QP with the rows in."""
    rng = np.random.default_rng(3)
    for _ in range(20):
        problem, tick = _built_problem(rng, 4)
        solver = IncrementSolver(problem)
        free = solver.solve()
        # Rows the free step breaks (it closes each pair twice as fast as allowed) and dq = 0 keeps: feasible.
        coeffs = rng.normal(size=(3, 7)) * 0.3
        coeffs *= -np.sign(coeffs @ free.dq)[:, None]  # the free step moves against each row
        bound = 0.5 * (coeffs @ free.dq)  # negative: half the closing the free step makes
        problem.set_distance_rows(coeffs, bound)
        answer = solver.solve()
        assert answer.ok and not answer.distance_relaxed
        assert np.all(coeffs @ answer.dq >= bound - DISTANCE_TOLERANCE_M)
        assert solver.full_solves >= 1
        step = QDOT_MAX / 500
        assert np.all(np.abs(answer.dq) <= step + 1e-12)
        # The same QP solved afresh by a separate OSQP to tight tolerances: the same optimum (objective, tip
        # step), the same distance rows kept. Directions that only damping weighs stay loose, as in test_solver.
        qp = problem.snapshot()
        fresh = osqp.OSQP()
        fresh.setup(qp.P, qp.c, qp.A, qp.lower, qp.upper, verbose=False, eps_abs=1e-10, eps_rel=1e-10, max_iter=100000)
        ref = fresh.solve(raise_error=False).x[:7] * problem.scale
        assert qp.objective(answer.dq) == pytest.approx(qp.objective(ref), abs=1e-6)
        np.testing.assert_allclose(
            tick["jac_pos"] @ answer.dq, tick["jac_pos"] @ ref, atol=1e-3 * np.linalg.norm(tick["jac_pos"] @ ref) + 1e-9
        )


def test_a_row_the_joint_box_cannot_keep_is_relaxed_alone() -> None:
    """Of two distance rows, one asking joint 1 for more than its box allows and one the box allows (and the free
    step breaks): the commanded answer keeps the second to DISTANCE_TOLERANCE_M, and breaks the first alone, by no
    more than the box forces (joint 1 at its edge). A slack shared by the rows would let the second break as much."""
    rng = np.random.default_rng(9)
    step = QDOT_MAX / 500
    for _ in range(10):
        problem, tick = _built_problem(rng, 4)
        solver = IncrementSolver(problem)
        free = solver.solve()
        room = problem.upper[0] * step[0]  # the most joint 1 may turn this tick [rad]
        impossible = np.zeros(7)
        impossible[0] = 0.3
        possible = rng.normal(size=7) * 0.3
        possible[0] = 0.0  # joint 1's place is taken: the box, not this row, decides it
        possible *= -np.sign(possible @ free.dq)
        coeffs = np.array([impossible, possible])
        bound = np.array([0.3 * (room + 2 * step[0]), 0.5 * (possible @ free.dq)])  # two steps past the box; half
        problem.set_distance_rows(coeffs, bound)
        answer = solver.solve()
        assert answer.ok and answer.distance_relaxed
        rows = coeffs @ answer.dq
        assert rows[1] >= bound[1] - DISTANCE_TOLERANCE_M  # the row that can hold holds
        assert answer.dq[0] == pytest.approx(room, rel=1e-6)  # the other is broken only by what the box refuses
        assert answer.distance_excess_m == pytest.approx(bound[0] - rows[0], rel=1e-9)


def test_obstacles_are_checked_and_added_to_the_model() -> None:
    """Bad obstacles name the field and the accepted forms; good ones become world geoms the physics sees."""
    with pytest.raises(InvalidInputError, match="obstacle.*accepted: 'sphere X Y Z R'"):
        parse_obstacles([["cube", 0, 0, 0, 1]])
    with pytest.raises(InvalidInputError, match="sizes in"):
        parse_obstacles([["sphere", 0, 0, 0, -1]])
    with pytest.raises(InvalidInputError, match="box takes 6 numbers"):
        parse_obstacles([["box", 0, 0, 0, 1]])
    arm = load_arm(obstacles=[["box", 0.5, 0.0, 0.3, 0.1, 0.2, 0.05], SPHERE])
    assert len(arm.obstacle_geoms) == 2
    box = arm.obstacle_geoms[0]
    assert arm.model.geom_type[box] == mujoco.mjtGeom.mjGEOM_BOX
    np.testing.assert_allclose(arm.model.geom_size[box], [0.1, 0.2, 0.05])
    assert arm.model.geom_conaffinity[box] == 1


def test_a_recovery_still_moves_with_the_rows_on(arm: ArmModel) -> None:
    """The start the base's limit holds back (tests/control/test_recovery.py) converges through a recovery with the rows
    on as without them: rows that no joint can move (link 1 over the floor) take no slot and stop no transfer."""
    from tests.control.test_recovery import HELD_BY_THE_BASE

    goal, q0 = HELD_BY_THE_BASE
    s = simulate(RunConfig(goal=goal, q0=q0, collisions=True), arm).summary
    assert s.status == "converged" and s.recoveries >= 1
    _assert_kept_apart(s)


def test_an_injected_answer_is_measured_against_the_distance_rows_itself() -> None:
    """An answer a fault puts in OSQP's place is measured against the rows anew (not the one OSQP gave): a
    step that breaks a row the free answer keeps reads as relaxed, by what it breaks."""
    rng = np.random.default_rng(4)
    problem, _ = _built_problem(rng, 2)
    free = IncrementSolver(problem).solve()
    j = int(np.argmax(np.abs(free.dq)))  # the joint the free answer moves most
    row = np.zeros((1, 7))
    row[0, j] = np.sign(free.dq[j])
    bound = np.array([abs(free.dq[j]) - 1e-4])  # the free answer keeps it by 0.1 mm
    assert bound[0] > 0.0
    problem.set_distance_rows(row, bound)

    def fault(raw: object) -> object:  # the joint held still instead
        x = raw.x.copy()
        x[j] = 0.0
        return raw._replace(x=x)

    answer = IncrementSolver(problem, fault=fault).solve()
    assert answer.ok and answer.dq[j] == 0.0
    assert answer.distance_relaxed
    assert answer.distance_excess_m == pytest.approx(bound[0], abs=1e-12)
