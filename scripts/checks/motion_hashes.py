"""Hash the motion of a fixed list of runs, to check that a change leaves every run's motion bit for bit as it was.

Runs each of the list below through the ``iiwa-mj`` command (so the check does
not depend on the package's inner layout): the four scenarios at 200, 500 and
1000 Hz, random starts at r = 0 and r = 1, obstacles (a sphere, a box, the
scene's own), a push, noise, ``--no-collisions``, the test arms through
``--arm``, an arm through ``--model``/``--site``, a two-link arm, a goal under
the floor, a 2 kHz run without the fixture, other gains and limits, and a
small sweep. For each run it hashes every field of ``record.npz`` but the
solve times (dtype, shape and bytes: the motion arrays ``t``, ``q``,
``qdot``, ``q_cmd``, ``dq``, ``tip`` and ``error``, and the rest: the
Jacobians, statuses, iterations, fixture excess, final state) and the
summary; for the sweep, its ``results.csv``. The hashes go to
``OUT/hashes.json``.

Before a change, and after it, from the repository root:

    .venv/bin/python scripts/checks/motion_hashes.py /tmp/h-before
    .venv/bin/python scripts/checks/motion_hashes.py /tmp/h-after --compare /tmp/h-before/hashes.json
    .venv/bin/python scripts/checks/motion_hashes.py /tmp/h-after --no-run --compare /tmp/h-before/hashes.json

``--compare`` prints ``N runs; identical`` or the runs that differ (exit 1).
The hashes hold for one set of MuJoCo, OSQP and numpy versions on one
machine: compare runs made on the same installation. About a minute on 2 cores.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
"""The repository root: the runs' model paths are relative to it, and the runs run there."""
KEYS = (
    "t", "q", "qdot", "q_cmd", "dq", "tip", "tip_measured", "error", "tool_axis", "jac_pos", "jac_rot", "status",
    "osqp_status", "iterations", "fixture_excess_m", "q_cmd0", "final_t", "final_q", "final_tip", "final_tool_axis",
    "goal", "q_lower", "q_upper", "step_max",
)  # fmt: skip
"""The record's fields that are hashed: every one but ``solve_time_s`` (a timing), the motion arrays first."""
HASHES_FILE = "hashes.json"


def _runs() -> dict[str, list[str]]:
    """The reference list of runs: name -> ``iiwa-mj run`` arguments (without ``--out`` and ``--json``).

    The list, its order and the random starts' seed are the contract: a change to them makes old hashes
    incomparable.
    """
    rng = np.random.default_rng(12345)
    lo = np.radians([-170, -120, -170, -120, -170, -120, -175])
    hi = -lo

    def random_start() -> list[str]:
        centre, half = (lo + hi) / 2, (hi - lo) / 2 * 0.9
        return [f"{v:.6f}" for v in rng.uniform(centre - half, centre + half)]

    runs: dict[str, list[str]] = {}
    scenarios = (
        ("A-close", (-0.5, 0, 0.1), 0),
        ("A-far", (0.3, 0.5, 0.7), 0),
        ("B-close", (-0.5, 0, 0.1), 1),
        ("B-far", (0.3, 0.5, 0.7), 1),
    )
    for rate in (200, 500, 1000):
        for name, goal, r in scenarios:
            runs[f"{name}@{rate}"] = ["--goal", *map(str, goal), "--r", str(r), "--rate", str(rate)]
    goals = [("0.5", "0.3", "0.4"), ("-0.3", "0.5", "0.6"), ("0.6", "-0.2", "0.3"), ("0.2", "0.6", "0.2")]
    for i, g in enumerate(goals):
        for r in (0, 1):
            runs[f"random{i}-r{r}"] = ["--goal", *g, "--r", str(r), "--q0", *random_start()]
    runs["obstacle"] = ["--goal", "0.5", "0.0", "0.3", "--obstacle", "sphere", "0.45", "0.0", "0.6", "0.08"]
    runs["obstacle-box"] = [
        *("--goal", "0.3", "0.5", "0.7"),
        *("--obstacle", "box", "0.3", "0.2", "0.8", "0.05", "0.05", "0.05"),
    ]
    runs["push"] = ["--goal", "0.3", "0.5", "0.7", "--push", "20", "0", "0", "1.0", "0.2", "--max-time", "4"]
    runs["noise"] = ["--goal", "-0.5", "0", "0.1", "--noise", "0.0005", "--seed", "3", "--max-time", "4"]
    runs["no-collisions"] = ["--goal", "0.3", "0.5", "0.7", "--no-collisions"]
    runs["no-collisions-r1"] = ["--goal", "-0.5", "0", "0.1", "--r", "1", "--no-collisions", "--rate", "1000"]
    for arm in ("ur5e_like", "panda_like", "panda_gripper", "ur5e_behind_box"):
        runs[f"arm-{arm}"] = ["--goal", "0.4", "0.2", "0.4", "--arm", f"models/arms/{arm}.toml"]
    runs["model-site"] = [
        *("--goal", "0.4", "0.1", "0.5", "--model", "models/arms/ur5e_like.xml", "--site", "tool0"),
        *("--qdot-max", "3.14", "3.14", "3.14", "3.14", "3.14", "3.14"),
    ]
    runs["two-link"] = ["--goal", "0.3", "0.0", "0.3", "--arm", "tests/models/two_link.toml", "--max-time", "3"]
    runs["under-floor"] = ["--goal", "0.5", "0.0", "-0.1", "--max-time", "3"]
    runs["2khz-nofixture"] = ["--goal", "0.3", "0.5", "0.7", "--rate", "2000", "--fixture", "none"]
    runs["scene-obstacles"] = [
        *("--goal", "0.4", "0.2", "0.3", "--arm", "models/arms/ur5e_behind_box.toml", "--scene-obstacles", "all"),
    ]
    runs["tip-gain"] = [
        *("--goal", "0.3", "-0.5", "0.5", "--tip", "0", "0", "0.15", "--gain", "4", "--max-tip-speed", "0.3"),
        *("--damping", "0.001", "--rate", "250"),
    ]
    runs["limits"] = [
        *("--goal", "0.5", "0.3", "0.4"),
        *("--q-lower", "-2", "-1.5", "-2", "-1.5", "-2", "-1.8", "-2"),
        *("--q-upper", "2", "1.5", "2", "1.8", "2", "1.8", "2"),
    ]
    return runs


SWEEP_ARGS = [
    *("--goals-reachable", "8", "--starts-random", "8", "--pair-starts", "--r", "0", "1"),
    *("--collisions", "on", "off", "--workers", "2", "--no-progress", "--seed", "7", "--max-time", "5"),
]
"""The sweep whose results.csv is hashed (32 runs)."""


def record_hash(folder: Path) -> str:
    """The hash of a saved run: its motion arrays (:data:`KEYS`), its summary, its ticks and status.

    Args:
        folder: A folder written by ``iiwa-mj run --out``.

    Returns:
        ``"<motion hash> summary=<summary hash> ticks=<n> status=<status>"``.
    """
    with np.load(folder / "record.npz") as record:
        h = hashlib.sha256()
        for key in KEYS:
            a = np.ascontiguousarray(record[key])
            h.update(key.encode())
            h.update(str(a.dtype).encode())
            h.update(str(a.shape).encode())
            h.update(a.tobytes())
        ticks = len(record["t"])
    summary = json.loads((folder / "summary.json").read_text())["summary"]
    summary_hash = hashlib.sha256(json.dumps(summary, sort_keys=True).encode()).hexdigest()[:12]
    return f"{h.hexdigest()[:16]} summary={summary_hash} ticks={ticks} status={summary.get('status')}"


def hash_runs(exe: str, out: Path) -> dict[str, str]:
    """Runs the list and the sweep into ``out`` (each folder made afresh) and returns their hashes by name."""
    out.mkdir(parents=True, exist_ok=True)
    hashes: dict[str, str] = {}
    for name, args in _runs().items():
        folder = out / name
        if folder.exists():
            shutil.rmtree(folder)
        done = subprocess.run(
            [exe, "run", *args, "--out", str(folder), "--json"], capture_output=True, text=True, cwd=ROOT
        )
        # Exit 1 is a run that ended short of its goal, saved; a failed run saves nothing.
        if done.returncode not in (0, 1) or not (folder / "record.npz").exists():
            hashes[name] = f"rc={done.returncode} {done.stderr.strip()[-200:]}"
        else:
            hashes[name] = record_hash(folder)
        print(f"{name:22s} {hashes[name]}", flush=True)
    folder = out / "sweep"
    if folder.exists():
        shutil.rmtree(folder)
    done = subprocess.run([exe, "sweep", "--out", str(folder), *SWEEP_ARGS], capture_output=True, text=True, cwd=ROOT)
    if done.returncode == 0:
        hashes["sweep"] = hashlib.sha256((folder / "results.csv").read_bytes()).hexdigest()[:16]
    else:
        hashes["sweep"] = f"rc={done.returncode}"
    print("sweep", hashes["sweep"], flush=True)
    return hashes


def compare(before: dict[str, str], after: dict[str, str]) -> list[str]:
    """The names of ``before``'s runs whose hash ``after`` does not repeat (missing ones included)."""
    return [name for name in before if before[name] != after.get(name)]


def _default_exe() -> str:
    beside = Path(sys.executable).parent / "iiwa-mj"  # the virtual environment's own command
    return str(beside) if beside.exists() else (shutil.which("iiwa-mj") or "iiwa-mj")


def main(argv: list[str] | None = None) -> int:
    """Hashes the runs into ``OUT/hashes.json`` and, with ``--compare``, compares them; 1 if any differs."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("out", type=Path, metavar="OUT", help="folder for the runs and hashes.json")
    parser.add_argument(
        "--exe", default=_default_exe(), help="the iiwa-mj command (default: the one beside this Python)"
    )
    parser.add_argument("--compare", type=Path, metavar="FILE", help="a hashes.json of earlier runs to compare with")
    parser.add_argument("--no-run", action="store_true", help="read OUT/hashes.json as it is, run nothing")
    args = parser.parse_args(argv)
    out = args.out.resolve()
    if args.no_run:
        hashes = json.loads((out / HASHES_FILE).read_text())
    else:
        hashes = hash_runs(args.exe, out)
        (out / HASHES_FILE).write_text(json.dumps(hashes, indent=1))
    if args.compare is None:
        return 0
    before = json.loads(args.compare.read_text())
    differ = compare(before, hashes)
    print(len(before), "runs;", "identical" if not differ else f"differ: {differ}")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
