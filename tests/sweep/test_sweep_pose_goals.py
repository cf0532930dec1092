"""Sweeps of pose goals: a goal file's orientation columns, one orientation for every goal (--goal-quat,
--goal-axis, a sweep file's goals.quat and goals.axis), the orientation columns of the table, bad input refused;
a sweep of positions keeps its ids, digest and columns."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
from pathlib import Path

import numpy as np
import pytest

from iiwa_mj.cli.main import build_parser, main
from iiwa_mj.cli.sweep import sweep_options
from iiwa_mj.control.orientation import OrientationGoal
from iiwa_mj.errors import InvalidInputError
from iiwa_mj.sweep.axes import goals_csv
from iiwa_mj.sweep.files import load_sweep_file
from iiwa_mj.sweep.journal import RESULTS_FILE
from iiwa_mj.sweep.local_engine import LocalEngine
from iiwa_mj.sweep.options import SweepOptions, build_spec
from iiwa_mj.sweep.rows import (
    ORIENTATION_COLUMNS,
    ORIENTATION_SUMMARY_KEYS,
    SUMMARY_COLUMNS,
    input_row,
    table_columns,
)
from iiwa_mj.sweep.runner import run_sweep
from iiwa_mj.sweep.trajectories import TrajectoryOptions

HALF = math.sqrt(0.5)

POSE_CSV = "x,y,z,qw,qx,qy,qz\n0.5,0.2,0.4,0,2,0,0\n-0.3,0.5,0.6,1,0,0,1\n"
"""Two goals with their full pose: a half turn about x (given at length 2), a quarter turn about z."""

AXIS_CSV = "x,y,z,ax,ay,az,label\n0.5,0.2,0.4,0,0,-1,a\n-0.3,0.5,0.6,3,0,4,b\n"
"""Two goals with their tool axis (roll free): straight down, and (0.6, 0, 0.8) given at length 5."""


def _write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.write_text(text)
    return path


def _cli(args: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = main(args)
    return status, out.getvalue(), err.getvalue()


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def test_a_goal_file_gives_each_row_its_pose_or_its_axis_normalised(tmp_path: Path) -> None:
    """qw,qx,qy,qz columns are each row's full pose, ax,ay,az its tool axis, both normalised; other columns are
    ignored and a file of positions has no orientation."""
    pose = goals_csv(_write(tmp_path, "pose.csv", POSE_CSV))
    assert pose.goals == ((0.5, 0.2, 0.4), (-0.3, 0.5, 0.6))
    assert [o.kind for o in pose.orientations] == ["pose", "pose"]
    assert pose.orientations[0].quat == (0.0, 1.0, 0.0, 0.0)
    assert pose.orientations[1].quat == pytest.approx((HALF, 0.0, 0.0, HALF), abs=1e-15)
    axis = goals_csv(_write(tmp_path, "axis.csv", AXIS_CSV))
    assert axis.orientations == (OrientationGoal("axis", None, (0.0, 0.0, -1.0)), OrientationGoal.tool_axis((3, 0, 4)))
    assert axis.orientations[1].axis == pytest.approx((0.6, 0.0, 0.8), abs=1e-15)
    assert goals_csv(_write(tmp_path, "xyz.csv", "x,y,z\n0.5,0.2,0.4\n")).orientations == ()


@pytest.mark.parametrize(
    ("text", "says"),
    [
        ("x,y,z,qw,qx,qy,qz,ax,ay,az\n0.5,0.2,0.4,1,0,0,0,0,0,1\n", "names both ['qw', 'qx', 'qy', 'qz'] and"),
        ("x,y,z,qw,qx,qy\n0.5,0.2,0.4,1,0,0\n", "names ['qw', 'qx', 'qy'] but not ['qz']"),
        ("x,y,z,ax,az\n0.5,0.2,0.4,0,1\n", "names ['ax', 'az'] but not ['ay']"),
        ("x,y,z,qx\n0.5,0.2,0.4,1\n", "names ['qx'] but not ['qw', 'qy', 'qz']"),
        ("x,y,z,qw,qx,qy,qz\n0.5,0.2,0.4,1,0,0,0\n0.5,0.2,0.4,0,0,0,0\n", "line 3: qw,qx,qy,qz = ['0', '0', '0', '0']"),
        ("x,y,z,qw,qx,qy,qz\n0.5,0.2,0.4,1,nan,0,0\n", "line 2: qw,qx,qy,qz = ['1', 'nan', '0', '0']"),
        ("x,y,z,ax,ay,az\n0.5,0.2,0.4,0,inf,1\n", "line 2: ax,ay,az = ['0', 'inf', '1']"),
        ("x,y,z,ax,ay,az\n0.5,0.2,0.4,0,,1\n", "line 2: ax,ay,az = ['0', '', '1']"),
        ("x,y,z,ax,ay,az\n0.5,0.2,0.4,0,1\n", "line 2: ax,ay,az = ['0', '1', None]"),
        ("x,y,z,ax,ay,az\n0.5,0.2,0.4,0,up,1\n", "line 2: ax,ay,az = ['0', 'up', '1']"),
    ],
    ids=["both", "three-of-four", "two-of-three", "one-of-four", "zero", "nan", "inf", "empty", "short", "text"],
)
def test_a_goal_file_with_both_orientations_a_part_of_one_or_a_bad_cell_is_refused(
    text: str, says: str, tmp_path: Path
) -> None:
    """The library names goals_csv, the file and the columns (or the line); the CLI exits 2 with that one line
    and writes nothing."""
    path = _write(tmp_path, "goals.csv", text)
    with pytest.raises(InvalidInputError) as info:
        goals_csv(path)
    assert info.value.field == "goals_csv"
    assert str(path) in info.value.detail and says in info.value.detail and "accepted:" in info.value.detail
    out = tmp_path / "never"
    status, stdout, stderr = _cli(["sweep", "--out", str(out), "--goals-csv", str(path)])
    lines = stderr.strip().splitlines()
    assert status == 2 and stdout == "" and len(lines) == 1
    assert lines[0].startswith("iiwa-mj: error: --goals-csv: ") and says in lines[0]
    assert not out.exists()


def test_each_rows_orientation_reaches_its_runs_config(tmp_path: Path) -> None:
    """Every run of a goal file's row has the row's goal_quat (or goal_axis) in its RunConfig, crossed with the
    params; the swept orientation tolerance reaches it too."""
    path = _write(tmp_path, "pose.csv", POSE_CSV)
    spec = build_spec(SweepOptions(goals_csv=path, params={"orientation_tolerance_deg": [0.1, 1.0]}))
    configs = [run.config() for run in spec.runs()]
    assert [(c.goal, c.orientation_tolerance_deg) for c in configs] == [
        ((0.5, 0.2, 0.4), 0.1),
        ((0.5, 0.2, 0.4), 1.0),
        ((-0.3, 0.5, 0.6), 0.1),
        ((-0.3, 0.5, 0.6), 1.0),
    ]
    assert [c.goal_quat for c in configs[:2]] == [(0.0, 1.0, 0.0, 0.0)] * 2
    assert configs[2].goal_quat == pytest.approx((HALF, 0.0, 0.0, HALF), abs=1e-15)
    assert all(c.goal_axis is None for c in configs)
    axis = build_spec(SweepOptions(goals_csv=_write(tmp_path, "axis.csv", AXIS_CSV)))
    axes = np.array([run.config().goal_axis for run in axis.runs()])
    assert axes == pytest.approx(np.array([[0.0, 0.0, -1.0], [0.6, 0.0, 0.8]]), abs=1e-15)


def test_one_orientation_for_every_goal_from_the_flags_or_a_sweep_file(tmp_path: Path) -> None:
    """--goal-axis gives every goal (and every trajectory) the same axis, normalised; a sweep file's goals.axis
    is the same sweep (the same ids); --goal-quat a full pose for each."""
    flags = ["sweep", "--out", "o", "--goal", "0.5", "0.2", "0.4", "--goal", "-0.3", "0.5", "0.6"]
    spec = build_spec(sweep_options(build_parser().parse_args([*flags, "--goal-axis", "0", "0", "-2"])))
    assert [run.config().goal_axis for run in spec.runs()] == [(0.0, 0.0, -1.0)] * 2
    toml = "[goals]\nlist = [[0.5, 0.2, 0.4], [-0.3, 0.5, 0.6]]\naxis = [0, 0, -2]\n"
    from_file = build_spec(load_sweep_file(_write(tmp_path, "sweep.toml", toml)))
    assert [r.id for r in from_file.runs()] == [r.id for r in spec.runs()]
    pose = build_spec(sweep_options(build_parser().parse_args([*flags, "--goal-quat", "0", "0", "0", "3"])))
    assert [run.config().goal_quat for run in pose.runs()] == [(0.0, 0.0, 0.0, 1.0)] * 2
    moving = build_spec(SweepOptions(trajectories=TrajectoryOptions(path=["circle", "line"]), goal_axis=[0, 0, -1]))
    assert [run.config().goal_axis for run in moving.runs()] == [(0.0, 0.0, -1.0)] * 2


def test_an_orientation_makes_other_runs_and_another_sweep_a_position_sweep_keeps_its_own() -> None:
    """A goal with an orientation is another run (another id) and another sweep (digest); a sweep of positions
    has no orientation in its runs' inputs, its record or its table's columns."""
    goals = [[0.5, 0.2, 0.4], [-0.3, 0.5, 0.6]]
    position = build_spec(SweepOptions(goal=goals))
    pose = build_spec(SweepOptions(goal=goals, goal_quat=[1, 0, 0, 0]))
    axis = build_spec(SweepOptions(goal=goals, goal_axis=[0, 0, 1]))
    ids = [{r.id for r in s.runs()} for s in (position, pose, axis)]
    assert not (ids[0] & ids[1] or ids[0] & ids[2] or ids[1] & ids[2])
    assert len({s.digest() for s in (position, pose, axis)}) == 3
    assert "orientations" not in position.to_dict()
    assert pose.to_dict()["orientations"] == [{"kind": "pose", "quat": [1.0, 0.0, 0.0, 0.0]}]
    for run in position.runs():
        assert not {"goal_quat", "goal_axis", "orientation_tolerance_deg"} & run.inputs.keys()
        assert not set(ORIENTATION_COLUMNS) & input_row(run).keys()
    header = table_columns(["q0_1"], moving=False)
    assert not (set(ORIENTATION_COLUMNS) | set(ORIENTATION_SUMMARY_KEYS)) & set(header)
    assert not set(ORIENTATION_SUMMARY_KEYS) & set(SUMMARY_COLUMNS)


def test_an_oriented_sweeps_table_has_the_orientation_columns_and_figures_of_single_runs(tmp_path: Path) -> None:
    """results.csv of a sweep of axis goals: the unit axis and the tolerance after the inputs, the quaternion's
    columns empty, and the orientation figures after the summary, each equal to `iiwa-mj run --json`'s."""
    path = _write(tmp_path, "axis.csv", AXIS_CSV)
    options = SweepOptions(goals_csv=path, params={"max_time_s": [0.05], "orientation_tolerance_deg": [0.5]})
    out = tmp_path / "sweep"
    run_sweep(build_spec(options), out, engine=LocalEngine(workers=1), progress=False)
    text = (out / RESULTS_FILE).read_text()
    header = text.splitlines()[0].split(",")
    starts = [c for c in header if c.startswith("q0_")]
    assert header == table_columns(starts, moving=False, oriented=True)
    assert header[header.index("seed") + 1 : header.index("seed") + 1 + len(ORIENTATION_COLUMNS)] == list(
        ORIENTATION_COLUMNS
    )
    rows = _rows(out / RESULTS_FILE)
    assert len(rows) == 2
    for row in rows:
        assert [row[c] for c in ("goal_qw", "goal_qx", "goal_qy", "goal_qz")] == [""] * 4
        assert row["orientation_tolerance_deg"] == "0.5"
        axis = [row["goal_ax"], row["goal_ay"], row["goal_az"]]
        goal = [row["goal_x"], row["goal_y"], row["goal_z"]]
        args = ["run", "--goal", *goal, "--goal-axis", *axis, "--orientation-tolerance", "0.5", "--max-time", "0.05"]
        status, stdout, _ = _cli([*args, "--json"])
        assert status == 0
        single = json.loads(stdout)
        for key in ORIENTATION_SUMMARY_KEYS:
            value = single[key]
            assert row[key] == ("" if value is None else repr(value)), key
        assert row["final_error_m"] == repr(single["final_error_m"])
    axes = np.array(sorted([float(r[c]) for c in ("goal_ax", "goal_ay", "goal_az")] for r in rows))
    assert axes == pytest.approx(np.array([[0.0, 0.0, -1.0], [0.6, 0.0, 0.8]]), abs=1e-15)


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["--goal-quat", "0", "0", "0", "0"], "iiwa-mj: error: --goal-quat: [0.0, 0.0, 0.0, 0.0] is zero"),
        (["--goal-quat", "1", "0", "nan", "0"], "iiwa-mj: error: --goal-quat: [1.0, 0.0, nan, 0.0] holds a NaN"),
        (["--goal-axis", "0", "0", "inf"], "iiwa-mj: error: --goal-axis: [0.0, 0.0, inf] holds a NaN"),
        (["--goal-axis", "0", "0"], "argument --goal-axis: expected 3 arguments"),
        (["--goal-quat", "1", "0", "0", "0", "--goal-axis", "0", "0", "1"], "argument --goal-axis: not allowed"),
        (["--goal-axis", "0", "0", "1", "--orientation-tolerance", "0"], "--orientation-tolerance: 0 is out of"),
        (["--goal-axis", "0", "0", "1", "--orientation-tolerance", "1", "12"], "--orientation-tolerance: 12 is out"),
        (["--goal-axis", "0", "0", "1", "--orientation-tolerance", "nan"], "--orientation-tolerance: must be a"),
        (["--orientation-tolerance", "1"], "--orientation-tolerance: swept with goals of no orientation"),
    ],
)
def test_bad_orientation_flags_are_refused_with_one_line_and_nothing_written(
    args: list[str], says: str, tmp_path: Path
) -> None:
    """A bad --goal-quat, --goal-axis or --orientation-tolerance (or a tolerance with no orientation) exits 2
    with one line naming the flag, before any work."""
    out = tmp_path / "never"
    status, stdout, stderr = _cli(["sweep", "--out", str(out), "--goal", "0.5", "0.2", "0.4", *args])
    lines = stderr.strip().splitlines()
    assert status == 2 and stdout == "" and len(lines) == 1 and says in lines[0], lines
    assert not out.exists()


def test_an_orientation_for_every_goal_beside_a_files_own_is_refused(tmp_path: Path) -> None:
    """--goal-axis with a goal file that has orientation columns names --goal-axis and the file; a sweep file
    with goals.quat and goals.axis names goal_axis; --goal-quat beside --file names --file."""
    path = _write(tmp_path, "pose.csv", POSE_CSV)
    out = ["sweep", "--out", str(tmp_path / "o")]
    status, _, stderr = _cli([*out, "--goals-csv", str(path), "--goal-axis", "0", "0", "1"])
    assert status == 2 and stderr.startswith("iiwa-mj: error: --goal-axis: given with a goals CSV")
    assert str(path) in stderr and stderr.count("\n") == 1
    toml = "[goals]\nreachable = 2\nquat = [1, 0, 0, 0]\naxis = [0, 0, 1]\n"
    with pytest.raises(InvalidInputError) as info:
        build_spec(load_sweep_file(_write(tmp_path, "both.toml", toml)))
    assert info.value.field == "goal_axis" and "accepted:" in info.value.detail
    bad_kind = _write(tmp_path, "bad.toml", "[goals]\nreachable = 2\nquat = [1, 0, 0]\n")
    with pytest.raises(InvalidInputError, match=r"goals.quat = \[1, 0, 0\]; accepted: 4 numbers") as info:
        load_sweep_file(bad_kind)
    assert info.value.field == "file"
    sweep_file = _write(tmp_path, "ok.toml", "[goals]\nreachable = 2\n")
    status, _, stderr = _cli([*out, "--file", str(sweep_file), "--goal-quat", "1", "0", "0", "0"])
    assert status == 2 and stderr == (
        "iiwa-mj: error: --file: --goal-quat given with --file; accepted: the sweep in the file, or in flags\n"
    )
    assert not (tmp_path / "o").exists()
