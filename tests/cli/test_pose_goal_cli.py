"""Pose goals on the command line: --goal-quat, --goal-axis and --orientation-tolerance reach the run's config
(run, view, serve), the table shows the orientation, and a position run prints as it always has."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from iiwa_mj.cli import view
from iiwa_mj.cli.main import build_parser, main
from iiwa_mj.cli.run import orientation_rows
from iiwa_mj.control.orientation import DEFAULT_ORIENTATION_TOLERANCE_DEG, OrientationGoal

RUN = ["run", "--goal", "0.3", "0.5", "0.7", "--max-time", "0.05"]
"""A run of 25 ticks: enough for the options to reach the config and the summary."""

POSITION_ROWS = [
    "status",
    "ticks",
    "simulated time",
    "final error",
    "worst error after 3 mm",
    "tool-axis tilt",
    "min joint-limit margin",
    "max |dq|/(qdot_max dt)",
    "held ticks",
    "fixture",
    "fixture gave way",
    "mean OSQP iterations",
    "nearest pairs",
    "distance rows",
    "start clearance",
    "recoveries",
]
"""The rows of a position run's table (the built-in arm, collision rows on), in their order (the last two
since issue 23: the start's nearest pair, and the recoveries with their certified lines and plans)."""


def _table(out: str) -> dict[str, str]:
    """A summary table's rows: name -> value (the name ends where two spaces start the value)."""
    rows = {}
    for line in out.splitlines():
        name, _, value = line.partition("  ")
        rows[name.strip()] = value.strip()
    return rows


def test_run_saves_the_goal_quaternion_normalised_with_its_tolerance(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`run --goal-quat 0 2 0 0 --orientation-tolerance 0.5` saves goal_quat [0, 1, 0, 0], no axis, 0.5 deg."""
    out = tmp_path / "run"
    assert main([*RUN, "--goal-quat", "0", "2", "0", "0", "--orientation-tolerance", "0.5", "--out", str(out)]) == 0
    config = json.loads((out / "summary.json").read_text())["config"]
    assert config["goal_quat"] == [0.0, 1.0, 0.0, 0.0]
    assert config["goal_axis"] is None
    assert config["orientation_tolerance_deg"] == 0.5
    capsys.readouterr()


def test_run_saves_the_goal_axis_normalised_with_the_default_tolerance(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`run --goal-axis 0 -3 4` saves goal_axis [0, -0.6, 0.8], no quaternion, the default 0.1 deg tolerance."""
    out = tmp_path / "run"
    assert main([*RUN, "--goal-axis", "0", "-3", "4", "--out", str(out)]) == 0
    config = json.loads((out / "summary.json").read_text())["config"]
    assert config["goal_axis"] == pytest.approx([0.0, -0.6, 0.8], abs=1e-15)
    assert config["goal_quat"] is None
    assert config["orientation_tolerance_deg"] == DEFAULT_ORIENTATION_TOLERANCE_DEG
    capsys.readouterr()


def test_a_position_run_saves_no_orientation_keys(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Without --goal-quat or --goal-axis the saved config has none of the orientation keys (a position goal)."""
    out = tmp_path / "run"
    assert main([*RUN, "--out", str(out)]) == 0
    config = json.loads((out / "summary.json").read_text())["config"]
    assert not {"goal_quat", "goal_axis", "orientation_tolerance_deg"} & config.keys()
    capsys.readouterr()


def test_a_position_runs_table_has_the_rows_it_always_had(capsys: pytest.CaptureFixture[str]) -> None:
    """A position run's table: the same rows in the same order, aligned as before (names padded to 22)."""
    assert main(RUN) == 0
    out = capsys.readouterr().out
    assert list(_table(out)) == POSITION_ROWS
    assert out.splitlines()[0] == f"{'status':<22}  time_limit"
    assert "orientation" not in out and "angle" not in out


def test_the_table_shows_the_pose_goal_and_the_summarys_orientation_figures(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """With --goal-quat the table adds the goal and tolerance, and the final and worst orientation errors that
    `--json` gives, after the position's rows; the rest as a position run's."""
    args = [*RUN, "--goal-quat", "0", "1", "0", "0"]
    assert main([*args, "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert main(args) == 0
    rows = _table(capsys.readouterr().out)
    names = list(rows)
    assert names[5:8] == ["orientation goal", "final angle error", "worst angle after capture"]
    expected = [("worst error after capture" if name == "worst error after 3 mm" else name) for name in POSITION_ROWS]
    assert names[:5] + names[8:] == expected  # the tip's after-capture row counts from the pose's capture
    assert rows["orientation goal"] == "pose, quaternion (w x y z) 0 1 0 0; tolerance 0.1 deg"
    assert rows["final angle error"] == f"{summary['final_orientation_error_deg']:.4f} deg"
    worst = summary["max_orientation_error_after_capture_deg"]
    assert rows["worst angle after capture"] == ("- deg" if worst is None else f"{worst:.4f} deg")


def test_orientation_rows_show_an_axis_goal_and_only_the_figures_the_summary_has() -> None:
    """An axis goal's row names the axis and 'roll free'; a figure the summary lacks has no row, a None a dash."""
    goal = OrientationGoal.tool_axis((0.0, 0.0, -2.0))
    assert orientation_rows({}, goal, 0.25) == [("orientation goal", "tool axis 0 0 -1, roll free; tolerance 0.25 deg")]
    rows = orientation_rows(
        {"final_orientation_error_deg": 0.012345, "max_orientation_error_after_capture_deg": None}, goal, 0.1
    )
    assert rows[1:] == [("final angle error", "0.0123 deg"), ("worst angle after capture", "- deg")]
    assert orientation_rows({"final_orientation_error_deg": 1.0}, None, 0.1) == []


def test_view_takes_the_orientation_options_into_its_config() -> None:
    """`view --goal-quat` and `--orientation-tolerance` reach the viewer's RunConfig, normalised (no window opened)."""
    args = build_parser().parse_args(["view", "--goal", "0.3", "0.5", "0.7", "--goal-quat", "1", "1", "0", "0"])
    config = view.config_from_args(args)
    half = math.sqrt(0.5)
    assert config.goal_quat == pytest.approx((half, half, 0.0, 0.0), abs=1e-15)
    assert config.goal_axis is None
    args = build_parser().parse_args(["view", "--goal-axis", "0", "0", "-1", "--orientation-tolerance", "2"])
    config = view.config_from_args(args)
    assert config.goal_axis == (0.0, 0.0, -1.0)
    assert config.orientation_tolerance_deg == 2.0


@pytest.mark.parametrize("command", ["view", "serve"])
@pytest.mark.parametrize(
    ("flags", "says"),
    [
        (["--goal-quat", "0", "0", "0", "0"], "iiwa-mj: error: --goal-quat: [0.0, 0.0, 0.0, 0.0] is zero"),
        (["--goal-axis", "0", "nan", "1"], "iiwa-mj: error: --goal-axis: [0.0, nan, 1.0] holds a NaN"),
        (["--goal-axis", "0", "0", "1", "--orientation-tolerance", "11"], "--orientation-tolerance: 11 is out of"),
        (["--goal-quat", "1", "0", "0", "0", "--goal-axis", "0", "0", "1"], "argument --goal-axis: not allowed"),
        (["--goal-quat", "1", "0"], "argument --goal-quat: expected 4 arguments"),
    ],
)
def test_view_and_serve_refuse_a_bad_orientation_with_one_line(
    command: str, flags: list[str], says: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """`view` and `serve` check the orientation as `run` does, before any window or loop: exit 2, one line."""
    assert main([command, *flags]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and says in lines[0], lines
