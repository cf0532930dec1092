"""The 3 mm virtual fixture: the polytope against the sphere, its QP rows, and the loop under disturbances."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.arm.spec import QDOT_MAX
from iiwa_mj.control.blocks.faces import APPROACH_ZONE
from iiwa_mj.control.fixture import grid_directions, inner_radius, min_angle_between, sphere_fixture
from iiwa_mj.control.problem import IncrementProblem
from iiwa_mj.control.solution import FIXTURE_TOLERANCE_M, RawAnswer, TickStatus
from iiwa_mj.control.solver import IncrementSolver
from iiwa_mj.control.weights import ObjectiveWeights
from iiwa_mj.errors import InvalidInputError
from iiwa_mj.sim.config import Push
from iiwa_mj.sim.scenarios import scenario
from iiwa_mj.sim.simulate import simulate

GRIDS = [(2, 3), (4, 4), (8, 8), (12, 12), (3, 7)]
EPS = 3e-3


def _vertices_by_brute_force(directions: np.ndarray, offset: float) -> np.ndarray:
    """Every intersection of three face planes that satisfies all the half-spaces."""
    found = []
    for i, j, k in itertools.combinations(range(len(directions)), 3):
        M = directions[[i, j, k]]
        if abs(np.linalg.det(M)) < 1e-9:
            continue
        x = np.linalg.solve(M, np.full(3, offset))
        if np.all(directions @ x <= offset * (1 + 1e-9)):
            found.append(x)
    return np.array(found)


@pytest.mark.parametrize("grid", GRIDS)
def test_grid_directions_are_unit_and_distinct(grid: tuple[int, int]) -> None:
    """n x m directions, unit length, no two within 3 degrees of each other."""
    dirs = grid_directions(*grid)
    assert dirs.shape == (grid[0] * grid[1], 3)
    np.testing.assert_allclose(np.linalg.norm(dirs, axis=1), 1.0, atol=1e-15)
    assert np.degrees(min_angle_between(dirs)) > 3.0


def test_the_reports_grid_repeats_directions() -> None:
    """The report's grid (elevation 2 pi i / n over a whole turn) holds repeated directions; ours does not."""
    n = m = 8
    alpha = 2 * np.pi * np.arange(n) / n
    beta = 2 * np.pi * np.arange(m) / m
    a, b = np.meshgrid(alpha, beta, indexing="ij")
    report = np.stack([np.cos(a) * np.cos(b), np.cos(a) * np.sin(b), np.sin(a)], axis=-1).reshape(-1, 3)
    assert min_angle_between(report) < 1e-6
    assert min_angle_between(grid_directions(n, m)) > 0.1


@pytest.mark.parametrize("grid", GRIDS[:4])
def test_polytope_vertices_lie_within_the_sphere(grid: tuple[int, int]) -> None:
    """Every vertex (enumerated from plane triples, independently of scipy) is within eps; the farthest on it."""
    f = sphere_fixture(EPS, grid)
    verts = _vertices_by_brute_force(f.directions, f.offset)
    radii = np.linalg.norm(verts, axis=1)
    assert radii.max() <= EPS * (1 + 1e-9)
    assert radii.max() == pytest.approx(EPS, rel=1e-9)
    np.testing.assert_allclose(np.linalg.norm(f.vertices, axis=1).max(), EPS, rtol=1e-9)


@pytest.mark.parametrize("grid", GRIDS)
def test_every_point_of_the_polytope_is_within_eps(grid: tuple[int, int]) -> None:
    """Random points up to 1.3 eps from the goal: those inside the polytope are all within eps."""
    f = sphere_fixture(EPS, grid)
    rng = np.random.default_rng(41)
    points = rng.normal(size=(20000, 3))
    points *= (1.3 * EPS * rng.random(20000) ** (1 / 3) / np.linalg.norm(points, axis=1))[:, None]
    inside = np.all(points @ f.directions.T <= f.offset, axis=1)
    assert inside.any()
    assert np.linalg.norm(points[inside], axis=1).max() <= EPS


@pytest.mark.parametrize("grid", GRIDS)
def test_inner_radius_is_the_largest_ball_inside(grid: tuple[int, int]) -> None:
    """The reported inner radius is the LP's Chebyshev radius; that ball around the goal fits, 1 % more does not."""
    f = sphere_fixture(EPS, grid)
    assert f.inner_radius == pytest.approx(inner_radius(f.directions, np.full(f.rows, f.offset)), rel=1e-9)
    assert f.inner_radius < EPS
    rng = np.random.default_rng(46)
    on_ball = rng.normal(size=(5000, 3))
    on_ball /= np.linalg.norm(on_ball, axis=1)[:, None]
    assert np.all(on_ball * 0.999 * f.inner_radius @ f.directions.T <= f.offset)
    # Along a face normal, 1 % beyond the inner radius is outside the polytope.
    assert np.any(1.01 * f.inner_radius * f.directions[0] @ f.directions.T > f.offset)


def test_finer_grids_cover_more_of_the_sphere() -> None:
    """Coverage (inner radius / eps) grows from 4x4 to 8x8 to 12x12."""
    cover = [sphere_fixture(EPS, g).coverage for g in ((4, 4), (8, 8), (12, 12))]
    assert cover[0] < cover[1] < cover[2] < 1.0


@pytest.mark.parametrize(
    ("radius", "grid", "field"),
    [
        (0.0, (8, 8), "fixture_radius"),
        (float("nan"), (8, 8), "fixture_radius"),
        (EPS, (1, 8), "fixture_grid"),
        (EPS, (8, 2), "fixture_grid"),
        (EPS, (8, 64), "fixture_grid"),
        (EPS, (8.5, 8), "fixture_grid"),
    ],
)
def test_bad_fixture_parameters_name_the_field(radius: float, grid: tuple, field: str) -> None:
    """A non-positive or NaN radius, or a grid out of range or not whole numbers, is refused by name."""
    with pytest.raises(InvalidInputError, match=field):
        sphere_fixture(radius, grid)


def _fixture_problem(rate: int = 500) -> IncrementProblem:
    upper = np.deg2rad([170, 120, 170, 120, 170, 120, 175])
    return IncrementProblem(-upper, upper, QDOT_MAX, 1 / rate, ObjectiveWeights(), sphere_fixture(), servo_lag_s=0.1)


def _tick(rng: np.random.Generator, distance: float) -> dict[str, np.ndarray]:
    axis = rng.normal(size=3)
    tip = rng.normal(size=3)
    tip *= distance / np.linalg.norm(tip)
    return {
        "tip": tip,
        "tool_axis": axis / np.linalg.norm(axis),
        "jac_pos": rng.normal(scale=0.4, size=(3, 7)),
        "jac_rot": rng.normal(size=(3, 7)),
        "goal": np.zeros(3),
        "q_cmd": np.zeros(7),
        "qdot": rng.normal(scale=0.05, size=7),
    }


def _headed(tick: dict[str, np.ndarray]) -> np.ndarray:
    return tick["tip"] - tick["goal"] + 0.1 * tick["jac_pos"] @ tick["qdot"]


def _captured(rng: np.random.Generator) -> tuple[IncrementProblem, dict[str, np.ndarray]]:
    """A fixture problem built once with the tip 0.1 mm from the goal and at rest: captured."""
    problem = _fixture_problem()
    tick = _tick(rng, 1e-4)
    tick["qdot"][:] = 0.0
    problem.build(**tick)
    assert problem.captured
    return problem, tick


def test_zero_increment_is_feasible_wherever_the_tip_is() -> None:
    """On approach, dq = 0 (and no slack) satisfies every row, from 0.1 mm to 1 m away."""
    rng = np.random.default_rng(42)
    for distance in (1e-4, 2e-3, 5e-3, 0.05, 1.0):
        problem = _fixture_problem()
        problem.build(**_tick(rng, distance))
        qp = problem.snapshot()
        assert qp.feasible(qp.variables(np.zeros(7)), tol=0.0)


def test_approach_rows_let_no_face_violation_grow() -> None:
    """Outside the polytope but within the approach zone, every dq the rows admit lets no face's violation grow."""
    rng = np.random.default_rng(43)
    problem = _fixture_problem()
    f = problem.fixture
    admitted = 0
    for _ in range(10):
        tick = _tick(rng, 0.01)
        tick["qdot"] *= 0.02  # headed 10 mm away, give or take: outside, inside the zone
        problem.reset_capture()
        problem.build(**tick)
        assert not problem.captured
        qp = problem.snapshot()
        d = _headed(tick)
        before = f.directions @ d - f.offset
        for dq in rng.uniform(-1, 1, size=(300, 7)) * problem.scale:
            x = qp.variables(dq)
            box = x[:7]
            if np.all(box >= qp.lower[:7]) and np.all(box <= qp.upper[:7]) and qp.feasible(x):
                admitted += 1
                after = f.directions @ (d + tick["jac_pos"] @ dq) - f.offset
                assert np.all(after <= np.maximum(before, 0.0) + 1e-15)
    assert admitted > 0


def test_faces_are_off_beyond_the_approach_zone() -> None:
    """Headed more than APPROACH_ZONE radii from the goal and not yet captured, no face constrains the step."""
    rng = np.random.default_rng(47)
    problem = _fixture_problem()
    tick = _tick(rng, 0.2)
    tick["qdot"][:] = 0.0
    assert np.linalg.norm(_headed(tick)) > APPROACH_ZONE * problem.fixture.radius
    problem.build(**tick)
    qp = problem.snapshot()
    assert np.all(qp.upper[problem.slack_index + 1 :] >= 1e30)
    assert qp.upper[problem.slack_index] == 0.0  # and no slack either
    assert not problem.captured


def test_captured_rows_hold_every_face_up_to_the_slack() -> None:
    """Once the tip has been inside, the rows ask every face to hold; only the slack can relax them."""
    rng = np.random.default_rng(44)
    problem, tick = _captured(rng)
    tick_out = _tick(rng, 4e-3)  # pushed out: d outside the polytope
    problem.build(**tick_out)
    assert problem.captured
    qp = problem.snapshot()
    assert not qp.feasible(qp.variables(np.zeros(7)))  # dq = 0 alone no longer does
    f = problem.fixture
    violation = float(np.max(f.directions @ _headed(tick_out) - f.offset))
    with_slack = qp.variables(np.zeros(7), slack=violation / problem.fixture_scale)
    assert qp.feasible(with_slack, tol=1e-12)  # ... dq = 0 with the slack does
    assert qp.upper[problem.slack_index] >= 1e30 and qp.lower[problem.slack_index] == 0.0


@pytest.mark.parametrize("distance", [1e-4, 2.5e-3, 4e-3, 1e-2, 0.2])
def test_face_excess_agrees_with_the_qps_face_rows(distance: float) -> None:
    """face_excess(z) > 0 exactly when a face row of the built QP is broken, by that row's excess; else a bound >= it.

    The rows are read off the snapshot's A and bounds (U y <= rhs with no
    slack), not from face_excess's own products, so its inscribed-ball
    shortcut is checked against the whole polytope.
    """
    rng = np.random.default_rng(48)
    problem = _fixture_problem()
    broken = holding = 0
    for capture in (False, True):
        for _ in range(5):
            tick = _tick(rng, distance)
            problem.reset_capture()
            if capture:  # enter once, then move the tip to ``distance``
                inside = dict(tick, tip=np.zeros(3), qdot=np.zeros(7))
                problem.build(**inside)
                assert problem.captured
            problem.build(**tick)
            qp = problem.snapshot()
            rows = slice(problem.slack_index + 1, None)
            faces, rhs = qp.A.toarray()[rows, 7:10], qp.upper[rows]
            for z in rng.uniform(-1, 1, size=(40, 7)) * rng.choice([1e-3, 0.1, 1.0]):
                y = problem.tip_step(z, np.zeros(3))
                exact = float(np.max(faces @ y - rhs)) if np.all(rhs < 1e29) else -np.inf
                excess = problem.face_excess(z)
                if exact > 0:
                    broken += 1
                    assert excess == pytest.approx(exact, rel=1e-9, abs=1e-12)
                else:
                    holding += 1
                    assert exact - 1e-12 <= excess <= 0.0
    assert broken > 0 and holding > 0


def test_solved_increment_pulls_a_pushed_tip_back_inside() -> None:
    """A captured tip pushed 0.5 mm past a face is brought back inside by the commanded increment."""
    rng = np.random.default_rng(45)
    problem, tick = _captured(rng)
    solver = IncrementSolver(problem)
    out = dict(tick)
    out["tip"] = np.array([problem.fixture.offset + 5e-4, 0.0, 0.0])
    problem.build(**out)
    solution = solver.solve()
    assert solution.status is TickStatus.SOLVED
    after = problem.fixture.directions @ (_headed(out) + out["jac_pos"] @ solution.dq)
    assert np.all(after <= problem.fixture.offset + FIXTURE_TOLERANCE_M)
    assert not solution.fixture_gave


def _converged_pose(arm: ArmModel, name: str) -> tuple[float, ...]:
    return tuple(simulate(scenario(name).config(), arm).record.final_q)


@pytest.fixture(scope="module")
def hold_pose(arm: ArmModel) -> tuple[float, ...]:
    """The joint angles at which A-close converged: a start with the tip at the goal."""
    return _converged_pose(arm, "A-close")


def test_holding_with_measurement_noise_never_leaves_3mm(arm: ArmModel, hold_pose: tuple[float, ...]) -> None:
    """Holding at the goal for 10 s with 0.3 mm noise on the measured tip, the true tip stays within 3 mm."""
    result = simulate(scenario("A-close").config(q0=hold_pose, noise_m=3e-4, max_time_s=10.0), arm)
    rec = result.record
    assert result.summary.status == "time_limit" and rec.final_t == pytest.approx(10.0)
    assert np.std(rec.tip_measured - rec.tip) == pytest.approx(3e-4, rel=0.1)  # the noise was there
    assert rec.errors_with_final().max() <= 3e-3
    assert result.summary.fixture_slack_ticks == 0 and result.summary.holds == 0


@pytest.mark.parametrize("direction", range(6))
def test_a_10N_push_in_each_axis_direction_never_leaves_3mm(
    arm: ArmModel, hold_pose: tuple[float, ...], direction: int
) -> None:
    """A 10 N push on the last link for 100 ms, along +-x, +-y, +-z, keeps the tip within 3 mm."""
    force = 10.0 * np.vstack([np.eye(3), -np.eye(3)])[direction]
    push = Push(force=tuple(force), start_s=0.5, duration_s=0.1)
    result = simulate(scenario("A-close").config(q0=hold_pose, push=push, max_time_s=2.0), arm)
    errors = result.record.errors_with_final()
    assert errors.max() <= 3e-3
    assert errors.max() > 5e-4  # the push did move the tip


def test_the_fixture_holds_a_push_that_breaks_3mm_without_it(arm: ArmModel, hold_pose: tuple[float, ...]) -> None:
    """30 N along +y for 100 ms: without the fixture the tip leaves 3 mm, with it it does not."""
    push = Push(force=(0.0, 30.0, 0.0), start_s=0.5, duration_s=0.1)
    with_fixture = simulate(scenario("A-close").config(q0=hold_pose, push=push, max_time_s=2.0), arm)
    without = simulate(scenario("A-close").config(q0=hold_pose, push=push, max_time_s=2.0, fixture="none"), arm)
    assert with_fixture.record.errors_with_final().max() <= 3e-3
    assert without.record.errors_with_final().max() > 3e-3


def test_fixture_summary_describes_the_polytope(scenario_runs: dict) -> None:
    """Runs with the fixture report its radius, grid, rows and inner radius, and how often it gave."""
    s = scenario_runs[("A-close", 500)].summary
    assert s.fixture is not None
    assert s.fixture["grid"] == [8, 8] and s.fixture["rows"] == 64
    assert s.fixture["inner_radius_m"] == pytest.approx(sphere_fixture().inner_radius)
    assert s.fixture_slack_ticks == 0


def test_noisy_runs_are_reproducible(arm: ArmModel, hold_pose: tuple[float, ...]) -> None:
    """The same seed gives a bit-identical record; another seed another noise."""
    config = scenario("A-close").config(q0=hold_pose, noise_m=3e-4, max_time_s=0.2)
    a, b = simulate(config, arm).record, simulate(config, arm).record
    np.testing.assert_array_equal(a.q_cmd, b.q_cmd)
    np.testing.assert_array_equal(a.tip_measured, b.tip_measured)
    c = simulate(scenario("A-close").config(q0=hold_pose, noise_m=3e-4, max_time_s=0.2, seed=1), arm).record
    assert not np.array_equal(a.tip_measured, c.tip_measured)


def test_an_answer_that_breaks_a_face_is_reported_by_how_much() -> None:
    """A commanded answer that leaves the polytope (here a fault's) reports its own worst face's excess and gives."""
    rng = np.random.default_rng(49)
    problem, tick = _captured(rng)
    z_fault = np.zeros(7)
    # Every joint at its speed limit, in the direction that moves the tip along +x: a few mm in one tick.
    z_fault[:] = np.sign(tick["jac_pos"][0])

    def fault(raw: RawAnswer) -> RawAnswer:
        x = raw.x.copy()
        x[:7] = z_fault
        return raw._replace(x=x)

    solver = IncrementSolver(problem, fault=fault)
    problem.build(**tick)
    solution = solver.solve()
    assert solution.status is TickStatus.SOLVED  # in the box: nothing to hold for
    f = problem.fixture
    expected = float(np.max(f.directions @ (_headed(tick) + tick["jac_pos"] @ solution.dq)) - f.offset)
    assert expected > 1e-3  # the step leaves the sphere by more than a millimetre
    assert solution.fixture_excess_m == pytest.approx(expected, rel=1e-9)
    assert solution.fixture_gave
