"""The pose study's goals: clear of the floor and of the arm by 20 mm, the forward kinematics of their pose."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from iiwa_mj.arm.loader import load_arm
from iiwa_mj.arm.model import ArmModel
from iiwa_mj.arm.profile import load_profile
from iiwa_mj.bench.pose_goals import (
    GOAL_CLEARANCE_M,
    JOINT_RANGE_SHARE,
    clear_configurations,
    clearance_pairs,
    pose_goals,
)
from iiwa_mj.control.collision.pairs import default_pairs, pair_distances
from iiwa_mj.control.orientation import quat_to_matrix
from iiwa_mj.errors import InvalidInputError
from tests.arms import ARMS_DIR


@pytest.fixture(scope="module", params=["iiwa14", "panda_like", "ur5e_like"])
def study_arm(request: pytest.FixtureRequest) -> ArmModel:
    if request.param == "iiwa14":
        return load_arm()
    return load_arm(load_profile(ARMS_DIR / f"{request.param}.toml"))


def test_goals_are_clear_by_20_mm(study_arm: ArmModel) -> None:
    """At every goal's configuration each pair the rule measures is at least 20 mm apart (read to 10 m)."""
    goals = pose_goals(study_arm, 40, np.random.default_rng(2))
    q = np.array([goal.q for goal in goals])
    distances = pair_distances(study_arm, clearance_pairs(study_arm), q, 10.0)
    assert distances.min() >= GOAL_CLEARANCE_M


def test_pairs_left_out_of_the_rule_keep_one_distance(study_arm: ArmModel) -> None:
    """The floor and self pairs the rule leaves out read the same distance at every goal as at the arm's start."""
    kept = set(clearance_pairs(study_arm))
    left_out = tuple(pair for pair in default_pairs(study_arm) if pair not in kept)
    assert len(left_out) < len(kept)
    if not left_out:
        return
    goals = pose_goals(study_arm, 20, np.random.default_rng(3))
    q = np.array([study_arm.q_start] + [goal.q for goal in goals])
    distances = pair_distances(study_arm, left_out, q, 10.0)
    np.testing.assert_allclose(distances, np.broadcast_to(distances[0], distances.shape), rtol=0, atol=1e-6)


def test_goals_are_the_forward_kinematics_of_their_configuration(study_arm: ArmModel) -> None:
    """A goal's position and frame are the tip site's at its configuration, its axis the frame's z."""
    data = mujoco.MjData(study_arm.model)
    for goal in pose_goals(study_arm, 10, np.random.default_rng(4)):
        data.qpos[study_arm.qpos_adr] = goal.q
        mujoco.mj_kinematics(study_arm.model, data)
        site = study_arm.tip_site_id
        np.testing.assert_allclose(goal.position, data.site_xpos[site], rtol=0, atol=1e-12)
        frame = data.site_xmat[site].reshape(3, 3)
        np.testing.assert_allclose(quat_to_matrix(goal.quat), frame, rtol=0, atol=1e-12)
        np.testing.assert_allclose(goal.axis, frame[:, 2], rtol=0, atol=1e-12)
        assert goal.quat[0] >= 0.0


def test_configurations_lie_in_the_central_90_percent(arm: ArmModel) -> None:
    """Every drawn configuration is inside the central 90 % of each joint range."""
    q = clear_configurations(arm, 50, np.random.default_rng(5))
    mid, half = (arm.q_lower + arm.q_upper) / 2, JOINT_RANGE_SHARE * (arm.q_upper - arm.q_lower) / 2
    assert q.shape == (50, arm.nq)
    assert np.all(np.abs(q - mid) <= half)


def test_goals_are_seeded(arm: ArmModel) -> None:
    """The same seed draws the same goals; another seed others."""
    a = pose_goals(arm, 5, np.random.default_rng(6))
    assert a == pose_goals(arm, 5, np.random.default_rng(6))
    assert a != pose_goals(arm, 5, np.random.default_rng(7))


def test_a_clearance_out_of_range_names_the_field(arm: ArmModel) -> None:
    """A clearance below 0 or beyond what the distances are read to raises InvalidInputError naming it."""
    for clearance_m in (-0.001, 0.05):
        with pytest.raises(InvalidInputError) as info:
            clear_configurations(arm, 1, np.random.default_rng(0), clearance_m)
        assert info.value.field == "clearance_m"


def test_orientation_of_an_unknown_kind_names_the_field(arm: ArmModel) -> None:
    """A goal's orientation of a kind other than 'pose' or 'axis' raises InvalidInputError naming 'kind'."""
    goal = pose_goals(arm, 1, np.random.default_rng(0))[0]
    assert goal.orientation("pose").quat == goal.quat
    assert goal.orientation("axis").axis == pytest.approx(goal.axis)
    with pytest.raises(InvalidInputError) as info:
        goal.orientation("roll")
    assert info.value.field == "kind"
