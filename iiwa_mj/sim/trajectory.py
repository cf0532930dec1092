"""Trajectories known ahead: waypoints (arrays or a CSV file) and the named paths (circle, line, figure-eight).

A trajectory gives the goal's position, velocity and acceleration at any time
``s`` of its own clock, from 0 to its ``duration_s``; before 0 it waits at its
first point and after its end at its last, at rest. The clock is the run's
unless the loop slows it (:class:`~iiwa_mj.sim.goals.TrajectoryGoal`).

- **Waypoints**: times ``t`` (strictly increasing, at least 2) and points,
  optionally with velocities. On each interval a quintic through both ends'
  position, velocity and acceleration, so the goal is ``C2`` (position,
  velocity and acceleration continuous). Without velocities the
  velocities and accelerations at the waypoints are those of the cubic
  spline through them at rest at its ends, the accelerations at the two ends
  set to 0: the goal starts and stops at rest, smoothly; a point repeated at
  two times is a pause (velocity and acceleration 0 at both). With velocities,
  the accelerations at the waypoints are the centred differences of the
  velocities (0 at the ends); a last velocity that is not 0 stops short.
- **Named paths** (:data:`PATH_NAMES`): a curve ``r(u)`` run at a speed
  profile that starts and ends at rest, its speed rising to ``speed`` over
  ``ramp_s`` (a quintic smoothstep, so the acceleration is continuous):

  - ``circle``: centre ``c``, radius ``size``, in the plane through ``c``
    normal to ``normal``, counter-clockwise about it, from
    ``c + size e1`` (``e1 = z x normal``, normalised; ``x`` when the normal
    is along ``z``; ``e2 = normal x e1``), ``laps`` times round;
  - ``eight``: a figure-eight (the lemniscate of Gerono) through ``c``,
    ``size`` wide along ``e1`` each side and half that along ``e2``, from
    ``c`` along ``e1 + e2``, ``laps`` times;
  - ``line``: from ``c - size axis`` to ``c + size axis``, once.

  ``speed`` is the path's speed between the ramps: exact on the circle and
  the line, the mean over a lap on the figure-eight.
"""

from __future__ import annotations

import bisect
import csv
import dataclasses
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from iiwa_mj.errors import InvalidInputError
from iiwa_mj.validation import finite_number, finite_vector, whole_number

PATH_NAMES = ("circle", "line", "eight")
"""The named paths."""

DEFAULT_PATH_CENTER = (0.5, 0.0, 0.5)
"""The named paths' default centre [m]: in front of the iiwa, in its easy workspace."""
DEFAULT_PATH_SIZE_M = 0.1
"""The named paths' default size [m]: the circle's radius, the eight's half width, the line's half length."""
DEFAULT_PATH_SPEED = 0.1
"""The named paths' default speed [m/s]."""
DEFAULT_PATH_NORMAL = (1.0, 0.0, 0.0)
"""The circle's and the eight's default plane normal: the plane x = const, facing the arm."""
DEFAULT_PATH_AXIS = (0.0, 1.0, 0.0)
"""The line's default direction."""
DEFAULT_RAMP_S = 0.5
"""Time over which a named path's speed rises from rest and falls back to it [s]."""
MIN_WAYPOINT_INTERVAL_S = 1e-6
"""The shortest interval between two waypoints [s]: closer times make an interpolant of no meaning."""
MAX_WAYPOINTS = 100_000
"""The most waypoints a trajectory takes."""

_CSV_COLUMNS = ("t", "x", "y", "z")
_CSV_VELOCITY_COLUMNS = ("vx", "vy", "vz")


def _smooth_profile(x: float) -> tuple[float, float, float]:
    """The quintic smoothstep ``S(x) = 10x^3 - 15x^4 + 6x^5`` on [0, 1]: its integral from 0, its value, its slope."""
    x2 = x * x
    x3 = x2 * x
    return x3 * x * (2.5 - x * (3.0 - x)), x3 * (10.0 - x * (15.0 - 6.0 * x)), 30.0 * x2 * (1.0 - x) ** 2


class Trajectory:
    """A goal trajectory: :meth:`sample` gives ``p, v, a`` at a time of its clock.

    Attributes:
        duration_s: When it ends [s] (it is at rest from then on).
        start: Its first point [m], (3,).
    """

    duration_s: float
    start: np.ndarray

    def sample(self, s: float, p: np.ndarray, v: np.ndarray, a: np.ndarray) -> None:
        """Writes position [m], velocity [m/s] and acceleration [m/s^2] at time ``s`` [s] into ``p``, ``v``, ``a``."""
        raise NotImplementedError


class PiecewisePolynomial(Trajectory):
    """A trajectory that is a polynomial in time on each interval between breakpoints.

    Args:
        breaks: The breakpoints [s], (m + 1,), strictly increasing, from 0.
        coeffs: Each interval's coefficients, highest power first, (k + 1, m, 3):
            on ``[breaks[i], breaks[i + 1]]`` the position is
            ``sum_j coeffs[j, i] (s - breaks[i])^(k - j)`` (scipy's ``PPoly`` layout).
    """

    def __init__(self, breaks: np.ndarray, coeffs: np.ndarray) -> None:
        self._breaks = [float(b) for b in breaks]
        self.duration_s = self._breaks[-1]
        # Per interval, the position, velocity and acceleration polynomials side by side (power first, the
        # derivatives padded with leading zeros), (k + 1, 9): one Horner pass a sample.
        self._coeffs = []
        for i in range(coeffs.shape[1]):
            pos = np.asarray(coeffs[:, i, :], dtype=float)
            vel = _derivative(pos)
            acc = _derivative(vel)
            table = np.zeros((len(pos), 9))
            table[:, 0:3] = pos
            table[len(pos) - len(vel) :, 3:6] = vel
            table[len(pos) - len(acc) :, 6:9] = acc
            self._coeffs.append(table)
        self._out = np.zeros(9)
        self.start = self._coeffs[0][-1, 0:3].copy()
        self._end_p = self._horner(len(self._coeffs) - 1, self.duration_s - self._breaks[-2])[0:3].copy()

    def _horner(self, i: int, h: float) -> np.ndarray:
        table, out = self._coeffs[i], self._out
        out[:] = table[0]
        for row in table[1:]:
            out *= h
            out += row
        return out

    def sample(self, s: float, p: np.ndarray, v: np.ndarray, a: np.ndarray) -> None:
        if s <= 0.0 or s >= self.duration_s:
            p[:] = self.start if s <= 0.0 else self._end_p
            v[:] = 0.0
            a[:] = 0.0
            return
        i = bisect.bisect_right(self._breaks, s) - 1
        out = self._horner(i, s - self._breaks[i])
        p[:] = out[0:3]
        v[:] = out[3:6]
        a[:] = out[6:9]


def _derivative(c: np.ndarray) -> np.ndarray:
    """The derivative of a polynomial whose coefficients ``c`` (power first, (k + 1, 3)) are given."""
    k = len(c) - 1
    if k == 0:
        return np.zeros((1, c.shape[1]))
    return c[:-1] * np.arange(k, 0, -1, dtype=float)[:, None]


def waypoint_trajectory(
    times: Sequence[float] | np.ndarray,
    points: Sequence[Sequence[float]] | np.ndarray,
    velocities: Sequence[Sequence[float]] | np.ndarray | None = None,
    field: str = "waypoints",
) -> PiecewisePolynomial:
    """The ``C2`` interpolant of waypoints (module docstring).

    Args:
        times: Waypoint times [s], strictly increasing, the first >= 0; at least 2.
        points: Waypoints [m], (m, 3).
        velocities: Velocities at the waypoints [m/s], (m, 3), or None (a cubic spline at rest at its ends).
        field: The input's name, for errors.

    Raises:
        InvalidInputError: If the times do not strictly increase, a value is
            not finite, or there are fewer than 2 waypoints.
    """
    from scipy.interpolate import BPoly, CubicSpline, PPoly  # at set-up only

    try:
        t = np.asarray(times, dtype=float)
        p = np.asarray(points, dtype=float)
        vel_given = None if velocities is None else np.asarray(velocities, dtype=float)
    except (TypeError, ValueError) as err:
        raise InvalidInputError(field, f"{err}; accepted: numbers: m times [s], (m, 3) points [m]") from err
    if t.ndim != 1 or p.shape != (len(t), 3):
        raise InvalidInputError(field, f"times {t.shape} and points {p.shape}; accepted: m times and (m, 3) points")
    if len(t) < 2:
        raise InvalidInputError(field, f"{len(t)} waypoint; accepted: at least 2")
    if len(t) > MAX_WAYPOINTS:
        raise InvalidInputError(field, f"{len(t)} waypoints; accepted: at most {MAX_WAYPOINTS}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(p))):
        raise InvalidInputError(field, "a time or a point is not finite; accepted: finite numbers")
    if t[0] < 0.0:
        raise InvalidInputError(field, f"first time {t[0]:g} s; accepted: >= 0 s")
    steps = np.diff(t)
    if np.any(steps < MIN_WAYPOINT_INTERVAL_S):
        i = int(np.flatnonzero(steps < MIN_WAYPOINT_INTERVAL_S)[0])
        raise InvalidInputError(
            field,
            f"time {t[i + 1]:g} s after {t[i]:g} s; accepted: strictly increasing times, "
            f"at least {MIN_WAYPOINT_INTERVAL_S:g} s apart",
        )
    if velocities is None:
        # The clamped cubic spline's velocities and accelerations at the waypoints, the accelerations at the
        # ends set to 0: at rest at both ends, and C2 where it holds there.
        spline = CubicSpline(t, p, bc_type="clamped")
        vel, acc = spline(t, 1), spline(t, 2)
        acc[0] = acc[-1] = 0.0
        # A point repeated at two times is a pause: the goal rests there in between.
        still = np.flatnonzero(np.all(p[1:] == p[:-1], axis=1))
        for i in (*still, *(still + 1)):
            vel[i] = 0.0
            acc[i] = 0.0
    else:
        vel = vel_given
        assert vel is not None
        if vel.shape != p.shape or not np.all(np.isfinite(vel)):
            raise InvalidInputError(field, f"velocities {vel.shape}; accepted: (m, 3) finite numbers [m/s]")
        acc = np.zeros_like(vel)
        if len(t) > 2:
            acc[1:-1] = (vel[2:] - vel[:-2]) / (t[2:] - t[:-2])[:, None]
    # A quintic on each interval through both ends' position, velocity and acceleration: C2 by construction.
    ppoly = PPoly.from_bernstein_basis(BPoly.from_derivatives(t, np.stack([p, vel, acc], axis=1)))
    breaks, coeffs = ppoly.x, ppoly.c
    if breaks[0] > 0.0:  # at rest at the first waypoint until its time
        breaks = np.concatenate([[0.0], breaks])
        hold = np.zeros((coeffs.shape[0], 1, 3))
        hold[-1, 0] = p[0]
        coeffs = np.concatenate([hold, coeffs], axis=1)
    return PiecewisePolynomial(breaks, coeffs)


def read_waypoints_csv(path: str | Path, with_lines: bool = False) -> tuple:  # type: ignore[type-arg]
    """Reads a waypoint file: a header ``t,x,y,z`` (seconds, metres), optionally ``vx,vy,vz``; a row a waypoint.

    Returns:
        The times (m,), the points (m, 3) and the velocities (m, 3) or None;
        with ``with_lines``, also each waypoint's line in the file.

    Raises:
        InvalidInputError: Naming the file, the line and the column of the
            first bad value (field 'waypoints'): a missing column, a value that
            is not a finite number, times that do not strictly increase, fewer
            than 2 rows.
    """
    path = Path(path)
    try:
        with path.open(newline="") as f:
            rows = list(csv.reader(f))
    except OSError as err:
        raise InvalidInputError("waypoints", f"{path}: {err.strerror or err}; accepted: a readable CSV file") from err
    except UnicodeDecodeError as err:
        raise InvalidInputError("waypoints", f"{path}: not text; accepted: a CSV file") from err
    if not rows:
        raise InvalidInputError("waypoints", f"{path}: empty; accepted: a header t,x,y,z and at least 2 rows")
    header = [name.strip().lower() for name in rows[0]]
    missing = [name for name in _CSV_COLUMNS if name not in header]
    if missing:
        raise InvalidInputError(
            "waypoints", f"{path}, line 1: no column {', '.join(missing)}; accepted: a header t,x,y,z[,vx,vy,vz]"
        )
    given_v = [name for name in _CSV_VELOCITY_COLUMNS if name in header]
    if given_v and len(given_v) != 3:
        absent = [name for name in _CSV_VELOCITY_COLUMNS if name not in header]
        raise InvalidInputError(
            "waypoints", f"{path}, line 1: no column {', '.join(absent)}; accepted: vx, vy and vz together, or none"
        )
    columns = _CSV_COLUMNS + (_CSV_VELOCITY_COLUMNS if given_v else ())
    index = [header.index(name) for name in columns]
    values, lines = [], []
    for line, row in enumerate(rows[1:], start=2):
        if not any(cell.strip() for cell in row):
            continue  # a blank line
        if len(values) >= MAX_WAYPOINTS:
            raise InvalidInputError("waypoints", f"{path}: more than {MAX_WAYPOINTS} rows; accepted: at most that")
        numbers = []
        for name, i in zip(columns, index, strict=True):
            cell = row[i].strip() if i < len(row) else ""
            try:
                value = float(cell)
            except ValueError:
                value = math.nan
            if not math.isfinite(value):
                raise InvalidInputError(
                    "waypoints", f"{path}, line {line}, column {name}: {cell!r}; accepted: a finite number"
                )
            numbers.append(value)
        if values and numbers[0] <= values[-1][0]:
            raise InvalidInputError(
                "waypoints",
                f"{path}, line {line}, column t: {numbers[0]:g} s after {values[-1][0]:g} s; "
                "accepted: strictly increasing times",
            )
        if not values and numbers[0] < 0.0:
            raise InvalidInputError(
                "waypoints", f"{path}, line {line}, column t: {numbers[0]:g} s; accepted: >= 0 s from the run's start"
            )
        values.append(numbers)
        lines.append(line)
    if len(values) < 2:
        raise InvalidInputError("waypoints", f"{path}: {len(values)} waypoint row; accepted: at least 2")
    table = np.array(values)
    velocities = table[:, 4:7] if given_v else None
    if with_lines:
        return table[:, 0], table[:, 1:4], velocities, tuple(lines)
    return table[:, 0], table[:, 1:4], velocities


def _plane_basis(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``e1 = z x n`` (normalised; ``x`` when ``n`` is along ``z``) and ``e2 = n x e1``."""
    e1 = np.cross([0.0, 0.0, 1.0], normal)
    norm = float(np.linalg.norm(e1))
    e1 = np.array([1.0, 0.0, 0.0]) if norm < 1e-9 else e1 / norm
    return e1, np.cross(normal, e1)


class NamedPath(Trajectory):
    """A named path (module docstring) run at ``speed`` between ramps of ``ramp_s`` from and to rest.

    Args:
        name: One of :data:`PATH_NAMES`.
        center: Its centre [m].
        size: The circle's radius, the eight's half width, the line's half length [m], > 0.
        speed: Its speed [m/s], > 0.
        laps: Times round (circle, eight); 1 for the line.
        normal: The circle's and the eight's plane normal (any length but 0).
        axis: The line's direction (any length but 0).
        ramp_s: The speed's ramp from and to rest [s], >= 0.

    Raises:
        InvalidInputError: Naming the field out of range.
    """

    def __init__(
        self,
        name: str,
        center: object = DEFAULT_PATH_CENTER,
        size: object = DEFAULT_PATH_SIZE_M,
        speed: object = DEFAULT_PATH_SPEED,
        laps: object = 1,
        normal: object = DEFAULT_PATH_NORMAL,
        axis: object = DEFAULT_PATH_AXIS,
        ramp_s: object = DEFAULT_RAMP_S,
    ) -> None:
        if name not in PATH_NAMES:
            raise InvalidInputError("path", f"{name!r}; accepted: {', '.join(PATH_NAMES)}")
        self.name = name
        self.center = finite_vector(center, "path_center", 3, "m")
        self.size = finite_number(size, "path_size", minimum=0.0, strict=True, maximum=10.0, unit="m")
        self.speed = finite_number(speed, "path_speed", minimum=0.0, strict=True, maximum=100.0, unit="m/s")
        self.laps = whole_number(laps, "path_laps", minimum=1, maximum=1000)
        self.ramp_s = finite_number(ramp_s, "path_ramp", minimum=0.0, maximum=60.0, unit="s")
        if name == "line" and self.laps != 1:
            raise InvalidInputError("path_laps", f"{self.laps} for the line; accepted: 1 (the line runs once)")
        direction = finite_vector(
            axis if name == "line" else normal, "path_axis" if name == "line" else "path_normal", 3
        )
        norm = float(np.linalg.norm(direction))
        if norm < 1e-9:
            field = "path_axis" if name == "line" else "path_normal"
            raise InvalidInputError(field, f"{direction.tolist()}; accepted: a vector of non-zero length")
        direction = direction / norm
        if name == "line":
            self._e1, self._e2 = direction, np.zeros(3)
            self._u_length = 2.0 * self.size  # r(u) = c + (u - size) axis, u in [0, 2 size]: unit speed in u
            self.lap_length_m = self._u_length
        else:
            self._e1, self._e2 = _plane_basis(direction)
            if name == "circle":
                self.lap_length_m = 2.0 * math.pi * self.size
            else:
                theta = np.linspace(0.0, 2.0 * math.pi, 20001)
                dx, dy = np.cos(theta), np.cos(2.0 * theta)  # |r'(theta)| / size over the lap
                speed_theta = self.size * np.sqrt(dx * dx + dy * dy)
                self.lap_length_m = float(np.sum((speed_theta[1:] + speed_theta[:-1]) * 0.5 * np.diff(theta)))
            self._u_length = 2.0 * math.pi
        self.length_m = self.lap_length_m * self.laps
        # The parameter u runs at a rate proportional to the speed profile: u' = U' S(.), with U' = speed * (u per m).
        self._u_per_m = (self._u_length * self.laps) / self.length_m
        ramp = min(self.ramp_s, self.length_m / self.speed)  # a path shorter than the ramps ramps over its length
        self._ramp = ramp
        self.duration_s = self.length_m / self.speed + ramp
        self._u_rate = self.speed * self._u_per_m
        self._frame = (tuple(self.center.tolist()), tuple(self._e1.tolist()), tuple(self._e2.tolist()))
        self.start = np.zeros(3)
        self.sample(0.0, self.start, np.zeros(3), np.zeros(3))

    def _parameter(self, s: float) -> tuple[float, float, float]:
        """The curve parameter ``u`` and its first two time derivatives at time ``s``."""
        rate, ramp, end = self._u_rate, self._ramp, self.duration_s
        s = min(max(s, 0.0), end)
        if ramp <= 0.0:
            return rate * s, (rate if 0.0 < s < end else 0.0), 0.0
        total = rate * (end - ramp)  # the whole parameter range: the two ramps cover rate * ramp / 2 each
        if s < ramp:
            integral, value, slope = _smooth_profile(s / ramp)
            return rate * ramp * integral, rate * value, rate * slope / ramp
        if s > end - ramp:
            integral, value, slope = _smooth_profile((end - s) / ramp)
            return total - rate * ramp * integral, rate * value, -rate * slope / ramp
        return rate * (s - 0.5 * ramp), rate, 0.0

    def sample(self, s: float, p: np.ndarray, v: np.ndarray, a: np.ndarray) -> None:
        u, du, ddu = self._parameter(s)
        size = self.size
        if self.name == "line":  # r(u) = c + (u - size) e1: r' = e1, r'' = 0
            x, dx, ddx, y, dy, ddy = u - size, 1.0, 0.0, 0.0, 0.0, 0.0
        else:
            if self.name == "circle":
                cu, su = math.cos(u), math.sin(u)
                x, dx, ddx = size * cu, -size * su, -size * cu
                y, dy, ddy = size * su, size * cu, -size * su
            else:  # Gerono: x = size sin u, y = size sin u cos u = (size / 2) sin 2u
                su, cu, s2, c2 = math.sin(u), math.cos(u), math.sin(2.0 * u), math.cos(2.0 * u)
                x, dx, ddx = size * su, size * cu, -size * su
                y, dy, ddy = 0.5 * size * s2, size * c2, -2.0 * size * s2
        # Chain rule: r(u(s)) has r' u' for its velocity and r'' u'^2 + r' u'' for its acceleration.
        ddx, ddy = ddx * du * du + dx * ddu, ddy * du * du + dy * ddu
        dx, dy = dx * du, dy * du
        # In Python floats: three-vectors cost less so than numpy's temporaries (a sample every tick).
        (c0, c1, c2_), (e10, e11, e12), (e20, e21, e22) = self._frame
        p[:] = (c0 + x * e10 + y * e20, c1 + x * e11 + y * e21, c2_ + x * e12 + y * e22)
        v[:] = (dx * e10 + dy * e20, dx * e11 + dy * e21, dx * e12 + dy * e22)
        a[:] = (ddx * e10 + ddy * e20, ddx * e11 + ddy * e21, ddx * e12 + ddy * e22)


_WAYPOINT_KEYS = frozenset({"file", "times", "points", "velocities"})
_PATH_KEYS = frozenset({"center", "size", "speed", "laps", "normal", "axis", "ramp_s"})


@dataclasses.dataclass(frozen=True)
class TrajectorySpec:
    """A run's trajectory, as a config keeps it: waypoints (with the file they came from) or a named path.

    Attributes:
        kind: 'waypoints' or one of :data:`PATH_NAMES`.
        times: The waypoints' times [s] (waypoints only).
        points: The waypoints [m] (waypoints only).
        velocities: The waypoints' velocities [m/s], or None.
        file: The file the waypoints came from, or None (for the record only).
        lines: The file's line of each waypoint (for errors only).
        center, size, speed, laps, normal, axis, ramp_s: A named path's (:class:`NamedPath`).
    """

    kind: str
    times: tuple[float, ...] = ()
    points: tuple[tuple[float, float, float], ...] = ()
    velocities: tuple[tuple[float, float, float], ...] | None = None
    file: str | None = None
    lines: tuple[int, ...] = dataclasses.field(default=(), compare=False)
    center: tuple[float, float, float] = DEFAULT_PATH_CENTER
    size: float = DEFAULT_PATH_SIZE_M
    speed: float = DEFAULT_PATH_SPEED
    laps: int = 1
    normal: tuple[float, float, float] = DEFAULT_PATH_NORMAL
    axis: tuple[float, float, float] = DEFAULT_PATH_AXIS
    ramp_s: float = DEFAULT_RAMP_S

    @classmethod
    def from_file(cls, path: str | Path) -> TrajectorySpec:
        """Waypoints read from a CSV file (:func:`read_waypoints_csv`)."""
        times, points, velocities, lines = read_waypoints_csv(path, with_lines=True)
        spec = cls.from_waypoints(times, points, velocities, file=str(path))
        return dataclasses.replace(spec, lines=lines)

    @classmethod
    def from_waypoints(
        cls,
        times: Sequence[float] | np.ndarray,
        points: Sequence[Sequence[float]] | np.ndarray,
        velocities: Sequence[Sequence[float]] | np.ndarray | None = None,
        file: str | None = None,
    ) -> TrajectorySpec:
        """Waypoints from arrays; checked now (:func:`waypoint_trajectory`)."""
        waypoint_trajectory(times, points, velocities)
        vel = None if velocities is None else tuple(tuple(float(x) for x in row) for row in np.asarray(velocities))
        return cls(
            "waypoints",
            times=tuple(float(x) for x in np.asarray(times, dtype=float)),
            points=tuple(tuple(float(x) for x in row) for row in np.asarray(points, dtype=float)),  # type: ignore[misc]
            velocities=vel,  # type: ignore[arg-type]
            file=file,
        )

    @classmethod
    def named(cls, name: str, **params: object) -> TrajectorySpec:
        """A named path; checked now (:class:`NamedPath`'s arguments)."""
        path = NamedPath(name, **params)  # type: ignore[arg-type]
        return cls(
            name,
            center=tuple(path.center.tolist()),  # type: ignore[arg-type]
            size=path.size,
            speed=path.speed,
            laps=path.laps,
            normal=tuple(float(x) for x in finite_vector(params.get("normal", DEFAULT_PATH_NORMAL), "path_normal", 3)),  # type: ignore[arg-type]
            axis=tuple(float(x) for x in finite_vector(params.get("axis", DEFAULT_PATH_AXIS), "path_axis", 3)),  # type: ignore[arg-type]
            ramp_s=path.ramp_s,
        )

    def trajectory(self) -> Trajectory:
        """The trajectory this spec describes."""
        if self.kind == "waypoints":
            return waypoint_trajectory(self.times, self.points, self.velocities)
        return NamedPath(self.kind, self.center, self.size, self.speed, self.laps, self.normal, self.axis, self.ramp_s)

    def to_dict(self) -> dict[str, object]:
        """JSON builtins: a waypoint file's name and its rows, or a path's parameters."""
        if self.kind == "waypoints":
            return {
                "kind": "waypoints",
                "file": self.file,
                "times": list(self.times),
                "points": [list(p) for p in self.points],
                "velocities": None if self.velocities is None else [list(v) for v in self.velocities],
            }
        return {
            "kind": self.kind,
            "center": list(self.center),
            "size": self.size,
            "speed": self.speed,
            "laps": self.laps,
            "normal": list(self.normal),
            "axis": list(self.axis),
            "ramp_s": self.ramp_s,
        }

    @classmethod
    def from_dict(cls, data: object) -> TrajectorySpec:
        """The inverse of :meth:`to_dict`.

        Raises:
            InvalidInputError: If ``data`` is not such a dict (field 'trajectory').
        """
        if not isinstance(data, dict) or not isinstance(data.get("kind"), str):
            raise InvalidInputError("trajectory", f"{data!r}; accepted: a dict with a 'kind'")
        kind = data["kind"]
        keys = _WAYPOINT_KEYS if kind == "waypoints" else _PATH_KEYS
        unknown = sorted(set(data) - keys - {"kind"})
        if unknown:
            raise InvalidInputError("trajectory", f"unknown keys {unknown} for {kind!r}; accepted: {sorted(keys)}")
        if data.get("file") is not None and not isinstance(data["file"], str):
            raise InvalidInputError("trajectory", f"file {data['file']!r}; accepted: a file name or None")
        if kind == "waypoints":
            return cls.from_waypoints(
                data.get("times", ()), data.get("points", ()), data.get("velocities"), data.get("file")
            )
        params = {k: data[k] for k in ("center", "size", "speed", "laps", "normal", "axis", "ramp_s") if k in data}
        return cls.named(kind, **params)
