"""``iiwa-mj bench --realtime``: the paced loop's figures add up (no pacing figure is asserted: the benchmark's
business), and the command prints and saves them."""

from __future__ import annotations

import json

import pytest

from iiwa_mj.arm.loader import load_model
from iiwa_mj.bench.realtime import format_realtime, realtime_rate, run_realtime_benchmark
from iiwa_mj.cli.main import main
from iiwa_mj.errors import InvalidInputError


def test_a_paced_rate_counts_its_timed_ticks_and_its_figures_are_consistent() -> None:
    row = realtime_rate(load_model(), 500, ticks=300, warmup=50)
    assert row["ticks"] == 300 and row["rate_hz"] == 500 and row["collisions"]
    assert 0 <= row["misses"] <= 300 and row["misses_per_10k"] == pytest.approx(1e4 * row["misses"] / 300)
    assert 0.0 <= row["lateness_p50_s"] <= row["lateness_p99_s"] <= row["lateness_max_s"]
    assert 0.0 < row["tick_p50_s"] <= row["tick_p99_s"] <= row["work_p99_s"] + 1e-3
    # 349 periods at least on the wall clock: the pacer never runs ahead of the schedule.
    assert row["wall_time_s"] >= 349 / 500
    assert row["dropped_slots"] >= 0 and (row["dropped_slots"] == 0 or row["lateness_max_s"] >= 1 / 500)


def test_the_realtime_benchmark_runs_each_rate_with_and_without_rows_and_prints_them() -> None:
    result = run_realtime_benchmark([500], ticks=100, warmup=10)
    assert [(r["rate_hz"], r["collisions"]) for r in result["rows"]] == [(500, True), (500, False)]
    assert len(result["load_before"]) == 3 and result["environment"]["cores"]
    text = format_realtime(result)
    assert text.count("\n 500  ") == 2 and " 500  on " in text and " 500  off" in text
    with pytest.raises(InvalidInputError, match="ticks"):
        realtime_rate(load_model(), 500, ticks=0)


def test_bench_realtime_prints_the_table_and_saves_the_json(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "rt.json"
    assert main(["bench", "--realtime", "--rate", "500", "--ticks", "100", "--warmup", "10", "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "misses" in printed and "lateness p50" in printed
    saved = json.loads(out.read_text())
    assert [row["rate_hz"] for row in saved["rows"]] == [500, 500]
