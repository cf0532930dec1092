"""Collision-free motion over seeded random goals: the floor, the arm itself and obstacles (docs/collisions.md).

Goals of four kinds, each from the report's start and from random starts the
arm can take (every link above the floor), r = 0 and r = 1 in turn:

- ``reachable``: the tip of a random configuration (the sweep's reachable goals);
- ``under-floor``: 1 to 20 cm under the floor, anywhere around the arm;
- ``inside-arm``: inside the arm's own volume (within 5 cm of the base axis, 5 to 35 cm up);
- ``behind-obstacle``: a reachable goal with a sphere (radius 5 to 8 cm) on the straight line from the
  start's tip to it, at a third to two thirds of the way.

Every run is a normal run with the collision rows on (``collisions=True``, the
other inputs the defaults), watched tick by tick:
the smallest distance of each controlled kind of pair, measured apart from
the rows: ``mj_geomDistance`` of every pair (those the rows leave out as
proven apart, ``iiwa_mj.control.collision.separation``, too) at the joint angles of every
tick of the record; the ticks with a physics contact between an arm geom and
the floor or an obstacle; and the joint limit and speed limit violations
(from the record).

    python scripts/studies/collision_study.py [--goals 130] [--seed 3] [--workers 2]

``--goals`` is per kind: 130 gives 520 runs.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import multiprocessing
import sys
import time

import mujoco
import numpy as np

from iiwa_mj.arm.loader import load_arm
from iiwa_mj.arm.model import ArmModel
from iiwa_mj.arm.obstacles import Obstacle
from iiwa_mj.arm.spec import BUILTIN_ARM
from iiwa_mj.control.collision.guard import DEFAULT_SAFETY_M
from iiwa_mj.control.collision.pairs import arm_geoms, default_pairs, floor_geoms, obstacle_pairs, pair_distances
from iiwa_mj.sim.config import RunConfig
from iiwa_mj.sim.loop import ClosedLoop
from iiwa_mj.sim.recorder import Recorder
from iiwa_mj.sweep.axes import goals_reachable, starts_random

KINDS = ("reachable", "under-floor", "inside-arm", "behind-obstacle")
TOLERANCE_M = 0.5e-3


class ContactWatch:
    """Counts ticks with a physics contact between an arm geom and the floor or an obstacle.

    The tool rod has no physics contacts (contype and conaffinity 0); its distances are in the rows' minima.
    """

    def __init__(self, arm: ArmModel) -> None:
        self.arm_geoms = set(arm_geoms(arm))
        self.others = set(floor_geoms(arm.model)) | set(arm.obstacle_geoms)
        self.ticks = 0

    def start(self, loop: ClosedLoop) -> None:
        pass

    def tick(self, loop: ClosedLoop, k: int, solution: object) -> None:
        contact = loop.data.contact
        for i in range(loop.data.ncon):
            g1, g2 = int(contact.geom1[i]), int(contact.geom2[i])
            if (g1 in self.arm_geoms and g2 in self.others) or (g2 in self.arm_geoms and g1 in self.others):
                self.ticks += 1
                return

    def finish(self, loop: ClosedLoop) -> None:
        pass


@dataclasses.dataclass(frozen=True)
class StudyRun:
    """One run of the study: its kind of goal, the goal [m], the start (None: the report's), r and obstacles."""

    kind: str
    goal: tuple[float, ...]
    q0: tuple[float, ...] | None
    r: float
    obstacles: tuple[Obstacle, ...]


@dataclasses.dataclass(frozen=True)
class StudyResult:
    """What one run did: its status, and the smallest distance of each kind of pair over every tick [m]."""

    kind: str
    r: float
    start: str
    status: str
    minima: dict[str, float | None]
    watched_minima: dict[str, float | None]
    separated: int
    relaxed: int
    contact_ticks: int
    limit_ticks: int
    speed_ticks: int
    final_error_m: float


def draw(goals_per_kind: int, seed: int) -> list[StudyRun]:
    """The study's runs: kind, goal, start (None: the report's), r and obstacles."""
    rng = np.random.default_rng(seed)
    arm = load_arm()
    n = goals_per_kind
    reach = goals_reachable(arm, 2 * n, rng)
    starts = _clear_starts(arm, 4 * n, rng)
    q0 = tuple(arm.q_start.tolist())
    runs: list[StudyRun] = []
    for kind in KINDS:
        for i in range(n):
            start = None if i % 2 == 0 else starts[KINDS.index(kind) * n + i]
            obstacles: tuple[Obstacle, ...] = ()
            if kind == "reachable":
                goal = reach[i]
            elif kind == "under-floor":
                radius, angle = rng.uniform(0.2, 0.8), rng.uniform(-math.pi, math.pi)
                goal = (radius * math.cos(angle), radius * math.sin(angle), -rng.uniform(0.01, 0.2))
            elif kind == "inside-arm":
                radius, angle = rng.uniform(0.0, 0.05), rng.uniform(-math.pi, math.pi)
                goal = (radius * math.cos(angle), radius * math.sin(angle), rng.uniform(0.05, 0.35))
            else:
                goal = reach[n + i]
                q_start = start if start is not None else q0
                tip = _tip(arm, q_start)
                for _ in range(100):  # a sphere clear of the arm at the start (by 5 cm), or the next goal
                    share = rng.uniform(1 / 3, 2 / 3)
                    centre = tuple((np.asarray(tip) + share * (np.asarray(goal) - tip)).tolist())
                    obstacles = (Obstacle("sphere", centre, (float(rng.uniform(0.05, 0.08)),)),)
                    if _clearance(obstacles, q_start) >= 0.05:
                        break
                    goal = reach[int(rng.integers(0, len(reach)))]
            runs.append(StudyRun(kind, tuple(goal), start, float(i // 2 % 2), obstacles))
    return runs


def _clear_starts(arm: ArmModel, n: int, rng: np.random.Generator) -> list[tuple[float, ...]]:
    """``n`` random starts the arm can take: every controlled pair at least d_s + 5 mm apart (no link under the
    floor, none inside another): a start inside the safety distance is pushed out, not held, and is not this
    study's case."""
    pairs = default_pairs(arm)
    out: list[tuple[float, ...]] = []
    while len(out) < n:
        q = np.asarray(starts_random(arm, 1, rng)[0])
        if pair_distances(arm, pairs, q[None], 1.0).min() >= DEFAULT_SAFETY_M + 0.005:
            out.append(tuple(q.tolist()))
    return out


def _clearance(obstacles: tuple[Obstacle, ...], q: tuple[float, ...]) -> float:
    """The smallest distance between the obstacles and the arm at ``q`` [m]."""
    arm = load_arm(obstacles=obstacles)
    pairs = obstacle_pairs(arm, arm.obstacle_geoms)
    return float(pair_distances(arm, pairs, np.asarray(q)[None], 1.0).min())


def _tip(arm: ArmModel, q: tuple[float, ...]) -> np.ndarray:
    data = mujoco.MjData(arm.model)
    data.qpos[arm.qpos_adr] = q
    mujoco.mj_kinematics(arm.model, data)
    return data.site_xpos[arm.tip_site_id].copy()


def one(run: StudyRun) -> StudyResult:
    """Runs one and measures it."""
    config = RunConfig(goal=run.goal, q0=run.q0, r=run.r, obstacles=run.obstacles, collisions=True)
    arm = config.load_arm()
    watch = ContactWatch(arm)
    recorder = Recorder(1, int(config.max_time_s * config.rate_hz) + 1, arm.nq, arm.qdot_max * config.dt,
                        arm.q_lower, arm.q_upper)  # fmt: skip
    loop = ClosedLoop(config, arm, observers=(recorder, watch))
    end = loop.run()
    rec = recorder.record(
        q_cmd0=loop.q_cmd0, final_t=float(loop.data.time), final_q=loop.meas.q.copy(),
        final_tip=loop.true_tip.copy(), final_tool_axis=loop.meas.tool_axis.copy(), goal=np.array(config.goal),
        q_lower=np.array(arm.q_lower), q_upper=np.array(arm.q_upper), step_max=arm.qdot_max * config.dt,
    )  # fmt: skip
    every = default_pairs(arm) + obstacle_pairs(arm, arm.obstacle_geoms)
    distances = pair_distances(arm, every, rec.q, 1.0)  # (ticks, pairs)
    minima = {
        kind: (float(distances[:, [p.kind == kind for p in every]].min()) if any(p.kind == kind for p in every)
               else None)
        for kind in ("floor", "self", "obstacle")
    }  # fmt: skip
    outside = (rec.q_cmd < rec.q_lower) | (rec.q_cmd > rec.q_upper)
    fast = np.abs(rec.dq) > rec.step_max + 1e-12
    guard = loop.guard
    return StudyResult(
        kind=run.kind,
        r=run.r,
        start="q0" if run.q0 is None else "random",
        status=end.status,
        minima=minima,
        watched_minima=guard.minima() if guard is not None else {},
        separated=len(guard.separated) if guard is not None else 0,
        relaxed=guard.relaxed_ticks if guard is not None else 0,
        contact_ticks=watch.ticks,
        limit_ticks=int(np.count_nonzero(outside.any(axis=1))),
        speed_ticks=int(np.count_nonzero(fast.any(axis=1))),
        final_error_m=float(np.linalg.norm(loop.true_tip - np.array(config.goal))),
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--goals", type=int, default=130, help="goals per kind (default 130: 520 runs)")
    parser.add_argument("--seed", type=int, default=3, help="seed (default 3)")
    parser.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    args = parser.parse_args(argv)
    runs = draw(args.goals, args.seed)
    start = time.perf_counter()
    with multiprocessing.get_context("forkserver").Pool(args.workers) as pool:
        results = pool.map(one, runs, chunksize=4)
    wall = time.perf_counter() - start
    print(f"{len(results)} runs in {wall:.1f} s ({BUILTIN_ARM.name}, 500 Hz, fixture on, collision rows on, "
          f"d_s = {1e3 * DEFAULT_SAFETY_M:g} mm)\n")  # fmt: skip
    print("| goals | runs | converged | blocked | other | nearest floor [mm] | nearest self [mm] | "
          "nearest obstacle [mm] | rows gave way [ticks] | contact ticks | limit / speed violations |")  # fmt: skip
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for kind in KINDS:
        group = [r for r in results if r.kind == kind]
        print(_row(kind, group))
    print(_row("all", results))
    worst = min(v for r in results for v in r.minima.values() if v is not None)
    print(f"\nrows watch {len(default_pairs(load_arm())) - results[0].separated} of the "
          f"{len(default_pairs(load_arm()))} floor and self pairs ({results[0].separated} proven apart); "
          "the distances above are of every pair")  # fmt: skip
    print(f"smallest distance of any controlled pair at any tick: {1e3 * worst:.3f} mm "
          f"(d_s - 0.5 mm = {1e3 * (DEFAULT_SAFETY_M - TOLERANCE_M):.1f} mm)")  # fmt: skip
    for r in results:
        near = {k: v for k, v in r.minima.items() if v is not None and v < DEFAULT_SAFETY_M - TOLERANCE_M}
        if near or r.contact_ticks:
            shown = {k: round(1e3 * v, 2) for k, v in near.items()}
            print(f"  nearer than d_s - 0.5 mm or touching: {r.kind} from {r.start}, r = {r.r}: "
                  f"{shown} mm, {r.contact_ticks} contact ticks")  # fmt: skip
    others = sorted({r.status for r in results} - {"converged", "blocked"})
    for status in others:
        print(f"  {status}: " + ", ".join(f"{k} {sum(r.status == status and r.kind == k for r in results)}"
                                        for k in KINDS))  # fmt: skip
    return 0


def _row(name: str, group: list[StudyResult]) -> str:
    def nearest(kind: str) -> str:
        values = [v for r in group if (v := r.minima[kind]) is not None]
        return f"{1e3 * min(values):.2f}" if values else "-"

    converged = sum(r.status == "converged" for r in group)
    blocked = sum(r.status == "blocked" for r in group)
    return (
        f"| {name} | {len(group)} | {converged} | {blocked} | {len(group) - converged - blocked} | "
        f"{nearest('floor')} | {nearest('self')} | {nearest('obstacle')} | {sum(r.relaxed for r in group)} | "
        f"{sum(r.contact_ticks for r in group)} | "
        f"{sum(r.limit_ticks for r in group)} / {sum(r.speed_ticks for r in group)} |"
    )


if __name__ == "__main__":
    sys.exit(main())
