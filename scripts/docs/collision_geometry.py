"""Does the built-in iiwa's collision geometry overlap itself where the real arm does not?

Samples ``--configs`` joint configurations uniformly inside the joint limits
(seeded) and, for every self pair of ``iiwa_mj.control.collision.pairs.default_pairs``
(arm geoms on links at least two apart: a link and its parent meet at their
joint and are left out; the base and link 1 are links 0 and 1, the tool rod
belongs to link 7), measures the signed distance with ``mj_geomDistance``.
Per pair it prints the worst (most negative) distance and the number of
overlapping configurations, over all the configurations and over the poses
the arm can take standing on its floor (no arm geom below it).

Two kinds of overlap mean two different things:

- links two apart (one link between them) overlap only by a flaw of the
  geometry: their relative pose is set by the two joints between them, over
  whose ranges the real arm's links are built to clear each other;
- farther pairs can overlap because the arm really reaches into itself
  inside its joint box (folded at joints 2 and 4, the wrist goes into the
  base): those poses also put the wrist under the floor.

Exits 1 if a pair two links apart overlaps anywhere, or any self pair in a
pose above the floor; else 0.

Run: ``python scripts/docs/collision_geometry.py [--configs N] [--seed S]``.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from iiwa_mj.arm.loader import load_model
from iiwa_mj.control.collision.pairs import default_pairs, links_apart, pair_distances


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--configs", type=int, default=20000, help="configurations sampled (default 20000)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument(
        "--distmax", type=float, default=0.1, help="farthest distance measured [m]; farther reads as it (default 0.1)"
    )
    args = parser.parse_args()

    arm = load_model()
    model = arm.model
    pairs = default_pairs(arm)
    self_pairs = tuple(p for p in pairs if p.kind == "self")
    floor_pairs = tuple(p for p in pairs if p.kind == "floor")
    q = np.random.default_rng(args.seed).uniform(arm.q_lower, arm.q_upper, size=(args.configs, arm.nq))
    dist = pair_distances(arm, self_pairs, q, args.distmax)
    above = np.all(pair_distances(arm, floor_pairs, q, args.distmax) >= 0.0, axis=1)

    cap = f">={args.distmax * 1e3:.0f}"

    def mm(value: float) -> str:
        return f"{cap:>8s}" if value >= args.distmax else f"{value * 1e3:8.1f}"

    print(f"{args.configs} configurations uniform in the joint limits (seed {args.seed}),", end=" ")
    print(f"{int(above.sum())} above the floor")
    header = ("pair", "apart", "worst mm", "overlaps", "above floor: worst mm", "overlaps")
    print(f"{header[0]:20s} {header[1]:>5s} {header[2]:>8s} {header[3]:>8s} {header[4]:>22s} {header[5]:>8s}")
    failed = []
    for k, pair in enumerate(self_pairs):
        apart = links_apart(arm, pair.geom1, pair.geom2)
        col = dist[:, k]
        col_above = col[above]
        worst_above = float(col_above.min()) if col_above.size else float("inf")
        overlaps, overlaps_above = int((col < 0).sum()), int((col_above < 0).sum())
        print(
            f"{pair.label(model):20s} {apart:5d} {mm(float(col.min()))} {overlaps:8d} "
            f"{mm(worst_above):>22s} {overlaps_above:8d}"
        )
        if overlaps_above or (apart == 2 and overlaps):
            failed.append(pair.label(model))
    if failed:
        print(f"FAIL: overlaps the real arm does not have: {', '.join(failed)}")
        return 1
    print("OK: no overlap of links two apart anywhere, and none of any self pair above the floor")
    return 0


if __name__ == "__main__":
    sys.exit(main())
