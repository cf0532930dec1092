"""Trajectories known ahead and the position-only filter: their velocity and acceleration are the derivatives of
their position, they are C2 where they say so, they start and end at rest, and bad waypoints are refused."""

from __future__ import annotations

import math

import numpy as np
import pytest

from iiwa_mj.errors import InvalidInputError
from iiwa_mj.sim.goals import MotionFilter, TrajectoryGoal
from iiwa_mj.sim.trajectory import PATH_NAMES, NamedPath, TrajectorySpec, read_waypoints_csv, waypoint_trajectory

WAYPOINT_T = [0.0, 0.9, 1.5, 2.7, 3.0]
WAYPOINTS = [[0.5, 0.0, 0.5], [0.5, 0.06, 0.52], [0.5, 0.1, 0.6], [0.5, 0.0, 0.66], [0.5, -0.02, 0.6]]


def _samples(trajectory: object, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    p, v, a = np.zeros(3), np.zeros(3), np.zeros(3)
    rows = []
    for s in times:
        trajectory.sample(float(s), p, v, a)  # type: ignore[attr-defined]
        rows.append(np.concatenate([p, v, a]))
    table = np.array(rows)
    return table[:, 0:3], table[:, 3:6], table[:, 6:9]


def _assert_derivatives(trajectory: object, duration: float) -> None:
    """v and a are the central differences of p and v, to the differences' own error."""
    h = 1e-5
    for s in np.linspace(0.01, duration - 0.01, 97):
        (p0, p1, p2), (v0, v1, v2), (_, a1, _) = _samples(trajectory, np.array([s - h, s, s + h]))
        np.testing.assert_allclose((p2 - p0) / (2 * h), v1, atol=1e-6)
        np.testing.assert_allclose((v2 - v0) / (2 * h), a1, atol=1e-4)


@pytest.mark.parametrize("name", PATH_NAMES)
def test_named_paths_velocity_and_acceleration_are_the_derivatives_and_they_start_and_end_at_rest(name: str) -> None:
    path = NamedPath(name, size=0.1, speed=0.2)
    _assert_derivatives(path, path.duration_s)
    p, v, a = _samples(path, np.array([-1.0, 0.0, path.duration_s, path.duration_s + 1.0]))
    np.testing.assert_array_equal(v, 0.0)
    np.testing.assert_array_equal(a, 0.0)
    np.testing.assert_allclose(p[0], path.start)
    # The length run equals the path's length, and the speed between the ramps is the speed asked for (the mean,
    # over a lap, for the figure-eight).
    times = np.linspace(0.0, path.duration_s, 20001)
    points, velocities, _ = _samples(path, times)
    np.testing.assert_allclose(np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1)), path.length_m, rtol=1e-4)
    cruise = (times > path.ramp_s) & (times < path.duration_s - path.ramp_s)
    speeds = np.linalg.norm(velocities[cruise], axis=1)
    if name == "eight":  # the mean speed: the length run in the time between the two half ramps
        assert path.duration_s - path.ramp_s == pytest.approx(path.length_m / 0.2)
        assert speeds.min() < 0.2 < speeds.max()
    else:
        np.testing.assert_allclose(speeds, 0.2, rtol=1e-9)


def test_the_circle_is_a_circle_in_its_plane_through_its_first_point() -> None:
    path = NamedPath("circle", center=(0.5, 0.0, 0.5), size=0.1, normal=(1.0, 0.0, 0.0), laps=2)
    points, _, _ = _samples(path, np.linspace(0.0, path.duration_s, 2001))
    np.testing.assert_allclose(np.linalg.norm(points - path.center, axis=1), 0.1, atol=1e-12)
    np.testing.assert_allclose(points[:, 0], 0.5, atol=1e-12)
    np.testing.assert_allclose(path.start, (0.5, 0.1, 0.5), atol=1e-12)  # c + size (z x n)
    assert path.length_m == pytest.approx(2 * 2 * math.pi * 0.1)


@pytest.mark.parametrize("with_velocities", [False, True])
def test_waypoints_pass_through_their_points_and_are_c2(with_velocities: bool) -> None:
    velocities = [[0, 0, 0], [0, 0.1, 0.05], [0, 0.05, 0.1], [0, -0.1, 0.0], [0, 0, 0]] if with_velocities else None
    trajectory = waypoint_trajectory(WAYPOINT_T, WAYPOINTS, velocities)
    p, v, a = _samples(trajectory, np.array(WAYPOINT_T))
    np.testing.assert_allclose(p, WAYPOINTS, atol=1e-12)
    if velocities is not None:
        np.testing.assert_allclose(v, velocities, atol=1e-12)
    _assert_derivatives(trajectory, WAYPOINT_T[-1])
    # Continuous position, velocity and acceleration across each waypoint, and at rest (a = 0) at both ends.
    for t in [*WAYPOINT_T[1:-1]]:
        before, after = _samples(trajectory, np.array([t - 1e-9])), _samples(trajectory, np.array([t + 1e-9]))
        for x, y in zip(before, after, strict=True):
            np.testing.assert_allclose(x, y, atol=1e-6)
    _, v_end, a_end = _samples(trajectory, np.array([1e-9, WAYPOINT_T[-1] - 1e-9]))
    np.testing.assert_allclose(a_end, 0.0, atol=1e-6)
    np.testing.assert_allclose(v_end, 0.0, atol=1e-6)


def test_waypoints_after_zero_wait_at_the_first_point() -> None:
    trajectory = waypoint_trajectory([1.0, 2.0], [[0.5, 0.0, 0.5], [0.5, 0.1, 0.5]])
    p, v, _ = _samples(trajectory, np.array([0.0, 0.5, 1.0]))
    np.testing.assert_allclose(p, [[0.5, 0.0, 0.5]] * 3, atol=1e-12)
    np.testing.assert_allclose(v, 0.0, atol=1e-12)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("t,x,y,z\n0,0.5,0,0.5\n1,0.5,0.1,0.5\n0.5,0.5,0,0.6\n", "line 4, column t: 0.5 s after 1 s"),
        ("t,x,y,z\n0,0.5,0,0.5\n1,0.5,nan,0.5\n", "line 3, column y: 'nan'"),
        ("t,x,y\n0,0.5,0\n1,0.5,0.1\n", "line 1: no column z"),
        ("t,x,y,z\n0,0.5,0,0.5\n", "1 waypoint row; accepted: at least 2"),
        ("t,x,y,z,vx\n0,0.5,0,0.5,0\n1,0.5,0.1,0.5,0\n", "no column vy, vz"),
        ("t,x,y,z\n0,0.5,0,0.5\n1,0.5\n", "line 3, column y: ''"),
        ("", "empty"),
    ],
)
def test_bad_waypoint_files_are_refused_naming_the_line_and_the_column(tmp_path, text: str, message: str) -> None:
    path = tmp_path / "w.csv"
    path.write_text(text)
    with pytest.raises(InvalidInputError, match="waypoints") as err:
        read_waypoints_csv(path)
    assert message in str(err.value) and str(path) in str(err.value)


def test_a_waypoint_file_reads_back_as_its_rows_and_its_lines(tmp_path) -> None:
    path = tmp_path / "w.csv"
    path.write_text("t, x, y, z, vx, vy, vz\n0,0.5,0,0.5,0,0,0\n\n1.5,0.5,0.1,0.5,0,0.1,0\n")
    times, points, velocities, lines = read_waypoints_csv(path, with_lines=True)
    np.testing.assert_array_equal(times, [0.0, 1.5])
    np.testing.assert_array_equal(points, [[0.5, 0, 0.5], [0.5, 0.1, 0.5]])
    np.testing.assert_array_equal(velocities, [[0, 0, 0], [0, 0.1, 0]])
    assert lines == (2, 4)
    spec = TrajectorySpec.from_file(path)
    assert TrajectorySpec.from_dict(spec.to_dict()) == spec


def test_named_path_inputs_are_checked_by_name() -> None:
    for kwargs, field in [
        ({"speed": 0.0}, "path_speed"),
        ({"size": -1.0}, "path_size"),
        ({"normal": (0.0, 0.0, 0.0)}, "path_normal"),
        ({"laps": 0}, "path_laps"),
        ({"ramp_s": float("nan")}, "path_ramp"),
    ]:
        with pytest.raises(InvalidInputError, match=field):
            NamedPath("circle", **kwargs)
    with pytest.raises(InvalidInputError, match="path_laps"):
        NamedPath("line", laps=2)
    with pytest.raises(InvalidInputError, match="accepted: circle, line, eight"):
        NamedPath("square")


def test_a_slowed_clock_scales_velocity_and_acceleration_and_counts_its_delay() -> None:
    goal = TrajectoryGoal(NamedPath("circle", speed=0.1, ramp_s=0.0))
    dt = 0.002
    goal.update(0, 0.0)
    goal.set_scale(0.5)
    for k in range(1, 101):
        goal.update(k, k * dt)
        goal.set_scale(0.5)
    assert goal.clock_s == pytest.approx(0.5 * 100 * dt)
    assert goal.delay_s == pytest.approx(0.5 * 100 * dt)
    np.testing.assert_allclose(goal.velocity, 0.5 * goal.nominal_velocity)
    np.testing.assert_allclose(goal.acceleration, 0.25 * goal.nominal_acceleration)
    assert np.linalg.norm(goal.velocity) == pytest.approx(0.05)
    assert goal.scale_min == 0.5 and not goal.settled


def test_the_motion_filter_follows_a_constant_acceleration_and_a_step_as_its_poles_say() -> None:
    dt, w = 0.002, 20.0
    a0, v0, p0 = np.array([0.2, -0.1, 0.05]), np.array([0.1, 0.0, -0.2]), np.array([0.5, 0.0, 0.5])
    flt = MotionFilter(p0, bandwidth=w)
    for k in range(1, 1001):  # 2 s: 40 time constants
        t = k * dt
        flt.step(p0 + v0 * t + 0.5 * a0 * t * t, dt)
    t = 1000 * dt
    # No error but the Euler steps' own, a fraction of a tick's change of each (|a| dt = 0.45 mm/s).
    np.testing.assert_allclose(flt.acceleration, a0, atol=1e-6)
    np.testing.assert_allclose(flt.velocity, v0 + a0 * t, atol=2.0 * np.max(np.abs(a0)) * dt)
    np.testing.assert_allclose(flt.position, p0 + v0 * t + 0.5 * a0 * t * t, atol=1e-6)
    # A step: the error is (1 - 2wt + (wt)^2 / 2) e^-wt, the continuous filter's, to the Euler steps' error.
    step = MotionFilter(np.zeros(3), bandwidth=w)
    errors = []
    for _ in range(500):
        step.step(np.array([0.01, 0.0, 0.0]), dt)
        errors.append(0.01 - step.position[0])
    wt = w * dt * np.arange(1, 501)
    np.testing.assert_allclose(errors, 0.01 * (1 - 2 * wt + wt * wt / 2) * np.exp(-wt), atol=0.01 * 0.05)
    assert abs(errors[-1]) < 1e-6


def test_trajectory_dicts_and_arrays_of_the_wrong_kind_are_refused_by_name() -> None:
    for data in (
        {"kind": "waypoints", "times": "abc", "points": [[0.5, 0, 0.5], [0.5, 0.1, 0.5]]},
        {"kind": "waypoints", "times": [0, 1], "points": [[0.5, None, 0.5], [0.5, 0.1, 0.5]]},
        {"kind": "waypoints", "times": [0, 1], "points": [[0.5, 0, 0.5], [0.5, 0.1, 0.5]], "velocities": "fast"},
    ):
        with pytest.raises(InvalidInputError, match="waypoints"):
            TrajectorySpec.from_dict(data)
    with pytest.raises(InvalidInputError, match=r"unknown keys \['radius'\]"):
        TrajectorySpec.from_dict({"kind": "circle", "radius": 0.2})
    with pytest.raises(InvalidInputError, match="file 5"):
        TrajectorySpec.from_dict({"kind": "waypoints", "file": 5, "times": [0, 1], "points": [[0, 0, 1]] * 2})
    with pytest.raises(InvalidInputError, match="at least 1e-06 s apart"):
        waypoint_trajectory([0.0, 1e-300, 1.0], [[0.5, 0, 0.5], [0.5, 0.1, 0.5], [0.5, 0, 0.6]])
