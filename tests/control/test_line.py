"""Certified joint lines: a line the certifier passes is clear everywhere on it, checked densely apart from it."""

from __future__ import annotations

import numpy as np

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.control.collision.line import LineCertifier
from iiwa_mj.control.collision.pairs import pair_distances
from iiwa_mj.control.collision.separation import run_pairs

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
