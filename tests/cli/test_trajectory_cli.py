"""``iiwa-mj run`` with a goal that moves: --waypoints and --path, their figures, and every bad trajectory input
refused with one line naming the file, the line and the column, nothing written."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from iiwa_mj.cli.main import main
from iiwa_mj.sim.record import TRACKING_KEYS

GOOD = "t,x,y,z\n0,0.5,0,0.5\n1,0.5,0.05,0.5\n2,0.5,0.05,0.55\n"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("t,x,y,z\n0,0.5,0,0.5\n1,0.5,0.1,0.5\n0.5,0.5,0,0.6\n", "line 4, column t: 0.5 s after 1 s"),
        ("t,x,y,z\n0,0.5,0,0.5\n1,0.5,0.1,0.5\n1,0.5,0,0.6\n", "line 4, column t: 1 s after 1 s"),
        ("t,x,y,z\n0,0.5,0,0.5\n1,0.5,nan,0.5\n", "line 3, column y: 'nan'"),
        ("t,x,y,z\n0,0.5,0,0.5\n1,inf,0,0.5\n", "line 3, column x: 'inf'"),
        ("t,x,y\n0,0.5,0\n1,0.5,0.1\n", "line 1: no column z"),
        ("x,y,z\n0.5,0,0.5\n0.5,0.1,0.5\n", "line 1: no column t"),
        ("t,x,y,z\n0,0.5,0,0.5\n", "1 waypoint row; accepted: at least 2"),
        ("t,x,y,z\n0,0.5,0,0.5\n1,500,0,500\n", "waypoint 2 (line 3)"),
    ],
    ids=["decreasing", "repeated-time", "nan", "inf", "no-z", "no-t", "one-row", "millimetres"],
)
def test_bad_waypoints_exit_2_with_one_line_naming_file_line_and_column(
    tmp_path: Path, text: str, message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "path.csv"
    path.write_text(text)
    out = tmp_path / "never"
    assert main(["run", "--waypoints", str(path), "--out", str(out)]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"iiwa-mj: error: --waypoints: {path}")
    assert message in lines[0]
    assert captured.out == "" and not out.exists()


@pytest.mark.parametrize(
    ("args", "flag"),
    [
        (["--path", "circle", "--path-speed", "0"], "--path-speed"),
        (["--path", "circle", "--path-size", "-0.1"], "--path-size"),
        (["--path", "circle", "--path-normal", "0", "0", "0"], "--path-normal"),
        (["--path", "line", "--path-laps", "2"], "--path-laps"),
        (["--path", "circle", "--path-ramp", "nan"], "--path-ramp"),
        (["--path", "circle", "--path-center", "500", "0", "0"], "--path"),
        (["--path", "circle", "--track-from", "-1"], "--track-from"),
        (["--waypoints", "no-such-file.csv"], "--waypoints"),
    ],
)
def test_bad_path_options_exit_2_naming_the_flag(
    tmp_path: Path, args: list[str], flag: str, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "never"
    assert main(["run", *args, "--out", str(out)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"iiwa-mj: error: {flag}: ")
    assert not out.exists()


def test_goal_and_waypoints_exclude_each_other(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "path.csv"
    path.write_text(GOOD)
    assert main(["run", "--goal", "0.5", "0", "0.5", "--waypoints", str(path)]) == 2
    assert "not allowed with argument --goal" in capsys.readouterr().err


def test_a_waypoint_run_prints_and_saves_its_tracking_figures(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "path.csv"
    path.write_text(GOOD)
    out = tmp_path / "run"
    assert main(["run", "--waypoints", str(path), "--json", "--out", str(out)]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert set(TRACKING_KEYS) <= set(summary)
    assert summary["status"] == "converged" and summary["sim_time_s"] >= 2.0
    assert 0 < summary["tracking_rms_m"] < 2e-3 and summary["tracking_outside_ticks"] == 0
    saved = json.loads((out / "summary.json").read_text())
    assert saved["config"]["trajectory"]["kind"] == "waypoints"
    assert saved["config"]["trajectory"]["file"] == str(path)
    assert saved["summary"]["tracking_rms_m"] == summary["tracking_rms_m"]
    # The table names the figures too.
    assert main(["run", "--path", "circle", "--path-speed", "0.2", "--path-laps", "1"]) == 0
    text = capsys.readouterr().out
    assert "tracking error" in text and "outside the tube" in text and "time scale" in text
