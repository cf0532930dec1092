"""Sweeps of goals that move: the trajectory axis, ids by content, tracking columns equal to single runs,
resumes, bad input refused; sweeps of fixed goals keep their table."""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import hashlib
import io
import json
from pathlib import Path

import pytest

from iiwa_mj.cli.main import main
from iiwa_mj.errors import InvalidInputError
from iiwa_mj.sim.config import RunConfig
from iiwa_mj.sim.record import TRACKING_KEYS
from iiwa_mj.sim.simulate import simulate, start_on_trajectory
from iiwa_mj.sim.trajectory import TrajectorySpec
from iiwa_mj.sweep.files import load_sweep_file
from iiwa_mj.sweep.journal import JOURNAL_FILE, RESULTS_FILE
from iiwa_mj.sweep.local_engine import LocalEngine
from iiwa_mj.sweep.options import SweepOptions, build_spec
from iiwa_mj.sweep.rows import SUMMARY_COLUMNS, TRAJECTORY_COLUMNS, summary_row
from iiwa_mj.sweep.runner import run_sweep
from iiwa_mj.sweep.spec import SweepSpec, run_id
from iiwa_mj.sweep.trajectories import TrajectoryOptions

WAYPOINTS = "t,x,y,z\n0,0.5,0.0,0.5\n0.6,0.5,0.05,0.55\n1.2,0.5,0.1,0.5\n"
"""A 1.2 s arc in the plane x = 0.5, in front of the iiwa."""

FIXED_HEADER = (
    "id,arm,goal_x,goal_y,goal_z,r,rate_hz,fixture,fixture_radius,noise_m,max_time_s,tolerance_m,gain_per_s,"
    "max_tip_speed,damping,collisions,seed,q0_1,q0_2,q0_3,q0_4,q0_5,q0_6,q0_7,status,converged,ticks,sim_time_s,"
    "final_error_m,max_error_after_capture_m,tilt_deg,max_tilt_deg,min_limit_margin_rad,max_speed_ratio,holds,"
    "holds_by_reason,fixture_polytope,fixture_slack_ticks,mean_iterations,best_error_m,limited_joints,recoveries,"
    "min_distance_floor_m,min_distance_self_m,min_distance_obstacle_m,distance_active_ticks,"
    "distance_relaxed_ticks,separated_pairs,start_clearance_m,lines,plans,path_length_rad,error_kind,error"
)
"""results.csv's header of a sweep of fixed goals with the built-in iiwa: as it was before trajectories, with
issue 23's four recovery columns before the error columns (every earlier column where it was; the plans' wall
times are not a row's)."""


def _write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.write_text(text)
    return path


def _options(csv_path: Path, **params: list[object]) -> SweepOptions:
    """A waypoint file and a 0.1 m line at 0.1 and 0.2 m/s (1.5 and 1.0 s), 0.2 s after each ends."""
    return SweepOptions(
        trajectories=TrajectoryOptions(waypoints=[csv_path], path=["line"], speed=[0.1, 0.2], size=0.05),
        params={"max_time_s": [0.2], **params},
    )


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def _cli(args: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = main(args)
    return status, out.getvalue(), err.getvalue()


def _cell(value: object) -> str:
    return "" if value is None else repr(value) if isinstance(value, float) else str(value)


@pytest.fixture(scope="module")
def waypoints(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _write(tmp_path_factory.mktemp("wp"), "arc.csv", WAYPOINTS)


@pytest.fixture(scope="module")
def moving_table(tmp_path_factory: pytest.TempPathFactory, waypoints: Path) -> bytes:
    """results.csv of the three trajectories at r = 0 and r = 1 from one worker."""
    out = tmp_path_factory.mktemp("moving")
    run_sweep(build_spec(_options(waypoints, r=[0.0, 1.0])), out, engine=LocalEngine(workers=1), progress=False)
    return (out / RESULTS_FILE).read_bytes()


def test_the_trajectory_axis_expands_to_each_file_then_each_path_at_each_speed(waypoints: Path) -> None:
    """Files first, then each path at each speed, crossed with the params; each run's goal is its path's first
    point and its start is found on it unless starts are given (then crossed, or paired)."""
    spec = build_spec(_options(waypoints, r=[0.0, 1.0]))
    runs = list(spec.runs())
    assert spec.count == len(runs) == 6 and spec.goals == ()
    kinds = [
        (r.inputs["trajectory"]["kind"], r.inputs["trajectory"].get("speed"), r.inputs.get("r", 0.0)) for r in runs
    ]
    assert kinds == [("waypoints", None, 0.0), ("waypoints", None, 1.0), ("line", 0.1, 0.0), ("line", 0.1, 1.0),
                     ("line", 0.2, 0.0), ("line", 0.2, 1.0)]  # fmt: skip
    assert runs[0].inputs["goal"] == [0.5, 0.0, 0.5] and runs[0].inputs["trajectory"]["file"] == str(waypoints)
    assert runs[2].inputs["goal"] == [0.5, -0.05, 0.5]  # the line from c - size * axis
    assert all(r.starts_on_path and r.inputs["q0"] is None for r in runs)
    assert runs[0].config().trajectory == TrajectorySpec.from_file(waypoints)
    q0 = [[0.0, 0.5, 0.0, 1.5, 0.0, -1.0, 0.0], [0.1, 0.4, 0.0, 1.4, 0.0, -1.1, 0.0]]
    crossed = build_spec(dataclasses.replace(_options(waypoints), q0=q0))
    assert crossed.count == 6 and not any(r.starts_on_path for r in crossed.runs())
    paired = build_spec(dataclasses.replace(_options(waypoints), q0=[*q0, q0[0]], pair_starts=True))
    assert [r.inputs["q0"] for r in paired.runs()] == [*q0, q0[0]]
    assert all(run_id(r.inputs) == r.id for r in runs)  # the id a run carries is the one its inputs give


def test_ids_follow_the_waypoints_not_the_file_name_and_an_edit_is_another_run(tmp_path: Path) -> None:
    """The same waypoints in a file of another name and folder: the same ids and sweep; one value edited:
    other ids and another sweep; the row names the file it read."""
    a = _write(tmp_path, "a.csv", WAYPOINTS)
    (tmp_path / "sub").mkdir()
    b = _write(tmp_path / "sub", "b.csv", WAYPOINTS)
    edited = _write(tmp_path, "c.csv", WAYPOINTS.replace("0.55", "0.56"))

    def sweep(path: Path) -> SweepSpec:
        return build_spec(SweepOptions(trajectories=TrajectoryOptions(waypoints=[path]), params={"r": [0, 1]}))

    ids = [r.id for r in sweep(a).runs()]
    assert ids == [r.id for r in sweep(b).runs()] and sweep(a).digest() == sweep(b).digest()
    assert set(ids).isdisjoint(r.id for r in sweep(edited).runs()) and sweep(a).digest() != sweep(edited).digest()
    assert len(set(ids)) == 2
    status, out, _ = _cli(["sweep", "--out", str(tmp_path / "dry"), "--waypoints", str(b), "--dry-run"])
    first = json.loads(out.splitlines()[1])
    assert status == 0 and first["id"] == ids[0] and first["trajectory"] == "b.csv" and first["path_speed"] is None


def test_rows_carry_the_tracking_figures_of_single_runs_of_the_same_inputs(
    waypoints: Path, moving_table: bytes
) -> None:
    """Each row's summary and tracking columns, and its start, equal `simulate` of the same trajectory started
    as `iiwa-mj run` starts it; the waypoint row equals `iiwa-mj run --waypoints --json` too."""
    rows = {(r["trajectory"], r["path_speed"], r["r"]): r for r in csv.DictReader(io.StringIO(moving_table.decode()))}
    assert len(rows) == 6
    assert all(r["error_kind"] == "" and r["tracking_ticks"] not in ("", "0") for r in rows.values())
    cases = {
        ("arc.csv", "", "0.0"): TrajectorySpec.from_file(waypoints),
        ("line", "0.2", "1.0"): TrajectorySpec.named("line", size=0.05, speed=0.2),
    }
    for key, trajectory in cases.items():
        config = start_on_trajectory(RunConfig(trajectory=trajectory, r=float(key[2]), max_time_s=0.2, record_every=0))
        single = summary_row(simulate(config).summary)
        row = rows[key]
        for column in (*SUMMARY_COLUMNS, *TRACKING_KEYS):
            assert row[column] == _cell(single[column]), column
        assert [float(row[f"q0_{i}"]) for i in range(1, 8)] == list(config.q0)
        assert row["track_from_s"] == "0.5" and row["trajectory_id"] != ""
    status, out, _ = _cli(["run", "--waypoints", str(waypoints), "--max-time", "0.2", "--json"])
    assert status == 0
    single = json.loads(out)
    for column in TRACKING_KEYS:
        assert rows[("arc.csv", "", "0.0")][column] == _cell(single[column]), column


def test_a_trajectory_table_is_the_same_whatever_the_workers_batches_or_resumes(
    tmp_path: Path, waypoints: Path, moving_table: bytes
) -> None:
    """1 or 2 workers, batches of 1, and a journal cut short and torn mid-line then resumed: the same bytes."""
    spec = build_spec(_options(waypoints, r=[0.0, 1.0]))
    run_sweep(spec, tmp_path / "two", engine=LocalEngine(workers=2, batch_size=1), progress=False)
    assert (tmp_path / "two" / RESULTS_FILE).read_bytes() == moving_table
    journal = tmp_path / "two" / JOURNAL_FILE
    lines = journal.read_text().splitlines(keepends=True)
    journal.write_text("".join(lines[:2]) + lines[2][: len(lines[2]) // 2])
    report = run_sweep(spec, tmp_path / "two", engine=LocalEngine(workers=1), progress=False)
    assert (report.skipped, report.ran) == (2, 4)
    assert (tmp_path / "two" / RESULTS_FILE).read_bytes() == moving_table
    header = moving_table.decode().splitlines()[0].split(",")
    assert header[17:21] == list(TRAJECTORY_COLUMNS) and header[-10:-2] == list(TRACKING_KEYS)


def test_a_sweep_of_fixed_goals_keeps_its_header_ids_and_digest(tmp_path: Path) -> None:
    """A sweep without trajectories: the header, run ids and digest the code before trajectories gave."""
    spec = SweepSpec(
        goals=((-0.5, 0.0, 0.3), (0.3, 0.5, 0.7)),
        starts=(None, (0.1, 0.2, 0.0, 1.5, 0.0, -1.2, 0.0)),
        params=(("r", (0, 1)), ("max_time_s", (10.0, 2.0)), ("collisions", ("on", "off"))),
        seed=4,
    )
    ids = " ".join(r.id for r in spec.runs())
    assert (
        hashlib.sha256(ids.encode()).hexdigest() == "03df68c7b6dacb92baa28a3e8f4439afa703247acded401d1ab7ea150d7c66ba"
    )
    assert spec.digest() == "5a5490ad3516d9e9" and "trajectories" not in spec.to_dict()
    run_sweep(
        build_spec(SweepOptions(goal=[[-0.5, 0.0, 0.3]], params={"max_time_s": [0.05]})),
        tmp_path,
        engine=LocalEngine(workers=1),
        progress=False,
    )
    assert (tmp_path / RESULTS_FILE).read_text().splitlines()[0] == FIXED_HEADER


def test_a_sweep_file_with_trajectories_says_what_the_flags_say(tmp_path: Path, waypoints: Path) -> None:
    """A [trajectories] table (waypoints beside the file) builds the same runs as the flags; unknown keys and
    values of the wrong kind are refused as 'file', naming the key."""
    _write(tmp_path, "arc.csv", WAYPOINTS)
    path = _write(
        tmp_path,
        "sweep.toml",
        '[trajectories]\nwaypoints = ["arc.csv"]\npath = ["line"]\nspeed = [0.1, 0.2]\nsize = 0.05\n'
        "[params]\nmax_time_s = [0.2]\n",
    )
    from_file = build_spec(load_sweep_file(path))
    assert [r.id for r in from_file.runs()] == [r.id for r in build_spec(_options(waypoints)).runs()]
    for table, key in (("speeds = [0.1]", "trajectories.speeds"), ('path = "circle"', "trajectories.path"),
                       ("size = true", "trajectories.size")):  # fmt: skip
        bad = _write(tmp_path, "bad.toml", f"[trajectories]\n{table}\n")
        with pytest.raises(InvalidInputError, match=key) as info:
            load_sweep_file(bad)
        assert info.value.field == "file"


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--waypoints", "{bad}"], ["--waypoints:", "bad.csv, line 3, column y"]),
        (["--waypoints", "{good}", "{bad}"], ["--waypoints:", "bad.csv, line 3"]),
        (["--waypoints", "{good}", "{same}"], ["--waypoints:", "same trajectory"]),
        (["--waypoints", "{far}"], ["--waypoints:", "far.csv", "[500.0, 0.0, 500.0]"]),
        (["--path", "circle", "--path-speed", "0.1", "0"], ["--path-speed:", "0"]),
        (["--path", "circle", "--path-speed", "-0.2"], ["--path-speed:"]),
        (["--goal", "0.5", "0", "0.5", "--path-speed", "0.1"], ["--path-speed:", "with --path only"]),
        (["--goal", "0.5", "0", "0.5", "--path", "line"], ["--goal:", "goal and trajectories"]),
        (["--path", "line", "--track-from", "-1"], ["--track-from:"]),
        (["--goal", "0.5", "0", "0.5", "--track-from", "1"], ["--track-from:", "with --waypoints or --path"]),
    ],
)
def test_bad_trajectory_input_exits_2_with_one_line_and_writes_nothing(
    tmp_path: Path, args: list[str], words: list[str]
) -> None:
    """A bad row in a file of the axis, a speed <= 0, a path option without --path, goals with trajectories,
    a file in millimetres: exit 2, one stderr line naming the field (and file and line), no folder."""
    files = {
        "good": _write(tmp_path, "good.csv", WAYPOINTS),
        "same": _write(tmp_path, "same.csv", WAYPOINTS),
        "bad": _write(tmp_path, "bad.csv", "t,x,y,z\n0,0.5,0,0.5\n1,0.5,oops,0.5\n"),
        "far": _write(tmp_path, "far.csv", "t,x,y,z\n0,500,0,500\n1,500,100,500\n"),
    }
    out = tmp_path / "never"
    status, stdout, stderr = _cli(["sweep", "--out", str(out), *(a.format(**files) for a in args)])
    lines = stderr.strip().splitlines()
    assert status == 2 and stdout == "" and len(lines) == 1, stderr
    assert all(word in lines[0] for word in words), lines[0]
    assert not out.exists()


def test_sweep_plot_prints_the_tracking_figures_of_a_trajectory_sweep(tmp_path: Path, moving_table: bytes) -> None:
    """The summary of a sweep of trajectories ends with a table per trajectory, speed and r whose figures are
    the rows' own (in mm); a waypoint file's row has no speed."""
    from iiwa_mj.sweep.plots.stats import summary_table

    (tmp_path / RESULTS_FILE).write_bytes(moving_table)
    text = summary_table(tmp_path)
    assert "Tracking, by trajectory and path_speed and r:" in text
    rows = {(r["trajectory"], r["path_speed"], r["r"]): r for r in _rows(tmp_path / RESULTS_FILE)}
    lines = {tuple(line.split(" | ")[:3]): line for line in text.splitlines() if line.startswith("| arc.csv")}
    for r in ("0", "1"):
        cells = lines[("| arc.csv", "", r)].strip("| ").split(" | ")
        row = rows[("arc.csv", "", f"{r}.0")]
        assert cells[5] == f"{1000 * float(row['tracking_rms_m']):.2f}"
        assert cells[8] == f"{1000 * float(row['tracking_max_m']):.2f}"
