"""A pose-goal tick timed, ours beside mink's: our loop to seeded goal poses, mink replaying each stretch of it.

The position benchmark (:mod:`iiwa_mj.bench.benchmark`) times our tick and
mink's position-only peer between the report's two goals. This is its
pose-goal twin: our closed loop (:class:`~iiwa_mj.sim.loop.ClosedLoop` with
the recorder a run keeps and :class:`~iiwa_mj.bench.timer.TickTimer`) is
sent from the arm's start to each of a few seeded goal poses in turn
(:func:`~iiwa_mj.bench.pose_goals.pose_goals`, the full pose or the tool
axis), ``period_s`` each, and mink's pose peer
(:class:`~iiwa_mj.bench.peer_mink.MinkPosePeer`, osqp and daqp) replays every
stretch of our measured joint angles right after our loop timed it
(:class:`~iiwa_mj.bench.peer_mink.StretchTimer`), toward the same goal.
mink's tick computes the kinematics of the ``q`` it is given; ours reads
them from the simulation, so the ratio compares mink with our tick plus a
forward kinematics pass, as the position benchmark's does.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.bench.peer_mink import PEER_SOLVERS, MinkPosePeer, StretchTimer
from iiwa_mj.bench.pose_goals import PoseGoal, pose_goals
from iiwa_mj.bench.result import PeerResult, Percentiles
from iiwa_mj.bench.timer import TICK_PHASES, TickTimer
from iiwa_mj.control.collision.separation import run_pairs
from iiwa_mj.control.orientation import ORIENTATION_KINDS
from iiwa_mj.errors import InvalidInputError
from iiwa_mj.sim.config import DEFAULT_RATE_HZ, RunConfig
from iiwa_mj.sim.loop import ClosedLoop
from iiwa_mj.sim.recorder import Recorder
from iiwa_mj.validation import finite_number, whole_number

DEFAULT_POSE_GOALS = 4
"""Goal poses timed by default."""

DEFAULT_POSE_PERIOD_S = 2.5
"""Control time toward each goal pose [s] (the position benchmark's goal period)."""

DEFAULT_POSE_WARMUP_S = 0.5
"""Untimed control time first, toward the first goal [s]."""


@dataclasses.dataclass(frozen=True)
class PoseTiming:
    """Our pose-goal tick and mink's on the same measured states.

    Attributes:
        arm: The arm's name.
        kind: 'pose' or 'axis'.
        rate_hz: Control rate [Hz].
        goals: The goal poses, in the order driven to.
        ticks: Timed ticks (ours, and each peer's).
        tick_us: Our tick, its five phases (:data:`~iiwa_mj.bench.timer.TICK_PHASES`) [us].
        forward_kinematics_us: A forward kinematics pass alone, timed beside ours [us].
        holds: Our timed ticks whose answer was refused.
        peers: mink's tick per backend (``mink_osqp``, ``mink_daqp``); empty without peers.
    """

    arm: str
    kind: str
    rate_hz: int
    goals: tuple[PoseGoal, ...]
    ticks: int
    tick_us: Percentiles
    forward_kinematics_us: Percentiles
    holds: int
    peers: dict[str, PeerResult]

    @property
    def baseline_us(self) -> float:
        """Our tick's p50 plus forward kinematics': what mink's p50 is set against [us]."""
        return self.tick_us.p50 + self.forward_kinematics_us.p50

    def ratio_p50(self) -> dict[str, float]:
        """Each peer's p50 over :attr:`baseline_us`."""
        return {name: peer.tick_us.p50 / self.baseline_us for name, peer in self.peers.items()}

    def to_dict(self) -> dict[str, object]:
        """As JSON-ready builtins."""
        return {
            "arm": self.arm,
            "kind": self.kind,
            "rate_hz": self.rate_hz,
            "goals": [goal.to_dict() for goal in self.goals],
            "ticks": self.ticks,
            "tick_us": self.tick_us.to_dict(),
            "forward_kinematics_us": self.forward_kinematics_us.to_dict(),
            "holds": self.holds,
            "peers": {n: {"tick_us": p.tick_us.to_dict(), "failures": p.failures} for n, p in self.peers.items()},
            "peer_ratio_p50": self.ratio_p50(),
            "peer_baseline_us": self.baseline_us,
        }


def pose_config(arm: ArmModel, goal: PoseGoal, kind: str, rate_hz: int, collisions: bool = True) -> RunConfig:
    """A run of ``arm`` (its spec and tip) from its start to ``goal``: the full pose, or its z axis for 'axis'.

    Raises:
        InvalidInputError: Naming 'kind' if it is not one of ``ORIENTATION_KINDS``, or an input out of range.
    """
    if kind not in ORIENTATION_KINDS:
        raise InvalidInputError("kind", f"{kind!r}; accepted: one of {list(ORIENTATION_KINDS)}")
    return RunConfig(
        goal=goal.position,
        goal_quat=goal.quat if kind == "pose" else None,
        goal_axis=goal.axis if kind == "axis" else None,
        rate_hz=rate_hz,
        arm=arm.spec,
        tip_offset=tuple(arm.tip_offset.tolist()),
        collisions=collisions,
    )


def pose_timing(
    arm: ArmModel,
    rate_hz: int = DEFAULT_RATE_HZ,
    goals: int = DEFAULT_POSE_GOALS,
    kind: str = "pose",
    period_s: float = DEFAULT_POSE_PERIOD_S,
    warmup_s: float = DEFAULT_POSE_WARMUP_S,
    seed: int = 0,
    collisions: bool = True,
    peers: bool = True,
) -> PoseTiming:
    """Times our tick toward ``goals`` seeded goal poses and, with ``peers``, mink's beside it (module docstring).

    Args:
        arm: The loaded arm (its default tip).
        rate_hz: Control rate [Hz].
        goals: How many goal poses, ``period_s`` each.
        kind: 'pose' (the full pose) or 'axis' (the tool axis, roll free).
        period_s: Control time toward each [s].
        warmup_s: Untimed control time first, toward the first goal [s].
        seed: The goals' seed.
        collisions: With our collision rows (and mink's CollisionAvoidanceLimit on the same pairs).
        peers: Time mink (osqp and daqp) beside ours.

    Raises:
        InvalidInputError: If an input is out of range.
        PeerUnavailableError: With ``peers``, if mink or a backend is not installed.
    """
    goals = whole_number(goals, "goals", minimum=1, maximum=1000)
    period_s = finite_number(period_s, "period_s", minimum=0.0, strict=True, maximum=60.0, unit="s")
    warmup_s = finite_number(warmup_s, "warmup_s", minimum=0.0, maximum=60.0, unit="s")
    poses = pose_goals(arm, goals, np.random.default_rng(seed))
    configs = [pose_config(arm, goal, kind, rate_hz, collisions) for goal in poses]  # checked before any work
    period, warmup = max(1, int(round(period_s * rate_hz))), int(round(warmup_s * rate_hz))
    timers: dict[str, StretchTimer] = {}
    if peers:
        pairs = run_pairs(arm, configs[0].safety_distance_m)[0] if collisions else ()
        orientation = configs[0].orientation_goal()
        assert orientation is not None  # a pose config's
        timers = {
            f"mink_{solver}": StretchTimer(
                MinkPosePeer(arm, configs[0].dt, solver, orientation, collision_pairs=pairs),
                goals * period,
                warmup,
            )
            for solver in PEER_SOLVERS
        }

    def each_stretch(q_rows: np.ndarray, goal_rows: np.ndarray) -> None:
        for stretch in timers.values():
            stretch(q_rows, goal_rows)

    tick, fk, holds = [], [], 0
    for i, config in enumerate(configs):
        orientation = config.orientation_goal()
        assert orientation is not None  # a pose config's
        for stretch in timers.values():
            stretch.peer.set_orientation(orientation)  # type: ignore[attr-defined]
        untimed = warmup if i == 0 else 0
        ours = TickTimer(untimed, period, arm.nq, each_stretch if timers else None)
        loaded = config.arm_limits(arm)
        recorder = Recorder(1, untimed + period, arm.nq, loaded.qdot_max * config.dt, loaded.q_lower, loaded.q_upper)
        ClosedLoop(config, loaded, observers=(recorder, ours), stop=False, ticks=untimed + period).run()
        tick.append(ours.times[: len(TICK_PHASES)].sum(axis=0) / 1e3)
        fk.append(ours.fk_alone / 1e3)
        holds += ours.holds
    results = {}
    for name, stretch in timers.items():
        timing = stretch.timing()
        results[name] = PeerResult(name, Percentiles.of(timing.durations_us), timing.failures)
    return PoseTiming(
        arm=arm.name,
        kind=kind,
        rate_hz=rate_hz,
        goals=poses,
        ticks=goals * period,
        tick_us=Percentiles.of(np.concatenate(tick)),
        forward_kinematics_us=Percentiles.of(np.concatenate(fk)),
        holds=holds,
        peers=results,
    )


def format_pose_timing(timing: PoseTiming) -> str:
    """The timing as a few lines of text: ours, then each peer with its ratio."""
    ours = timing.tick_us
    lines = [
        f"pose-goal tick ({timing.kind}, {timing.arm}, {timing.rate_hz} Hz, {len(timing.goals)} goals, "
        f"{timing.ticks} ticks):",
        f"  ours       p50 {ours.p50:8.1f} us  p99 {ours.p99:8.1f} us  (+ forward kinematics "
        f"{timing.forward_kinematics_us.p50:.1f} us = {timing.baseline_us:.1f} us)  holds {timing.holds}",
    ]
    for name, ratio in timing.ratio_p50().items():
        peer = timing.peers[name]
        lines.append(
            f"  {name:10s} p50 {peer.tick_us.p50:8.1f} us  p99 {peer.tick_us.p99:8.1f} us  "
            f"x{ratio:.2f} ours  failures {peer.failures}"
        )
    return "\n".join(lines)
