"""Unreachable and limit-held goals end by the stall rule; singular starts give bounded, limit-respecting commands."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from iiwa_mj.arm.loader import load_model
from iiwa_mj.arm.model import ArmModel
from iiwa_mj.arm.sensor import Sensor
from iiwa_mj.control.controller import Controller
from iiwa_mj.control.weights import ObjectiveWeights
from iiwa_mj.sim.config import RunConfig
from iiwa_mj.sim.record import RunRecord
from iiwa_mj.sim.simulate import simulate
from iiwa_mj.sim.stop import (
    STALL_PROGRESS_RATIO,
    STALL_WINDOW_S,
    STALL_WINDOWS,
    StallWatch,
    asked_progress,
    distance_beyond_reach,
    joints_on_limits,
    stall_status,
)

ZERO = (0.0,) * 7


def _assert_commands_safe(rec: RunRecord) -> None:
    assert np.all(np.isfinite(rec.q_cmd)) and np.all(np.isfinite(rec.dq))
    assert np.all(rec.q_cmd >= rec.q_lower) and np.all(rec.q_cmd <= rec.q_upper)
    assert np.all(np.abs(rec.dq) <= rec.step_max + 1e-9)


def test_reach_is_the_sum_of_the_arms_segments(arm: ArmModel) -> None:
    """The reach sphere is centred on the shoulder (0, 0, 0.36) with radius 0.42 + 0.40 + 0.126 + 0.1 m."""
    np.testing.assert_allclose(arm.shoulder, [0.0, 0.0, 0.36], atol=1e-12)
    assert arm.reach_m == pytest.approx(0.42 + 0.40 + 0.126 + 0.1, abs=1e-12)
    longer = load_model(tip_offset=(0.0, 0.0, 0.3))
    assert longer.reach_m == pytest.approx(0.42 + 0.40 + 0.126 + 0.3, abs=1e-12)


def test_no_pose_puts_the_tip_outside_the_reach_sphere(arm: ArmModel) -> None:
    """Over 2000 random poses inside the limits, the tip is never farther from the shoulder than reach_m."""
    rng = np.random.default_rng(7)
    data = mujoco.MjData(arm.model)
    worst = 0.0
    for _ in range(2000):
        data.qpos[arm.qpos_adr] = rng.uniform(arm.q_lower, arm.q_upper)
        mujoco.mj_kinematics(arm.model, data)
        worst = max(worst, float(np.linalg.norm(data.site_xpos[arm.tip_site_id] - arm.shoulder)))
    assert worst <= arm.reach_m
    assert distance_beyond_reach(arm, np.array([0.0, 0.0, 0.36 + arm.reach_m + 0.01])) == pytest.approx(0.01)


def test_asked_progress_is_the_gain_or_the_speed_cap() -> None:
    """The progress asked for over a window is e (1 - exp(-gain W)), capped at max_tip_speed W."""
    assert asked_progress(0.01, 2.5, 0.5, 1.0) == pytest.approx(0.01 * (1 - math.exp(-2.5)))
    assert asked_progress(2.0, 2.5, 0.5, 1.0) == pytest.approx(0.5)


def test_stall_rule_fires_after_two_windows_without_progress() -> None:
    """The watch fires on the second window in a row whose error fell by under 10 % of the asked-for progress."""
    watch = StallWatch(500, 1e-4, 2.5, 0.5, first_error_m=0.20)
    assert watch.next_check == 500
    assert not watch.stalled(0.02)  # converging: 0.18 m of 0.18 asked
    assert watch.next_check == 1000 and watch.flat_windows == 0
    assert not watch.stalled(0.0199)  # one flat window
    assert watch.flat_windows == 1 and watch.last_progress_ratio < STALL_PROGRESS_RATIO
    assert not watch.stalled(0.010)  # progress again: the count restarts
    assert watch.flat_windows == 0
    assert not watch.stalled(0.0099)
    assert watch.stalled(0.0099)  # two flat windows in a row
    near = StallWatch(500, 1e-4, 2.5, 0.5, first_error_m=5e-5)
    assert not near.stalled(5e-5) and not near.stalled(5e-5)  # within tolerance: never stalled


def test_stall_rule_scales_with_the_gain() -> None:
    """At a gain of 0.3 /s, removing 25 % of the error a second is progress (the loop asks for 26 %)."""
    watch = StallWatch(500, 1e-4, 0.3, 0.5, first_error_m=0.1)
    for error in (0.075, 0.056, 0.042):
        assert not watch.stalled(error)
    assert watch.flat_windows == 0


def test_stall_status_names_beyond_reach_joint_limits_or_local_minimum(arm: ArmModel) -> None:
    """A stall beyond the sphere is 'unreachable'; inside, 'joint_limits' (a joint on a limit) or 'local_minimum'."""
    q_mid = 0.5 * (arm.q_lower + arm.q_upper)
    q_on_limit = q_mid.copy()
    q_on_limit[3] = arm.q_upper[3]
    assert stall_status(arm, np.array([0.0, 0.0, 2.0]), q_on_limit) == "unreachable"
    assert stall_status(arm, np.array([0.05, 0.0, 0.40]), q_on_limit) == "joint_limits"
    assert stall_status(arm, np.array([0.05, 0.0, 0.40]), q_mid) == "local_minimum"
    assert stall_status(arm, np.array([0.05, 0.0, 0.40])) == "local_minimum"
    assert joints_on_limits(arm, q_on_limit) == (arm.joint_names[3],)


def test_goal_beyond_reach_ends_unreachable_at_the_closest_point(arm: ArmModel) -> None:
    """A goal 0.554 m beyond reach ends 'unreachable' within 6 s, the tip within 1 cm of the sphere's closest point."""
    goal = (-1.6, 0.0, 0.36)
    result = simulate(RunConfig(goal=goal, max_time_s=10.0), arm)
    s = result.summary
    assert s.status == "unreachable" and not s.converged
    assert s.sim_time_s < 6.0
    closest = distance_beyond_reach(arm, np.array(goal))
    assert closest == pytest.approx(0.554, abs=1e-3)
    assert closest <= s.final_error_m <= closest + 0.01
    _assert_commands_safe(result.record)


def test_goal_straight_up_from_the_singular_pose_ends_unreachable_without_moving(arm: ArmModel) -> None:
    """From q = 0 (stretched straight up, singular) a goal above reach ends 'unreachable' after two windows, unmoved."""
    result = simulate(RunConfig(goal=(0.0, 0.0, 2.0), q0=ZERO, max_time_s=10.0), arm)
    assert result.summary.status == "unreachable"
    assert result.summary.sim_time_s == pytest.approx(STALL_WINDOWS * STALL_WINDOW_S, abs=0.01)
    assert result.summary.final_error_m == pytest.approx(distance_beyond_reach(arm, np.array([0, 0, 2.0])), abs=1e-3)
    _assert_commands_safe(result.record)
    assert result.summary.holds == 0


@pytest.mark.parametrize(
    ("goal", "kwargs"),
    [
        ((0.05, 0.0, 0.40), {}),  # beside the shoulder: the elbow's limit keeps the arm from folding that far
        ((0.5, 0.0, -0.3), {"collisions": False}),  # under the floor, the bare controller (else 'blocked')
        ((0.0, 0.6, 0.5), {"q_lower": (-0.1, -2, -2.9, -2, -2.9, -2, -3), "q_upper": (0.1, 2, 2.9, 2, 2.9, 2, 3)}),
    ],
    ids=["beside-shoulder", "under-floor", "base-held-by-software-limits"],
)
def test_goal_the_limits_keep_away_ends_joint_limits(arm: ArmModel, goal: tuple, kwargs: dict) -> None:
    """A goal inside the reach sphere that limits or the floor keep away ends 'joint_limits' within 5 s, naming them.

    No pose inside 90 % of the ranges puts the tip there, so no recovery starts.
    """
    result = simulate(RunConfig(goal=goal, max_time_s=10.0, **kwargs), arm)
    s = result.summary
    assert s.status == "joint_limits" and not s.converged
    assert s.sim_time_s <= 5.0 + 1e-9  # data.time accumulates rounding
    assert s.final_error_m > 0.01
    assert s.best_error_m <= s.final_error_m
    assert s.limited_joints and set(s.limited_joints) <= set(arm.joint_names)
    assert s.recoveries == 0
    _assert_commands_safe(result.record)


def test_software_limits_hold_the_command(arm: ArmModel) -> None:
    """With joint 1 limited to +-0.1 rad, no command of the run leaves that range."""
    lower = (-0.1, -2, -2.9, -2, -2.9, -2, -3)
    upper = (0.1, 2, 2.9, 2, 2.9, 2, 3)
    result = simulate(RunConfig(goal=(0.0, 0.6, 0.5), q_lower=lower, q_upper=upper, max_time_s=5.0), arm)
    rec = result.record
    np.testing.assert_array_equal(rec.q_lower, lower)
    assert rec.q_cmd[:, 0].min() >= -0.1 and rec.q_cmd[:, 0].max() <= 0.1
    assert result.summary.min_limit_margin_rad >= 0.0


@pytest.mark.parametrize("fixture", ["sphere", "none"])
@pytest.mark.parametrize(
    "goal",
    [(0.3, 0.5, 0.7), (0.0, 0.05, 1.35), (0.6, 0.0, 0.9), (-0.5, 0.0, 0.1)],
    ids=["far", "just-below-the-top", "reach-out", "close"],
)
def test_singular_start_gives_bounded_limit_respecting_commands(arm: ArmModel, goal: tuple, fixture: str) -> None:
    """From q = 0 (singular), toward goals near and through stretched poses: finite, in-limit, speed-bound commands."""
    result = simulate(RunConfig(goal=goal, q0=ZERO, max_time_s=1.5, rate_hz=200, fixture=fixture), arm)
    _assert_commands_safe(result.record)
    assert result.summary.holds == sum(result.summary.holds_by_reason.values())


def test_without_the_fixture_the_arm_leaves_the_singular_pose(arm: ArmModel) -> None:
    """From q = 0 toward the far goal (no fixture) the tip error falls from 0.92 m to under 1 mm within 3 s."""
    result = simulate(RunConfig(goal=(0.3, 0.5, 0.7), q0=ZERO, max_time_s=3.0, fixture="none"), arm)
    assert result.record.error[0] == pytest.approx(0.916, abs=1e-3)
    assert result.summary.final_error_m < 1e-3
    assert result.summary.holds == 0
    _assert_commands_safe(result.record)


def test_one_tick_at_the_singular_pose_is_bounded(arm: ArmModel) -> None:
    """At q = 0 (Jp of rank 1: the tip can only swing in x) the QP's answer is solved, finite and speed-bound."""
    data = mujoco.MjData(arm.model)
    data.qpos[arm.qpos_adr] = 0.0
    mujoco.mj_forward(arm.model, data)
    meas = Sensor(arm).read(data)
    assert np.linalg.matrix_rank(meas.jac_pos, tol=1e-9) == 1
    for goal in ([0.0, 0.0, 1.6], [0.0, 0.0, 1.0], [0.3, 0.0, 1.3]):
        controller = Controller(arm, 1 / 500, ObjectiveWeights(), np.array(goal), np.zeros(7), meas)
        solution = controller.step(meas)
        assert solution.ok
        assert np.all(np.isfinite(solution.dq))
        assert np.all(np.abs(solution.dq) <= arm.qdot_max / 500 * (1 + 1e-12))


def test_converging_scenarios_never_stall(scenario_runs: dict) -> None:
    """None of the four scenarios at 200, 500 and 1000 Hz ends by the stall rule: all converge."""
    statuses = {key: run.summary.status for key, run in scenario_runs.items()}
    assert set(statuses.values()) == {"converged"}


def test_disturbed_runs_do_not_stop_on_a_stall(arm: ArmModel) -> None:
    """With measurement noise, a goal beyond reach still runs to the time limit (the disturbance is recorded)."""
    result = simulate(RunConfig(goal=(-1.6, 0.0, 0.36), noise_m=1e-4, max_time_s=3.0), arm)
    assert result.summary.status == "time_limit"
    assert result.record.ticks == 1500


def test_a_higher_progress_ratio_fires_on_a_creeping_window() -> None:
    """A watch with progress_ratio 0.3 counts a window at 20 % of the asked progress as flat; the default does not."""
    asked = asked_progress(0.04, 2.5, 0.5, 0.5)
    creeping = 0.04 - 0.2 * asked
    default = StallWatch(500, 1e-4, 2.5, 0.5, 0.04, window_s=0.5, windows=1)
    strict = StallWatch(500, 1e-4, 2.5, 0.5, 0.04, window_s=0.5, windows=1, progress_ratio=0.3)
    assert not default.stalled(creeping)
    assert strict.stalled(creeping)


def test_deferred_watch_counts_its_next_window_as_progress() -> None:
    """After defer(k) the next check is k ticks later, and its window counts as one with progress."""
    watch = StallWatch(500, 1e-4, 2.5, 0.5, 0.04, window_s=0.5, windows=1)
    first = watch.next_check
    watch.defer(300)
    assert watch.next_check == first + 300
    assert not watch.stalled(0.04)  # no change, yet progress: the window after a transfer
    assert watch.stalled(0.04)
