"""The benchmark's text: the window it names, and ratios against a saved result (no time is asserted)."""

from __future__ import annotations

import pytest

from iiwa_mj.bench.benchmark import run_benchmark
from iiwa_mj.bench.report import format_comparison, format_report, window_text


def test_compare_prints_ratios_of_one_to_one_against_itself(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    """Comparing a result with itself gives ratios of exactly 1.00."""
    result = run_benchmark([500], ticks=30, warmup=5, tracking=False)
    text = format_comparison(result, result)
    rows = [line for line in text.splitlines() if "Hz" in line]
    assert rows
    for line in rows:
        assert set(line.split()[-4:]) == {"1.00"}
    assert "tick" in format_report(result)


def test_window_text_reads_new_and_old_settings() -> None:
    """Settings in seconds (the default) and in ticks (given, or saved before the window was in seconds) both read."""
    assert window_text({"ticks": None, "warmup": None, "window_s": 10.0, "warmup_s": 1.0}) == (
        "10 s of control per rate after 1 s warm-up"
    )
    assert window_text({"ticks": 5000, "warmup": 500}) == "5000 ticks per rate after 500 warm-up"
    assert window_text({"ticks": None, "warmup": None}) == "10 s of control per rate after 1 s warm-up"


def test_compare_flags_a_saved_result_of_another_window(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    """--compare against a result that timed another number of ticks at a rate says so."""
    new = run_benchmark([500], ticks=30, warmup=5, tracking=False)
    old = run_benchmark([500], ticks=20, warmup=5, tracking=False)
    text = format_comparison(new, old)
    assert "timed 30 ticks, the saved result 20" in text
    assert "timed" not in format_comparison(new, new)
