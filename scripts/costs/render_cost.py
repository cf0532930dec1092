"""What a scenario's media cost against its simulation, as ``iiwa-mj demo`` makes them.

Per scenario: the simulated duration, the wall time of ``simulate``, then the
media written as the demo writes them (one renderer kept open): the frame
rate of the renderer alone (scene update and render, at the default size),
the time of the GIFs and stills, of the two figures, and the ratios of the
media's time to the simulated duration and to the simulation's wall time.
Each figure is the median of ``--repeat`` rounds (default 3).

Then, as a user meets them: the wall time of the commands ``iiwa-mj run
--goal ... --r ... --out DIR`` and ``iiwa-mj render DIR`` per scenario, each
a fresh process (imports, model, GL probe and all), medians too.

Run: ``python scripts/costs/render_cost.py [--repeat N] [--out DIR]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from iiwa_mj.arm.loader import load_model
from iiwa_mj.sim.scenarios import SCENARIOS
from iiwa_mj.sim.simulate import simulate
from iiwa_mj.view.gl import gl_backend
from iiwa_mj.view.media import MediaOptions, write_media
from iiwa_mj.view.renderer import RunRenderer

FPS_FRAMES = 60
"""Frames drawn to measure the renderer's frame rate."""


def frame_rate(renderer: RunRenderer, states: int) -> float:
    """Frames per second of scene update + render over ``FPS_FRAMES`` states spread over the run."""
    started = time.perf_counter()
    for i in range(FPS_FRAMES):
        renderer.update_scene(i * (states - 1) // (FPS_FRAMES - 1), ellipsoid=i % 2 == 1)
        renderer.render()
    return FPS_FRAMES / (time.perf_counter() - started)


USER_ENV = dict(os.environ)
"""The environment as the user left it: gl_backend() below writes MUJOCO_GL into this process's."""


def command_s(args: list[str]) -> float:
    """Wall time of ``python -m iiwa_mj.cli ARGS`` in a fresh process with the user's environment [s]."""
    started = time.perf_counter()
    subprocess.run([sys.executable, "-m", "iiwa_mj.cli", *args], check=True, capture_output=True, env=USER_ENV)
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="rounds; each figure is their median (default 3)")
    parser.add_argument("--out", type=Path, default=None, help="where the media go (default: a temporary folder)")
    args = parser.parse_args()
    backend = gl_backend()
    import iiwa_mj.view.plots  # noqa: F401  (write_media imports it lazily: not inside the first timed round)

    arm = load_model()
    options = MediaOptions()
    rows: dict[str, list[dict[str, float]]] = {s.name: [] for s in SCENARIOS}
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp)
        warm = simulate(SCENARIOS[0].config(), arm).record  # imports, caches
        with RunRenderer(arm, warm, width=options.width, height=options.height) as renderer:
            for _ in range(args.repeat):
                for s in SCENARIOS:
                    started = time.perf_counter()
                    record = simulate(s.config(), arm).record
                    sim_s = time.perf_counter() - started
                    started = time.perf_counter()
                    media = write_media(out / s.name, record, arm, options=options, title=s.name, renderer=renderer)
                    media_s = time.perf_counter() - started
                    rows[s.name].append(
                        {
                            "simulated": float(record.final_t),
                            "sim": sim_s,
                            "frames": media.frames,
                            "fps": frame_rate(renderer, renderer.states),
                            "render": media.render_s,
                            "plots": media.plot_s,
                            "media": media_s,
                        }
                    )
    print(
        f"{options.width}x{options.height}, {options.fps:g} frames/s, MUJOCO_GL={backend}; "
        f"medians of {args.repeat} rounds\n"
    )
    print(
        "| scenario | simulated [s] | simulate [s] | GIF frames | frames/s | GIFs + stills [s] | figures [s] "
        "| media [s] | media / simulated | media / simulate |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for name, runs in rows.items():
        m = {key: statistics.median(run[key] for run in runs) for key in runs[0]}
        print(
            f"| {name} | {m['simulated']:.2f} | {m['sim']:.3f} | {m['frames']:.0f} | {m['fps']:.0f} "
            f"| {m['render']:.2f} | {m['plots']:.2f} | {m['media']:.2f} "
            f"| {m['media'] / m['simulated']:.2f} | {m['media'] / m['sim']:.1f} |"
        )
    print("\n| scenario | iiwa-mj run --out [s] | iiwa-mj render [s] | render / run |")
    print("|---|---:|---:|---:|")
    with tempfile.TemporaryDirectory() as tmp:
        for s in SCENARIOS:
            run_dir = str(Path(tmp) / s.name)
            goal = [str(v) for v in s.goal]
            # --overwrite: each round redoes the same folder, as a user re-running a goal does.
            run = ["run", "--goal", *goal, "--r", str(s.r), "--out", run_dir, "--overwrite"]
            runs = [command_s(run) for _ in range(args.repeat)]
            renders = [command_s(["render", run_dir, "--overwrite"]) for _ in range(args.repeat)]
            run_s, render_s = statistics.median(runs), statistics.median(renders)
            print(f"| {s.name} | {run_s:.2f} | {render_s:.2f} | {render_s / run_s:.1f} |")


if __name__ == "__main__":
    main()
