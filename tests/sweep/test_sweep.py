"""Sweeps: rows equal single runs, the same table whatever the workers or batches, nothing lost when interrupted."""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import io
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from iiwa_mj.cli.main import main
from iiwa_mj.errors import InvalidInputError
from iiwa_mj.sweep.axes import goals_csv, goals_grid
from iiwa_mj.sweep.engine import Batcher
from iiwa_mj.sweep.files import load_sweep_file
from iiwa_mj.sweep.journal import JOURNAL_FILE, RESULTS_FILE
from iiwa_mj.sweep.local_engine import WORKER_MODULE, LocalEngine, pool_worker_pids
from iiwa_mj.sweep.options import SweepOptions, build_spec
from iiwa_mj.sweep.rows import SUMMARY_COLUMNS, run_batch
from iiwa_mj.sweep.runner import make_engine, run_sweep
from iiwa_mj.sweep.spec import SweepSpec, run_id

REPO = Path(__file__).resolve().parents[2]

SMALL = SweepOptions(
    goals_grid=[-0.6, -0.3, 2, -0.2, 0.2, 2, 0.3, 0.3, 1],
    params={"r": [0.0, 1.0], "max_time_s": [1.0]},
)
"""Eight short runs: four goals at r = 0 and r = 1, 1 s each."""


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def _cli(args: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = main(args)
    return status, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def small_table(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    """The small sweep's results.csv from one worker."""
    out = tmp_path_factory.mktemp("one")
    run_sweep(build_spec(SMALL), out, engine=LocalEngine(workers=1), progress=False)
    return (out / RESULTS_FILE).read_bytes()


def test_run_ids_are_stable_and_differ_with_any_input() -> None:
    """The id of a run depends on its inputs only: equal inputs, equal ids; any change, another id."""
    a = {"goal": [0.1, 0.2, 0.3], "r": 0.0, "seed": 0}
    assert run_id(a) == run_id(dict(reversed(list(a.items()))))
    assert run_id(a) != run_id({**a, "r": 1e-12}) != run_id({**a, "seed": 1})
    spec = build_spec(SMALL)
    assert [r.id for r in spec.runs()] == [r.id for r in build_spec(SMALL).runs()]
    assert len({r.id for r in spec.runs()}) == spec.count == 8


def test_sweep_rows_equal_single_runs_of_the_same_inputs(tmp_path: Path, small_table: bytes) -> None:
    """Every summary column of a sweep's row equals `iiwa-mj run --json` of the same goal, r and time limit."""
    rows = list(csv.DictReader(io.StringIO(small_table.decode())))
    for row in rows[:3]:
        goal = [row["goal_x"], row["goal_y"], row["goal_z"]]
        status, out, _ = _cli(["run", "--goal", *goal, "--r", row["r"], "--max-time", row["max_time_s"], "--json"])
        assert status == 0
        single = json.loads(out)
        single["fixture_polytope"] = json.dumps(single.pop("fixture"), separators=(",", ":"))
        single["holds_by_reason"] = json.dumps(single["holds_by_reason"], sort_keys=True, separators=(",", ":"))
        single["limited_joints"] = json.dumps(single["limited_joints"], separators=(",", ":"))
        for key in SUMMARY_COLUMNS:
            value = single[key]
            expected = "" if value is None else repr(value) if isinstance(value, float) else str(value)
            assert row[key] == expected, key


def test_one_and_two_workers_and_any_batch_size_give_the_same_table(tmp_path: Path, small_table: bytes) -> None:
    """results.csv is byte for byte the same with 1 or 2 workers and batches of 1 or 5 runs."""
    for i, engine in enumerate((LocalEngine(workers=2), LocalEngine(workers=2, batch_size=5), LocalEngine(1, 1))):
        out = tmp_path / str(i)
        report = run_sweep(build_spec(SMALL), out, engine=engine, progress=False)
        assert report.ran == 8 and report.statuses.get("error", 0) == 0
        assert (out / RESULTS_FILE).read_bytes() == small_table


def test_rerun_runs_only_missing_ids_and_gives_the_same_table(tmp_path: Path, small_table: bytes) -> None:
    """A journal cut short (and torn mid-line, as a kill leaves it) is resumed: only the missing runs run."""
    spec = build_spec(SMALL)
    run_sweep(spec, tmp_path, engine=LocalEngine(workers=1), progress=False)
    journal = tmp_path / JOURNAL_FILE
    lines = journal.read_text().splitlines(keepends=True)
    journal.write_text("".join(lines[:3]) + lines[3][: len(lines[3]) // 2])  # three rows and a torn fourth
    report = run_sweep(spec, tmp_path, engine=LocalEngine(workers=2), progress=False)
    assert (report.skipped, report.ran) == (3, 5)
    assert (tmp_path / RESULTS_FILE).read_bytes() == small_table
    assert run_sweep(spec, tmp_path, engine=LocalEngine(workers=1), progress=False).ran == 0


def test_a_run_that_raises_is_a_row_not_the_end_of_the_sweep(tmp_path: Path) -> None:
    """A start outside the limits is refused by its run alone: its row carries the error, the others run."""
    spec = build_spec(
        SweepOptions(
            goal=[[-0.5, 0.0, 0.3]],
            q0=[[0, 0, 0, 1.57, 0, -1.57, 0], [0, 3.0, 0, 0, 0, 0, 0]],
            params={"max_time_s": [0.2]},
        )
    )
    report = run_sweep(spec, tmp_path, engine=LocalEngine(workers=1), progress=False)
    rows = _rows(tmp_path / RESULTS_FILE)
    bad = [r for r in rows if r["error_kind"]]
    assert report.statuses == {"time_limit": 1, "error": 1}
    assert len(bad) == 1 and bad[0]["error_kind"] == "InvalidInputError" and "q0: joint2 = 3" in bad[0]["error"]
    assert bad[0]["q0_2"] == "3.0" and bad[0]["status"] == ""


def test_another_sweep_in_the_folder_is_refused(tmp_path: Path) -> None:
    """A folder holding one sweep's journal refuses another sweep, before any work, naming --out."""
    run_sweep(build_spec(SweepOptions(goal=[[-0.5, 0.0, 0.3]], params={"max_time_s": [0.1]})), tmp_path, progress=False)
    before = (tmp_path / JOURNAL_FILE).read_bytes()
    status, out, err = _cli(["sweep", "--out", str(tmp_path), "--goal", "-0.5", "0", "0.3", "--max-time", "0.2"])
    assert status == 2 and out == "" and err.count("\n") == 1
    assert "--out:" in err and "another sweep's journal" in err
    assert (tmp_path / JOURNAL_FILE).read_bytes() == before


@pytest.mark.parametrize(
    ("args", "flag"),
    [
        (["--goals-grid", "0", "1", "0", "0", "1", "2", "0.3", "0.3", "1"], "--goals-grid"),
        (["--goals-grid", "0", "1", "2.5", "0", "1", "2", "0.3", "0.3", "1"], "--goals-grid"),
        (["--goal", "0", "0", "0.5", "--goals-random", "3"], "--goal"),
        ([], "--goal"),
        (["--goal", "0", "0", "0.5", "--r", "-1"], "--r"),
        (["--goal", "0", "0", "0.5", "--rate", "300"], "--rate"),
        (["--goal", "0", "0", "0.5", "--q0", "0", "0"], "--q0"),
        (["--goal", "0", "0", "0.5", "--engine", "local", "--address", "127.0.0.1:1"], "--address"),
        (["--goal", "0", "0", "0.5", "--workers", "0"], "--workers"),
        (["--goals-random", "3", "--goals-shell", "0.5", "0.2"], "--goals-shell"),
    ],
)
def test_bad_sweep_input_is_refused_with_one_line_and_nothing_written(
    args: list[str], flag: str, tmp_path: Path
) -> None:
    """Bad axes, values and engine flags exit 2 with one stderr line naming the flag; the folder is not created."""
    out = tmp_path / "never"
    status, stdout, stderr = _cli(["sweep", "--out", str(out), *args])
    assert status == 2 and stdout == ""
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and f"{flag}" in lines[0], lines
    assert not out.exists()


def test_a_goals_csv_with_a_bad_row_names_its_line(tmp_path: Path) -> None:
    """A goal CSV's bad row is refused with the file and its line number; a good one is read in order."""
    good = tmp_path / "goals.csv"
    good.write_text("x,y,z,label\n0.1,0.2,0.3,a\n-0.4,0,0.5,b\n")
    assert goals_csv(good) == (((0.1, 0.2, 0.3), (-0.4, 0.0, 0.5)), ())  # no orientation columns: none
    bad = tmp_path / "bad.csv"
    bad.write_text("x,y,z\n0.1,0.2,0.3\n0.1,oops,0.3\n")
    with pytest.raises(InvalidInputError, match=r"bad.csv, line 3") as info:
        goals_csv(bad)
    assert info.value.field == "goals_csv"
    status, _, err = _cli(["sweep", "--out", str(tmp_path / "o"), "--goals-csv", str(bad)])
    assert status == 2 and "--goals-csv:" in err and "line 3" in err


def test_a_sweep_file_says_what_the_flags_say_and_refuses_unknown_keys(tmp_path: Path) -> None:
    """A TOML sweep file builds the same sweep as the flags; an unknown key is refused by name."""
    good = tmp_path / "sweep.toml"
    good.write_text("seed = 3\n[goals]\ngrid = [-0.6, -0.3, 2, -0.2, 0.2, 2, 0.3, 0.3, 1]\n[params]\nr = [0.0, 1.0]\n")
    from_file = build_spec(load_sweep_file(good))
    from_flags = build_spec(SweepOptions(goals_grid=SMALL.goals_grid, params={"r": [0.0, 1.0]}, seed=3))
    assert [r.id for r in from_file.runs()] == [r.id for r in from_flags.runs()]
    bad = tmp_path / "bad.toml"
    bad.write_text("[goals]\nreachable = 3\n[params]\nrr = [0.0]\n")
    with pytest.raises(InvalidInputError, match="unknown key params.rr") as info:
        load_sweep_file(bad)
    assert info.value.field == "file"


@pytest.mark.parametrize(
    ("starts", "key"),
    [
        ("q0 = 5", "starts.q0"),
        ("q0 = [[0, true, 0, 1.5, 0, -1.5, 0]]", "starts.q0[]"),
        ("random = 0", "starts.random"),
        ("random = 2.5", "starts.random"),
    ],
)
def test_a_sweep_file_names_starts_of_the_wrong_kind(tmp_path: Path, starts: str, key: str) -> None:
    """A sweep file's starts that are not a list of lists of numbers, or not a count >= 1, are refused as 'file'."""
    path = tmp_path / "sweep.toml"
    path.write_text(f"[goals]\nlist = [[-0.5, 0.0, 0.3]]\n[starts]\n{starts}\n")
    with pytest.raises(InvalidInputError) as info:
        load_sweep_file(path)
    assert info.value.field == "file" and f"{path}: {key} = " in info.value.detail


def test_the_pool_preloads_the_module_its_workers_run() -> None:
    """The forkserver preloads the module that holds run_batch, what the pool's workers run on each task."""
    assert WORKER_MODULE == run_batch.__module__ == "iiwa_mj.sweep.rows"


def test_make_engine_refuses_an_unknown_name_and_an_address_without_ray() -> None:
    """make_engine takes 'local' or 'ray'; another name is refused on 'engine', an address on 'local' on 'address'."""
    assert make_engine("local", workers=2).workers == 2
    with pytest.raises(InvalidInputError, match="accepted: 'local' or 'ray'") as info:
        make_engine("dask")
    assert info.value.field == "engine"
    with pytest.raises(InvalidInputError, match="--engine ray only") as info:
        make_engine("local", address="127.0.0.1:6379")
    assert info.value.field == "address"


def test_axes_with_no_values_and_grids_of_no_points_are_refused() -> None:
    """An empty axis (goals, a parameter) is refused by name; so is a grid with a count below one."""
    with pytest.raises(InvalidInputError) as info:
        SweepSpec(goals=((0.0, 0.0, 0.5),), params=(("r", ()),))
    assert info.value.field == "r"
    with pytest.raises(InvalidInputError) as info:
        SweepSpec(goals=())
    assert info.value.field == "goals"
    with pytest.raises(InvalidInputError) as info:
        goals_grid([0, 1, 0, 0, 1, 1, 0, 1, 1])
    assert info.value.field == "goals_grid"


def test_random_axes_are_seeded_and_separate(tmp_path: Path) -> None:
    """The same seed draws the same goals and starts; adding random starts leaves the goals as they were."""
    base = SweepOptions(goals_reachable=4, seed=9)
    a, b = build_spec(base), build_spec(base)
    assert a.goals == b.goals
    with_starts = build_spec(dataclasses.replace(base, starts_random=4, pair_starts=True))
    assert with_starts.goals == a.goals and with_starts.count == 4
    assert build_spec(dataclasses.replace(base, seed=10)).goals != a.goals


def test_dry_run_prints_the_count_and_first_runs_and_writes_nothing(tmp_path: Path) -> None:
    """--dry-run prints the run count and the first rows' inputs and creates no folder."""
    out = tmp_path / "dry"
    status, stdout, _ = _cli(
        ["sweep", "--out", str(out), "--goals-grid", *map(str, SMALL.goals_grid), "--r", "0", "1", "--dry-run"]
    )
    lines = stdout.splitlines()
    assert status == 0 and lines[0] == f"8 runs into {out}/"
    assert json.loads(lines[1])["goal_x"] == -0.6 and len(lines) == 9
    assert not out.exists()


def test_a_worker_killed_mid_run_loses_nothing(tmp_path: Path, small_table: bytes) -> None:
    """SIGKILL of a pool worker mid-sweep: the pool restarts, lost runs run again, every id is there once."""
    spec = build_spec(dataclasses.replace(SMALL, params={"r": [0.0, 1.0], "max_time_s": [1.0, 1.5]}))
    engine = LocalEngine(workers=2, batch_size=2)
    killed: list[int] = []

    def kill_one() -> None:
        journal = tmp_path / JOURNAL_FILE
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not killed:
            if journal.exists() and journal.read_text().count("\n") >= 2:
                pids = pool_worker_pids()
                if pids:
                    os.kill(pids[0], signal.SIGKILL)
                    killed.append(pids[0])
            time.sleep(0.02)

    thread = threading.Thread(target=kill_one)
    thread.start()
    report = run_sweep(spec, tmp_path, engine=engine, progress=False)
    thread.join()
    rows = _rows(tmp_path / RESULTS_FILE)
    assert killed and engine.restarts >= 1
    assert len(rows) == len({r["id"] for r in rows}) == spec.count == 16
    assert report.statuses.get("error", 0) == 0
    expected = {r["id"]: r for r in csv.DictReader(io.StringIO(small_table.decode()))}
    for row in rows:  # the runs shared with the small sweep gave the same rows
        if row["id"] in expected:
            assert row == expected[row["id"]]


def test_sigint_stops_a_sweep_and_the_rerun_completes_it(tmp_path: Path, small_table: bytes) -> None:
    """Ctrl-C (SIGINT) exits 130 with its finished rows in the journal; the same command again completes the table."""
    out = tmp_path / "out"
    command = [
        sys.executable,
        "-m",
        "iiwa_mj.cli",
        "sweep",
        "--out",
        str(out),
        "--goals-grid",
        *map(str, SMALL.goals_grid),
        "--r",
        "0",
        "1",
        "--max-time",
        "1",
        "--workers",
        "1",
        "--batch",
        "1",
        "--no-progress",
    ]
    journal = out / JOURNAL_FILE
    # SIGINT back to its default in the child: a shell's background job (and
    # so a test run started with '&') inherits it ignored, and Python then
    # never raises KeyboardInterrupt.
    proc = subprocess.Popen(
        command,
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not (journal.exists() and journal.read_text().count("\n") >= 2):
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert "interrupted" in stderr and "Traceback" not in stderr
    kept = journal.read_text().count("\n")
    assert 2 <= kept < 8
    done = subprocess.run(command, cwd=REPO, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert f"({8 - kept} run now, {kept} already in the journal)" in done.stdout
    assert (out / RESULTS_FILE).read_bytes() == small_table


def test_batches_adapt_to_about_a_second_of_work() -> None:
    """The batcher starts small, then sizes tasks to about TARGET_TASK_S from the runs' measured cost."""
    spec = build_spec(SMALL)
    batcher = Batcher(list(spec.runs()))
    first = batcher.next()
    assert first is not None and len(first.runs) == 2
    batcher.observe(2, 0.5)  # 0.25 s a run
    assert batcher.size == 4
    batcher.observe(100, 0.5)  # now cheap runs
    assert batcher.size > 4


def test_sweep_plot_draws_the_figures_and_prints_the_table(tmp_path: Path) -> None:
    """`sweep --plot` and `sweep-plot DIR` write the PNGs under DIR/plots and print the summary by r."""
    grid = ["--goals-grid", *map(str, SMALL.goals_grid)]
    status, out, _ = _cli(
        ["sweep", "--out", str(tmp_path), *grid, "--r", "0", "1", "--max-time", "1", "--no-progress", "--plot"]
    )
    assert status == 0
    pngs = sorted(p.name for p in (tmp_path / "plots").glob("*.png"))
    assert "summary.png" in pngs and "workspace_status.png" in pngs and "success_r.png" in pngs
    assert all((tmp_path / "plots" / p).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in pngs)
    assert "| r [m²/rad²] |" in out
    status, again, _ = _cli(["sweep-plot", str(tmp_path), "--out", str(tmp_path / "again")])
    assert status == 0 and sorted(p.name for p in (tmp_path / "again").glob("*.png")) == pngs
    status, _, err = _cli(["sweep-plot", str(tmp_path / "nowhere")])
    assert status == 2 and err.startswith("iiwa-mj: error: DIR:")


def test_a_bad_sweep_file_and_an_unreachable_cluster_are_refused_by_the_cli(tmp_path: Path) -> None:
    """`sweep --file` with an unknown key, and `--address` of a port nothing listens on: exit 2, one line, no folder."""
    import socket

    bad = tmp_path / "bad.toml"
    bad.write_text("[goals]\nreachable = 3\nspeed = [1.0]\n")
    out = tmp_path / "never"
    status, stdout, stderr = _cli(["sweep", "--out", str(out), "--file", str(bad)])
    assert status == 2 and stdout == "" and stderr.count("\n") == 1
    assert stderr.startswith("iiwa-mj: error: --file:") and "unknown key goals.speed" in stderr
    with socket.socket() as s:  # a free port: bound, then released
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    status, stdout, stderr = _cli(
        ["sweep", "--out", str(out), "--goal", "-0.5", "0", "0.3", "--engine", "ray", "--address", f"127.0.0.1:{port}"]
    )
    assert status == 2 and stdout == "" and stderr.count("\n") == 1
    assert stderr.startswith("iiwa-mj: error: --address:")
    assert not out.exists()


def test_a_run_that_kills_its_worker_is_one_worker_died_row_and_is_retried_on_resume(
    tmp_path: Path, small_table: bytes
) -> None:
    """Only the run that kills its worker becomes a WorkerDied row (its pool-mates run); a resume runs it again."""
    import functools

    from tests.sweep_faults import kill_on

    spec = build_spec(SMALL)
    culprit = sorted(r.id for r in spec.runs())[3]
    engine = LocalEngine(workers=2, batch_size=3, task=functools.partial(kill_on, culprit))
    report = run_sweep(spec, tmp_path, engine=engine, progress=False)
    rows = {r["id"]: r for r in _rows(tmp_path / RESULTS_FILE)}
    died = [run for run, row in rows.items() if row["error_kind"]]
    assert died == [culprit] and rows[culprit]["error_kind"] == "WorkerDied"
    assert report.statuses.get("error") == 1 and len(rows) == 8
    expected = {r["id"]: r for r in csv.DictReader(io.StringIO(small_table.decode()))}
    assert all(rows[run] == expected[run] for run in rows if run != culprit)
    # Resumed with a healthy worker, the WorkerDied run is run again and the table is complete.
    again = run_sweep(spec, tmp_path, engine=LocalEngine(workers=1), progress=False)
    assert (again.skipped, again.ran) == (7, 1)
    assert (tmp_path / RESULTS_FILE).read_bytes() == small_table


def test_ids_do_not_depend_on_where_the_arm_was_read_from_nor_on_stated_defaults(tmp_path: Path) -> None:
    """The same profile from another folder, r given as 0 or 0.0, and a default stated or not: the same ids."""
    import shutil

    from iiwa_mj.arm.profile import load_profile

    here = REPO / "models" / "arms"
    copy = tmp_path / "arms"
    shutil.copytree(here, copy)
    base = SweepOptions(goal=[[0.3, 0.2, 0.4]], params={"r": [0, 1]})
    a = build_spec(dataclasses.replace(base, arms=(load_profile(here / "ur5e_like.toml"),)))
    b = build_spec(
        dataclasses.replace(
            base, params={"r": [0.0, 1.0], "max_time_s": [10.0]}, arms=(load_profile(copy / "ur5e_like.toml"),)
        )
    )
    assert [r.id for r in a.runs()] == [r.id for r in b.runs()] and a.digest() == b.digest()
    (copy / "ur5e_like.xml").write_text((copy / "ur5e_like.xml").read_text().replace('kp="2000"', 'kp="2100"', 1))
    c = build_spec(dataclasses.replace(base, arms=(load_profile(copy / "ur5e_like.toml"),)))
    assert {r.id for r in c.runs()}.isdisjoint(r.id for r in a.runs())  # the model changed: other runs


def test_a_journal_with_a_garbled_line_still_gives_its_table(tmp_path: Path, small_table: bytes) -> None:
    """A line of junk in the journal (two writers, a bad disk) is skipped: the table is the same."""
    spec = build_spec(SMALL)
    run_sweep(spec, tmp_path, engine=LocalEngine(workers=1), progress=False)
    journal = tmp_path / JOURNAL_FILE
    lines = journal.read_text().splitlines(keepends=True)
    journal.write_text("".join(lines[:4]) + '{"id": "abc", "sta\n' + "".join(lines[4:]))
    report = run_sweep(spec, tmp_path, engine=LocalEngine(workers=1), progress=False)
    assert report.ran == 0 and (tmp_path / RESULTS_FILE).read_bytes() == small_table


def test_collisions_sweep_as_an_axis_and_their_default_keeps_every_id(tmp_path: Path) -> None:
    """`--collisions off on` gives one row each, off as a bare `run --no-collisions`; the default (on) adds
    nothing to a run's inputs, so sweeps made before the axis keep their ids; a bad word names the field."""
    goal = ["-0.5", "0", "-0.05"]
    status, _, _ = _cli(["sweep", "--out", str(tmp_path / "s"), "--goal", *goal, "--collisions", "off", "on",
                         "--max-time", "1", "--workers", "1", "--no-progress"])  # fmt: skip
    assert status == 0
    rows = {row["collisions"]: row for row in _rows(tmp_path / "s" / RESULTS_FILE)}
    assert set(rows) == {"False", "True"}
    for word, flag in (("False", "--no-collisions"), ("True", "--collisions")):
        status, out, _ = _cli(["run", "--goal", *goal, "--max-time", "1", flag, "--json"])
        single = json.loads(out)
        assert rows[word]["final_error_m"] == repr(single["final_error_m"])
        assert rows[word]["min_distance_floor_m"] == ("" if single["min_distance_floor_m"] is None else
                                                     repr(single["min_distance_floor_m"]))  # fmt: skip
    default = next(build_spec(SweepOptions(goal=[[-0.5, 0.0, -0.05]], params={"max_time_s": [1.0]})).runs())
    assert rows["True"]["id"] == default.id
    status, _, err = _cli(["sweep", "--out", str(tmp_path / "bad"), "--goal", *goal, "--collisions", "maybe"])
    assert status == 2 and "--collisions" in err and "'on' or 'off'" in err
    assert not (tmp_path / "bad").exists()
