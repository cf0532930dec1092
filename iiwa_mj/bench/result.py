"""The benchmark's records: percentiles, one rate's result, a peer's, and the JSON document they make.

:class:`BenchResult` is what timing one rate gives; :class:`BenchJson` is the
whole benchmark as ``iiwa-mj bench --json`` writes it and ``--compare`` reads
it back. Keys a result saved by an older version may lack are
``NotRequired``: the report reads them with a default.
"""

from __future__ import annotations

import dataclasses
from typing import NotRequired, TypedDict

import numpy as np

from iiwa_mj.bench.paths import PathsJson
from iiwa_mj.bench.tracking import Tracking


class PercentilesJson(TypedDict):
    """:class:`Percentiles` in the JSON [us, or iterations]."""

    p50: float
    p95: float
    p99: float
    max: float


@dataclasses.dataclass(frozen=True)
class Percentiles:
    """p50, p95, p99 and max of a set of durations [us]."""

    p50: float
    p95: float
    p99: float
    max: float

    @classmethod
    def of(cls, values_us: np.ndarray) -> Percentiles:
        """The percentiles of ``values_us``."""
        p50, p95, p99 = np.percentile(values_us, [50, 95, 99])
        return cls(float(p50), float(p95), float(p99), float(np.max(values_us)))

    def to_dict(self) -> PercentilesJson:
        """As ``{"p50", "p95", "p99", "max"}``."""
        return PercentilesJson(p50=self.p50, p95=self.p95, p99=self.p99, max=self.max)


@dataclasses.dataclass(frozen=True)
class PeerResult:
    """One peer's per-tick times on our task."""

    name: str
    tick_us: Percentiles
    failures: int


class RateJson(TypedDict):
    """:class:`BenchResult` in the JSON, one entry of ``rates``."""

    rate_hz: int
    ticks: int
    warmup: int
    tick_us: PercentilesJson
    floor_us: PercentilesJson
    phases_us: dict[str, PercentilesJson]
    jacobian_alone_us: PercentilesJson
    forward_kinematics_us: PercentilesJson
    osqp_internal_us: PercentilesJson
    osqp_iterations: PercentilesJson
    ticks_per_s: float
    realtime_factor: float
    holds: int
    osqp_direct: bool
    tracking: Tracking | None
    distance_alone_us: NotRequired[PercentilesJson | None]
    distance_rows_p50: NotRequired[float]
    tick_without_rows_us: NotRequired[PercentilesJson | None]
    floor_without_rows_us: NotRequired[PercentilesJson | None]


def _json_or_none(p: Percentiles | None) -> PercentilesJson | None:
    return None if p is None else p.to_dict()


@dataclasses.dataclass(frozen=True)
class BenchResult:
    """The benchmark of one control rate.

    Attributes:
        rate_hz: Control rate [Hz].
        ticks: Timed ticks.
        warmup: Untimed ticks before them.
        tick_us: The tick (measure to command) [us].
        floor_us: ``mj_jacSite`` alone plus OSQP update and solve alone [us].
        phases_us: Each phase [us].
        jacobian_alone_us: ``mj_jacSite`` alone [us].
        forward_kinematics_us: ``mj_kinematics`` + ``mj_comPos`` alone [us]:
            what a tick that computed its own kinematics (as mink's does) adds.
        osqp_internal_us: OSQP's own update + solve time (its info timers) [us].
        osqp_iterations: ADMM iterations per tick, p50/p95/p99/max.
        ticks_per_s: Controller ticks per second of compute (1 / mean tick).
        realtime_factor: Simulated time over wall time of the whole loop
            (physics and recording included).
        holds: Timed ticks whose answer was refused.
        osqp_direct: Whether OSQP was called through its compiled solver
            object (True) or its Python wrapper.
        tracking: Tracking quality over the four scenarios at this rate, or None.
        distance_alone_us: With collision rows: ``mj_geomDistance`` and
            ``mj_jac`` of the tick's pairs alone [us] (part of the floor).
        distance_rows_p50: Median distance rows set a tick.
        tick_without_rows_us: With collision rows: the tick of the same motion
            timed with the rows off just after [us] (what the rows cost).
        floor_without_rows_us: Its floor [us].
    """

    rate_hz: int
    ticks: int
    warmup: int
    tick_us: Percentiles
    floor_us: Percentiles
    phases_us: dict[str, Percentiles]
    jacobian_alone_us: Percentiles
    forward_kinematics_us: Percentiles
    osqp_internal_us: Percentiles
    osqp_iterations: Percentiles
    ticks_per_s: float
    realtime_factor: float
    holds: int
    osqp_direct: bool
    tracking: Tracking | None = None
    distance_alone_us: Percentiles | None = None
    distance_rows_p50: float = 0.0
    tick_without_rows_us: Percentiles | None = None
    floor_without_rows_us: Percentiles | None = None

    def to_dict(self) -> RateJson:
        """JSON-ready builtins, keyed and ordered as the fields."""
        return RateJson(
            rate_hz=self.rate_hz,
            ticks=self.ticks,
            warmup=self.warmup,
            tick_us=self.tick_us.to_dict(),
            floor_us=self.floor_us.to_dict(),
            phases_us={name: p.to_dict() for name, p in self.phases_us.items()},
            jacobian_alone_us=self.jacobian_alone_us.to_dict(),
            forward_kinematics_us=self.forward_kinematics_us.to_dict(),
            osqp_internal_us=self.osqp_internal_us.to_dict(),
            osqp_iterations=self.osqp_iterations.to_dict(),
            ticks_per_s=self.ticks_per_s,
            realtime_factor=self.realtime_factor,
            holds=self.holds,
            osqp_direct=self.osqp_direct,
            tracking=None if self.tracking is None else self.tracking.copy(),
            distance_alone_us=_json_or_none(self.distance_alone_us),
            distance_rows_p50=self.distance_rows_p50,
            tick_without_rows_us=_json_or_none(self.tick_without_rows_us),
            floor_without_rows_us=_json_or_none(self.floor_without_rows_us),
        )


class SettingsJson(TypedDict):
    """What a benchmark was asked to time (``settings`` in the JSON)."""

    arm: NotRequired[str]
    rates_hz: list[int]
    ticks: int | None
    warmup: int | None
    window_s: NotRequired[float | None]
    warmup_s: NotRequired[float | None]
    r: float
    fixture: str
    fixture_grid: list[int] | None
    collisions: NotRequired[bool]
    goal_period_s: float
    goals: list[list[float]]
    osqp: dict[str, object]


class PeerJson(TypedDict):
    """A peer's tick times in the JSON."""

    tick_us: PercentilesJson
    failures: int


class BenchJson(TypedDict):
    """The whole benchmark, as ``iiwa-mj bench --json`` writes it.

    The top-level timing keys are those of the first rate; ``rates`` holds
    every rate's. ``peers``, ``peer_ratio_p50`` and ``peer_baseline_us``
    (our tick plus forward kinematics [us]) are there with a peer only;
    ``paths`` (:func:`~iiwa_mj.bench.paths.path_table`) where the path table ran.
    """

    tick_us: PercentilesJson
    floor_us: PercentilesJson
    phases_us: dict[str, PercentilesJson]
    ticks_per_s: float
    realtime_factor: float
    settings: SettingsJson
    versions: dict[str, str]
    cpu: str
    cores: int | None
    platform: str
    rates: list[RateJson]
    peers: NotRequired[dict[str, PeerJson]]
    peer_ratio_p50: NotRequired[dict[str, float]]
    peer_baseline_us: NotRequired[float]
    paths: NotRequired[PathsJson]
