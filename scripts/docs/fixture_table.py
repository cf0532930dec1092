"""The fixture-grid table of docs/controller.md: how much of the 3 mm sphere each grid's polytope covers.

For each grid, the faces, their common offset (which is the inner radius: the
largest ball inside the polytope, by linear programming), that radius as a
share of the sphere's, the farthest vertex (on the sphere by construction)
and the smallest angle between two face normals.

    python scripts/docs/fixture_table.py [--radius M] [--grids 2x3 4x4 ...]
"""

from __future__ import annotations

import argparse

import numpy as np

from iiwa_mj.control.fixture import CAPTURE_RADIUS_M, min_angle_between, sphere_fixture

GRIDS = ("2x3", "4x4", "6x6", "8x8", "10x10", "12x12")


def main(argv: list[str] | None = None) -> None:
    """Prints the table (Markdown)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--radius", type=float, default=CAPTURE_RADIUS_M, help="sphere radius [m] (default 0.003)")
    parser.add_argument("--grids", nargs="+", default=list(GRIDS), metavar="NxM", help="grids (default: the table's)")
    args = parser.parse_args(argv)
    print(
        "| grid | faces | face offset = inner radius [mm] | coverage | farthest vertex [mm] "
        "| closest two directions [deg] |"
    )
    print("|---|---:|---:|---:|---:|---:|")
    for text in args.grids:
        n, m = (int(v) for v in text.split("x"))
        f = sphere_fixture(args.radius, (n, m))
        farthest = float(np.max(np.linalg.norm(f.vertices, axis=1)))
        print(
            f"| {n}x{m} | {f.rows} | {1e3 * f.offset:.4f} | {100 * f.coverage:.1f} % | {1e3 * farthest:.4f} "
            f"| {np.degrees(min_angle_between(f.directions)):.2f} |"
        )


if __name__ == "__main__":
    main()
