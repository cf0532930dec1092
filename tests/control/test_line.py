"""Certified joint lines: a line the certifier passes is clear everywhere on it, checked densely apart from it."""

from __future__ import annotations

import numpy as np
import pytest

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.control.collision.line import LineCertifier
from iiwa_mj.control.collision.pairs import CollisionPair, pair_distances
from iiwa_mj.control.collision.separation import run_pairs
from iiwa_mj.errors import InvalidInputError

CLEARANCE_M = 0.015


def _lines(arm: ArmModel, count: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    mid, half = 0.5 * (arm.q_lower + arm.q_upper), 0.45 * (arm.q_upper - arm.q_lower)
    return [(rng.uniform(mid - half, mid + half), rng.uniform(mid - half, mid + half)) for _ in range(count)]


def test_a_certified_line_is_clear_everywhere_on_it_and_a_refused_one_is_not_always(arm: ArmModel) -> None:
    pairs, _ = run_pairs(arm, 0.01)
    certifier = LineCertifier(arm, pairs)
    passed = refused = 0
    for q0, q1 in _lines(arm, 40, seed=3):
        # Short lines (a tenth of the way) as well as long ones, so that both outcomes occur.
        for end in (q0 + 0.1 * (q1 - q0), q1):
            points = q0 + np.linspace(0.0, 1.0, 400)[:, None] * (end - q0)
            nearest = float(pair_distances(arm, pairs, points, 1.0).min())
            if certifier.certify(q0, end, CLEARANCE_M):
                passed += 1
                assert nearest >= CLEARANCE_M - 1e-9  # sampled 400 times apart from the certifier's own points
            else:
                refused += 1
    assert passed >= 5 and refused >= 1  # both outcomes exercised
    assert certifier.checks == 80


def test_a_line_through_the_floor_is_refused(arm: ArmModel) -> None:
    pairs, _ = run_pairs(arm, 0.01)
    certifier = LineCertifier(arm, pairs)
    start = np.zeros(arm.nq)  # the arm straight up
    down = start.copy()
    down[1] = 2.0  # the shoulder 115 deg forward: the straight arm down through the floor
    points = start + np.linspace(0.0, 1.0, 200)[:, None] * (down - start)
    assert float(pair_distances(arm, pairs, points, 1.0).min()) < 0.0  # it does go through
    assert not certifier.certify(start, down, CLEARANCE_M)
    assert certifier.certify(start, start, CLEARANCE_M) == (
        float(pair_distances(arm, pairs, start[None, :], 1.0).min()) >= CLEARANCE_M
    )


def test_a_threshold_array_equal_to_the_clearance_everywhere_gives_the_same_answers(arm: ArmModel) -> None:
    """Per-pair thresholds all at the clearance certify exactly the lines the one clearance does."""
    pairs, _ = run_pairs(arm, 0.01)
    certifier = LineCertifier(arm, pairs)
    everywhere = np.full(len(certifier.pairs), CLEARANCE_M)
    answers = []
    for q0, q1 in _lines(arm, 30, seed=5):
        for end in (q0 + 0.1 * (q1 - q0), q1):
            answers.append(certifier.certify(q0, end, CLEARANCE_M))
            assert certifier.certify(q0, end, everywhere) == answers[-1]
            assert certifier.clear(end, everywhere) == certifier.clear(end, CLEARANCE_M)
    assert any(answers) and not all(answers)


def test_lines_certified_at_per_pair_thresholds_are_clear_by_them_when_sampled_densely(arm: ArmModel) -> None:
    """Soundness with thresholds per pair: on a certified line no pair is, at 400 points, nearer than its own."""
    pairs, _ = run_pairs(arm, 0.01)
    certifier = LineCertifier(arm, pairs)
    rng = np.random.default_rng(11)
    passed = 0
    for q0, q1 in _lines(arm, 30, seed=7):
        thresholds = np.minimum(rng.uniform(0.0, 0.04, len(certifier.pairs)), certifier.thresholds(q0, 0.04))
        for end in (q0 + 0.2 * (q1 - q0), q1):
            if certifier.certify(q0, end, thresholds):
                passed += 1
                points = q0 + np.linspace(0.0, 1.0, 400)[:, None] * (end - q0)
                assert np.all(pair_distances(arm, certifier.pairs, points, 1.0) >= thresholds - 1e-9)
    assert passed >= 5


def _near_floor(arm: ArmModel, certifier: LineCertifier) -> np.ndarray:
    """A pose with the tool 0 to 15 mm above the floor, everything else farther than the clearance."""
    q = np.array([0.0, 1.17, 0.0, -1.2, 0.0, 0.6, 0.0])
    d = certifier.distances(q)
    nearest = int(d.argmin())
    assert certifier.pairs[nearest].kind == "floor" and 0.0 < d[nearest] < CLEARANCE_M - 1e-3
    assert np.sort(d)[1] > CLEARANCE_M + 0.01
    return q


def test_a_start_nearer_than_the_clearance_may_leave_or_stay_but_not_come_nearer(arm: ArmModel) -> None:
    """thresholds() lets a line from a pose inside the clearance go up or sideways, never further down."""
    pairs, _ = run_pairs(arm, 0.01)
    certifier = LineCertifier(arm, pairs)
    start = _near_floor(arm, certifier)
    d0 = certifier.distances(start)
    thresholds = certifier.thresholds(start, CLEARANCE_M)
    np.testing.assert_array_equal(thresholds, np.minimum(CLEARANCE_M, d0 - 5e-4))
    assert certifier.clear(start, thresholds) and not certifier.clear(start, CLEARANCE_M)
    up, sideways, down = start.copy(), start.copy(), start.copy()
    up[1] -= 0.3  # the shoulder back: the tool up off the floor
    sideways[0] += 0.5  # the base round: the tool at the same height
    down[1] += 0.005  # the shoulder forward: the tool nearer the floor, still above it
    assert 0.0 < float(certifier.distances(down).min()) < float(d0.min()) - 5e-4
    for end in (up, sideways):
        assert not certifier.certify(start, end, CLEARANCE_M)  # the one clearance fails it at the start
        assert certifier.certify(start, end, thresholds)
        points = start + np.linspace(0.0, 1.0, 1000)[:, None] * (end - start)
        assert np.all(pair_distances(arm, certifier.pairs, points, 1.0) >= thresholds - 1e-9)
    assert not certifier.certify(start, down, thresholds)


def test_distances_and_clear_agree_with_pair_distances(arm: ArmModel) -> None:
    """distances() reads each kept pair as pair_distances does; clear() is every one at its threshold."""
    pairs, _ = run_pairs(arm, 0.01)
    certifier = LineCertifier(arm, pairs)
    rng = np.random.default_rng(2)
    outcomes = set()
    for q, _ in _lines(arm, 20, seed=9):
        d = certifier.distances(q)
        np.testing.assert_array_equal(d, pair_distances(arm, certifier.pairs, q[None, :], 1.0)[0])
        thresholds = rng.uniform(-0.01, 0.1, len(d))
        outcomes.add(certifier.clear(q, thresholds))
        assert certifier.clear(q, thresholds) == bool(np.all(d >= thresholds))
    assert outcomes == {True, False}


def test_pairs_without_a_bound_are_left_out_and_the_index_map_names_the_kept(arm: ArmModel) -> None:
    """A pair on the goal's mocap body has no Lipschitz bound: kept skips its index, thresholds follow pairs."""
    import mujoco

    pairs, _ = run_pairs(arm, 0.01)
    goal_geom = mujoco.mj_name2id(arm.model, mujoco.mjtObj.mjOBJ_GEOM, "goal_sphere")
    mocap = CollisionPair(goal_geom, pairs[0].geom2, "obstacle")
    given = (pairs[0], mocap, *pairs[1:])
    certifier = LineCertifier(arm, given)
    assert certifier.kept == (0, *range(2, len(given)))
    assert certifier.pairs == tuple(given[i] for i in certifier.kept) == pairs
    q = np.zeros(arm.nq)
    assert certifier.thresholds(q, CLEARANCE_M).shape == (len(pairs),)


def test_thresholds_not_one_per_pair_are_refused(arm: ArmModel) -> None:
    """An array of the wrong length, or with NaN, raises naming 'clearance_m'."""
    pairs, _ = run_pairs(arm, 0.01)
    certifier = LineCertifier(arm, pairs)
    q = np.zeros(arm.nq)
    for bad in (
        np.full(len(pairs) - 1, CLEARANCE_M),
        np.full((1, len(pairs)), CLEARANCE_M),
        np.full(len(pairs), np.nan),
    ):
        with pytest.raises(InvalidInputError, match="clearance_m"):
            certifier.certify(q, q, bad)
        with pytest.raises(InvalidInputError, match="clearance_m"):
            certifier.clear(q, bad)
