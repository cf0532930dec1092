"""The benchmark runs end to end for a few ticks and reports what it promises (no time is asserted)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.bench.benchmark import bench_rate, run_benchmark
from iiwa_mj.bench.task import DEFAULT_WARMUP_S, DEFAULT_WINDOW_S, ticks_for
from iiwa_mj.bench.timer import PEER_STRETCH_TICKS, PHASES, TICK_PHASES
from iiwa_mj.cli.main import main
from iiwa_mj.errors import InvalidInputError

PERCENTILE_KEYS = {"p50", "p95", "p99", "max"}


def test_bench_rate_times_every_phase_and_the_tick_is_their_sum(arm: ArmModel) -> None:
    """Each phase has ordered percentiles, the floor is jacSite + solve, and the replay rows have one row per tick."""
    result, q_rows, goal_rows = bench_rate(arm, 500, ticks=60, warmup=10, fixture="sphere")
    assert set(result.phases_us) == set(PHASES)
    for p in [*result.phases_us.values(), result.tick_us, result.floor_us]:
        assert 0.0 < p.p50 <= p.p95 <= p.p99 <= p.max
    # The tick is the sum of its phases, tick by tick: no larger than the sum of
    # their maxima, and at every percentile at least each phase's own.
    assert result.tick_us.max <= sum(result.phases_us[name].max for name in TICK_PHASES) + 1e-9
    assert result.tick_us.p50 >= max(result.phases_us[name].p50 for name in TICK_PHASES)
    assert "physics" not in TICK_PHASES and "record" not in TICK_PHASES
    assert result.floor_us.p50 < result.tick_us.p50
    assert q_rows.shape == (60, 7) and goal_rows.shape == (60, 3)
    assert result.holds == 0 and result.ticks == 60
    assert result.realtime_factor > 0 and result.ticks_per_s > 0


def test_run_benchmark_json_has_the_documented_keys(tmp_path) -> None:
    """`bench --json` writes tick_us, floor_us, phases_us, ticks_per_s, realtime_factor, settings, versions, cpu."""
    out = tmp_path / "bench.json"
    assert (
        main(["bench", "--rate", "200", "500", "--ticks", "40", "--warmup", "5", "--no-tracking", "--json", str(out)])
        == 0
    )
    result = json.loads(out.read_text())
    for key in ("tick_us", "floor_us", "ticks_per_s", "realtime_factor", "settings", "versions", "cpu"):
        assert key in result
    assert set(result["tick_us"]) == PERCENTILE_KEYS
    assert set(result["phases_us"]) == set(PHASES)
    assert [r["rate_hz"] for r in result["rates"]] == [200, 500]
    assert result["settings"]["osqp"]["eps_abs"] > 0
    assert "osqp" in result["versions"] and "mujoco" in result["versions"]


def test_tracking_sweep_reports_the_scenarios(arm: ArmModel) -> None:
    """With tracking on, each rate reports four converged scenarios and no limit violation."""
    result = run_benchmark([1000], ticks=20, warmup=5, tracking=True, paths=False)
    tracking = result["rates"][0]["tracking"]
    assert tracking["converged"] == 4
    assert tracking["limit_violations"] == 0 and tracking["capture_violations"] == 0
    assert set(tracking["ticks_to_converge"]) == {"A-close", "A-far", "B-close", "B-far"}


def test_peer_needs_position_only_and_a_known_name() -> None:
    """The mink peer is refused with r > 0, and an unknown peer is refused by name."""
    with pytest.raises(InvalidInputError, match="r"):
        run_benchmark([500], ticks=5, warmup=0, r=1.0, peer="mink", tracking=False)
    with pytest.raises(InvalidInputError, match="peer"):
        run_benchmark([500], ticks=5, warmup=0, peer="pink", tracking=False)


def test_peer_ratios_are_reported_when_mink_is_installed() -> None:
    """With mink installed, --peer mink adds mink_osqp and mink_daqp tick times and their p50 ratios."""
    pytest.importorskip("mink", reason="mink is not installed (pip install 'iiwa-mj[compare]')")
    result = run_benchmark([500], ticks=30, warmup=5, peer="mink", tracking=False)
    assert set(result["peers"]) == {"mink_osqp", "mink_daqp"}
    for name, peer in result["peers"].items():
        assert set(peer["tick_us"]) == PERCENTILE_KEYS
        assert result["peer_ratio_p50"][name] == pytest.approx(peer["tick_us"]["p50"] / result["peer_baseline_us"])


def test_default_window_is_the_same_control_time_at_every_rate() -> None:
    """Unless ticks are given, every rate times DEFAULT_WINDOW_S of control after DEFAULT_WARMUP_S: the same motion."""
    assert ticks_for(500, None, None) == (5000, 500)
    for rate in (100, 200, 1000, 2000):
        timed, untimed = ticks_for(rate, None, None)
        assert timed / rate == DEFAULT_WINDOW_S and untimed / rate == DEFAULT_WARMUP_S
    assert ticks_for(2000, 30, 0) == (30, 0)


@pytest.mark.parametrize(
    ("args", "flag"),
    [(["--rate", "0"], "--rate"), (["--ticks", "0"], "--ticks"), (["--warmup", "-1"], "--warmup")],
    ids=["rate 0", "ticks 0", "warmup negative"],
)
def test_bad_bench_numbers_name_their_own_flag(args: list[str], flag: str, capsys: pytest.CaptureFixture[str]) -> None:
    """A bad rate, tick count or warm-up is refused with exit 2 and one line naming that flag and what is accepted."""
    assert main(["bench", "--no-tracking", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"error: {flag}" in err[0] and "accepted" in err[0]


def test_a_peer_gets_each_stretch_of_timed_ticks_as_it_is_timed(arm: ArmModel) -> None:
    """after_stretch sees the timed ticks' rows in order, PEER_STRETCH_TICKS at a time, the last stretch short."""
    seen: list[tuple[np.ndarray, np.ndarray]] = []
    ticks = 2 * PEER_STRETCH_TICKS + 17
    result, q_rows, goal_rows = bench_rate(
        arm, 500, ticks=ticks, warmup=5, fixture="none", after_stretch=lambda q, g: seen.append((q.copy(), g.copy()))
    )
    assert [len(q) for q, _ in seen] == [PEER_STRETCH_TICKS, PEER_STRETCH_TICKS, 17]
    np.testing.assert_array_equal(np.vstack([q for q, _ in seen]), q_rows)
    np.testing.assert_array_equal(np.vstack([g for _, g in seen]), goal_rows)
    assert result.ticks == ticks and result.realtime_factor > 0
