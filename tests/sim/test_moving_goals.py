"""Goals that move, in the closed loop: the circle tracked to a millimetre at three speeds and three rates, the tube
kept, limits kept, runs that wait for the goal to rest, a path too fast slowed, waypoints from a file, a mocap goal,
and a property over random smooth trajectories on the test arms."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import mujoco
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from iiwa_mj.arm.loader import load_model
from iiwa_mj.arm.profile import load_profile
from iiwa_mj.control.fixture import CAPTURE_RADIUS_M
from iiwa_mj.errors import InvalidInputError
from iiwa_mj.sim.config import RunConfig
from iiwa_mj.sim.goals import MocapGoal, SteppedGoal
from iiwa_mj.sim.loop import ClosedLoop
from iiwa_mj.sim.record import TRACKING_KEYS
from iiwa_mj.sim.recorder import Recorder
from iiwa_mj.sim.simulate import RunResult, simulate, start_on_trajectory
from iiwa_mj.sim.trajectory import TrajectorySpec
from tests.arms import ARM_PROFILES

ROOT = Path(__file__).resolve().parents[2]
SPEED_TOLERANCE = 1e-9
"""``|dq| <= qdot_max dt`` to rounding (the solver clips onto the box)."""


def _circle_run(speed: float, rate_hz: int = 500, **overrides: object) -> RunResult:
    spec = TrajectorySpec.named("circle", center=(0.5, 0.0, 0.5), size=0.1, speed=speed, normal=(1.0, 0.0, 0.0))
    return simulate(start_on_trajectory(RunConfig(trajectory=spec, rate_hz=rate_hz, **overrides)))


def _assert_limits_kept(result: RunResult) -> None:
    s, rec = result.summary, result.record
    assert s.min_limit_margin_rad >= 0.0
    assert s.max_speed_ratio <= 1.0 + SPEED_TOLERANCE
    assert np.all(rec.q_cmd >= rec.q_lower) and np.all(rec.q_cmd <= rec.q_upper)
    assert s.holds == 0


@pytest.fixture(scope="module")
def circles() -> dict[float, RunResult]:
    return {speed: _circle_run(speed) for speed in (0.1, 0.2, 0.4)}


@pytest.mark.parametrize(("speed", "rms_mm"), [(0.1, 1.0), (0.2, 4.0), (0.4, 15.0)])
def test_the_circle_is_tracked_within_its_bound_and_keeps_every_limit(
    circles: dict[float, RunResult], speed: float, rms_mm: float
) -> None:
    result = circles[speed]
    s = result.summary
    assert s.tracking_rms_m is not None and s.tracking_rms_m <= rms_mm * 1e-3
    assert s.tracking_max_m >= s.tracking_p95_m >= 0.0 and s.tracking_max_m <= 3 * rms_mm * 1e-3
    assert s.time_scale_min == 1.0 and s.time_delay_s == 0.0  # slow enough: never slowed
    _assert_limits_kept(result)
    # The figures are the record's: the RMS of the errors from 0.5 s to the trajectory's end.
    rec = result.record
    window = rec.goal_moving & (rec.t >= result.config.track_from_s)
    assert s.tracking_ticks == int(window.sum())
    np.testing.assert_allclose(s.tracking_rms_m, np.sqrt(np.mean(rec.error[window] ** 2)), rtol=1e-12)


def test_at_a_tenth_of_a_metre_a_second_the_tip_never_leaves_the_tube(circles: dict[float, RunResult]) -> None:
    s = circles[0.1].summary
    assert s.tracking_outside_ticks == 0
    assert s.max_error_after_capture_m <= CAPTURE_RADIUS_M
    assert s.fixture_slack_ticks == 0


def test_the_goal_moves_on_the_circle_and_the_record_keeps_it(circles: dict[float, RunResult]) -> None:
    result = circles[0.1]
    rec = result.record
    np.testing.assert_allclose(np.linalg.norm(rec.goal_pos - (0.5, 0.0, 0.5), axis=1), 0.1, atol=1e-12)
    np.testing.assert_allclose(rec.error, np.linalg.norm(rec.tip - rec.goal_pos, axis=1), atol=1e-15)
    speeds = np.linalg.norm(rec.goal_vel, axis=1)
    assert speeds.max() == pytest.approx(0.1, rel=1e-9)
    # The goal moves from the first tick to the trajectory's end, then rests, and the run converges on it.
    assert rec.goal_moving[0] and not rec.goal_moving[-1]
    end = int(np.argmin(rec.goal_moving))
    assert rec.t[end] == pytest.approx(result.config.trajectory.trajectory().duration_s, abs=2.5 / 500)
    assert result.summary.status == "converged" and result.summary.recoveries == 0
    # The tip leads nothing and trails little: the lag is a millisecond or two, not the 0.4 s of no feedforward.
    assert abs(result.summary.tracking_lag_s) < 0.01


@pytest.mark.parametrize("rate_hz", [200, 1000])
def test_the_circle_at_other_rates_stays_within_one_and_a_half_millimetres(rate_hz: int) -> None:
    result = _circle_run(0.1, rate_hz)
    assert result.summary.tracking_rms_m <= 1.5e-3
    _assert_limits_kept(result)


def test_a_circle_too_fast_for_the_joints_is_slowed_keeps_every_limit_and_stays_near_its_slowed_goal() -> None:
    result = _circle_run(2.0)
    s = result.summary
    assert s.time_scale_min < 1.0 and s.time_delay_s > 0.0
    assert s.tracking_rms_m <= 3e-3
    assert s.min_limit_margin_rad >= 0.0 and s.max_speed_ratio <= 1.0 + SPEED_TOLERANCE
    # The goal the tip followed is the slowed one: slower than the path's 2 m/s.
    assert np.linalg.norm(result.record.goal_vel, axis=1).max() < 2.0


def test_a_run_starting_on_the_path_waits_for_its_end_and_a_pause_does_not_end_it() -> None:
    """Waypoints with a 2 s pause in the middle: the run does not converge at tick 0 nor in the pause."""
    times = [0.0, 1.0, 3.0, 4.0]
    points = [[0.5, 0.0, 0.5], [0.5, 0.08, 0.5], [0.5, 0.08, 0.5], [0.5, 0.08, 0.58]]
    spec = TrajectorySpec.from_waypoints(times, points)
    result = simulate(start_on_trajectory(RunConfig(trajectory=spec)))
    s, rec = result.summary, result.record
    assert rec.error[0] < 1e-4  # on the path, at rest: converged by the fixed-goal rule at tick 0
    assert s.sim_time_s >= 4.0 and s.status == "converged"
    assert s.recoveries == 0
    pause = (rec.t > 1.2) & (rec.t < 2.8)
    assert rec.goal_moving[pause].all() and np.all(np.linalg.norm(rec.goal_vel[pause], axis=1) < 1e-12)
    _assert_limits_kept(result)


def test_waypoints_with_irregular_times_from_a_file_are_followed_within_two_millimetres() -> None:
    spec = TrajectorySpec.from_file(ROOT / "examples" / "waypoints.csv")
    assert len(set(np.round(np.diff(spec.times), 3))) == len(spec.times) - 1  # every interval different
    result = simulate(start_on_trajectory(RunConfig(trajectory=spec)))
    rec, s = result.record, result.summary
    moving = rec.goal_moving
    length = np.sum(np.linalg.norm(np.diff(rec.goal_pos[moving], axis=0), axis=1))
    mean_speed = length / (rec.t[moving][-1] - rec.t[moving][0])
    assert 0.09 <= mean_speed <= 0.11
    assert s.tracking_rms_m <= 2e-3 and s.recoveries == 0
    _assert_limits_kept(result)


def test_a_fixed_goal_has_no_tracking_keys_and_its_goal_rows_are_the_goal() -> None:
    result = simulate(RunConfig(goal=(-0.5, 0.0, 0.1), max_time_s=1.0))
    assert not set(TRACKING_KEYS) & set(result.summary.to_dict())
    rec = result.record
    np.testing.assert_array_equal(rec.goal_pos, np.tile(rec.goal, (rec.ticks, 1)))
    np.testing.assert_array_equal(rec.goal_vel, 0.0)
    assert not rec.goal_moving.any()


def test_a_goal_that_moves_keeps_the_capture_and_a_jump_resets_it() -> None:
    result = _circle_run(0.1, max_time_s=0.5)
    assert result.summary.tracking_outside_ticks == 0
    config = start_on_trajectory(
        RunConfig(trajectory=TrajectorySpec.named("circle", speed=0.05, ramp_s=0.0), max_time_s=0.2)
    )
    loop = ClosedLoop(config, load_model(), stop=False, ticks=300)
    loop.run()
    controller = loop.controller
    assert controller.problem.captured  # captured at the start and kept while the goal moved along
    step = np.array([0.0, 0.0, 0.9 * CAPTURE_RADIUS_M])
    controller.follow(controller.goal + step, np.zeros(3), np.zeros(3))
    assert controller.problem.captured
    controller.follow(controller.goal + 2 * step, np.zeros(3), np.zeros(3))
    assert not controller.problem.captured


def test_a_stepped_goal_after_capture_reports_the_error_after_its_own_capture() -> None:
    """max_error_after_capture_m means what it says: a jump starts the capture afresh."""
    config = RunConfig(goal=(-0.5, 0.0, 0.1), max_time_s=8.0)
    goals = iter([(-0.45, 0.05, 0.15)])
    source = SteppedGoal(config.goal, lambda: next(goals), period_ticks=2000)
    arm = load_model()
    loop = ClosedLoop(config, arm, source, stop=False, ticks=4000)
    recorder = Recorder(1, loop.max_ticks, arm.nq, arm.qdot_max * config.dt, arm.q_lower, arm.q_upper)
    loop.observers = (recorder,)
    loop.run()
    rec = recorder.record(**_state(loop, arm))
    summary = recorder.summary.summary("time_limit", 8.0, loop.error, rec.tool_axis[-1], rec.goal, 0.0, 500)
    jump = 2000
    second = rec.error[jump:]
    captured = jump + int(np.argmax(second <= CAPTURE_RADIUS_M))
    expected = max(rec.error[int(np.argmax(rec.error <= CAPTURE_RADIUS_M)) : jump].max(), rec.error[captured:].max())
    assert summary.max_error_after_capture_m == pytest.approx(max(expected, loop.error))
    assert summary.max_error_after_capture_m < CAPTURE_RADIUS_M < rec.error[jump]


def _state(loop: ClosedLoop, arm: object) -> dict[str, object]:
    return {
        "q_cmd0": loop.q_cmd0,
        "final_t": float(loop.data.time),
        "final_q": loop.meas.q.copy(),
        "final_tip": loop.true_tip.copy(),
        "final_tool_axis": loop.meas.tool_axis.copy(),
        "goal": loop.controller.goal.copy(),
        "q_lower": arm.q_lower,  # type: ignore[attr-defined]
        "q_upper": arm.q_upper,  # type: ignore[attr-defined]
        "step_max": arm.qdot_max * loop.dt,  # type: ignore[attr-defined]
    }


class _DragMarker:
    """Moves the goal marker along a line at a constant speed for a while, as a viewer's drag would."""

    def __init__(self, mocap_id: int, velocity: np.ndarray, until_s: float) -> None:
        self.mocap_id, self.velocity, self.until_s = mocap_id, velocity, until_s

    def start(self, loop: ClosedLoop) -> None:
        pass

    def tick(self, loop: ClosedLoop, k: int, solution: object) -> None:
        if loop.data.time < self.until_s:
            loop.data.mocap_pos[self.mocap_id] += self.velocity * loop.dt

    def finish(self, loop: ClosedLoop) -> None:
        pass


def test_a_dragged_mocap_goal_is_followed_and_rests_where_the_marker_stops() -> None:
    """The viewer's drag, as an observer moving the goal marker: followed at its speed, no recovery, then at rest."""
    arm = load_model()
    config = start_on_trajectory(
        RunConfig(trajectory=TrajectorySpec.from_waypoints([0, 1], [(0.5, 0.0, 0.5), (0.5, 0.0, 0.5)]))
    )
    config = dataclasses.replace(config, trajectory=None, goal=(0.5, 0.0, 0.5))
    body = int(np.flatnonzero(arm.model.body_mocapid == arm.goal_mocap_id)[0])
    name = mujoco.mj_id2name(arm.model, mujoco.mjtObj.mjOBJ_BODY, body)
    source = MocapGoal(name)
    loop = ClosedLoop(config, arm, source, stop=False, ticks=1500)  # a live run goes on: 3 s of it
    recorder = Recorder(1, loop.max_ticks, arm.nq, arm.qdot_max * config.dt, arm.q_lower, arm.q_upper)
    drag = _DragMarker(arm.goal_mocap_id, np.array([0.0, 0.05, 0.0]), until_s=2.0)
    loop.observers = (drag, recorder)
    loop.run()
    rec = recorder.record(**_state(loop, arm))
    assert loop.rules.recoveries == 0 and source.jumps == 0
    np.testing.assert_allclose(loop.controller.goal, (0.5, 0.1, 0.5), atol=1e-3)  # 2 s at 5 cm/s
    following = (rec.t > 1.0) & (rec.t < 2.0)
    assert rec.goal_moving[following].all() and not rec.goal_moving[-1] and not loop.rules.following
    np.testing.assert_allclose(rec.goal_vel[following], [[0.0, 0.05, 0.0]] * int(following.sum()), atol=1e-3)
    assert np.sqrt(np.mean(rec.error[following] ** 2)) < 1e-3
    assert rec.error[-1] < 0.5e-3 and np.all(rec.goal_vel[rec.t > 2.3] == 0.0)  # settling at the loop's gain


def _smooth_trajectory(arm_profile: Path, seed: int, speed: float) -> RunConfig:
    """A random smooth loop around the arm's start tip, its largest speed ``speed``, at rest at both ends."""
    spec = load_profile(arm_profile)
    base = RunConfig(goal=(0.0, 0.0, 0.5), arm=spec)
    arm = base.load_arm()
    data = mujoco.MjData(arm.model)
    data.qpos[arm.qpos_adr] = base.q0
    mujoco.mj_forward(arm.model, data)
    centre = data.site_xpos[arm.tip_site_id].copy()
    rng = np.random.default_rng(seed)
    amplitude = rng.uniform(0.01, 0.04, size=3)
    omega = rng.uniform(0.5, 2.0, size=3)
    times = np.linspace(0.0, 4.0, 41)
    window = np.sin(np.pi * times / times[-1]) ** 2  # from rest, back to rest
    offsets = window[:, None] * amplitude * np.sin(omega * times[:, None])
    peak = np.max(np.linalg.norm(np.gradient(offsets, times, axis=0), axis=1))
    points = centre + offsets * (speed / peak)
    return start_on_trajectory(
        dataclasses.replace(base, goal=None, trajectory=TrajectorySpec.from_waypoints(times, points), max_time_s=1.0)
    )


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True)
@given(
    arm=st.sampled_from(ARM_PROFILES),
    seed=st.integers(0, 10_000),
    speed=st.sampled_from([0.03, 0.05, 0.1, 0.2]),
)
def test_random_smooth_trajectories_keep_every_limit_and_slow_ones_never_leave_the_tube(
    arm: Path, seed: int, speed: float
) -> None:
    result = simulate(_smooth_trajectory(arm, seed, speed))
    s = result.summary
    assert s.min_limit_margin_rad >= 0.0 and s.max_speed_ratio <= 1.0 + SPEED_TOLERANCE
    assert s.tracking_ticks and s.tracking_ticks > 0
    if speed <= 0.05:
        assert s.tracking_outside_ticks == 0, (arm.stem, seed, speed, s.tracking_max_m)


def test_a_goal_driven_into_the_floor_lets_the_tube_lapse_instead_of_freezing_the_arm() -> None:
    """The tip held in the tube cannot follow the goal below the floor: the tube lapses, the floor row keeps
    the tip at the safety distance, and nearly every tick is commanded (before the lapse: every one held)."""
    spec = TrajectorySpec.named("line", center=(0.5, 0.0, 0.15), size=0.25, axis=(0, 0, -1), speed=0.5, ramp_s=0.1)
    result = simulate(start_on_trajectory(RunConfig(trajectory=spec, max_time_s=2.0)))
    s = result.summary
    assert s.holds <= 0.01 * s.ticks
    assert s.min_distance_floor_m >= 0.0099  # d_s = 10 mm, to the rows' rounding
    assert s.min_limit_margin_rad >= 0.0 and s.max_speed_ratio <= 1.0 + SPEED_TOLERANCE
    assert result.record.tip[-1, 2] < 0.15  # the tip went down with the goal as far as the floor let it


def test_a_goal_given_with_a_trajectory_must_be_its_first_point() -> None:
    spec = TrajectorySpec.named("circle")
    with pytest.raises(InvalidInputError, match="goal"):
        RunConfig(goal=(0.3, -0.3, 0.7), trajectory=spec)
    assert RunConfig(goal=(0.5, 0.1, 0.5), trajectory=spec).goal == RunConfig(trajectory=spec).goal


def test_a_slowed_trajectory_runs_to_its_real_end_and_then_its_time_limit() -> None:
    spec = TrajectorySpec.named("circle", size=0.15, speed=1.5)
    result = simulate(start_on_trajectory(RunConfig(trajectory=spec, max_time_s=0.5)))
    s = result.summary
    assert s.time_delay_s > 0.5  # slowed well past its own 1.13 s
    end = spec.trajectory().duration_s + s.time_delay_s
    assert not result.record.goal_moving[-1]  # the goal reached its end
    assert s.sim_time_s == pytest.approx(end + 0.5, abs=0.01)
