"""The motion bound of a pair's distance, and the proofs that some pairs never come within the safety distance."""

from __future__ import annotations

import copy
from pathlib import Path

import mujoco
import numpy as np
import pytest

from iiwa_mj.arm.loader import load_model
from iiwa_mj.arm.model import ArmModel
from iiwa_mj.control.collision import separation
from iiwa_mj.control.collision.pairs import default_pairs, obstacle_pairs, pair_distances, pair_motion
from iiwa_mj.control.collision.rows import DistanceRows
from iiwa_mj.control.collision.separation import RANGE_MARGIN_RAD, run_pairs, watched_pairs
from tests.control.test_collision import _toy_arm

SAFETY_M = 0.01


def _tight(arm: ArmModel) -> ArmModel:
    """The arm on a model copy whose convex solver converges to 1e-10, so that distances are exact to ~1e-9."""
    model = copy.copy(arm.model)
    model.opt.ccd_tolerance = 1e-10
    model.opt.ccd_iterations = 200
    return arm.with_model(model)


def _box_q(arm: ArmModel, count: int, seed: int, margin: float = 0.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(arm.q_lower - margin, arm.q_upper + margin, size=(count, arm.nq))


def test_the_distance_moves_no_faster_than_the_motion_bound(arm: ArmModel, tmp_path: Path) -> None:
    """|d(q) - d(q')| <= sum_j L_j |q_j - q'_j| for every pair with a bound, over near and far pairs of poses."""
    for model_arm in (_tight(arm), _tight(_toy_arm(tmp_path))):
        pairs = default_pairs(model_arm) + obstacle_pairs(model_arm, model_arm.obstacle_geoms)
        bounded = [(p, pair_motion(model_arm, p)) for p in pairs]
        bounded = [(p, m) for p, m in bounded if not m.reason]
        assert bounded
        q_a = _box_q(model_arm, 400, seed=1)
        rng = np.random.default_rng(2)
        scale = np.where(np.arange(400)[:, None] < 200, 0.05, 2.0)  # small steps and large jumps
        q_b = q_a + scale * rng.normal(size=q_a.shape)
        d_a = pair_distances(model_arm, tuple(p for p, _ in bounded), q_a, 10.0)
        d_b = pair_distances(model_arm, tuple(p for p, _ in bounded), q_b, 10.0)
        tightest = 0.0
        for col, (_, motion) in enumerate(bounded):
            weights = np.zeros(model_arm.nq)
            weights[list(motion.joints)] = motion.lipschitz
            bound = np.abs(q_b - q_a) @ weights
            change = np.abs(d_b[:, col] - d_a[:, col])
            assert np.all(change <= bound + 1e-8)
            tightest = max(tightest, float(np.max(change / np.maximum(bound, 1e-12))))
        assert tightest > 0.2  # the bound is not vacuous: some pair moves at a fifth of it or more


def test_joints_outside_a_pairs_motion_leave_its_distance_unchanged(arm: ArmModel) -> None:
    """Moving only the joints that move both geoms (not in PairMotion.joints) changes the distance by rounding only."""
    tight = _tight(arm)
    rng = np.random.default_rng(3)
    checked = 0
    for pair in default_pairs(tight):
        motion = pair_motion(tight, pair)
        others = [j for j in range(tight.nq) if j not in motion.joints]
        if not others:
            continue
        q = _box_q(tight, 20, seed=4)
        moved = q.copy()
        moved[:, others] = rng.uniform(tight.q_lower[others], tight.q_upper[others], size=(20, len(others)))
        d = pair_distances(tight, (pair,), np.vstack([q, moved]), 10.0)[:, 0]
        np.testing.assert_allclose(d[:20], d[20:], atol=1e-8)
        checked += 1
    assert checked >= 20


def test_a_geom_moved_by_a_slide_has_no_bound(tmp_path: Path) -> None:
    """On the toy arm (a slide, then two hinges), floor pairs have no bound (the slide), a pair past it one."""
    toy = _toy_arm(tmp_path)
    motions = {p.label(toy.model): pair_motion(toy, p) for p in default_pairs(toy)}
    assert "lift" in motions["floor-fore"].reason
    bar_fore = motions["bar-fore"]
    assert bar_fore.reason == "" and sorted(bar_fore.joints) == [1, 2]  # swing and bend; the slide moves both


def test_proven_pairs_stay_apart_at_every_sampled_pose_of_the_widened_ranges(arm: ArmModel) -> None:
    """Every pair proven d_s apart is at least d_s apart over 20000 poses drawn from the ranges widened as proven."""
    watched, proven = run_pairs(arm, SAFETY_M)
    assert len(proven) >= 10  # the links two apart, and more
    assert {s.pair.label(arm.model) for s in proven} >= {"link3-link5", "link5-link7", "link5_wrist-link7"}
    q = _box_q(arm, 20000, seed=5, margin=RANGE_MARGIN_RAD)
    distances = pair_distances(arm, tuple(s.pair for s in proven), q, 1.0)
    assert distances.min() >= SAFETY_M
    for s, column in zip(proven, distances.T, strict=True):
        assert s.proven and s.threshold_m == SAFETY_M and s.reason == ""
        assert s.nearest_m >= SAFETY_M
        assert column.min() >= SAFETY_M


def test_a_pair_that_comes_closer_than_the_threshold_is_not_proven(arm: ArmModel) -> None:
    """link5_wrist-link7 comes within 15 mm: proven at 10 mm, refused at 20 mm with a pose closer than that."""
    pair = next(p for p in default_pairs(arm) if p.label(arm.model) == "link5_wrist-link7")
    assert separation.separation(arm, pair, 0.01).proven
    refused = separation.separation(arm, pair, 0.02)
    assert not refused.proven and refused.nearest_m < 0.02 and "closer" in refused.reason
    far_apart = next(p for p in default_pairs(arm) if p.label(arm.model) == "base-tool")
    assert "joints" in separation.separation(arm, far_apart, 0.01).reason  # seven joints between: not searched


def test_watched_and_proven_pairs_split_the_pairs(arm: ArmModel) -> None:
    """watched_pairs keeps every pair exactly once: the watched in order, the others each with a proof."""
    pairs = default_pairs(arm)
    watched, proven = watched_pairs(arm, pairs, SAFETY_M)
    assert [p for p in pairs if p in set(watched)] == list(watched)
    assert set(watched) | {s.pair for s in proven} == set(pairs)
    assert not set(watched) & {s.pair for s in proven}
    assert all(p.kind != "obstacle" for p in watched)


def test_a_proof_is_made_once_per_geometry(arm: ArmModel, monkeypatch: pytest.MonkeyPatch) -> None:
    """A second arm loaded with the same geometry reuses the proofs: no search runs for it."""
    run_pairs(arm, SAFETY_M)

    def no_search(self: object, arm: ArmModel) -> None:
        raise AssertionError("searched again")

    monkeypatch.setattr(separation._Pair, "search", no_search)
    again = load_model()
    assert again is not arm
    assert [s.pair for s in run_pairs(again, SAFETY_M)[1]] == [s.pair for s in run_pairs(arm, SAFETY_M)[1]]


def test_fills_along_a_motion_read_what_mj_geomDistance_reads_while_asking_less(arm: ArmModel) -> None:
    """Along a smooth motion, each fill's distances equal mj_geomDistance's (d_i where farther), bit for bit,
    though the motion bound leaves most pairs unasked at most fills."""
    pairs = run_pairs(arm, SAFETY_M)[0]
    rows = DistanceRows(arm, pairs, safety_m=SAFETY_M, detect_m=0.12, gain_m=0.0005, self_detect_m=0.05)
    detect = np.array([0.05 if p.kind == "self" else 0.12 for p in pairs])
    rng = np.random.default_rng(6)
    q = np.zeros((3000, arm.nq))
    for start in range(0, 3000, 500):  # six sweeps, each from one random pose to another in 500 steps
        a, b = _box_q(arm, 2, seed=int(rng.integers(1 << 30)))
        q[start : start + 500] = a + np.linspace(0.0, 1.0, 500)[:, None] * (b - a)
    expected = np.minimum(pair_distances(arm, pairs, q, 1.0), detect)
    data = mujoco.MjData(arm.model)
    asked = 0
    for qk, reference in zip(q, expected, strict=True):
        data.qpos[arm.qpos_adr] = qk
        mujoco.mj_fwdPosition(arm.model, data)
        rows.fill(data)
        asked += len(rows.measured)
        np.testing.assert_array_equal(rows.distance, np.where(reference < detect, reference, detect))
    assert (expected < detect).any()  # some pairs came within d_i
    assert asked < 0.1 * len(pairs) * len(q)  # measured: 5 %


def test_an_arm_with_obstacles_gets_their_pairs_after_one_without(arm: ArmModel) -> None:
    """The set-up kept per arm and process never carries an arm's pairs over to the same arm with obstacles."""
    from iiwa_mj.arm.loader import load_arm
    from iiwa_mj.arm.obstacles import Obstacle

    bare = run_pairs(arm, SAFETY_M)[0]
    assert not any(p.kind == "obstacle" for p in bare)
    with_sphere = load_arm(obstacles=(Obstacle("sphere", (0.5, 0.0, 0.4), (0.05,)),))
    watched, proven = run_pairs(with_sphere, SAFETY_M)
    obstacle = [p for p in watched if p.kind == "obstacle"] + [s.pair for s in proven if s.pair.kind == "obstacle"]
    assert len(obstacle) == len(obstacle_pairs(with_sphere, with_sphere.obstacle_geoms)) > 0


def test_proofs_cover_the_models_ranges_whatever_software_limits_came_first() -> None:
    """A copy with narrower software limits (a push can carry a joint past those) proves over the model's
    ranges, so set up first it leaves the full arm the same proofs as a fresh load."""
    fresh = {s.pair for s in run_pairs(load_model(), SAFETY_M)[1]}
    arm = load_model()
    narrow = arm.with_limits(np.maximum(arm.q_lower, -0.1), np.minimum(arm.q_upper, 0.1))
    assert {s.pair for s in run_pairs(narrow, SAFETY_M)[1]} == fresh
    assert {s.pair for s in run_pairs(arm, SAFETY_M)[1]} == fresh


def test_a_joint_angle_that_is_not_finite_has_every_pair_asked(arm: ArmModel) -> None:
    """After a fill at a NaN pose the motion bound holds nothing: the next fill at a finite pose asks every
    pair and reads mj_geomDistance's distances."""
    pairs = run_pairs(arm, SAFETY_M)[0]
    rows = DistanceRows(arm, pairs, safety_m=SAFETY_M, detect_m=0.12, gain_m=0.0005, self_detect_m=0.05)
    data = mujoco.MjData(arm.model)
    q = _box_q(arm, 1, seed=11)[0]
    data.qpos[arm.qpos_adr] = q
    mujoco.mj_fwdPosition(arm.model, data)
    rows.fill(data)
    data.qpos[arm.qpos_adr[0]] = np.nan
    rows.fill(data)
    data.qpos[arm.qpos_adr] = q
    mujoco.mj_fwdPosition(arm.model, data)
    rows.fill(data)
    assert len(rows.measured) == len(pairs)
    detect = np.array([0.05 if p.kind == "self" else 0.12 for p in pairs])
    expected = np.minimum(pair_distances(arm, pairs, q[None], 1.0)[0], detect)
    np.testing.assert_array_equal(rows.distance, expected)
