"""The path table: ours and mink on the same path through the same servos, measured alike (no time is asserted)."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.bench import paths
from iiwa_mj.bench.peer_mink import INSTALL_HINT, LIMIT_TOLERANCE_RAD, MinkPeer
from iiwa_mj.bench.report import path_lines
from iiwa_mj.cli.main import main
from iiwa_mj.errors import InvalidInputError, SolverError
from iiwa_mj.sim.config import RunConfig
from iiwa_mj.sim.simulate import RunResult, simulate

pytestmark = pytest.mark.filterwarnings("ignore:Converted matrix")


@pytest.fixture(scope="module")
def mink_installed() -> None:
    pytest.importorskip("mink", reason=f"mink is not installed ({INSTALL_HINT})")
    qpsolvers = pytest.importorskip("qpsolvers", reason=f"qpsolvers is not installed ({INSTALL_HINT})")
    if paths.PATH_PEER_SOLVER not in qpsolvers.available_solvers:
        pytest.skip(f"qpsolvers has no {paths.PATH_PEER_SOLVER} backend ({INSTALL_HINT})")


@pytest.fixture(scope="module")
def circle(arm: ArmModel) -> RunConfig:
    """The circle at 0.1 m/s, the tip starting on it."""
    return paths.path_config(arm, "circle", 0.1)


@pytest.fixture(scope="module")
def ours(arm: ArmModel, circle: RunConfig) -> RunResult:
    return simulate(circle, arm)


@pytest.fixture(scope="module")
def mink_run(arm: ArmModel, circle: RunConfig, mink_installed: None) -> paths.ServoRun:
    return paths.mink_on_path(circle, arm)


def test_path_errors_are_the_rms_p95_max_and_lag_over_the_window() -> None:
    """Only ticks with the goal moving from track_from_s on count; RMS, p95, max and lag are those of a hand sum."""
    t = np.array([0.0, 0.25, 0.5, 0.75, 1.0, 1.25])
    moving = np.array([True, True, True, True, True, False])
    goal_pos = np.zeros((6, 3))
    goal_vel = np.tile([1.0, 0.0, 0.0], (6, 1))
    tip = np.array([[50.0, 0, 0], [-9.0, 0, 0], [-3.0, 0, 0], [-4.0, 0, 0], [0, 12.0, 0], [99.0, 0, 0]])
    error = np.linalg.norm(tip - goal_pos, axis=1)
    figures = paths.path_errors(t, error, moving, 0.5, tip, goal_pos, goal_vel)
    assert figures.ticks == 3
    assert figures.rms_m == pytest.approx(math.sqrt((9 + 16 + 144) / 3), rel=1e-15)
    assert figures.p95_m == pytest.approx(4 + 0.9 * 8, rel=1e-15)  # linear between the 2nd and 3rd of 3
    assert figures.max_m == 12.0
    assert figures.lag_s == pytest.approx(7 / 3, rel=1e-15)  # -((-3) + (-4) + 0) / 3
    empty = paths.path_errors(t, error, np.zeros(6, dtype=bool), 0.5)
    assert empty.ticks == 0 and math.isnan(empty.rms_m)


def test_path_errors_of_our_record_are_our_summary(ours: RunResult) -> None:
    """path_errors of our run's own record gives its summary's tracking figures: mink's error is measured as ours."""
    rec, summary = ours.record, ours.summary
    assert rec is not None
    figures = paths.path_errors(rec.t, rec.error, rec.goal_moving, 0.5, rec.tip, rec.goal_pos, rec.goal_vel)
    assert figures.ticks == summary.tracking_ticks
    assert figures.rms_m == summary.tracking_rms_m
    assert figures.p95_m == summary.tracking_p95_m
    assert figures.max_m == summary.tracking_max_m
    assert figures.lag_s == pytest.approx(summary.tracking_lag_s, rel=1e-12, abs=1e-15)


def test_a_row_holds_the_runs_own_numbers(
    arm: ArmModel, circle: RunConfig, ours: RunResult, mink_run: paths.ServoRun
) -> None:
    """Our row is simulate's summary of the same config, mink's that of mink_on_path, the ratio theirs."""
    row = paths.path_row(circle, arm, peer=True)
    summary = ours.summary
    assert row["path"] == "circle" and row["speed_m_s"] == 0.1
    assert row["ours"]["rms_m"] == summary.tracking_rms_m
    assert row["ours"]["p95_m"] == summary.tracking_p95_m and row["ours"]["max_m"] == summary.tracking_max_m
    assert row["ours"]["ticks"] == summary.tracking_ticks and row["ours"]["failures"] == summary.holds
    assert row["time_scale_min"] == summary.time_scale_min
    mink = row["mink"]
    assert mink is not None
    assert mink["rms_m"] == mink_run.errors.rms_m and mink["max_m"] == mink_run.errors.max_m
    assert row["mink_over_ours"] == mink_run.errors.rms_m / summary.tracking_rms_m
    assert row["ours"]["limit_violations"] == 0 and mink["limit_violations"] == 0


def test_at_0_1_m_s_on_the_circle_ours_is_at_least_ten_times_more_accurate_than_mink(
    ours: RunResult, mink_run: paths.ServoRun
) -> None:
    """The issue's bar: over the same window, mink's RMS error through the same servos is 10 times ours or more."""
    assert ours.summary.time_scale_min == 1.0  # our clock was never slowed: both windows are the same ticks
    assert mink_run.errors.ticks == ours.summary.tracking_ticks
    assert ours.summary.tracking_rms_m is not None
    assert mink_run.errors.rms_m >= 10.0 * ours.summary.tracking_rms_m


def test_mink_starts_from_our_start_state(ours: RunResult, mink_run: paths.ServoRun, circle: RunConfig) -> None:
    """mink's first tick sees the tip ours saw, at rest on the path's first point, with the same goal."""
    rec = ours.record
    assert rec is not None
    np.testing.assert_array_equal(mink_run.tip[0], rec.tip[0])
    np.testing.assert_array_equal(mink_run.goal_pos[0], rec.goal_pos[0])
    assert mink_run.error[0] <= 1e-4  # start_on_trajectory's pose tolerance
    np.testing.assert_array_equal(mink_run.t[: len(rec.t)], rec.t[: len(mink_run.t)])
    assert np.any(mink_run.gravity_offset != 0.0)


def test_mink_keeps_every_limit_on_the_path(arm: ArmModel, mink_run: paths.ServoRun, circle: RunConfig) -> None:
    """Every command of mink's loop is within the joint range and one tick's speed limit of the last, as counted."""
    tol = LIMIT_TOLERANCE_RAD[paths.PATH_PEER_SOLVER]
    steps = np.diff(np.vstack([np.asarray(circle.q0), mink_run.q_cmd]), axis=0)
    np.testing.assert_allclose(steps, mink_run.dq, rtol=0, atol=1e-15)
    assert np.all(mink_run.q_cmd >= arm.q_lower - tol) and np.all(mink_run.q_cmd <= arm.q_upper + tol)
    assert np.all(np.abs(mink_run.dq) <= arm.qdot_max * circle.dt + tol)
    assert mink_run.limit_violations == 0 and mink_run.failures == 0


def test_limit_violations_counts_each_tick_past_a_bound() -> None:
    """A tick past a limit or qdot_max dt counts once, however many it breaks; on a bound or within tolerance, none."""
    lower, upper, step = np.array([-1.0, -1.0]), np.array([1.0, 1.0]), np.array([0.1, 0.1])
    q = np.array([[0.0, 0.0], [-1.5, 0.0], [0.0, 0.0], [1.5, 0.0], [1.0 + 1e-10, 0.0]])
    dq = np.array([[0.1, -0.1], [0.0, 0.0], [0.0, 0.2], [0.3, 0.0], [0.0, 0.0]])
    assert paths.limit_violations(q, dq, lower, upper, step, 1e-9) == 3


def test_mink_loop_reports_a_tick_it_could_not_solve_or_that_broke_a_limit(
    arm: ArmModel, mink_installed: None, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A tick mink cannot solve holds the command and is counted; a step past the speed limit is counted."""
    config = paths.path_config(arm, "circle", 0.4)
    real_tick = MinkPeer.tick
    calls = [0]

    def faulty(self: MinkPeer, q: np.ndarray, goal: np.ndarray) -> np.ndarray:
        calls[0] += 1
        if calls[0] % 100 == 0:
            raise SolverError("injected")
        step = real_tick(self, q, goal)
        return step + 2.0 * self.arm.qdot_max * self.dt if calls[0] % 100 == 50 else step

    monkeypatch.setattr(MinkPeer, "tick", faulty)
    run = paths.mink_on_path(config, arm)
    ticks = len(run.t)
    assert run.failures == ticks // 100
    held = np.arange(99, ticks, 100)
    np.testing.assert_array_equal(run.dq[held], 0.0)
    broke = np.abs(run.dq) > arm.qdot_max * config.dt + LIMIT_TOLERANCE_RAD[paths.PATH_PEER_SOLVER]
    assert run.limit_violations == int(np.count_nonzero(broke.any(axis=1))) == len(np.arange(49, ticks, 100))


def test_the_actuator_examples_law_is_minks_best_here(
    arm: ArmModel, circle: RunConfig, mink_run: paths.ServoRun
) -> None:
    """Re-syncing mink to the measured q each tick, or leaving out the gravity offset, tracks worse than the default."""
    resynced = paths.mink_on_path(circle, arm, resync=True)
    no_offset = paths.mink_on_path(circle, arm, gravity_offset=False)
    assert mink_run.errors.rms_m < no_offset.errors.rms_m < resynced.errors.rms_m
    assert resynced.limit_violations == 0 and no_offset.limit_violations == 0
    np.testing.assert_array_equal(no_offset.gravity_offset, 0.0)


def test_path_lines_print_both_sides_and_say_what_the_mink_row_is(
    arm: ArmModel, circle: RunConfig, ours: RunResult, mink_run: paths.ServoRun
) -> None:
    """With mink: its columns, the ratio and the line on its law; without it: ours alone, said so."""
    row = paths.path_row(circle, arm, peer=False)
    table = paths.PathsJson(rate_hz=500, track_from_s=0.5, collisions=True, peer=None, rows=[row])
    alone = path_lines(table)
    assert "ours alone" in alone[-1] and "mink / ours" not in alone[1]
    assert f"{1e3 * row['ours']['rms_m']:.3f}" in alone[2]
    figures = dataclasses.asdict(mink_run.errors)
    del figures["ticks"]
    mink = paths.PathFiguresJson(ticks=mink_run.errors.ticks, **figures, limit_violations=0, failures=0)
    row_mink = dict(row, mink=mink, mink_over_ours=25.0)
    both = path_lines(dict(table, peer="mink_daqp", rows=[row_mink]))  # type: ignore[arg-type]
    assert "mink / ours" in both[1] and both[2].rstrip().endswith("25.0")
    assert "best physical use" in both[-1] and "static gravity offset" in both[-1] and "leads the tip" in both[-1]


@pytest.mark.parametrize(
    ("call", "field"),
    [
        (lambda arm: paths.path_config(arm, "square", 0.1), "path"),
        (lambda arm: paths.path_config(arm, "circle", -0.1), "path_speed"),
        (lambda arm: paths.path_table(arm, speeds=()), "path"),
        (lambda arm: paths.mink_on_path(RunConfig(goal=(0.5, 0.0, 0.5)), arm), "trajectory"),
    ],
    ids=["unknown path", "negative speed", "no speed", "no trajectory"],
)
def test_bad_path_input_names_the_field(arm: ArmModel, call, field: str) -> None:
    """Each bad input is refused with InvalidInputError naming its field and what is accepted."""
    with pytest.raises(InvalidInputError) as err:
        call(arm)
    assert err.value.field == field and "accepted" in err.value.detail


def test_bench_prints_and_saves_the_path_table_unless_told_not_to(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`iiwa-mj bench` prints the table (ours alone without --peer) and saves its rows; --no-paths leaves it out."""
    out = tmp_path / "bench.json"
    assert main(["bench", "--ticks", "20", "--warmup", "2", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    saved = json.loads(out.read_text())["paths"]
    assert saved["peer"] is None and saved["rate_hz"] == 500
    assert [(r["path"], r["speed_m_s"]) for r in saved["rows"]] == [
        (p, s) for p in paths.TABLE_PATHS for s in paths.TABLE_SPEEDS_M_S
    ]
    assert all(r["mink"] is None and r["ours"]["limit_violations"] == 0 for r in saved["rows"])
    assert "path tracking at 500 Hz" in text and "ours alone" in text
    assert main(["bench", "--ticks", "20", "--warmup", "2", "--no-paths", "--json", str(out)]) == 0
    assert "paths" not in json.loads(out.read_text()) and "path tracking" not in capsys.readouterr().out
