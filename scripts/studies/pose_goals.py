"""The pose-goal study (issue 22): ours and mink to seeded goal poses the arm can take, side by side.

Goals are the tip pose (position and the tip site frame's orientation) of a
random configuration uniform in the central 90 % of every joint range, kept
only if every floor, self and obstacle pair is 20 mm apart there, the tool
included (:mod:`iiwa_mj.bench.pose_goals`): reachable by construction. Starts
are the arm's default start (``q0``) or, one per goal, a random configuration
drawn by the same rule (``random``); the goals are the same whichever starts
are asked for. Each goal is run by ours (``simulate`` of a ``RunConfig`` with
``goal_quat``, or ``goal_axis``, the frame's z axis, for ``--kind axis``;
collision rows on, 500 Hz, 10 s, ``record_every=0``) and by mink
(:func:`iiwa_mj.bench.pose_loop.mink_to_pose`: mink's FrameTask, or FrameTask
and AxisAlignTask, through the same servos, converged at the same
tolerances), in a pool of worker processes.

    python scripts/studies/pose_goals.py --arm iiwa14 --goals 1000 --kind pose --starts q0 random --out DIR
    python scripts/studies/pose_goals.py --goals 1000 --kind axis --starts q0 random --out DIR
    python scripts/studies/pose_goals.py --arm panda_like --goals 300 --no-mink --out DIR
    python scripts/studies/pose_goals.py --goals 20 --starts q0   # a quick look

The table has a row per start and side; ``--out`` writes every run (its
start, goal, status and errors) to ``DIR/pose_goals_<arm>_<kind>.json`` so
that failures can be listed, and the first failures are printed.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import sys
import time
from pathlib import Path

import numpy as np

# Run as a script, this folder is on sys.path: the any-start study's statuses and violation rule.
from any_start import LIMIT_TOLERANCE_RAD, STATUSES, run_in_pool

from iiwa_mj.arm.loader import load_arm
from iiwa_mj.arm.model import ArmModel
from iiwa_mj.arm.profile import load_profile
from iiwa_mj.arm.spec import BUILTIN_ARM, ArmSpec
from iiwa_mj.bench.pose_goals import PoseGoal, clear_configurations, pose_goals
from iiwa_mj.bench.pose_loop import mink_to_pose
from iiwa_mj.control.collision.guard import DEFAULT_SAFETY_M
from iiwa_mj.control.fixture import CAPTURE_RADIUS_M
from iiwa_mj.control.orientation import CONE_RADIUS_DEG
from iiwa_mj.errors import IiwaMjError
from iiwa_mj.sim.config import RunConfig
from iiwa_mj.sim.simulate import simulate

ARMS_DIR = Path(__file__).resolve().parents[2] / "models" / "arms"
ARMS = ("iiwa14", "panda_like", "ur5e_like")
KINDS = ("pose", "axis")
STARTS = ("q0", "random")
SIDES = ("ours", "mink")


@dataclasses.dataclass(frozen=True)
class StudyRun:
    """One run of the study: which goal, from which start, of which arm and kind."""

    index: int
    arm: str
    kind: str
    start: str
    q0: tuple[float, ...]
    goal: PoseGoal


def arm_spec(name: str) -> ArmSpec:
    """The arm a name of :data:`ARMS` stands for: the built-in iiwa 14 or a profile of models/arms."""
    return BUILTIN_ARM if name == "iiwa14" else load_profile(ARMS_DIR / f"{name}.toml")


@functools.lru_cache(maxsize=4)
def loaded_arm(name: str) -> ArmModel:
    """The arm, loaded once per process."""
    return load_arm(arm_spec(name))


def draw(arm_name: str, goals: int, kind: str, starts: list[str], seed: int) -> list[StudyRun]:
    """The study's runs: each goal from each start asked for; the goals do not depend on the starts."""
    arm = loaded_arm(arm_name)
    poses = pose_goals(arm, goals, np.random.default_rng([seed, 0]))
    randoms = clear_configurations(arm, goals, np.random.default_rng([seed, 1])) if "random" in starts else None
    q0 = tuple(float(v) for v in arm.q_start)
    runs = []
    for start in starts:
        for i, goal in enumerate(poses):
            q = q0 if start == "q0" or randoms is None else tuple(float(v) for v in randoms[i])
            runs.append(StudyRun(i, arm_name, kind, start, q, goal))
    return runs


def config_of(run: StudyRun) -> RunConfig:
    """The run's config: collision rows on, 500 Hz, 10 s (the defaults), the summary only."""
    arm = loaded_arm(run.arm)
    return RunConfig(
        goal=run.goal.position,
        goal_quat=run.goal.quat if run.kind == "pose" else None,
        goal_axis=run.goal.axis if run.kind == "axis" else None,
        q0=run.q0,
        arm=arm.spec,
        collisions=True,
        record_every=0,
    )


def run_ours(run: StudyRun) -> dict[str, object]:
    """Our controller on the run: the summary's figures the table reads."""
    try:
        summary = simulate(config_of(run), loaded_arm(run.arm)).summary.to_dict()
    except IiwaMjError as err:
        return {"status": "error", "converged": False, "error": f"{type(err).__name__}: {err}"}
    keys = (
        "status", "converged", "sim_time_s", "final_error_m", "final_orientation_error_deg",
        "max_error_after_capture_m", "max_orientation_error_after_capture_deg", "min_limit_margin_rad",
        "max_speed_ratio", "holds", "recoveries", "min_distance_floor_m", "min_distance_self_m",
        "min_distance_obstacle_m", "limited_joints",
    )  # fmt: skip
    out = {key: summary.get(key) for key in keys}
    out["time_to_converge_s"] = summary["sim_time_s"] if summary["converged"] else None
    margin, speed = float(summary["min_limit_margin_rad"]), float(summary["max_speed_ratio"])  # type: ignore[arg-type]
    out["limit_violations"] = int(margin < -LIMIT_TOLERANCE_RAD) + int(speed > 1.0 + LIMIT_TOLERANCE_RAD)
    return out


def run_mink(run: StudyRun) -> dict[str, object]:
    """mink's closed loop on the run."""
    try:
        return mink_to_pose(config_of(run), loaded_arm(run.arm)).to_dict()
    except IiwaMjError as err:
        return {"status": "error", "converged": False, "error": f"{type(err).__name__}: {err}"}


def one(run: StudyRun, mink: bool) -> dict[str, object]:
    """Both sides on one run, as a row of the JSON."""
    out: dict[str, object] = {
        "index": run.index, "start": run.start, "q0": list(run.q0), "goal": run.goal.to_dict(), "ours": run_ours(run),
    }  # fmt: skip
    if mink:
        out["mink"] = run_mink(run)
    return out


def run_all(runs: list[StudyRun], mink: bool, workers: int) -> list[dict[str, object]]:
    """Every run in a pool of ``workers`` processes, a progress line on stderr; rows in the runs' order."""
    return run_in_pool(one, [(run, mink) for run in runs], workers)


def _values(rows: list[dict[str, object]], key: str) -> np.ndarray:
    return np.array([float(v) for row in rows if (v := row.get(key)) is not None], dtype=float)


def _pair(values: np.ndarray, scale: float, digits: int) -> str:
    if not values.size:
        return "-"
    return f"{scale * np.median(values):.{digits}f} / {scale * values.max():.{digits}f}"


def table_row(start: str, side: str, rows: list[dict[str, object]]) -> str:
    """One row of the table: a start's runs on one side."""
    n = len(rows)
    converged = sum(bool(row["converged"]) for row in rows)
    names = dict.fromkeys([*STATUSES, *(str(row["status"]) for row in rows)])  # any new status too
    counts = {s: sum(row["status"] == s for row in rows) for s in names}
    statuses = ", ".join(f"{s} {k}" for s, k in counts.items() if k and s != "converged") or "-"
    times = _values(rows, "time_to_converge_s")
    time_cells = f"{np.median(times):.2f} | {np.percentile(times, 95):.2f}" if times.size else "- | -"
    capture_m, capture_deg = (
        _values(rows, "max_error_after_capture_m"),
        _values(rows, "max_orientation_error_after_capture_deg"),
    )
    capture = (f"{1e3 * capture_m.max():.3f} mm / " if capture_m.size else "- / ") + (
        f"{capture_deg.max():.3f} deg" if capture_deg.size else "-"
    )
    ticks = [row["tick_us"] for row in rows if isinstance(row.get("tick_us"), dict)]
    tick = (
        f"{np.median([t['p50'] for t in ticks]):.0f} / {np.median([t['p99'] for t in ticks]):.0f}" if ticks else "-"
    )  # fmt: skip
    cells = [
        start, side, str(n), f"{converged} ({100.0 * converged / n:.1f} %)", statuses, time_cells,
        _pair(_values(rows, "final_error_m"), 1e3, 4), _pair(_values(rows, "final_orientation_error_deg"), 1.0, 4),
        capture, str(sum(int(row.get("limit_violations") or 0) > 0 for row in rows)), tick,
    ]  # fmt: skip
    return "| " + " | ".join(cells) + " |"


def checks(rows: list[dict[str, object]]) -> list[str]:
    """Our run's clearance against d_s and every side's runs that left 3 mm or 1 deg once inside."""
    lines = []
    ours = [row["ours"] for row in rows]
    for kind in ("floor", "self", "obstacle"):
        values = _values(ours, f"min_distance_{kind}_m")  # type: ignore[arg-type]
        if values.size:
            d_s = f"d_s {1e3 * DEFAULT_SAFETY_M:g} mm"
            lines.append(f"ours: nearest {kind} pair over every run {1e3 * values.min():.3f} mm ({d_s})")
    if lines:
        lines.append("  (a kind of pair that never came within its detection distance reads that distance)")
    for side in SIDES:
        group = [row[side] for row in rows if side in row]
        if not group:
            continue
        left_m = sum(float(r.get("max_error_after_capture_m") or 0.0) > CAPTURE_RADIUS_M for r in group)  # type: ignore[union-attr]
        left_deg = sum(float(r.get("max_orientation_error_after_capture_deg") or 0.0) > CONE_RADIUS_DEG for r in group)  # type: ignore[union-attr]
        lines.append(f"{side}: {left_m} runs left 3 mm and {left_deg} runs left 1 deg after first inside")
    return lines


def failures(rows: list[dict[str, object]], limit: int = 20) -> list[str]:
    """The first ``limit`` runs that did not converge, per side."""
    lines = []
    for side in SIDES:
        failed = [row for row in rows if side in row and not row[side]["converged"]]  # type: ignore[index]
        for row in failed[:limit]:
            r = row[side]
            error = r.get("final_error_m")  # type: ignore[union-attr]
            turned = r.get("final_orientation_error_deg")  # type: ignore[union-attr]
            lines.append(
                f"  {side} goal {row['index']} from {row['start']}: {r['status']}"  # type: ignore[index]
                + (f", {1e3 * float(error):.3f} mm" if error is not None else "")
                + (f", {float(turned):.3f} deg" if turned is not None else "")
                + (f", joints on limits {r['limited_joints']}" if r.get("limited_joints") else "")  # type: ignore[union-attr,index]
                + (f" ({r['error']})" if r.get("error") else "")  # type: ignore[union-attr,index]
            )
        if len(failed) > limit:
            lines.append(f"  {side}: {len(failed) - limit} more")
    return lines


def main(argv: list[str] | None = None) -> int:
    """Draws the runs, runs them, prints the table (and writes the JSON with ``--out``)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--arm", choices=ARMS, default="iiwa14", help="the arm (default iiwa14)")
    parser.add_argument("--goals", type=int, default=20, help="goal poses (default 20)")
    parser.add_argument("--kind", choices=KINDS, default="pose", help="full pose or tool axis (default pose)")
    parser.add_argument("--starts", choices=STARTS, nargs="+", default=["q0"], help="starts (default q0)")
    parser.add_argument("--seed", type=int, default=1, help="seed (default 1)")
    parser.add_argument("--no-mink", action="store_true", help="ours only")
    parser.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    parser.add_argument("--out", type=Path, default=None, metavar="DIR", help="write every run to DIR as JSON")
    args = parser.parse_args(argv)
    if args.goals < 1 or args.workers < 1:
        parser.error("--goals and --workers take a whole number >= 1")
    runs = draw(args.arm, args.goals, args.kind, list(dict.fromkeys(args.starts)), args.seed)
    start = time.perf_counter()
    rows = run_all(runs, not args.no_mink, args.workers)
    print(
        f"{len(runs)} runs in {time.perf_counter() - start:.1f} s ({args.arm}, {args.kind} goals, seed {args.seed}, "
        "500 Hz, collision rows on, 10 s; tolerances 0.1 mm and 0.1 deg)\n"
    )
    print(
        "| start | side | runs | converged | other statuses | time p50 [s] | time p95 [s] | final error p50 / max [mm] "
        "| final orientation p50 / max [deg] | max after capture | runs with limit violations | tick p50 / p99 [us] |"
    )
    print("|---|---|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|")
    for start_kind in dict.fromkeys(run.start for run in runs):
        for side in SIDES:
            group = [row[side] for row in rows if row["start"] == start_kind and side in row]
            if group:
                print(table_row(start_kind, side, group))  # type: ignore[arg-type]
    print("\nmink's tick: the median over runs of each run's p50 and p99 (ours: iiwa_mj.bench.pose_timing)")
    for line in checks(rows) + failures(rows):
        print(line)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        path = args.out / f"pose_goals_{args.arm}_{args.kind}.json"
        settings = {"arm": args.arm, "kind": args.kind, "goals": args.goals, "starts": args.starts, "seed": args.seed}
        path.write_text(json.dumps({"settings": settings, "runs": rows}, indent=1) + "\n")
        print(f"saved to {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
