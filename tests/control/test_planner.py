"""The joint planner: round a wall the straight line cannot pass, on certified segments, the same path per seed."""

from __future__ import annotations

import hashlib
import subprocess
import sys

import numpy as np
import pytest

from iiwa_mj.arm.loader import load_arm
from iiwa_mj.arm.model import ArmModel
from iiwa_mj.control.collision.line import LineCertifier
from iiwa_mj.control.collision.pairs import pair_distances
from iiwa_mj.control.collision.separation import run_pairs
from iiwa_mj.control.planner import JointPlanner, PlanResult, path_length
from iiwa_mj.errors import InvalidInputError

CLEARANCE_M = 0.015
SAFETY_M = 0.01
BUDGET_S = 1.0
WALL = {"kind": "box", "center": [0.7, 0.0, 0.45], "size": [0.45, 0.03, 0.45]}
"""A wall 0.9 m high in the x-z plane, in front of the arm: the base turning across it sweeps the arm through it."""
Q_LEFT = np.array([1.0, 0.9, 0.0, -1.2, 0.0, 0.6, 0.0])
"""The arm reaching forward and down, turned 1 rad to the left of the wall."""
Q_RIGHT = Q_LEFT * np.array([-1.0, 1, 1, 1, 1, 1, 1])
"""The same reach turned 1 rad to the right."""

# Builds the scene as the fixtures do and prints a digest of two plans' paths: a fresh process's answer.
_FRESH_PROCESS = f"""
import hashlib, numpy as np
from iiwa_mj.arm.loader import load_arm
from iiwa_mj.control.collision.line import LineCertifier
from iiwa_mj.control.collision.separation import run_pairs
from iiwa_mj.control.planner import JointPlanner
arm = load_arm(obstacles=[{WALL!r}])
certifier = LineCertifier(arm, run_pairs(arm, {SAFETY_M!r})[0])
q_left = np.array({Q_LEFT.tolist()!r})
q_right = np.array({Q_RIGHT.tolist()!r})
for _ in range(2):
    result = JointPlanner(arm, certifier).plan(q_left, [q_right], {CLEARANCE_M!r}, {BUDGET_S!r}, seed=3)
    print(hashlib.sha1(b"".join(q.tobytes() for q in result.path)).hexdigest())
"""


def _digest(result: PlanResult) -> str:
    assert result.path is not None
    return hashlib.sha1(b"".join(q.tobytes() for q in result.path)).hexdigest()


@pytest.fixture(scope="module")
def walled() -> ArmModel:
    return load_arm(obstacles=[WALL])


@pytest.fixture(scope="module")
def certifier(walled: ArmModel) -> LineCertifier:
    return LineCertifier(walled, run_pairs(walled, SAFETY_M)[0])


@pytest.fixture(scope="module")
def plans(walled: ArmModel, certifier: LineCertifier) -> dict[int, PlanResult]:
    """Left to right round the wall, at the one clearance, for a few seeds."""
    planner = JointPlanner(walled, certifier)
    return {seed: planner.plan(Q_LEFT, [Q_RIGHT], CLEARANCE_M, BUDGET_S, seed) for seed in range(4)}


def _dense(path: tuple[np.ndarray, ...], step_rad: float = 1e-3) -> np.ndarray:
    """Points along every segment of ``path``, no joint moving more than ``step_rad`` between two."""
    points = []
    for a, b in zip(path[:-1], path[1:], strict=True):
        count = max(2, int(np.ceil(np.max(np.abs(b - a)) / step_rad)) + 1)
        points.append(a + np.linspace(0.0, 1.0, count)[:, None] * (b - a))
    return np.concatenate(points)


def test_the_straight_line_is_blocked_and_the_plan_goes_round_the_wall(
    certifier: LineCertifier, plans: dict[int, PlanResult]
) -> None:
    """The line fails its certificate; every plan reaches the goal with a path from the start to it."""
    assert certifier.clear(Q_LEFT, CLEARANCE_M) and certifier.clear(Q_RIGHT, CLEARANCE_M)
    assert not certifier.certify(Q_LEFT, Q_RIGHT, CLEARANCE_M)
    for result in plans.values():
        assert result.solved and result.reason == "" and result.goal_index == 0
        assert result.path is not None and len(result.path) >= 3
        np.testing.assert_array_equal(result.path[0], Q_LEFT)
        np.testing.assert_array_equal(result.path[-1], Q_RIGHT)
        assert result.length_rad == pytest.approx(path_length(result.path))
        assert result.length_rad > float(np.linalg.norm(Q_RIGHT - Q_LEFT))
        assert result.states >= 2 and result.plan_time_s > 0.0


def test_every_segment_certifies_and_every_waypoint_is_inside_the_limits(
    walled: ArmModel, certifier: LineCertifier, plans: dict[int, PlanResult]
) -> None:
    """The path handed back is certified segment by segment, within the joint box."""
    check = LineCertifier(walled, certifier.pairs)  # a certifier apart from the planner's
    for result in plans.values():
        assert result.path is not None
        for a, b in zip(result.path[:-1], result.path[1:], strict=True):
            assert check.certify(a, b, CLEARANCE_M)
        for q in result.path:
            assert np.all(q >= walled.q_lower) and np.all(q <= walled.q_upper)


def test_the_path_sampled_every_milliradian_is_clear_by_the_clearance(
    walled: ArmModel, certifier: LineCertifier, plans: dict[int, PlanResult]
) -> None:
    """pair_distances along every path, 1 mrad a joint apart, never reads below the clearance."""
    for result in plans.values():
        assert result.path is not None
        points = _dense(result.path)
        assert float(pair_distances(walled, certifier.pairs, points, 1.0).min()) >= CLEARANCE_M - 1e-9


def test_the_same_seed_gives_the_same_path_in_this_process_and_in_a_fresh_one(
    walled: ArmModel, certifier: LineCertifier, plans: dict[int, PlanResult]
) -> None:
    """Seeded plans repeat bit for bit, whatever planned before them; other seeds find other paths."""
    again = JointPlanner(walled, certifier).plan(Q_LEFT, [Q_RIGHT], CLEARANCE_M, BUDGET_S, seed=3)
    assert _digest(again) == _digest(plans[3])
    fresh = subprocess.run(
        [sys.executable, "-c", _FRESH_PROCESS], capture_output=True, text=True, check=True, timeout=60
    )
    assert fresh.stdout.split() == [_digest(plans[3])] * 2
    assert fresh.stderr == ""  # OMPL's own output is silenced, and nothing leaks at exit
    assert len({_digest(result) for result in plans.values()}) >= 2


def test_a_start_nearer_than_the_clearance_plans_with_its_thresholds(
    walled: ArmModel, certifier: LineCertifier
) -> None:
    """From a pose with the tool inside the clearance of the floor: refused at the one clearance, solved with
    thresholds(), and no pair on the path comes nearer than it started (less below_m)."""
    start = Q_LEFT.copy()
    start[1] = 1.17  # the shoulder forward: the tool 0 to 15 mm above the floor
    d_start = certifier.distances(start)
    assert 0.0 < float(d_start.min()) < CLEARANCE_M
    planner = JointPlanner(walled, certifier)
    refused = planner.plan(start, [Q_RIGHT], CLEARANCE_M, BUDGET_S, seed=0)
    assert not refused.solved and refused.reason == "start not clear" and refused.path is None
    thresholds = certifier.thresholds(start, CLEARANCE_M)
    result = planner.plan(start, [Q_RIGHT], thresholds, BUDGET_S, seed=0)
    assert result.solved and result.path is not None
    distances = pair_distances(walled, certifier.pairs, _dense(result.path), 1.0)
    assert np.all(distances >= thresholds - 1e-9)


def test_goals_not_clear_are_dropped_and_the_clear_one_is_reached(walled: ArmModel, certifier: LineCertifier) -> None:
    """Of three candidates, one through the wall and one through the floor, the plan reaches the third."""
    through_wall = Q_LEFT * np.array([0.0, 1, 1, 1, 1, 1, 1])  # the arm in the wall's plane
    through_floor = Q_RIGHT + np.array([0.0, 0.5, 0, 0, 0, 0, 0])
    assert not certifier.clear(through_wall, CLEARANCE_M) and not certifier.clear(through_floor, CLEARANCE_M)
    result = JointPlanner(walled, certifier).plan(Q_LEFT, [through_wall, through_floor, Q_RIGHT], CLEARANCE_M, seed=1)
    assert result.solved and result.goal_index == 2 and result.path is not None
    np.testing.assert_array_equal(result.path[-1], Q_RIGHT)


def test_a_goal_inside_the_wall_is_not_solved_and_says_so(walled: ArmModel, certifier: LineCertifier) -> None:
    """No candidate clear: not solved, no path, the reason, and no search spent."""
    through_wall = Q_LEFT * np.array([0.0, 1, 1, 1, 1, 1, 1])
    result = JointPlanner(walled, certifier).plan(Q_LEFT, [through_wall], CLEARANCE_M, BUDGET_S, seed=0)
    assert (result.solved, result.path, result.reason, result.states) == (False, None, "no goal clear", 0)
    assert result.length_rad == 0.0 and result.goal_index == -1


def test_an_enclosed_goal_runs_out_of_its_budget(walled: ArmModel, certifier: LineCertifier) -> None:
    """With every joint but the base held within 0.05 rad, the wall parts the two sides: the search spends
    its budget and reports that, within it (plus the set-up's slack)."""
    lower = np.maximum(walled.q_lower, Q_LEFT - 0.05)
    upper = np.minimum(walled.q_upper, Q_LEFT + 0.05)
    lower[0], upper[0] = -1.1, 1.1
    boxed = walled.with_limits(lower, upper)
    budget_s = 0.3
    result = JointPlanner(boxed, certifier).plan(Q_LEFT, [Q_RIGHT], CLEARANCE_M, budget_s, seed=0)
    assert not result.solved and result.reason == "no path within the budget" and result.path is None
    assert result.states > 2  # the trees grew, on both sides
    assert budget_s * 0.9 <= result.plan_time_s <= budget_s + 0.25


def test_a_clear_straight_line_is_the_path(walled: ArmModel, certifier: LineCertifier) -> None:
    """When the line to a goal certifies, the plan is that line: two waypoints, no search."""
    near = Q_LEFT + np.array([0.2, -0.1, 0, 0, 0, 0, 0])
    assert certifier.certify(Q_LEFT, near, CLEARANCE_M)
    result = JointPlanner(walled, certifier).plan(Q_LEFT, [near], CLEARANCE_M, BUDGET_S, seed=0)
    assert result.solved and result.states == 0 and result.path is not None and len(result.path) == 2
    assert result.length_rad == pytest.approx(float(np.linalg.norm(near - Q_LEFT)))


def test_bad_inputs_are_refused_naming_the_argument(walled: ArmModel, certifier: LineCertifier) -> None:
    """Malformed starts, goals, budgets, seeds and thresholds raise InvalidInputError with their name."""
    planner = JointPlanner(walled, certifier)
    cases = [
        ("q_start", (Q_LEFT[:3], [Q_RIGHT], CLEARANCE_M, BUDGET_S, 0)),
        ("q_start", (Q_LEFT * np.nan, [Q_RIGHT], CLEARANCE_M, BUDGET_S, 0)),
        ("goals", (Q_LEFT, [], CLEARANCE_M, BUDGET_S, 0)),
        ("goals", (Q_LEFT, [Q_RIGHT[:5]], CLEARANCE_M, BUDGET_S, 0)),
        ("budget_s", (Q_LEFT, [Q_RIGHT], CLEARANCE_M, 0.0, 0)),
        ("budget_s", (Q_LEFT, [Q_RIGHT], CLEARANCE_M, float("inf"), 0)),
        ("seed", (Q_LEFT, [Q_RIGHT], CLEARANCE_M, BUDGET_S, -1)),
        ("seed", (Q_LEFT, [Q_RIGHT], CLEARANCE_M, BUDGET_S, 1.5)),
        ("clearance_m", (Q_LEFT, [Q_RIGHT], np.zeros(3), BUDGET_S, 0)),
    ]
    for name, args in cases:
        with pytest.raises(InvalidInputError, match=name):
            planner.plan(*args)
    outside = Q_LEFT.copy()
    outside[1] = walled.q_upper[1] + 0.1
    assert planner.plan(outside, [Q_RIGHT], CLEARANCE_M, BUDGET_S, 0).reason == "start outside the joint limits"
