"""Sweep figures and table: valid PNGs in a fixed order, numbers that equal the CSV's, every edge case drawn."""

from __future__ import annotations

import csv
import logging
import math
import statistics
import struct
from pathlib import Path

import numpy as np
import pytest
from matplotlib.collections import PathCollection, QuadMesh
from matplotlib.figure import Figure

from iiwa_mj.errors import InvalidInputError
from iiwa_mj.sim.record import RUN_STATUSES
from iiwa_mj.sweep.journal import RESULTS_FILE
from iiwa_mj.sweep.local_engine import LocalEngine
from iiwa_mj.sweep.options import SweepOptions, build_spec
from iiwa_mj.sweep.plots.charts import success_rate_figure, summary_figure
from iiwa_mj.sweep.plots.layout import goal_layout
from iiwa_mj.sweep.plots.maps import workspace_figures
from iiwa_mj.sweep.plots.results import load_results
from iiwa_mj.sweep.plots.stats import summary_table
from iiwa_mj.sweep.plots.style import OUTCOME_COLORS
from iiwa_mj.sweep.plots.write import plot_sweep, sweep_figures
from iiwa_mj.sweep.rows import ERROR_COLUMNS, INPUT_COLUMNS, SUMMARY_COLUMNS
from iiwa_mj.sweep.runner import run_sweep

SWEEP_STATUSES = tuple(s for s in RUN_STATUSES if s != "stopped")
"""How a sweep's run can end: not 'stopped', a live run's, halted from outside."""

TINY = SweepOptions(
    goals_grid=[-0.5, -0.3, 2, -0.1, 0.1, 2, 0.3, 0.5, 2],
    params={"r": [0.0, 1.0], "max_time_s": [2.2]},
)
"""Sixteen short runs: eight goals on a 2 x 2 x 2 grid at r = 0 and r = 1, 2.2 s each (some converge, some not)."""

TINY_PNGS = ["workspace_status", "workspace_time", "workspace_tilt", "success_r", "summary"]

HEADER = ["id", *INPUT_COLUMNS, *(f"q0_{i}" for i in range(1, 8)), *SUMMARY_COLUMNS, *ERROR_COLUMNS]
"""The header of a results.csv of the built-in arm."""

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def tiny_sweep(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tiny sweep's folder, run once with one worker."""
    out = tmp_path_factory.mktemp("tiny")
    run_sweep(build_spec(TINY), out, engine=LocalEngine(workers=1), progress=False)
    return out


@pytest.fixture(scope="module")
def tiny_plots(tiny_sweep: Path) -> list[Path]:
    """The PNGs of the tiny sweep, written once."""
    return plot_sweep(tiny_sweep)


def _csv_rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def _png_size(path: Path) -> tuple[int, int]:
    """Width and height from a PNG's IHDR chunk; fails on anything that is not a PNG."""
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE, path
    assert data[12:16] == b"IHDR", path
    assert data[-8:-4] == b"IEND", path  # the file ends: nothing half-written
    return struct.unpack(">II", data[16:24])


def _p95(values: list[float]) -> float:
    """The 95th percentile, linear between order statistics, by the statistics module."""
    return values[0] if len(values) == 1 else statistics.quantiles(values, n=20, method="inclusive")[18]


def _write_results(folder: Path, rows: list[dict[str, object]], extra: tuple[str, ...] = ()) -> Path:
    """A results.csv of the real header (plus ``extra`` columns) with ``rows`` over plausible defaults."""
    folder.mkdir(parents=True, exist_ok=True)
    defaults: dict[str, object] = {
        "arm": "iiwa14",
        "r": 0.0,
        "rate_hz": 500,
        "fixture": "sphere",
        "fixture_radius": 0.003,
        "noise_m": 0.0,
        "max_time_s": 5.0,
        "tolerance_m": 1e-4,
        "gain_per_s": 2.5,
        "max_tip_speed": 0.5,
        "damping": 1e-4,
        "seed": 0,
    }
    with (folder / RESULTS_FILE).open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=[*HEADER, *extra], restval="")
        writer.writeheader()
        for i, row in enumerate(rows):
            writer.writerow({**defaults, "id": f"{i:016d}", **row})
    return folder


def _random_rows(
    rng: np.random.Generator, goals: list[tuple[float, float, float]], **axes: list[object]
) -> list[dict[str, object]]:
    """One finished run for every goal and every combination of ``axes``, with a random status."""
    combos: list[dict[str, object]] = [{}]
    for name, values in axes.items():
        combos = [{**c, name: v} for c in combos for v in values]
    rows = []
    for goal in goals:
        for combo in combos:
            status = str(rng.choice(SWEEP_STATUSES))
            rows.append(
                {
                    "goal_x": goal[0],
                    "goal_y": goal[1],
                    "goal_z": goal[2],
                    **combo,
                    "status": status,
                    "converged": str(status == "converged"),
                    "sim_time_s": float(rng.uniform(0.5, 5.0)),
                    "tilt_deg": float(rng.uniform(0.0, 90.0)),
                }
            )
    return rows


def _texts(figure: Figure) -> str:
    """Every text of a figure (titles, labels, annotations, legends), one a line."""
    return "\n".join(t.get_text() for t in figure.findobj(lambda a: hasattr(a, "get_text")))


def test_plot_sweep_writes_valid_pngs_in_a_fixed_order(tiny_sweep: Path, tiny_plots: list[Path]) -> None:
    """plot_sweep returns the maps, the success plot and the summary, in that order, each a whole PNG in DIR/plots."""
    assert [p.stem for p in tiny_plots] == TINY_PNGS
    assert all(p.parent == tiny_sweep / "plots" and p.suffix == ".png" for p in tiny_plots)
    for path in tiny_plots:
        width, height = _png_size(path)
        assert 600 <= width <= 4000 and 400 <= height <= 4000, (path.name, width, height)
        assert path.stat().st_size > 10_000, path.name
    assert sorted(p.name for p in (tiny_sweep / "plots").iterdir()) == sorted(p.name for p in tiny_plots)


def test_the_synthetic_header_is_the_real_one(tiny_sweep: Path) -> None:
    """The header the edge-case tables use is the header a real sweep writes."""
    with (tiny_sweep / RESULTS_FILE).open(newline="") as f:
        assert next(csv.reader(f)) == HEADER


def _table_sections(table: str) -> dict[str, list[dict[str, str]]]:
    """The markdown tables of summary_table by their heading ("By r:"), each row a dict by column header."""
    sections: dict[str, list[dict[str, str]]] = {}
    heading = ""
    header: list[str] = []
    for line in table.splitlines():
        if line.startswith("By "):
            heading, header = line, []
            sections[heading] = []
        elif line.startswith("|") and not header:
            header = [c.strip() for c in line.strip("|").split("|")]
        elif line.startswith("|") and not line.startswith("|---"):
            cells = [c.strip() for c in line.strip("|").split("|")]
            sections[heading].append(dict(zip(header, cells, strict=True)))
    return sections


def _check_row(cells: dict[str, str], mine: list[dict[str, str]]) -> None:
    """A table row against the csv rows of its group: counts, share, median and p95 of time and tilt."""
    converged = [row for row in mine if row["status"] == "converged"]
    assert cells["runs"] == str(len(mine))
    assert cells["converged share"] == f"{100 * len(converged) / len(mine):.1f} % ({len(converged)}/{len(mine)})"
    for status in SWEEP_STATUSES:
        assert cells[status] == str(sum(row["status"] == status for row in mine)), status
    assert cells["error"] == str(sum(bool(row["error_kind"]) for row in mine))
    times = [float(row["sim_time_s"]) for row in converged]
    tilts = [float(row["tilt_deg"]) for row in mine if not row["error_kind"]]
    assert cells["time median [s]"] == (f"{statistics.median(times):.2f}" if times else "–")
    assert cells["time p95 [s]"] == (f"{_p95(times):.2f}" if times else "–")
    assert cells["tilt median [deg]"] == f"{statistics.median(tilts):.1f}"
    assert cells["tilt p95 [deg]"] == f"{_p95(tilts):.1f}"


def test_summary_table_numbers_equal_counts_from_the_csv(tiny_sweep: Path) -> None:
    """Runs, converged share, per-status counts, median/p95 time and tilt by r equal ones counted with csv."""
    rows = _csv_rows(tiny_sweep / RESULTS_FILE)
    assert {row["status"] for row in rows} >= {"converged", "time_limit"}  # the sweep holds both kinds of run
    sections = _table_sections(summary_table(load_results(tiny_sweep / RESULTS_FILE)))
    assert list(sections) == ["By r:"]
    assert [cells["r [m²/rad²]"] for cells in sections["By r:"]] == ["0", "1"]
    for cells in sections["By r:"]:
        _check_row(cells, [row for row in rows if float(row["r"]) == float(cells["r [m²/rad²]"])])


def test_summary_table_has_a_table_per_other_swept_axis_whose_numbers_equal_the_csv(tmp_path: Path) -> None:
    """With rate_hz swept too, a second table by rate_hz and r, each row equal to its csv rows' numbers."""
    rng = np.random.default_rng(8)
    goals = [(x, y, 0.4) for x in (-0.3, 0.0, 0.3) for y in (-0.3, 0.0, 0.3)]
    rows = _random_rows(rng, goals, r=[0.0, 1.0], rate_hz=[200, 1000])
    rows[0].update(status="", converged="", sim_time_s="", tilt_deg="", error_kind="SolverError", error="x")
    folder = _write_results(tmp_path, rows)
    csv_rows = _csv_rows(folder / RESULTS_FILE)
    sections = _table_sections(summary_table(folder))
    assert list(sections) == ["By r:", "By rate_hz and r:"]
    assert [(c["rate_hz [Hz]"], c["r [m²/rad²]"]) for c in sections["By rate_hz and r:"]] == [
        ("200", "0"),
        ("200", "1"),
        ("1000", "0"),
        ("1000", "1"),
    ]
    for cells in sections["By r:"]:
        _check_row(cells, [row for row in csv_rows if float(row["r"]) == float(cells["r [m²/rad²]"])])
    for cells in sections["By rate_hz and r:"]:
        mine = [
            row
            for row in csv_rows
            if float(row["r"]) == float(cells["r [m²/rad²]"]) and float(row["rate_hz"]) == float(cells["rate_hz [Hz]"])
        ]
        _check_row(cells, mine)
    assert sections["By r:"][0]["error"] == "1"


def test_summary_figure_prints_each_converged_share_on_its_bar(tiny_sweep: Path) -> None:
    """The summary figure's bars carry the converged share and count of each r, as counted with csv."""
    rows = _csv_rows(tiny_sweep / RESULTS_FILE)
    texts = _texts(summary_figure(load_results(tiny_sweep)))
    for r in ("0.0", "1.0"):
        mine = [row for row in rows if row["r"] == r]
        k = sum(row["status"] == "converged" for row in mine)
        assert f"{100 * k / len(mine):.1f} %\n{k}/{len(mine)}" in texts, r
    assert "r = 0 against r = 1" in texts


def test_load_results_reads_numbers_as_floats_and_empty_cells_as_nan_or_blank(tmp_path: Path) -> None:
    """Numeric columns are floats (empty: NaN), text columns strings (empty: ""), an id of digits stays text."""
    rows = [
        {"goal_x": 0.1, "goal_y": 0.2, "goal_z": 0.3, "status": "converged", "sim_time_s": 1.5, "tilt_deg": 2.0},
        {"goal_x": 0.4, "goal_y": 0.5, "goal_z": 0.6, "error_kind": "InvalidInputError", "error": "q0: bad"},
    ]
    results = load_results(_write_results(tmp_path, rows))
    assert len(results) == 2
    assert results["id"].tolist() == ["0000000000000000", "0000000000000001"]
    assert results["goal_x"].dtype == np.float64 and results["goal_x"].tolist() == [0.1, 0.4]
    assert results["sim_time_s"][0] == 1.5 and math.isnan(results["sim_time_s"][1])
    assert results["status"].tolist() == ["converged", ""]
    assert results["fixture"].tolist() == ["sphere", "sphere"]
    assert results.outcomes.tolist() == ["converged", "error"]


@pytest.mark.parametrize("case", ["no folder", "no results.csv", "not a results table"])
def test_a_missing_or_foreign_table_is_invalid_input_naming_sweep_dir(tmp_path: Path, case: str) -> None:
    """A missing folder, a folder without results.csv, or a CSV of other columns: InvalidInputError('sweep_dir')."""
    folder = tmp_path / "sweep"
    if case != "no folder":
        folder.mkdir()
    if case == "not a results table":
        (folder / RESULTS_FILE).write_text("x,y,z\n1,2,3\n")
    for call in (load_results, plot_sweep, summary_table):
        with pytest.raises(InvalidInputError) as err:
            call(folder)
        assert err.value.field == "sweep_dir"
        assert "accepted: a sweep folder holding results.csv" in err.value.detail
    assert not (folder / "plots").exists()


def test_a_sweep_where_every_run_raised_still_plots_and_says_so(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """A real sweep whose every run raised (a start outside the limits) gives every PNG, says so, and logs it."""
    spec = build_spec(
        SweepOptions(
            goal=[[-0.5, 0.0, 0.3], [-0.4, 0.1, 0.3]],
            q0=[[0, 3.0, 0, 0, 0, 0, 0]],
            params={"r": [0.0, 1.0]},
        )
    )
    run_sweep(spec, tmp_path, engine=LocalEngine(workers=1), progress=False)
    results = load_results(tmp_path)
    assert results.outcomes.tolist() == ["error"] * 4
    with caplog.at_level(logging.WARNING, logger="iiwa_mj.sweep.plots.write"):
        paths = plot_sweep(tmp_path)
    assert [p.stem for p in paths] == TINY_PNGS
    assert all(_png_size(p)[0] >= 600 for p in paths)
    assert any("every run" in record.getMessage() for record in caplog.records)
    for name, figure in sweep_figures(results):
        assert "every run raised (4 error rows), e.g. InvalidInputError" in _texts(figure), name
    table = summary_table(results)
    assert "| 0 | 2 | 0.0 % (0/2) | – | – | – | – | 0 | 0 | 0 | 0 | 0 | 0 | 0 | 2 |" in table  # no_path too


def test_goals_off_a_grid_are_scattered_and_a_grid_is_drawn_in_cells(tmp_path: Path, tiny_sweep: Path) -> None:
    """Random goals are points (no cell mesh), in height bands; the tiny sweep's grid is cells, one row a height."""
    rng = np.random.default_rng(3)
    goals = [tuple(float(v) for v in g) for g in rng.uniform([-0.7, -0.7, 0.1], [0.7, 0.7, 0.9], (30, 3))]
    results = load_results(_write_results(tmp_path, _random_rows(rng, goals, r=[0.0, 1.0])))
    layout = goal_layout(results)
    assert not layout.on_grid and len(layout.slices) == 3
    name, figure = next(workspace_figures(results))
    assert name == "workspace_status"
    assert figure.findobj(PathCollection) and not figure.findobj(QuadMesh)
    assert "goals not on a grid" in _texts(figure)
    assert sum(int(s.mask.sum()) for s in layout.slices) == len(results)

    grid = load_results(tiny_sweep)
    grid_layout = goal_layout(grid)
    assert grid_layout.on_grid and [s.label for s in grid_layout.slices] == ["goal z = 0.5 m", "goal z = 0.3 m"]
    _, grid_figure = next(workspace_figures(grid))
    assert len(grid_figure.findobj(QuadMesh)) == 4 and not grid_figure.findobj(PathCollection)


def test_a_grid_of_more_heights_than_six_shows_six_evenly_spread_ones(tmp_path: Path) -> None:
    """A grid of ten heights is drawn at six, the lowest and highest among them, and the title says so."""
    rng = np.random.default_rng(4)
    goals = [(x, y, z) for x in (-0.3, 0.3) for y in (-0.3, 0.3) for z in np.linspace(0.1, 1.0, 10).tolist()]
    results = load_results(_write_results(tmp_path, _random_rows(rng, goals)))
    layout = goal_layout(results)
    assert layout.on_grid and layout.heights == 10
    assert [s.label for s in layout.slices] == [f"goal z = {z:g} m" for z in (1.0, 0.8, 0.6, 0.5, 0.3, 0.1)]
    _, figure = next(workspace_figures(results))
    assert "6 of 10 goal heights shown (24 runs)" in _texts(figure)


def test_isotropy_and_condition_columns_get_their_own_maps_when_present(tmp_path: Path) -> None:
    """A table with goal_isotropy and goal_condition columns gets a map of each, after the tilt map."""
    rng = np.random.default_rng(5)
    goals = [(x, y, 0.4) for x in (-0.3, 0.0, 0.3) for y in (-0.3, 0.3)]
    rows = _random_rows(rng, goals)
    for row in rows:
        row.update(goal_isotropy=float(rng.uniform(1, 5)), goal_condition=float(rng.uniform(1, 1000)))
    results = load_results(_write_results(tmp_path, rows, extra=("goal_isotropy", "goal_condition")))
    names = [name for name, _ in sweep_figures(results)]
    assert names == [
        "workspace_status",
        "workspace_time",
        "workspace_tilt",
        "workspace_goal_isotropy",
        "workspace_goal_condition",
        "summary",
    ]


def test_success_rate_against_another_axis_has_one_line_per_r_with_csv_counted_shares(tmp_path: Path) -> None:
    """Against rate_hz, one line per r whose points are the converged shares counted with csv, labelled k/n."""
    rng = np.random.default_rng(6)
    goals = [(x, y, 0.4) for x in (-0.3, 0.0, 0.3) for y in (-0.3, 0.3)]
    folder = _write_results(tmp_path, _random_rows(rng, goals, r=[0.0, 1.0], rate_hz=[200, 500, 1000]))
    results = load_results(folder)
    assert results.swept == ("r", "rate_hz")
    assert [name for name, _ in sweep_figures(results)][3:] == ["success_r", "success_rate_hz", "summary"]
    figure = success_rate_figure(results, "rate_hz")
    ax = figure.axes[0]
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["r = 0 (18 runs)", "r = 1 (18 runs)"]
    rows = _csv_rows(folder / RESULTS_FILE)
    for container, r in zip(ax.containers, ("0.0", "1.0"), strict=True):
        expected = []
        for rate in ("200", "500", "1000"):
            mine = [row for row in rows if row["r"] == r and row["rate_hz"] == rate]
            expected.append(100 * sum(row["status"] == "converged" for row in mine) / len(mine))
        assert np.allclose(container.lines[0].get_ydata(), expected), r
    labels = {t.get_text() for t in ax.texts}
    assert all(text.endswith("/6") for text in labels) and labels


def test_every_run_status_has_its_own_fixed_colour() -> None:
    """Each status a run can end with, and 'error', has a colour of its own."""
    names = [*RUN_STATUSES, "error"]
    assert set(names) <= set(OUTCOME_COLORS)
    assert len({OUTCOME_COLORS[n] for n in names}) == len(names)


def test_a_png_that_fails_half_way_leaves_no_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """When writing a figure fails, neither its PNG nor a temporary file is left behind."""
    rng = np.random.default_rng(7)
    folder = _write_results(tmp_path / "sweep", _random_rows(rng, [(0.3, 0.3, 0.4), (0.3, -0.3, 0.4)]))

    def torn_savefig(self: Figure, fname: object, **kwargs: object) -> None:
        Path(str(fname)).write_bytes(PNG_SIGNATURE)  # a start, then the disk fills
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(Figure, "savefig", torn_savefig)
    with pytest.raises(OSError):
        plot_sweep(folder)
    assert list((folder / "plots").iterdir()) == []
