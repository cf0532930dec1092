"""The benchmark as text: per rate its phases and tick against floor, the tracking table, the peers, the paths, ratios.

Both functions read the JSON document (:class:`~iiwa_mj.bench.result.BenchJson`)
rather than the in-memory results, so that a result saved by ``iiwa-mj bench
--json`` (an older one too) reads and compares as a fresh one does.
"""

from __future__ import annotations

from collections.abc import Sequence

from iiwa_mj.bench.paths import PathFiguresJson, PathsJson
from iiwa_mj.bench.result import BenchJson, PercentilesJson, RateJson, SettingsJson
from iiwa_mj.bench.task import DEFAULT_WARMUP_S, DEFAULT_WINDOW_S
from iiwa_mj.bench.timer import TICK_PHASES


def _row(name: str, p: PercentilesJson) -> str:
    return f"  {name:<24} {p['p50']:>8.1f} {p['p95']:>8.1f} {p['p99']:>8.1f} {p['max']:>8.1f}"


def window_text(settings: SettingsJson) -> str:
    """What each rate timed, from a result's settings: '10 s of control per rate after 1 s warm-up', say.

    Results saved before the window was counted in seconds hold only ``ticks`` and ``warmup``.
    """
    if settings.get("ticks") is not None:
        ticks = f"{settings['ticks']} ticks"
    else:
        ticks = f"{settings.get('window_s') or DEFAULT_WINDOW_S:g} s of control"
    if settings.get("warmup") is not None:
        warmup = f"{settings['warmup']}"
    else:
        warmup = f"{settings.get('warmup_s') or DEFAULT_WARMUP_S:g} s"
    return f"{ticks} per rate after {warmup} warm-up"


def format_report(result: BenchJson) -> str:
    """The benchmark as text: per rate, phases and tick against floor; then the sweep and the peers."""
    lines = _header_lines(result)
    for rate in result["rates"]:
        lines.append("")
        lines.extend(_rate_lines(rate))
    lines.append("")
    lines.extend(_tracking_lines(result["rates"]))
    if "peers" in result:
        lines.append("")
        lines.extend(_peer_lines(result))
    if "paths" in result:
        lines.append("")
        lines.extend(path_lines(result["paths"]))
    return "\n".join(lines)


def _header_lines(result: BenchJson) -> list[str]:
    """What was timed, and where."""
    settings = result["settings"]
    grid = settings["fixture_grid"]
    return [
        f"iiwa-mj bench: {settings.get('arm', 'iiwa14')}, {window_text(settings)}, "
        f"r = {settings['r']}, fixture {settings['fixture']}"
        + (f" {grid[0]}x{grid[1]}" if grid else "")
        + (", collision rows on" if settings.get("collisions") else ", collision rows off"),
        f"cpu: {result['cpu']} ({result['cores']} cores); "
        + ", ".join(f"{k} {v}" for k, v in result["versions"].items()),
    ]


def _rate_lines(rate: RateJson) -> list[str]:
    """One rate's phases, tick, floor and its parts, and what the collision rows cost."""
    lines = [f"{rate['rate_hz']} Hz control [us]        p50      p95      p99      max   ({rate['ticks']} ticks)"]
    for name, p in rate["phases_us"].items():
        tag = "" if name in TICK_PHASES else "  (not in tick)"
        lines.append(_row(name + tag, p))
    lines.append(_row("tick", rate["tick_us"]))
    distance = rate.get("distance_alone_us")
    lines.append(_row("floor: jacSite + OSQP" + (" + dist." if distance else ""), rate["floor_us"]))
    lines.append(_row("  mj_jacSite alone", rate["jacobian_alone_us"]))
    if distance:
        lines.append(_row("  distance queries alone", distance))
    lines.append(_row("  OSQP's own timers", rate["osqp_internal_us"]))
    lines.append(_row("OSQP iterations", rate["osqp_iterations"]))
    tick, floor = rate["tick_us"], rate["floor_us"]
    lines.append(
        f"  tick / floor p50 {tick['p50'] / floor['p50']:.2f}; tick p99 / p50 {tick['p99'] / tick['p50']:.2f}; "
        f"{rate['ticks_per_s']:.0f} ticks/s; whole loop {rate['realtime_factor']:.1f}x real time; "
        f"held {rate['holds']}"
    )
    bare = rate.get("tick_without_rows_us")
    bare_floor = rate.get("floor_without_rows_us")
    if bare and bare_floor:
        lines.append(
            f"  collision rows: tick p50 {tick['p50']:.1f} us against {bare['p50']:.1f} us without them "
            f"(the same motion, timed just after): {tick['p50'] / bare['p50']:.2f}x; without them "
            f"tick / floor p50 {bare['p50'] / bare_floor['p50']:.2f}"
        )
    return lines


def _tracking_lines(rates: Sequence[RateJson]) -> list[str]:
    """The table of every rate's tick against floor and, where run, how its scenarios went."""
    tracked = next((rate["tracking"] for rate in rates if rate["tracking"]), None)
    names = " ".join(tracked["ticks_to_converge"]) if tracked else "A-close A-far B-close B-far"
    lines = [
        f"rate   tick p50  p99  floor p50  converged  ticks ({names})  final [mm]  "
        "worst<3mm [mm]  limit viol.  3mm viol.  fixture gave"
    ]
    for rate in rates:
        t = rate["tracking"]
        tick, floor = rate["tick_us"], rate["floor_us"]
        if t is None:
            lines.append(f"{rate['rate_hz']:>4}  {tick['p50']:>8.1f} {tick['p99']:>5.1f} {floor['p50']:>9.1f}")
            continue
        ticks = " ".join(f"{v:>5}" for v in t["ticks_to_converge"].values())
        lines.append(
            f"{rate['rate_hz']:>4}  {tick['p50']:>8.1f} {tick['p99']:>5.1f} {floor['p50']:>9.1f}  {t['converged']:>5}/4"
            f"  {ticks:>38}  {1e3 * t['max_final_error_m']:>10.4f}  {1e3 * t['max_error_after_capture_m']:>14.3f}"
            f"  {t['limit_violations']:>11}  {t['capture_violations']:>9}  {t['fixture_slack_ticks']:>12}"
        )
    return lines


def _peer_lines(result: BenchJson) -> list[str]:
    """Each peer's tick beside ours (tick plus forward kinematics), as a ratio at p50."""
    lines = [
        f"peer on the same task and limits, {result['rates'][0]['rate_hz']} Hz "
        f"(ours: tick + forward kinematics = {result['peer_baseline_us']:.1f} us p50)"
    ]
    for name, p in result["peers"].items():
        lines.append(
            _row(name, p["tick_us"])
            + f"   {result['peer_ratio_p50'][name]:.1f}x ours at p50"
            + (f", {p['failures']} failed" if p["failures"] else "")
        )
    return lines


def _side(figures: PathFiguresJson) -> str:
    """RMS, p95 and max [mm] and lag [ms] of one side of a path row."""
    return (
        f"{1e3 * figures['rms_m']:>8.3f} {1e3 * figures['p95_m']:>7.3f} {1e3 * figures['max_m']:>7.3f}"
        f" {1e3 * figures['lag_s']:>7.1f}"
    )


def path_lines(paths: PathsJson) -> list[str]:
    """The path table: per path and speed our RMS, p95, max and lag, our clock's slowest rate, mink's, the ratio.

    Under it one line on the limits kept and one on what the mink row is (or that ours ran alone).
    """
    peer = paths["peer"]
    lines = [
        f"path tracking at {paths['rate_hz']} Hz, r = 0, collision rows {'on' if paths['collisions'] else 'off'}: "
        f"the tip from rest on the path's first point, its distance to the goal from {paths['track_from_s']:g} s "
        "to the path's end",
        "path    speed [m/s]   ours: RMS     p95     max [mm]  lag [ms]  clock min"
        + ("   mink: RMS     p95     max [mm]  lag [ms]  mink / ours" if peer else ""),
    ]
    violations, failures = [0, 0], [0, 0]
    for row in paths["rows"]:
        line = f"{row['path']:<7} {row['speed_m_s']:>11.2f}   {_side(row['ours'])}  {row['time_scale_min']:>9.2f}"
        violations[0] += row["ours"]["limit_violations"]
        failures[0] += row["ours"]["failures"]
        mink = row["mink"]
        if mink is not None:
            line += f"   {_side(mink)}  {row['mink_over_ours']:>11.1f}"
            violations[1] += mink["limit_violations"]
            failures[1] += mink["failures"]
        lines.append(line)
    kept = f"limit violations: ours {violations[0]}" + (f", mink {violations[1]}" if peer else "")
    kept += f"; ticks held: ours {failures[0]}" + (f", mink unsolved {failures[1]}" if peer else "")
    kept += "; clock min < 1: our goal's clock slowed to fit the speed limits" + (" (mink's never is)" if peer else "")
    lines.append(kept)
    if peer:
        lines.append(
            f"mink: {peer}'s solve_ik toward the goal through the same position servos, data.ctrl = configuration.q "
            "+ a static gravity offset (its actuator example's law): mink's best physical use here, which trails "
            "the goal by the servos' lag; ours leads the tip by the goal's motion (v + tau a)"
        )
    else:
        lines.append("ours alone (with --peer mink, mink on the same paths through the same servos beside it)")
    return lines


def format_comparison(result: BenchJson, baseline: BenchJson) -> str:
    """Ratios of this result to a saved one (new / old), rate by rate."""
    old_rates = {r["rate_hz"]: r for r in baseline.get("rates", [])}
    lines = ["against the saved result (new / old)           p50      p95      p99      max"]
    for rate in result["rates"]:
        old = old_rates.get(rate["rate_hz"])
        if old is None:
            lines.append(f"{rate['rate_hz']} Hz: not in the saved result")
            continue
        if rate.get("ticks") != old.get("ticks"):
            lines.append(
                f"  {rate['rate_hz']:>4} Hz timed {rate.get('ticks')} ticks, the saved result "
                f"{old.get('ticks')}: not the same stretch of motion"
            )
        for key, new_p, old_p in (
            ("tick_us", rate["tick_us"], old["tick_us"]),
            ("floor_us", rate["floor_us"], old["floor_us"]),
        ):
            lines.append(f"  {rate['rate_hz']:>4} Hz {key:<32} {_ratios(new_p, old_p)}")
        for name in rate["phases_us"]:
            if name in old["phases_us"]:
                cells = _ratios(rate["phases_us"][name], old["phases_us"][name])
                lines.append(f"  {rate['rate_hz']:>4} Hz   {name:<30} {cells}")
    old_peers = baseline.get("peers", {})
    for name, peer in result.get("peers", {}).items():
        if name in old_peers:
            lines.append(f"  peer {name:<34} {peer['tick_us']['p50'] / old_peers[name]['tick_us']['p50']:>8.2f}")
    return "\n".join(lines)


def _ratios(new: PercentilesJson, old: PercentilesJson) -> str:
    """``new / old`` at each percentile, as the comparison's cells."""
    ratios = (new["p50"] / old["p50"], new["p95"] / old["p95"], new["p99"] / old["p99"], new["max"] / old["max"])
    return " ".join(f"{ratio:>8.2f}" for ratio in ratios)
