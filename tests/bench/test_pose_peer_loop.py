"""mink's closed loop to a goal pose and the pose-goal tick timed beside ours."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.bench.peer_mink import INSTALL_HINT, PEER_SOLVERS
from iiwa_mj.bench.pose_goals import tip_pose
from iiwa_mj.bench.pose_loop import mink_to_pose
from iiwa_mj.bench.pose_timing import format_pose_timing, pose_timing
from iiwa_mj.control.orientation import quat_to_matrix
from iiwa_mj.errors import InvalidInputError
from iiwa_mj.sim.config import RunConfig

pytestmark = pytest.mark.filterwarnings("ignore:Converted matrix")


@pytest.fixture(scope="module", autouse=True)
def _mink() -> None:
    pytest.importorskip("mink", reason=f"mink is not installed ({INSTALL_HINT})")


def _near_goal(arm: ArmModel, kind: str) -> RunConfig:
    """A goal pose a short turn of three joints from the start: the tip some centimetres and degrees away."""
    q = np.array(arm.q_start) + np.array([0.2, -0.15, 0.0, 0.1, 0.0, 0.2, 0.3])
    position, quat = tip_pose(arm, q)
    orientation = {"goal_quat": quat} if kind == "pose" else {"goal_axis": tuple(quat_to_matrix(quat)[:, 2])}
    return RunConfig(goal=tuple(position), collisions=True, record_every=0, **orientation)  # type: ignore[arg-type]


@pytest.mark.parametrize("kind", ["pose", "axis"])
def test_mink_reaches_a_near_pose_within_both_tolerances_at_rest(arm: ArmModel, kind: str) -> None:
    """mink through the servos ends converged: within 0.1 mm and 0.1 deg, no limit broken, no tick failed."""
    config = _near_goal(arm, kind)
    run = mink_to_pose(config, arm)
    assert run.status == "converged" and run.converged
    assert run.final_error_m <= config.tolerance_m
    assert run.final_orientation_error_deg <= config.orientation_tolerance_deg
    assert run.time_to_converge_s == pytest.approx(run.ticks * config.dt)
    assert run.limit_violations == 0 and run.failures == 0
    assert run.max_error_after_capture_m is not None and run.max_error_after_capture_m <= 3e-3
    assert run.tick_us.p50 > 0.0


def test_mink_out_of_time_ends_time_limit_after_the_limit(arm: ArmModel) -> None:
    """A run too short to get there ends 'time_limit' after max_time_s of ticks, with no time to converge."""
    config = dataclasses.replace(_near_goal(arm, "pose"), max_time_s=0.05)
    run = mink_to_pose(config, arm)
    assert run.status == "time_limit" and not run.converged
    assert run.ticks == 25 and run.time_to_converge_s is None
    assert run.to_dict()["tick_us"]["p50"] == run.tick_us.p50  # type: ignore[index]


def test_mink_without_a_goal_orientation_names_the_field(arm: ArmModel) -> None:
    """A position goal is refused with InvalidInputError naming 'goal_quat'."""
    with pytest.raises(InvalidInputError) as info:
        mink_to_pose(RunConfig(goal=(0.5, 0.0, 0.5)), arm)
    assert info.value.field == "goal_quat"


def test_pose_timing_times_each_peer_on_every_one_of_our_ticks(arm: ArmModel) -> None:
    """Every peer is timed on as many ticks as ours, with no failure; the ratio is its p50 over ours plus kinematics."""
    timing = pose_timing(arm, goals=2, period_s=0.05, warmup_s=0.01)
    assert timing.ticks == 50 and len(timing.goals) == 2
    assert set(timing.peers) == {f"mink_{solver}" for solver in PEER_SOLVERS}
    for name, peer in timing.peers.items():
        assert peer.failures == 0
        assert timing.ratio_p50()[name] == pytest.approx(peer.tick_us.p50 / timing.baseline_us)
        assert name in format_pose_timing(timing)
    assert timing.to_dict()["peer_baseline_us"] == timing.baseline_us
