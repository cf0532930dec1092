"""A run's media: what files they are (motion and ellipsoid GIFs, first and final stills, figures) and writing them.

:func:`write_media` draws one recorded run into a folder, every file written
under a temporary name and all renamed once every one is written;
:func:`write_run_media` does it for a run saved by ``iiwa-mj run --out``, and
:func:`write_demo` runs the report's scenarios and the tracked paths of
:data:`DEMO_PATHS` and writes each one's run and media through one renderer.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import NamedTuple

import imageio.v3 as iio
import mujoco
import numpy as np

from iiwa_mj.arm.loader import load_arm, load_model
from iiwa_mj.arm.model import ArmModel
from iiwa_mj.arm.spec import BUILTIN_ARM, ArmSpec
from iiwa_mj.control.orientation import DEFAULT_ORIENTATION_TOLERANCE_DEG, OrientationGoal
from iiwa_mj.errors import IiwaMjError, InvalidInputError
from iiwa_mj.sim.config import DEFAULT_RATE_HZ, RunConfig
from iiwa_mj.sim.record import RunRecord, save_run
from iiwa_mj.sim.saved import load_run
from iiwa_mj.sim.scenarios import SCENARIOS
from iiwa_mj.sim.simulate import simulate, start_on_trajectory
from iiwa_mj.sim.trajectory import TrajectorySpec
from iiwa_mj.view.cameras import DEFAULT_HEIGHT, DEFAULT_WIDTH, close_up_camera
from iiwa_mj.view.gif import GifWriter, frame_states, gif_palette
from iiwa_mj.view.gl import gl_backend, start_gl_probe
from iiwa_mj.view.markers import ELLIPSOID_SCALE_RAD
from iiwa_mj.view.metrics import RunMetrics, run_metrics
from iiwa_mj.view.renderer import RunRenderer

logger = logging.getLogger(__name__)

MEDIA_FILES: tuple[str, ...] = (
    "motion.gif",
    "ellipsoid.gif",
    "initial.png",
    "final.png",
    "ellipsoids_final.png",
    "metrics.png",
)
"""What :func:`write_media` writes, in the order it writes them."""


@dataclasses.dataclass(frozen=True)
class DemoPath:
    """A moving goal :func:`write_demo` tracks after the scenarios, the tip starting on its first point.

    Attributes:
        name: Its folder under the demo's.
        trajectory: The goal's path.
        title: Its figures' title.
    """

    name: str
    trajectory: TrajectorySpec
    title: str


DEMO_PATHS: tuple[DemoPath, ...] = (
    DemoPath(
        "eight",
        TrajectorySpec.named("eight", center=(0.5, 0.0, 0.5), size=0.1, speed=0.1, normal=(1.0, 0.0, 0.0)),
        "eight at 0.1 m/s",
    ),
)
"""The demo's tracked paths: a figure-eight 0.1 m wide each side of (0.5, 0, 0.5) m in the plane x = 0.5, at 0.1 m/s."""


def demo_folders() -> tuple[str, ...]:
    """The folders :func:`write_demo` writes under its own: the scenarios', then the tracked paths'."""
    return (*(s.name for s in SCENARIOS), *(p.name for p in DEMO_PATHS))


ProgressCallback = Callable[[int, int, str], None]
"""Called as ``progress(done, total, what)`` after each frame or file; ``done`` counts up to ``total``."""


@dataclasses.dataclass(frozen=True)
class MediaOptions:
    """How a run's media are drawn.

    Attributes:
        width: Frame width [px] of GIFs and stills (at most 1280).
        height: Frame height [px] (at most 960).
        fps: GIF frame rate [frames/s]. GIF delays are whole hundredths of a
            second, so rates dividing 100 (10, 20, 25, 50) play exactly.
        speedup: Simulated seconds per second of GIF (1: real time).
        max_frames: Most frames per GIF; a longer run is sped up to fit.
        hold_s: How long each GIF shows its last frame [s].
        ellipsoid_scale_rad: The drawn linear ellipsoid is ``{Jp dq : |dq| <= this}`` [rad].
    """

    width: int = DEFAULT_WIDTH
    height: int = DEFAULT_HEIGHT
    fps: float = 10.0
    speedup: float = 1.0
    max_frames: int = 100
    hold_s: float = 1.0
    ellipsoid_scale_rad: float = ELLIPSOID_SCALE_RAD

    def __post_init__(self) -> None:
        for name, lo, hi in (("width", 16, 1280), ("height", 16, 960), ("max_frames", 2, 2000)):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or not lo <= value <= hi:
                raise InvalidInputError(name, f"{value!r} is out of range; accepted: a whole number in [{lo}, {hi}]")
        for name, low, high in (("fps", 1.0, 50.0), ("speedup", 0.01, 100.0), ("hold_s", 0.0, 10.0)):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and np.isfinite(value) and low <= value <= high):
                raise InvalidInputError(name, f"{value!r} is out of range; accepted: a number in [{low:g}, {high:g}]")
        if not (np.isfinite(self.ellipsoid_scale_rad) and self.ellipsoid_scale_rad > 0):
            raise InvalidInputError(
                "ellipsoid_scale_rad", f"{self.ellipsoid_scale_rad!r} is out of range; accepted: a number > 0 [rad]"
            )


@dataclasses.dataclass(frozen=True)
class MediaResult:
    """What :func:`write_media` wrote.

    Attributes:
        out_dir: The folder.
        files: Paths written, in :data:`MEDIA_FILES` order.
        frames: Frames in the GIFs (fewer than rendered if one had to shrink to fit 4 MiB).
        speedup: Simulated seconds per GIF second actually used.
        render_s: Wall time spent rendering and encoding the GIFs and stills [s].
        plot_s: Wall time spent on the figures [s].
    """

    out_dir: Path
    files: tuple[Path, ...]
    frames: int
    speedup: float
    render_s: float
    plot_s: float


class _Drawn(NamedTuple):
    """The run :func:`_write_files` draws: its record and metrics, its goal orientation and tolerance."""

    record: RunRecord
    metrics: RunMetrics
    orientation: OrientationGoal | None
    orientation_tolerance_deg: float


class _Written(NamedTuple):
    """What :func:`_write_files` took and made."""

    render_s: float
    plot_s: float
    frames: int  # the fewer of the two GIFs'


def _write_gif(
    renderer: RunRenderer,
    path: Path,
    states: np.ndarray,
    options: MediaOptions,
    camera: str | mujoco.MjvCamera,
    ellipsoid: bool,
    report: Callable[[str], None],
) -> int:
    """Writes the frames of ``states`` from ``camera`` to ``path``; returns the frames the GIF kept."""
    # One palette from the first and last frames: the scene, the caption band,
    # and the trail and ellipsoid at their largest.
    samples = []
    for state in (states[0], states[-1]):
        renderer.update_scene(int(state), camera=camera, ellipsoid=ellipsoid)
        samples.append(renderer.render().copy())
    with GifWriter(path, options.fps, palette=gif_palette(samples)) as gif:
        for i, state in enumerate(states):
            renderer.update_scene(int(state), camera=camera, ellipsoid=ellipsoid)
            gif.append(renderer.render(), hold_s=options.hold_s if i == len(states) - 1 else 0.0)
            report(path.name.removeprefix(".partial-"))
    logger.info("wrote %s: %d frames, %.2f MB", path, gif.frames_written, path.stat().st_size / 1e6)
    return gif.frames_written


def write_media(
    out_dir: Path,
    record: RunRecord,
    arm: ArmModel | None = None,
    *,
    tip_offset: Sequence[float] | None = None,
    options: MediaOptions | None = None,
    title: str = "",
    progress: ProgressCallback | None = None,
    renderer: RunRenderer | None = None,
    metrics: RunMetrics | None = None,
    orientation: OrientationGoal | None = None,
    orientation_tolerance_deg: float = DEFAULT_ORIENTATION_TOLERANCE_DEG,
) -> MediaResult:
    """Writes :data:`MEDIA_FILES` for one recorded run into ``out_dir``.

    ``motion.gif``: the arm from its workspace camera
    (:func:`iiwa_mj.view.cameras.workspace_camera`: the iiwa scene's
    ``workspace`` camera, the model's own, or a free camera framing the run),
    with the goal (red) and the tip's trail (green), and for a goal that moved
    the goal at each frame's tick and its path (red travelled, pale red ahead:
    :class:`~iiwa_mj.view.renderer.RunRenderer`). ``ellipsoid.gif``: the same
    frames from a camera closer to the tip's path, with the linear
    manipulability ellipsoid drawn at the tip (see-through blue, the tip
    displacements of joint steps of norm ``options.ellipsoid_scale_rad``).
    Every frame carries a caption of time, tip error and the condition numbers
    of ``Jp`` and ``Jr``. A run with an orientation goal draws the goal frame
    at the goal and the tip's frame at the tip (x red, y green, z blue; only z
    for a tool-axis goal), its captions add the orientation error, and its
    ``metrics.png`` the orientation error's panel (when the record has
    ``orientation_error_deg``). ``initial.png`` and ``final.png``: the first and
    final states. ``ellipsoids_final.png`` (angular and linear ellipsoids at
    the final pose) and ``metrics.png``: :mod:`iiwa_mj.view.plots`.

    Args:
        out_dir: Folder to write into; created if missing.
        record: The run.
        arm: The run's arm, loaded with its tip offset; the built-in iiwa
            14 is loaded here (with ``tip_offset``) if None.
        tip_offset: The run's tool tip in the flange frame [m], when ``arm``
            is None (the default tip if both are None).
        options: Sizes, frame rate and speed; defaults if None.
        title: Title of the figures (the scenario's name, say).
        progress: Called after each frame and file (see :data:`ProgressCallback`).
        renderer: An open renderer at the options' size, of a model with
            the run's tip offset, to reuse: it is loaded with ``record``, given
            the options' ellipsoid scale, and left open. One is made and
            closed here if None.
        metrics: The run's metrics (:func:`iiwa_mj.view.metrics.run_metrics`),
            computed here if None.
        orientation: The run's goal orientation
            (:meth:`~iiwa_mj.sim.config.RunConfig.orientation_goal`), or None
            for a position goal.
        orientation_tolerance_deg: The run's orientation tolerance [deg], drawn
            on the orientation error's panel.

    Returns:
        What was written and how long it took.

    Raises:
        GLBackendError: If no off-screen OpenGL backend works.
        InvalidInputError: If ``tip_offset`` is malformed.
        ValueError: If ``renderer`` is of another size than the options'
            or of another arm or tip offset than ``arm``'s (nothing is
            written).
    """
    options = options or MediaOptions()
    if renderer is not None:
        if (renderer.width, renderer.height) != (options.width, options.height):
            raise ValueError(
                f"renderer is {renderer.width} x {renderer.height}, options ask {options.width} x {options.height}"
            )
        if arm is None:
            arm = renderer.arm
        elif renderer.arm.spec != arm.spec:
            raise ValueError(f"renderer draws arm {renderer.arm.name!r}, arm is {arm.name!r}")
        elif not np.array_equal(renderer.arm.tip_offset, arm.tip_offset):
            raise ValueError(
                f"renderer has tip offset {renderer.arm.tip_offset.tolist()}, arm {arm.tip_offset.tolist()}"
            )
    if arm is None:
        arm = load_model() if tip_offset is None else load_model(tip_offset)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    metrics = metrics if metrics is not None else run_metrics(record)
    states, speedup = frame_states(record, options.fps, options.speedup, options.max_frames)
    if speedup != options.speedup:
        logger.info("run of %.2f s sped up %.2fx to fit %d frames", record.final_t, speedup, options.max_frames)
    total = 2 * len(states) + 4
    done = 0

    def report(what: str) -> None:
        nonlocal done
        done += 1
        if progress is not None:
            progress(done, total, what)

    # Each file is written under a temporary name and all are renamed once every one is written: a
    # failure leaves earlier media in out_dir as they were, and no half-written set.
    paths = {name: out_dir / f".partial-{name}" for name in MEDIA_FILES}
    try:
        drawn = _Drawn(record, metrics, orientation, orientation_tolerance_deg)
        written = _write_files(paths, drawn, arm, options, title, report, renderer, states)
        for name in MEDIA_FILES:
            os.replace(paths[name], out_dir / name)
    finally:
        for path in paths.values():
            path.unlink(missing_ok=True)
    logger.info(
        "media of %d frames in %s: render %.2f s, plots %.2f s", len(states), out_dir, written.render_s, written.plot_s
    )
    return MediaResult(
        out_dir=out_dir,
        files=tuple(out_dir / name for name in MEDIA_FILES),
        frames=written.frames,
        speedup=speedup,
        render_s=written.render_s,
        plot_s=written.plot_s,
    )


def _write_files(
    paths: dict[str, Path],
    drawn: _Drawn,
    arm: ArmModel,
    options: MediaOptions,
    title: str,
    report: Callable[[str], None],
    renderer: RunRenderer | None,
    states: np.ndarray,
) -> _Written:
    """Draws and writes every media file to ``paths``."""
    record, metrics = drawn.record, drawn.metrics
    # matplotlib is imported here, not with this module: it costs 0.4 s that
    # every other command (run, scenarios, bench) would pay for nothing.
    from iiwa_mj.view.plots import save_ellipsoids_png, save_metrics_png

    started = time.perf_counter()
    context: contextlib.AbstractContextManager[RunRenderer]
    if renderer is None:
        context = RunRenderer(
            arm,
            record,
            width=options.width,
            height=options.height,
            metrics=metrics,
            ellipsoid_scale_rad=options.ellipsoid_scale_rad,
            orientation=drawn.orientation,
        )
    else:
        renderer.ellipsoid_scale_rad = options.ellipsoid_scale_rad
        renderer.load(record, metrics, drawn.orientation)
        context = contextlib.nullcontext(renderer)
    with context as drawing:
        close_up = close_up_camera(record, metrics, options.ellipsoid_scale_rad)
        workspace = drawing.camera  # workspace_camera(arm, record) at the frame's aspect
        frames = _write_gif(drawing, paths["motion.gif"], states, options, workspace, False, report)
        frames_ellipsoid = _write_gif(drawing, paths["ellipsoid.gif"], states, options, close_up, True, report)
        for name, state in (("initial.png", 0), ("final.png", record.ticks)):
            drawing.update_scene(state, camera=workspace)
            iio.imwrite(paths[name], drawing.render())
            report(name)
        final_linear, final_angular = drawing.state_metrics(record.ticks)
    render_s = time.perf_counter() - started
    started = time.perf_counter()
    save_ellipsoids_png(paths["ellipsoids_final.png"], final_linear, final_angular, title)
    report("ellipsoids_final.png")
    save_metrics_png(paths["metrics.png"], record, metrics, title, drawn.orientation_tolerance_deg)
    report("metrics.png")
    plot_s = time.perf_counter() - started
    return _Written(render_s, plot_s, min(frames, frames_ellipsoid))


def write_run_media(
    run_dir: Path,
    out_dir: Path | None = None,
    *,
    options: MediaOptions | None = None,
    progress: ProgressCallback | None = None,
) -> MediaResult:
    """Writes :data:`MEDIA_FILES` for a saved run (``iiwa-mj render RUN_DIR``).

    Args:
        run_dir: A folder written by ``iiwa-mj run --out`` (``record.npz``, ``summary.json``).
        out_dir: Where the media go; ``run_dir`` itself if None.
        options: Sizes, frame rate and speed; defaults if None.
        progress: See :func:`write_media`.

    Returns:
        What was written.

    Raises:
        InvalidInputError: If the run cannot be read, or its arm cannot be
            loaded with its tip offset.
        GLBackendError: If no off-screen OpenGL backend works.
    """
    record, config, title = load_run(run_dir)
    arm = config.load_arm()
    start_gl_probe()  # on another core, while write_media imports matplotlib
    return write_media(
        out_dir if out_dir is not None else run_dir,
        record,
        arm,
        options=options,
        title=title,
        progress=progress,
        orientation=config.orientation_goal(),
        orientation_tolerance_deg=config.orientation_tolerance_deg,
    )


def write_demo(
    out_dir: Path,
    *,
    rate_hz: int = DEFAULT_RATE_HZ,
    options: MediaOptions | None = None,
    progress: ProgressCallback | None = None,
    arm: ArmSpec = BUILTIN_ARM,
) -> tuple[MediaResult, ...]:
    """Runs the report's four scenarios and the tracked paths on ``arm``; writes each one's run and media.

    Each run goes to ``out_dir/<name>/`` (:func:`demo_folders`), with
    ``record.npz`` and ``summary.json`` (so ``iiwa-mj render`` can redraw it)
    and :data:`MEDIA_FILES`. A tracked path (:data:`DEMO_PATHS`) starts with
    the tip on its first point (:func:`~iiwa_mj.sim.simulate.start_on_trajectory`);
    one that no start pose of ``arm`` puts its tip on is left out, with a
    warning logged.

    Args:
        out_dir: Parent folder; created if missing.
        rate_hz: Control rate of the runs [Hz].
        options: Sizes, frame rate and speed; defaults if None.
        progress: Called as in :func:`write_media`, per run (``done``
            restarts at 1 for each), with ``what`` as ``"<name>: <file>"``.
        arm: The arm driven from its own start pose, with its own tip, to
            the report's goals; the built-in iiwa 14 by default. The
            figures of another arm are titled with its name.

    Returns:
        One result per scenario, in the report's order, then one per tracked path.

    Raises:
        GLBackendError: If no off-screen OpenGL backend works (raised before
            any simulation runs).
        InvalidInputError: If ``arm`` does not load.
    """
    gl_backend()
    options = options or MediaOptions()
    out_dir = Path(out_dir)
    loaded = load_arm(arm)
    results: list[MediaResult] = []
    renderer: RunRenderer | None = None
    try:
        for name, config, title in _demo_runs(rate_hz, arm, loaded):
            result = simulate(config, loaded)
            record = result.record
            if record is None:  # a demo run keeps every tick
                raise IiwaMjError(f"demo run {name} kept no record to draw")
            folder = out_dir / name
            save_run(folder, record, result.summary, result.config.to_dict())

            def named(done: int, total: int, what: str, name: str = name) -> None:
                if progress is not None:
                    progress(done, total, f"{name}: {what}")

            metrics = run_metrics(record)  # once, for the renderer and the figures
            if renderer is None:  # one GL context for all the runs
                renderer = RunRenderer(
                    loaded,
                    record,
                    width=options.width,
                    height=options.height,
                    metrics=metrics,
                    ellipsoid_scale_rad=options.ellipsoid_scale_rad,
                )
            results.append(
                write_media(
                    folder,
                    record,
                    loaded,
                    options=options,
                    title=title if arm.builtin else f"{arm.name} {title}",
                    progress=named,
                    renderer=renderer,
                    metrics=metrics,
                    orientation=result.config.orientation_goal(),
                    orientation_tolerance_deg=result.config.orientation_tolerance_deg,
                )
            )
    finally:
        if renderer is not None:
            renderer.close()
    return tuple(results)


def _demo_runs(rate_hz: int, arm: ArmSpec, loaded: ArmModel) -> list[tuple[str, RunConfig, str]]:
    """The demo's runs as (folder, config, title): the scenarios, then the tracked paths ``arm`` can start on."""
    runs = [(s.name, s.config(rate_hz=rate_hz, arm=arm), s.name) for s in SCENARIOS]
    for path in DEMO_PATHS:
        try:
            config = start_on_trajectory(RunConfig(trajectory=path.trajectory, rate_hz=rate_hz, arm=arm), loaded)
        except InvalidInputError as err:
            logger.warning("demo run %s left out: %s", path.name, err)
            continue
        runs.append((path.name, config, path.title))
    return runs
