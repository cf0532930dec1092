"""The 3 mm virtual fixture: a polytope of half-spaces inscribed in a sphere around the goal.

The report (section 3.2, "VF1") linearises ``||delta + Jp dq|| <= eps`` as the
half-spaces ``u_k . (delta + Jp dq) <= b_k`` over a grid of unit directions
``u_k``. Two of its choices are changed here:

- Its grid ``alpha_i = 2 pi i / n`` runs the elevation over a whole turn, so
  ``(alpha, beta)`` and ``(pi - alpha, beta + pi)`` give the same direction and
  the poles repeat. Here the ``n`` rings sit at elevations strictly between
  the poles, ``-pi/2 + pi (i + 1/2) / n``, and odd rings are turned by half an
  azimuth step so that no two directions coincide.
- Offsets ``b_k = eps`` put every face *on* the sphere, so the polytope
  circumscribes it and its corners poke out. Here every offset is
  ``b = eps / R``, with ``R`` the distance of the farthest vertex of the
  polytope with unit offsets (computed exactly by half-space intersection), so
  the farthest vertex lies on the sphere and every point of the polytope lies
  within ``eps``.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import math

import numpy as np
import scipy.optimize
import scipy.spatial

from iiwa_mj.control.orientation import CONE_RADIUS_DEG
from iiwa_mj.errors import InvalidInputError
from iiwa_mj.validation import finite_number, whole_number

CAPTURE_RADIUS_M = 3e-3
"""The 3 mm sphere: once the tip is this close it must stay this close."""

DEFAULT_RADIUS_M = CAPTURE_RADIUS_M
DEFAULT_GRID = (8, 8)
MAX_GRID = 32
"""Largest accepted rings or directions per ring: 32 x 32 is already 1024 rows."""
MIN_RADIUS_M = 1e-4
"""Smallest accepted fixture radius [m]: 0.1 mm, still 5000 times OSQP's
resolution on a face row (about 20 nm at 100 Hz)."""
MAX_RADIUS_M = 0.1
"""Largest accepted fixture radius [m]: beyond 10 cm it no longer fixes anything."""


def check_fixture_parameters(radius: object, grid: object) -> tuple[float, tuple[int, int]]:
    """The fixture's radius and grid, checked, without building the polytope.

    Args:
        radius: Sphere radius ``eps`` [m], in ``[MIN_RADIUS_M, MAX_RADIUS_M]``.
        grid: ``(n, m)``: ``2 <= n <= 32`` rings of ``3 <= m <= 32`` directions.

    Returns:
        ``(radius, (n, m))`` as a float and two ints.

    Raises:
        InvalidInputError: Naming 'fixture_radius' or 'fixture_grid' and the accepted range.
    """
    radius = finite_number(radius, "fixture_radius", minimum=MIN_RADIUS_M, maximum=MAX_RADIUS_M, unit="m")
    accepted = f"accepted: N M with 2 <= N <= {MAX_GRID} rings and 3 <= M <= {MAX_GRID} per ring"
    if isinstance(grid, str | bytes) or not hasattr(grid, "__len__") or len(grid) != 2:  # type: ignore[arg-type]
        raise InvalidInputError("fixture_grid", f"expected two whole numbers N M, got {grid!r}; {accepted}")
    try:
        n = whole_number(grid[0], "fixture_grid")  # type: ignore[index]
        m = whole_number(grid[1], "fixture_grid")  # type: ignore[index]
    except InvalidInputError as err:
        raise InvalidInputError("fixture_grid", f"expected two whole numbers N M, got {grid!r}; {accepted}") from err
    if not (2 <= n <= MAX_GRID and 3 <= m <= MAX_GRID):
        raise InvalidInputError("fixture_grid", f"{n} x {m} is out of range; {accepted}")
    return radius, (n, m)


def grid_directions(n: int, m: int) -> np.ndarray:
    """``n x m`` distinct unit directions: ``n`` rings of ``m``, odd rings staggered.

    Args:
        n: Rings of constant elevation (>= 2).
        m: Directions per ring (>= 3).

    Returns:
        Unit vectors, (n * m, 3).
    """
    rings = -np.pi / 2 + np.pi * (np.arange(n) + 0.5) / n
    dirs = np.empty((n * m, 3))
    for i, elevation in enumerate(rings):
        azimuth = 2 * np.pi * (np.arange(m) + 0.5 * (i % 2)) / m
        rows = slice(i * m, (i + 1) * m)
        dirs[rows, 0] = np.cos(elevation) * np.cos(azimuth)
        dirs[rows, 1] = np.cos(elevation) * np.sin(azimuth)
        dirs[rows, 2] = np.sin(elevation)
    return dirs


def polytope_vertices(directions: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Vertices of ``{x : directions @ x <= offsets}`` (bounded, origin inside), exact to rounding.

    Args:
        directions: Unit normals, (K, 3).
        offsets: Positive offsets, (K,).

    Returns:
        The vertices, (V, 3).
    """
    halfspaces = np.hstack([directions, -np.asarray(offsets, dtype=float)[:, None]])
    return scipy.spatial.HalfspaceIntersection(halfspaces, np.zeros(3)).intersections


def inner_radius(directions: np.ndarray, offsets: np.ndarray) -> float:
    """Radius of the largest ball inside ``{x : directions @ x <= offsets}`` (Chebyshev ball, by LP)."""
    norms = np.linalg.norm(directions, axis=1)
    # max r  s.t.  u_k . c + r |u_k| <= b_k ;  variables (c, r)
    res = scipy.optimize.linprog(
        c=[0, 0, 0, -1],
        A_ub=np.hstack([directions, norms[:, None]]),
        b_ub=offsets,
        bounds=[(None, None)] * 3 + [(0, None)],
        method="highs",
    )
    return float(res.x[3])


@dataclasses.dataclass(frozen=True)
class SphereFixture:
    """A polytope inscribed in the sphere of radius ``radius`` around the goal.

    Attributes:
        radius: The sphere's radius ``eps`` [m].
        grid: ``(n, m)``: rings and directions per ring.
        directions: Unit face normals ``u_k``, (n * m, 3).
        offset: The faces' common distance from the goal ``b`` [m].
        inner_radius: Radius of the largest ball inside the polytope [m]
            (how much of the sphere it covers).
        vertices: The polytope's vertices relative to the goal [m], (V, 3).
    """

    radius: float
    grid: tuple[int, int]
    directions: np.ndarray
    offset: float
    inner_radius: float
    vertices: np.ndarray

    @property
    def rows(self) -> int:
        """Number of half-spaces."""
        return len(self.directions)

    @property
    def coverage(self) -> float:
        """Inner radius as a fraction of the sphere's radius."""
        return self.inner_radius / self.radius

    def contains(self, delta: np.ndarray, tol: float = 0.0) -> bool:
        """Whether the offset ``delta`` from the goal [m] satisfies every half-space (within ``tol``)."""
        return bool(np.all(self.directions @ delta <= self.offset + tol))

    def describe(self) -> dict[str, object]:
        """JSON-ready description for summaries."""
        return {
            "radius_m": self.radius,
            "grid": list(self.grid),
            "rows": self.rows,
            "offset_m": self.offset,
            "inner_radius_m": self.inner_radius,
        }


def sphere_fixture(radius: float = DEFAULT_RADIUS_M, grid: tuple[int, int] = DEFAULT_GRID) -> SphereFixture:
    """Builds the inscribed polytope of an ``n x m`` grid.

    Args:
        radius: Sphere radius ``eps`` [m], in ``[MIN_RADIUS_M, MAX_RADIUS_M]``.
        grid: ``(n, m)`` with ``2 <= n <= 32`` rings and ``3 <= m <= 32`` directions per ring.

    Returns:
        The fixture.

    Raises:
        InvalidInputError: If the radius or grid is out of range (see :func:`check_fixture_parameters`).
    """
    radius, (n, m) = check_fixture_parameters(radius, grid)
    directions = grid_directions(n, m)
    unit = polytope_vertices(directions, np.ones(len(directions)))
    offset = radius / float(np.max(np.linalg.norm(unit, axis=1)))
    return SphereFixture(
        radius=radius,
        grid=(n, m),
        directions=directions,
        offset=offset,
        inner_radius=inner_radius(directions, np.full(len(directions), offset)),
        vertices=unit * offset,
    )


def min_angle_between(directions: np.ndarray) -> float:
    """Smallest angle between any two of the directions [rad]."""
    cos = max(float(a @ b) for a, b in itertools.combinations(directions, 2))
    return float(np.arccos(np.clip(cos, -1.0, 1.0)))


CONE_GRID = (4, 8)
"""The orientation fixture's direction grid: coarser than the sphere's (its rows sit in stage 2, every tick)."""


@functools.lru_cache(maxsize=4)
def cone_fixture(radius_deg: float = CONE_RADIUS_DEG, grid: tuple[int, int] = CONE_GRID) -> SphereFixture:
    """The orientation fixture: the inscribed polytope of a ball of ``radius_deg`` [deg] in rotation vectors.

    Its radius and offset are in radians; stage 2 of a goal orientation keeps
    the orientation error inside it once there (:mod:`iiwa_mj.control.blocks.pose`).
    """
    return sphere_fixture(math.radians(radius_deg), grid)
