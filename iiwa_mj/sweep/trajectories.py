"""A sweep's trajectory axis: waypoint files and named paths at each of a list of speeds
(:class:`TrajectoryOptions`, read by :func:`build_trajectories` into the
:class:`~iiwa_mj.sim.trajectory.TrajectorySpec` of each run).

The axis takes the place of the goals: each run follows one trajectory, its goal the trajectory's first
point, and starts with the tip at rest there unless the sweep gives starts (as ``iiwa-mj run`` does). The
files are read, and every value checked, here, before any work: a bad row names its file, line and
column. See docs/sweeps.md.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

from iiwa_mj.errors import InvalidInputError
from iiwa_mj.sim.config import DEFAULT_TRACK_FROM_S, MAX_TRAJECTORY_S
from iiwa_mj.sim.trajectory import DEFAULT_PATH_SPEED, TrajectorySpec
from iiwa_mj.sweep.spec import trajectory_identity
from iiwa_mj.validation import finite_number

PATH_OPTIONS = ("center", "size", "laps", "normal", "axis", "ramp_s")
"""The named path's options besides its speed: one value for every path of the sweep
(:meth:`TrajectorySpec.named <iiwa_mj.sim.trajectory.TrajectorySpec.named>`'s arguments)."""


@dataclasses.dataclass(frozen=True)
class TrajectoryOptions:
    """What a sweep's trajectory flags (or its file's ``[trajectories]`` table) say, unchecked.

    Attributes:
        waypoints: Waypoint CSV files (``t,x,y,z[,vx,vy,vz]``), one run each (with each start and value).
        path: Named paths (circle, line, eight), each run at every one of ``speed``.
        speed: The named paths' speeds [m/s] (default 0.1), an axis.
        center, size, laps, normal, axis, ramp_s: The named paths' other values
            (``iiwa-mj run --path-center`` ..), one each; the defaults if None.
        track_from_s: When the tracking figures start [s]; the default if None.
    """

    waypoints: Sequence[str | Path] | None = None
    path: Sequence[str] | None = None
    speed: Sequence[object] | None = None
    center: object = None
    size: object = None
    laps: object = None
    normal: object = None
    axis: object = None
    ramp_s: object = None
    track_from_s: object = None

    @property
    def given(self) -> bool:
        """Whether there is a trajectory axis: waypoint files or named paths."""
        return self.waypoints is not None or self.path is not None

    @property
    def count(self) -> int:
        """How many trajectories the axis holds (before they are read)."""
        speeds = len(self.speed) if self.speed is not None else 1
        return len(self.waypoints or ()) + len(self.path or ()) * speeds


def build_trajectories(options: TrajectoryOptions, base: Path | None = None) -> tuple[TrajectorySpec, ...]:
    """The trajectory axis: each file's waypoints, then each path at each speed.

    Args:
        options: The options.
        base: Folder that relative file names are read from.

    Raises:
        InvalidInputError: Naming the option that is wrong ('waypoints' with the file, its line and
            column; 'path_speed' and the other path options; 'track_from_s'), or two trajectories
            that are the same.
    """
    if options.path is None:
        given = [name for name in ("speed", *PATH_OPTIONS) if getattr(options, name) is not None]
        if given:
            raise InvalidInputError(_path_field(given[0]), "shapes the named paths; accepted: with --path only")
    trajectories: list[tuple[str, TrajectorySpec]] = []
    if options.waypoints is not None:
        if not options.waypoints:
            raise InvalidInputError("waypoints", "no files; accepted: one or more waypoint CSV files")
        for name in options.waypoints:
            path = Path(name)
            spec = TrajectorySpec.from_file(path if path.is_absolute() or base is None else base / path)
            trajectories.append(("waypoints", spec))
    if options.path is not None:
        trajectories.extend(("path_speed", spec) for spec in _named_paths(options))
    seen: dict[str, str] = {}
    for field, spec in trajectories:
        identity = trajectory_identity(spec.to_dict())
        name = spec.file if spec.file is not None else f"{spec.kind} at {spec.speed:g} m/s"
        if identity in seen:
            raise InvalidInputError(
                field, f"{seen[identity]} and {name} are the same trajectory; accepted: each trajectory once"
            )
        seen[identity] = name
    return tuple(spec for _, spec in trajectories)


def track_from(options: TrajectoryOptions | None) -> float:
    """When the tracking figures start [s]: the option, checked, or the default.

    Raises:
        InvalidInputError: Naming 'track_from_s' when it is out of range or given without a trajectory.
    """
    if options is None or options.track_from_s is None:
        return DEFAULT_TRACK_FROM_S
    if not options.given:
        raise InvalidInputError("track_from_s", "times a trajectory's tracking; accepted: with --waypoints or --path")
    return finite_number(options.track_from_s, "track_from_s", minimum=0.0, maximum=MAX_TRAJECTORY_S, unit="s")


def _named_paths(options: TrajectoryOptions) -> list[TrajectorySpec]:
    """Each named path at each speed, every value checked by :meth:`TrajectorySpec.named`."""
    names = list(options.path or ())
    speeds = list(options.speed) if options.speed is not None else [DEFAULT_PATH_SPEED]
    for field, values in (("path", names), ("path_speed", speeds)):
        if not values:
            raise InvalidInputError(field, "no values; accepted: one or more")
    shared = {name: getattr(options, name) for name in PATH_OPTIONS if getattr(options, name) is not None}
    return [TrajectorySpec.named(name, speed=speed, **shared) for name in names for speed in speeds]


def _path_field(option: str) -> str:
    """The field a named path's option is refused as (TrajectorySpec's own names: 'path_speed', 'path_ramp')."""
    return "path_ramp" if option == "ramp_s" else f"path_{option}"
