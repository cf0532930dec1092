"""The iiwa-mj command line: its outputs, files and errors."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

import iiwa_mj
from iiwa_mj.cli.main import main

SUMMARY_KEYS = {
    "status",
    "converged",
    "ticks",
    "sim_time_s",
    "final_error_m",
    "max_error_after_capture_m",
    "tilt_deg",
    "min_limit_margin_rad",
    "max_speed_ratio",
}


def test_run_json_prints_one_summary_object(capsys: pytest.CaptureFixture[str]) -> None:
    """`run --json` prints one JSON object with the documented keys, for a converged run."""
    assert main(["run", "--goal", "-0.5", "0", "0.1", "--rate", "200", "--json"]) == 0
    out = capsys.readouterr().out
    summary = json.loads(out)
    assert SUMMARY_KEYS <= summary.keys()
    assert summary["status"] == "converged" and summary["final_error_m"] <= 1e-4


def test_run_out_saves_record_and_summary(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    """`run --out DIR` writes record.npz and summary.json, with the tip and start it was given."""
    out = tmp_path / "run"
    args = [
        "run",
        "--goal",
        "0.3",
        "0.5",
        "0.7",
        "--r",
        "1",
        "--tip",
        "0",
        "0",
        "0.12",
        "--q0",
        "0",
        "0.1",
        "0",
        "1.5",
        "0",
        "-1.5",
        "0",
        "--max-time",
        "0.2",
        "--out",
        str(out),
    ]
    assert main(args) == 0
    assert "status" in capsys.readouterr().out
    payload = json.loads((out / "summary.json").read_text())
    assert payload["config"]["tip_offset"] == [0.0, 0.0, 0.12]
    assert payload["config"]["q0"][1] == 0.1
    assert payload["summary"]["status"] == "time_limit"
    assert (out / "record.npz").stat().st_size > 0


def test_scenarios_json_lists_the_four_scenarios(capsys: pytest.CaptureFixture[str]) -> None:
    """`scenarios --json` prints a list of four named summaries, all converged."""
    assert main(["scenarios", "--rate", "200", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["name"] for r in rows] == ["A-close", "A-far", "B-close", "B-far"]
    for row in rows:
        assert SUMMARY_KEYS <= row.keys()
        assert row["converged"]


def test_scenarios_table_has_one_row_each(capsys: pytest.CaptureFixture[str]) -> None:
    """The scenarios table has a header and one row per scenario with its status."""
    assert main(["scenarios", "--rate", "200"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0].split()[:2] == ["name", "status"]
    assert [line.split()[0] for line in lines[1:5]] == ["A-close", "A-far", "B-close", "B-far"]
    assert all(line.split()[1] == "converged" for line in lines[1:5])


@pytest.mark.parametrize(
    ("args", "flag"),
    [
        (["run", "--goal", "0", "0", "1", "--rate", "300"], "--rate"),
        (["run", "--goal", "0", "0", "nan"], "--goal"),
        (["run", "--goal", "0", "0", "1", "--r", "-1"], "--r"),
        (["run", "--goal", "0", "0", "1", "--tip", "0", "0", "2"], "--tip"),
        (["scenarios", "--rate", "7"], "--rate"),
    ],
)
def test_bad_input_prints_one_line_and_exits_2(
    args: list[str], flag: str, tmp_path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Bad input exits 2 with one line on stderr naming the flag typed, and writes no output folder."""
    out = tmp_path / "never"
    assert main([*args, "--out", str(out)]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"iiwa-mj: error: {flag}: ")
    assert captured.out == ""
    assert not out.exists()


def test_malformed_arguments_print_one_line_and_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    """An argument argparse itself refuses (too few numbers) gives one stderr line, no usage block, status 2."""
    assert main(["run", "--goal", "0", "0"]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert lines == ["iiwa-mj run: error: argument --goal: expected 3 arguments (see iiwa-mj run --help)"]
    assert captured.out == ""


def test_diverged_physics_exits_1_with_one_line_and_no_output(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    """A push the physics cannot take ends the run with status 1, one line naming MuJoCo's warning, no --out folder."""
    out = tmp_path / "run"
    args = ["run", "--goal", "0.3", "0.5", "0.7", "--push", "1e9", "0", "0", "0.1", "0.05", "--max-time", "0.3"]
    assert main([*args, "--out", str(out)]) == 1
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and "mjWARN_BADQACC" in lines[0]
    assert captured.out == ""
    assert not out.exists()


def test_unreachable_goal_is_reported_by_status(capsys: pytest.CaptureFixture[str]) -> None:
    """`run --json` to a goal beyond the reach sphere ends with status 'unreachable', not converged, exit 0."""
    assert main(["run", "--goal", "0", "0", "2", "--q0", *["0"] * 7, "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["status"] == "unreachable" and summary["converged"] is False
    assert summary["holds"] == sum(summary["holds_by_reason"].values())


def test_console_script_entry_point_runs() -> None:
    """`python -m iiwa_mj.cli --version` answers with the package version."""
    done = subprocess.run(
        [sys.executable, "-m", "iiwa_mj.cli", "--version"], capture_output=True, text=True, check=True
    )
    assert iiwa_mj.__version__ in done.stdout


def test_a_ray_sweep_without_ray_names_the_install_command_and_exits_2(tmp_path) -> None:
    """`sweep --engine ray` where Ray is not installed: exit 2, one line naming --engine and the install command."""
    args = ["sweep", "--out", str(tmp_path / "out"), "--goal", "-0.5", "0", "0.3", "--engine", "ray"]
    script = f"import sys\nsys.modules['ray'] = None\nfrom iiwa_mj.cli.main import main\nsys.exit(main({args!r}))\n"
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.splitlines() == [
        "iiwa-mj: error: --engine: Ray is not installed; accepted: pip install -e '.[ray]' (ray>=2.61,<3, "
        "Python 3.11 to 3.14)"
    ]
    assert not (tmp_path / "out").exists()


def test_all_lists_only_names_that_exist() -> None:
    """Every name in iiwa_mj.__all__ is an attribute of the package."""
    missing = [name for name in iiwa_mj.__all__ if not hasattr(iiwa_mj, name)]
    assert missing == []
