"""The reach study (issue 23): position goals from random starts, the clearance audited every tick apart from the rows.

Each pair is a start and a goal configuration, both uniform in the central
90 % of every joint range with every floor, self and obstacle pair at least
20 mm apart, the tool included (:func:`iiwa_mj.bench.pose_goals.clear_configurations`);
the goal is the tip site's position at the goal configuration, kept only if
its z is at least :data:`GOAL_MIN_Z_M` (drawn again otherwise). Starts and
goals come from two seeded streams (``[seed, 1]`` and ``[seed, 0]``), so pair
``i`` is the same whichever r are asked for and whatever ``--pairs`` is above
``i``. Each pair is run at each r (the axis weight ``RunConfig.r``) on the
built-in iiwa with the run defaults: 500 Hz, collision rows on, 10 s,
position only, ``record_every=0``.

With ``--obstacles`` each pair gets one obstacle, sphere and box in turn (pair
``i`` even: a sphere), from a third stream (``[seed, 2]``): centred at the
midpoint of the start tip and the goal tip, so the straight tip path runs
through its centre, with a radius or three half-sizes uniform in
:data:`OBSTACLE_SIZE_M`, axis-aligned. An obstacle is kept only if, in the
scene with it (``RunConfig.load_arm``), both the start and the goal
configuration still have every floor, self and obstacle pair at least 20 mm
apart (``mj_geomDistance``; the tool included, and the pairs whose distance no
joint changes too), both tips are at least 20 mm outside it, and it is at
least 20 mm from the arm's geoms no joint moves (the base, which has no
obstacle pair). It may reach into the floor (a block standing on it: the floor
and the obstacle are no pair). Up to :data:`OBSTACLE_TRIES` obstacles are drawn
for a pair; if none is kept, the pair is dropped and the next start and goal of
the streams are taken, so the obstacle study's pair ``i`` is not the plain
study's (and pairs whose tips are close together are dropped more often).

Every run has an audit (:class:`ClearanceAudit`, a
:class:`~iiwa_mj.sim.loop.Observer`) that measures every floor, self and
obstacle pair of the arm, watched by the rows or proven apart, with
``mj_geomDistance`` on the measured state each tick (after ``mj_step1``),
independently of the collision rows, and keeps the nearest per kind and over
all, and the tick of it. A pair farther than :data:`AUDIT_DISTMAX_M` reads that.

    python scripts/studies/reach_study.py --pairs 1000 --r 0 1 --out DIR
    python scripts/studies/reach_study.py --obstacles --out DIR             # 500 pairs, r = 0
    python scripts/studies/reach_study.py --pairs 1000 --only 17 403 --r 1  # rerun chosen pairs
    python scripts/studies/reach_study.py --pairs 10                         # a quick look

The output is a table per r, the checks (joint limit and speed violations,
the audited nearest pair against ``d_s - 0.5 mm``, recoveries, plans and
their times where the summary has them) and every failure with its start and
goal. ``--out`` writes every run to ``DIR/reach_study.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import math
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import mujoco
import numpy as np

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.arm.obstacles import Obstacle
from iiwa_mj.bench.pose_goals import GOAL_CLEARANCE_M, clear_configurations, tip_pose
from iiwa_mj.control.collision.guard import DEFAULT_SAFETY_M
from iiwa_mj.control.collision.pairs import PAIR_KINDS, arm_geoms, default_pairs, obstacle_pairs, pair_distances
from iiwa_mj.errors import IiwaMjError
from iiwa_mj.sim.audit import AUDIT_DISTMAX_M, ClearanceAudit
from iiwa_mj.sim.config import RunConfig
from iiwa_mj.sim.simulate import simulate

# Run as a script, this folder is on sys.path: the any-start study's statuses, violation rule and pool.
from any_start import LIMIT_TOLERANCE_RAD, STATUSES, run_in_pool  # isort: skip

GOAL_MIN_Z_M = 0.1
"""Lowest goal tip height kept [m]."""

OBSTACLE_SIZE_M = (0.05, 0.12)
"""Range of an obstacle's radius or each half-size [m]."""

OBSTACLE_TRIES = 20
"""Obstacles drawn for a pair before the pair is dropped."""

AUDIT_MARGIN_M = 0.5e-3
"""A run whose audited nearest pair is below ``d_s`` less this [m] counts as breaking the safety distance."""

SUMMARY_KEYS = (
    "status", "converged", "sim_time_s", "final_error_m", "recoveries", "min_limit_margin_rad", "max_speed_ratio",
    "limited_joints", "min_distance_floor_m", "min_distance_self_m", "min_distance_obstacle_m",
)  # fmt: skip
"""The summary's figures every run keeps."""

OPTIONAL_KEYS = ("start_clearance_m", "plans", "plan_time_total_s", "plan_time_max_s", "path_length_rad", "lines")
"""Figures kept where the code under study's summary has them (None otherwise)."""

_DRAW_BATCH = 64


@dataclasses.dataclass(frozen=True)
class ReachPair:
    """A start and a goal of the study, with the pair's obstacle if any.

    Attributes:
        index: The pair's number in the draw.
        q0: The start configuration [rad].
        goal_q: The configuration the goal was taken at [rad].
        goal: The tip site's position at ``goal_q`` [m].
        obstacle: The pair's obstacle (``--obstacles``), or None.
    """

    index: int
    q0: tuple[float, ...]
    goal_q: tuple[float, ...]
    goal: tuple[float, float, float]
    obstacle: Obstacle | None = None


@functools.lru_cache(maxsize=64)
def loaded_arm(obstacle: Obstacle | None) -> ArmModel:
    """The built-in iiwa loaded with ``obstacle`` (or none), once per process and obstacle."""
    return RunConfig(goal=(0.5, 0.0, 0.5), obstacles=() if obstacle is None else (obstacle,)).load_arm()


def _stream(arm: ArmModel, rng: np.random.Generator) -> Iterator[np.ndarray]:
    """Clear configurations one by one, in the order drawn (the same prefix whatever is taken of it)."""
    while True:
        yield from clear_configurations(arm, _DRAW_BATCH, rng)


def _goal_stream(arm: ArmModel, rng: np.random.Generator) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """Goal configurations with their tip positions, those whose tip is below ``GOAL_MIN_Z_M`` left out."""
    for q in _stream(arm, rng):
        tip, _ = tip_pose(arm, q)
        if tip[2] >= GOAL_MIN_Z_M:
            yield q, tip


def _point_outside(obstacle: Obstacle, point: np.ndarray) -> float:
    """How far ``point`` is outside ``obstacle`` [m] (negative inside)."""
    offset = point - np.asarray(obstacle.center)
    if obstacle.kind == "sphere":
        return float(np.linalg.norm(offset)) - obstacle.size[0]
    excess = np.abs(offset) - np.asarray(obstacle.size)
    return float(np.linalg.norm(np.maximum(excess, 0.0))) + min(float(excess.max()), 0.0)


def _obstacle_kept(obstacle: Obstacle, q0: np.ndarray, goal_q: np.ndarray, tips: tuple[np.ndarray, ...]) -> bool:
    """Whether ``obstacle`` leaves the pair valid (module docstring): both poses and tips clear, the base too.

    Every floor, self and obstacle pair is measured, not only :func:`~iiwa_mj.bench.pose_goals.clearance_pairs`:
    that rule leaves out pairs whose distance no joint changes (an obstacle and link 1, a capsule about
    joint 1's axis), which an obstacle may overlap all the same.
    """
    if min(_point_outside(obstacle, tip) for tip in tips) < GOAL_CLEARANCE_M:
        return False
    arm = loaded_arm(obstacle)
    distmax = 2.0 * GOAL_CLEARANCE_M
    pairs = default_pairs(arm) + obstacle_pairs(arm, arm.obstacle_geoms)
    if float(pair_distances(arm, pairs, np.stack([q0, goal_q]), distmax).min()) < GOAL_CLEARANCE_M:
        return False
    model = arm.model
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    fixed = [g for g in arm_geoms(arm) if int(model.body_weldid[model.geom_bodyid[g]]) == 0]
    return all(
        mujoco.mj_geomDistance(model, data, o, g, distmax, None) >= GOAL_CLEARANCE_M
        for o in arm.obstacle_geoms
        for g in fixed
    )


def _draw_obstacle(kind: str, center: np.ndarray, rng: np.random.Generator) -> Obstacle:
    low, high = OBSTACLE_SIZE_M
    size = (float(rng.uniform(low, high)),) if kind == "sphere" else tuple(float(v) for v in rng.uniform(low, high, 3))
    x, y, z = (float(v) for v in center)
    return Obstacle(kind, (x, y, z), size)


def draw(pairs: int, seed: int, obstacles: bool) -> list[ReachPair]:
    """The study's pairs (module docstring); the same whichever r are run."""
    arm = loaded_arm(None)
    starts = _stream(arm, np.random.default_rng([seed, 1]))
    goals = _goal_stream(arm, np.random.default_rng([seed, 0]))
    obstacle_rng = np.random.default_rng([seed, 2])
    out: list[ReachPair] = []
    while len(out) < pairs:
        q0 = next(starts)
        goal_q, goal = next(goals)
        obstacle = None
        if obstacles:
            start_tip, _ = tip_pose(arm, q0)
            kind = "sphere" if len(out) % 2 == 0 else "box"
            for _ in range(OBSTACLE_TRIES):
                candidate = _draw_obstacle(kind, 0.5 * (start_tip + goal), obstacle_rng)
                if _obstacle_kept(candidate, q0, goal_q, (start_tip, goal)):
                    obstacle = candidate
                    break
            if obstacle is None:
                continue
        x, y, z = (float(v) for v in goal)
        start_q, end_q = tuple(float(v) for v in q0), tuple(float(v) for v in goal_q)
        out.append(ReachPair(len(out), start_q, end_q, (x, y, z), obstacle))
    return out


def one(pair: ReachPair, r: float) -> dict[str, object]:
    """One run of the study: the pair at ``r``, as a row of the JSON."""
    row: dict[str, object] = {
        "index": pair.index, "r": r, "q0": list(pair.q0), "goal": list(pair.goal), "goal_q": list(pair.goal_q),
        "obstacle": None if pair.obstacle is None else pair.obstacle.to_dict(),
    }  # fmt: skip
    audit = ClearanceAudit()
    start = time.perf_counter()
    try:
        config = RunConfig(
            goal=pair.goal,
            q0=pair.q0,
            r=r,
            obstacles=() if pair.obstacle is None else (pair.obstacle,),
            collisions=True,
            record_every=0,
        )
        summary = simulate(config, loaded_arm(pair.obstacle), observers=[audit]).summary.to_dict()
    except IiwaMjError as err:
        row.update(status="error", converged=False, error=f"{type(err).__name__}: {err}")
        return row
    row["wall_s"] = time.perf_counter() - start
    row.update({key: summary.get(key) for key in SUMMARY_KEYS + OPTIONAL_KEYS})
    row["audit"] = audit.to_dict()
    return row


def run_all(jobs: list[tuple[ReachPair, float]], workers: int) -> list[dict[str, object]]:
    """Every run in a pool of ``workers`` processes, a progress line on stderr; rows in the jobs' order."""
    return run_in_pool(one, jobs, workers)


def _values(rows: list[dict[str, object]], key: str) -> np.ndarray:
    return np.array([float(v) for row in rows if (v := row.get(key)) is not None], dtype=float)  # type: ignore[arg-type]


def _spread(values: np.ndarray, digits: int = 2) -> str:
    if not values.size:
        return "-"
    p50, p95 = np.median(values), np.percentile(values, 95)
    return f"{p50:.{digits}f} / {p95:.{digits}f} / {values.max():.{digits}f}"


def table_row(r: float, rows: list[dict[str, object]]) -> str:
    """One row of the table: the runs at one r."""
    n = len(rows)
    converged = sum(bool(row["converged"]) for row in rows)
    names = dict.fromkeys([*STATUSES, *(str(row["status"]) for row in rows)])
    counts = {s: sum(row["status"] == s for row in rows) for s in names}
    statuses = ", ".join(f"{s} {k}" for s, k in counts.items() if k and s != "converged") or "-"
    times = _values([row for row in rows if row["converged"]], "sim_time_s")
    time_cells = f"{np.median(times):.2f} | {np.percentile(times, 95):.2f}" if times.size else "- | -"
    return f"| {r:g} | {n} | {converged} ({100.0 * converged / n:.1f} %) | {statuses} | {time_cells} |"


def _audit_min(row: dict[str, object], kind: str = "all") -> float | None:
    audit = row.get("audit")
    if not isinstance(audit, dict) or kind not in audit:
        return None
    return float(audit[kind]["min_m"])


def checks(rows: list[dict[str, object]]) -> list[str]:
    """Limits, speeds, the audited clearance against ``d_s``, recoveries and plans over every run."""
    done = [row for row in rows if row["status"] != "error"]
    lines = [f"{len(done)} runs done, {len(rows) - len(done)} errors"]
    margins, speeds = _values(done, "min_limit_margin_rad"), _values(done, "max_speed_ratio")
    if margins.size:
        limit_bad = int(np.count_nonzero(margins < -LIMIT_TOLERANCE_RAD))
        speed_bad = int(np.count_nonzero(speeds > 1.0 + LIMIT_TOLERANCE_RAD))
        lines.append(
            f"joint limit violations: {limit_bad} (smallest margin {margins.min():.3g} rad); "
            f"speed violations: {speed_bad} (largest speed ratio {speeds.max():.6f})"
        )
    floor_m = DEFAULT_SAFETY_M - AUDIT_MARGIN_M
    nearest = [(m, row) for row in done if (m := _audit_min(row)) is not None]
    if nearest:
        m, row = min(nearest, key=lambda item: item[0])
        audit = row["audit"]["all"]  # type: ignore[index]
        below = [row for m, row in nearest if m < floor_m]
        lines.append(
            f"audit: nearest pair over every run {1e3 * m:.3f} mm (pair {row['index']}, r {row['r']:g}, "
            f"{audit['pair']} at tick {audit['tick']}); runs below d_s - 0.5 mm = {1e3 * floor_m:g} mm: {len(below)}"
        )
        per_kind = []
        for kind in PAIR_KINDS:
            values = [v for row in done if (v := _audit_min(row, kind)) is not None]
            if values:
                per_kind.append(f"{kind} {1e3 * min(values):.3f} mm")
        reads = f"a kind never within {1e3 * AUDIT_DISTMAX_M:g} mm reads it"
        lines.append(f"audit per kind: {', '.join(per_kind)} ({reads})")
        for row in below:
            audit = row["audit"]["all"]  # type: ignore[index]
            lines.append(
                f"  below: pair {row['index']} r {row['r']:g}: {1e3 * audit['min_m']:.3f} mm, {audit['pair']} "
                f"at tick {audit['tick']} ({row['status']})"
            )
    recovered = [row for row in done if int(row.get("recoveries") or 0) > 0]  # type: ignore[call-overload]
    lines.append(
        f"runs with recoveries: {len(recovered)} ({sum(int(row['recoveries']) for row in recovered)} recoveries, "  # type: ignore[call-overload]
        f"{sum(bool(row['converged']) for row in recovered)} of those runs converged)"
    )
    if any(row.get("plans") is not None for row in done):
        planned = [row for row in done if int(row.get("plans") or 0) > 0]  # type: ignore[call-overload]
        plans = sum(int(row["plans"]) for row in planned)  # type: ignore[call-overload]
        lines.append(
            f"runs with plans: {len(planned)} ({plans} plans, {sum(bool(row['converged']) for row in planned)} "
            "of those runs converged)"
        )
        per_plan = np.array(
            [float(row["plan_time_total_s"]) / int(row["plans"]) for row in planned if row.get("plan_time_total_s")],  # type: ignore[arg-type,call-overload]
        )
        longest = _values(planned, "plan_time_max_s")
        lines.append(
            f"plan time p50 / p95 / max [ms]: mean per plan of each run {_spread(1e3 * per_plan)}; "
            f"longest plan of each run {_spread(1e3 * longest)}"
        )
        on_lines = [row for row in recovered if int(row.get("lines") or 0) > 0 and not int(row.get("plans") or 0)]  # type: ignore[call-overload]
        lines.append(
            f"runs whose recoveries took certified lines only: {len(on_lines)} "
            f"({sum(bool(row['converged']) for row in on_lines)} converged); runs with a plan: {len(planned)}; "
            f"runs with recoveries on neither (none found, or no collisions): "
            f"{len(recovered) - len(on_lines) - len(planned)}"
        )
        lengths = _values(planned, "path_length_rad")
        if lengths.size:
            lines.append(f"planned path length p50 / p95 / max [rad]: {_spread(lengths, 2)}")
    values = _values(done, "start_clearance_m")
    if values.size:
        lines.append(f"start_clearance_m p50 / p95 / max: {_spread(values, 4)} (min {values.min():.4f})")
    return lines


def failures(rows: list[dict[str, object]]) -> list[str]:
    """Every run that did not converge, with what reruns it."""
    lines = []
    for row in rows:
        if row["converged"]:
            continue
        error = row.get("final_error_m")
        obstacle = row.get("obstacle")
        lines.append(
            f"  pair {row['index']} r {row['r']:g}: {row['status']}"
            + (f", {1e3 * float(error):.3f} mm" if error is not None else "")  # type: ignore[arg-type]
            + f", recoveries {row.get('recoveries')}"
            + (f", plans {row['plans']}" if row.get("plans") is not None else "")
            + (f", joints on limits {list(row['limited_joints'])}" if row.get("limited_joints") else "")  # type: ignore[call-overload]
            + (f" ({row['error']})" if row.get("error") else "")
            + f"\n    q0 {_rounded(row['q0'])} goal {_rounded(row['goal'])}"
            + (f" obstacle {_described(obstacle)}" if isinstance(obstacle, dict) else "")
        )
    return lines or ["  none"]


def _rounded(values: object) -> list[float]:
    return [round(float(v), 6) for v in values]  # type: ignore[attr-defined]


def _described(obstacle: dict[str, object]) -> str:
    """An obstacle as its command-line words: ``sphere X Y Z R`` or ``box X Y Z HX HY HZ``."""
    numbers = _rounded(obstacle["center"]) + _rounded(obstacle["size"])
    return " ".join([str(obstacle["kind"]), *(f"{v:g}" for v in numbers)])


def main(argv: list[str] | None = None) -> int:
    """Draws the pairs, runs them at each r, prints the tables (and writes the JSON with ``--out``)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--pairs", type=int, default=None, help="start-goal pairs (default 1000; 500 with --obstacles)")
    parser.add_argument(
        "--r", type=float, nargs="+", default=None, help="axis weights r (default 0 1; 0 with --obstacles)"
    )
    parser.add_argument("--seed", type=int, default=777, help="seed (default 777)")
    parser.add_argument("--obstacles", action="store_true", help="one obstacle across each pair's straight tip path")
    parser.add_argument("--only", type=int, nargs="+", default=None, metavar="INDEX", help="run only these pairs")
    parser.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    parser.add_argument("--out", type=Path, default=None, metavar="DIR", help="write every run to DIR as JSON")
    args = parser.parse_args(argv)
    pairs_n = args.pairs if args.pairs is not None else (500 if args.obstacles else 1000)
    weights = list(dict.fromkeys(args.r if args.r is not None else ([0.0] if args.obstacles else [0.0, 1.0])))
    if pairs_n < 1 or args.workers < 1:
        parser.error("--pairs and --workers take a whole number >= 1")
    if args.only is not None and any(not 0 <= i < pairs_n for i in args.only):
        parser.error(f"--only takes pair indices in [0, {pairs_n})")
    if any(not math.isfinite(r) or r < 0.0 for r in weights):
        parser.error("--r takes finite weights >= 0")
    start = time.perf_counter()
    pairs = draw(pairs_n, args.seed, args.obstacles)
    drawn_s = time.perf_counter() - start
    chosen = pairs if args.only is None else [pairs[i] for i in dict.fromkeys(args.only)]
    jobs = [(pair, r) for r in weights for pair in chosen]
    start = time.perf_counter()
    rows = run_all(jobs, args.workers)
    mode = "one obstacle a pair" if args.obstacles else "no obstacles"
    print(
        f"{len(jobs)} runs in {time.perf_counter() - start:.1f} s (pairs drawn in {drawn_s:.1f} s; {len(chosen)} "
        f"pairs, seed {args.seed}, {mode}; built-in iiwa, position goals, 500 Hz, collision rows on, 10 s)\n"
    )
    print("| r | runs | converged | other statuses | time p50 [s] | time p95 [s] |")
    print("|---:|---:|---:|---|---:|---:|")
    for r in weights:
        print(table_row(r, [row for row in rows if row["r"] == r]))
    print()
    for line in checks(rows):
        print(line)
    print("failures:")
    for line in failures(rows):
        print(line)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        path = args.out / "reach_study.json"
        settings = {
            "pairs": pairs_n, "r": weights, "seed": args.seed, "obstacles": args.obstacles, "only": args.only,
        }  # fmt: skip
        path.write_text(json.dumps({"settings": settings, "runs": rows}, indent=1) + "\n")
        print(f"saved to {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
