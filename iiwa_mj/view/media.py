"""A run's media: motion and ellipsoid GIFs, initial and final PNGs, and its figures, in one folder."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import os
import time
import zipfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import NamedTuple

import imageio.v3 as iio
import numpy as np
from PIL import Image

from iiwa_mj.arm.model import BUILTIN_ARM, ArmModel, ArmSpec, load_arm, load_model
from iiwa_mj.errors import IiwaMjError, InvalidInputError
from iiwa_mj.sim.config import DEFAULT_RATE_HZ, RunConfig
from iiwa_mj.sim.record import RECORD_FILE, SUMMARY_FILE, RunRecord, save_run
from iiwa_mj.sim.scenarios import SCENARIOS
from iiwa_mj.sim.simulate import simulate
from iiwa_mj.view.metrics import RunMetrics, run_metrics
from iiwa_mj.view.renderer import (
    DEFAULT_HEIGHT,
    DEFAULT_WIDTH,
    ELLIPSOID_SCALE_RAD,
    RunRenderer,
    close_up_camera,
    gl_backend,
    start_gl_probe,
)

logger = logging.getLogger(__name__)

MAX_GIF_BYTES = 4 * 1024 * 1024
"""Every GIF is kept under 4 MiB."""

MEDIA_FILES: tuple[str, ...] = (
    "motion.gif",
    "ellipsoid.gif",
    "initial.png",
    "final.png",
    "ellipsoids_final.png",
    "metrics.png",
)
"""What :func:`write_media` writes, in the order it writes them."""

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
        for name, lo, hi in (("fps", 1.0, 50.0), ("speedup", 0.01, 100.0), ("hold_s", 0.0, 10.0)):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and np.isfinite(value) and lo <= value <= hi):
                raise InvalidInputError(name, f"{value!r} is out of range; accepted: a number in [{lo:g}, {hi:g}]")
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


def frame_states(record: RunRecord, fps: float, speedup: float, max_frames: int) -> tuple[np.ndarray, float]:
    """Which recorded state each GIF frame shows.

    Frame ``j`` shows simulated time ``j * speedup / fps``, as the last tick at
    or before it; the last frame is always the final state (``record.ticks``).

    Args:
        record: The run.
        fps: Frames per second of GIF.
        speedup: Simulated seconds per GIF second.
        max_frames: Most frames (at least 2); the speed-up grows to fit a long run.

    Returns:
        The state indices, (F,), and the speed-up used.
    """
    start = float(record.t[0]) if record.ticks else float(record.final_t)
    duration = max(float(record.final_t) - start, 0.0)
    step = speedup / fps
    if duration / step + 1 > max_frames:
        step = duration / (max_frames - 1)  # max_frames - 1 steps: the last lands on the final state
        speedup = step * fps
    # Tick times are sums of dt: compare with a nanosecond of slack.
    slack_s = 1e-9
    times = start + step * np.arange(int(np.floor((duration + slack_s) / step)) + 1) if step > 0 else np.zeros(0)
    times = times[times < float(record.final_t) - slack_s]
    states = np.searchsorted(record.t, times + slack_s, side="right") - 1
    states = np.append(np.clip(states, 0, None), record.ticks)
    return states.astype(int), speedup


def gif_palette(frames: Sequence[np.ndarray]) -> Image.Image:
    """A palette of at most 256 colours for all of ``frames`` (each (H, W, 3) uint8), by Pillow's fast octree."""
    stacked = np.concatenate([np.ascontiguousarray(f, dtype=np.uint8) for f in frames], axis=0)
    return Image.fromarray(stacked).quantize(colors=256, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE)


class GifWriter:
    """Collects frames and writes them as one looping GIF with Pillow, on :meth:`close`.

    Each frame is reduced to at most 256 colours as it arrives, with no
    dithering (flat-shaded renders need no more, and undithered frames
    compress well), and kept as a palette image. With ``palette`` every frame
    is mapped onto that one palette, a tenth of the cost of building one per
    frame; without it each frame gets its own (Pillow's fast octree). Pillow
    writes the palette images as they are; going through imageio would hand
    Pillow RGB frames and have it reduce every frame's colours again, which
    measured 3.4 times slower for the same file. If the file comes out over
    ``max_bytes``, every other frame is dropped (the kept ones shown twice as
    long) and it is written again, until it fits.

    Args:
        path: The GIF to write.
        fps: Frame rate [frames/s].
        max_bytes: Largest file accepted [bytes].
        palette: The colours of every frame (:func:`gif_palette`), or None
            for a palette per frame.
    """

    def __init__(
        self, path: Path, fps: float, max_bytes: int = MAX_GIF_BYTES, palette: Image.Image | None = None
    ) -> None:
        self.path = Path(path)
        self.max_bytes = max_bytes
        self._delay_ms = 1000.0 / fps
        self._palette = palette
        self._frames: list[Image.Image] = []
        self._durations_ms: list[float] = []
        self._closed = False
        self.frames_written = 0

    def append(self, frame: np.ndarray, hold_s: float = 0.0) -> None:
        """Adds ``frame`` (H, W, 3) uint8, shown one frame time plus ``hold_s``; the array is not kept."""
        if self._closed:
            raise RuntimeError(f"GIF writer for {self.path} is closed")
        image = Image.fromarray(np.ascontiguousarray(frame, dtype=np.uint8))
        if self._palette is not None:
            reduced = image.quantize(palette=self._palette, dither=Image.Dither.NONE)
        else:
            reduced = image.quantize(colors=256, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE)
        self._frames.append(reduced)
        self._durations_ms.append(self._delay_ms + 1000.0 * hold_s)

    def __len__(self) -> int:
        return len(self._frames)

    def close(self) -> None:
        """Writes the file (once); later calls do nothing.

        Raises:
            IiwaMjError: If even two frames do not fit in ``max_bytes``.
        """
        if self._closed:
            return
        self._closed = True
        frames, durations = self._frames, self._durations_ms
        self._frames, self._durations_ms = [], []
        while frames:
            # GIF stores delays in hundredths of a second; round, not truncate.
            delays = [max(20, int(round(d / 10.0)) * 10) for d in durations]
            frames[0].save(self.path, format="GIF", save_all=True, append_images=frames[1:], duration=delays, loop=0)
            size = self.path.stat().st_size
            if size <= self.max_bytes:
                self.frames_written = len(frames)
                return
            if len(frames) <= 2:
                self.path.unlink(missing_ok=True)
                raise IiwaMjError(
                    f"{self.path.name}: {size} bytes in 2 frames, over {self.max_bytes}; use a smaller frame"
                )
            logger.warning(
                "%s: %d bytes in %d frames, over %d: halving the frames", self.path, size, len(frames), self.max_bytes
            )
            keep = list(range(0, len(frames) - 1, 2)) + [len(frames) - 1]
            merged = [sum(durations[i:j]) for i, j in zip(keep[:-1], keep[1:], strict=True)] + [durations[-1]]
            frames, durations = [frames[i] for i in keep], merged

    def __enter__(self) -> GifWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _write_gif(
    renderer: RunRenderer,
    path: Path,
    states: np.ndarray,
    options: MediaOptions,
    scene_kwargs: dict[str, object],
    report: Callable[[str], None],
) -> int:
    # One palette from the first and last frames: the scene, the caption band,
    # and the trail and ellipsoid at their largest.
    samples = []
    for state in (states[0], states[-1]):
        renderer.update_scene(int(state), **scene_kwargs)  # type: ignore[arg-type]
        samples.append(renderer.render().copy())
    with GifWriter(path, options.fps, palette=gif_palette(samples)) as gif:
        for i, state in enumerate(states):
            renderer.update_scene(int(state), **scene_kwargs)  # type: ignore[arg-type]
            gif.append(renderer.render(), hold_s=options.hold_s if i == len(states) - 1 else 0.0)
            report(path.name.removeprefix(".partial-"))
    logger.info("wrote %s: %d frames, %.2f MB", path, gif.frames_written, path.stat().st_size / 1e6)
    return gif.frames_written


def write_media(
    out_dir: Path,
    record: RunRecord,
    arm: ArmModel | None = None,
    *,
    tip_offset: object = None,
    options: MediaOptions | None = None,
    title: str = "",
    progress: ProgressCallback | None = None,
    renderer: RunRenderer | None = None,
    metrics: RunMetrics | None = None,
) -> MediaResult:
    """Writes :data:`MEDIA_FILES` for one recorded run into ``out_dir``.

    ``motion.gif``: the arm from its workspace camera
    (:func:`iiwa_mj.view.renderer.workspace_camera`: the iiwa scene's
    ``workspace`` camera, the model's own, or a free camera framing the run),
    with the goal (red) and the tip's trail (green). ``ellipsoid.gif``: the same
    frames from a camera closer to the tip's path, with the linear
    manipulability ellipsoid drawn at the tip (see-through blue, the tip
    displacements of joint steps of norm ``options.ellipsoid_scale_rad``).
    Every frame carries a caption of time, tip error and the condition numbers
    of ``Jp`` and ``Jr``. ``initial.png`` and ``final.png``: the first and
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
        render_s, plot_s, frames, frames_ellipsoid = _write_files(
            paths, record, arm, options, title, report, renderer, metrics, states
        )
        for name in MEDIA_FILES:
            os.replace(paths[name], out_dir / name)
    finally:
        for path in paths.values():
            path.unlink(missing_ok=True)
    logger.info("media of %d frames in %s: render %.2f s, plots %.2f s", len(states), out_dir, render_s, plot_s)
    return MediaResult(
        out_dir=out_dir,
        files=tuple(out_dir / name for name in MEDIA_FILES),
        frames=min(frames, frames_ellipsoid),
        speedup=speedup,
        render_s=render_s,
        plot_s=plot_s,
    )


def _write_files(
    paths: dict[str, Path],
    record: RunRecord,
    arm: ArmModel,
    options: MediaOptions,
    title: str,
    report: Callable[[str], None],
    renderer: RunRenderer | None,
    metrics: RunMetrics,
    states: np.ndarray,
) -> tuple[float, float, int, int]:
    """Draws and writes every media file to ``paths``; returns render and plot time [s] and the GIFs' frames."""
    # matplotlib is imported here, not with this module: it costs 0.4 s that
    # every other command (run, scenarios, bench) would pay for nothing.
    from iiwa_mj.view.plots import save_ellipsoids_png, save_metrics_png

    started = time.perf_counter()
    if renderer is None:
        own = RunRenderer(
            arm,
            record,
            width=options.width,
            height=options.height,
            metrics=metrics,
            ellipsoid_scale_rad=options.ellipsoid_scale_rad,
        )
    else:
        renderer.ellipsoid_scale_rad = options.ellipsoid_scale_rad
        renderer.load(record, metrics)
        own = contextlib.nullcontext(renderer)
    with own as renderer:
        close_up = close_up_camera(record, metrics, options.ellipsoid_scale_rad)
        workspace = renderer.camera  # workspace_camera(arm, record) at the frame's aspect
        frames = _write_gif(renderer, paths["motion.gif"], states, options, {"camera": workspace}, report)
        frames_ellipsoid = _write_gif(
            renderer, paths["ellipsoid.gif"], states, options, {"camera": close_up, "ellipsoid": True}, report
        )
        for name, state in (("initial.png", 0), ("final.png", record.ticks)):
            renderer.update_scene(state, camera=workspace)
            iio.imwrite(paths[name], renderer.render())
            report(name)
        final_linear, final_angular = renderer.state_metrics(record.ticks)
    render_s = time.perf_counter() - started
    started = time.perf_counter()
    save_ellipsoids_png(paths["ellipsoids_final.png"], final_linear, final_angular, title)
    report("ellipsoids_final.png")
    save_metrics_png(paths["metrics.png"], record, metrics, title)
    report("metrics.png")
    plot_s = time.perf_counter() - started
    return render_s, plot_s, frames, frames_ellipsoid


class SavedRun(NamedTuple):
    """A run read back by :func:`load_run`.

    Attributes:
        record: Its record.
        config: Its inputs (the arm and tip offset to draw it with among them).
        title: A title for its figures (the folder's name).
    """

    record: RunRecord
    config: RunConfig
    title: str


def load_run(run_dir: Path) -> SavedRun:
    """Reads a run saved by :func:`iiwa_mj.sim.record.save_run` (``iiwa-mj run --out DIR``).

    A summary written before runs named their arm (no ``config["arm"]``) is a
    run of the built-in iiwa 14; one with no config at all, a run of it with
    the default tip to the record's goal.

    Args:
        run_dir: The folder holding ``record.npz`` and ``summary.json``.

    Returns:
        The record, the config and a title.

    Raises:
        InvalidInputError: If a file is missing or unreadable, or the config
            does not make a run (say, its arm's model file is gone).
    """
    run_dir = Path(run_dir)
    record_path, summary_path = run_dir / RECORD_FILE, run_dir / SUMMARY_FILE
    for path in (record_path, summary_path):
        if not path.is_file():
            raise InvalidInputError(
                "run_dir", f"{path} not found; save a run with 'iiwa-mj run --out DIR' and render DIR"
            )
    try:
        record = RunRecord.load_npz(record_path)
        values = json.loads(summary_path.read_text()).get("config") or {}
    except (OSError, ValueError, KeyError, AttributeError, zipfile.BadZipFile) as err:
        raise InvalidInputError("run_dir", f"cannot read the run in {run_dir}: {err}") from err
    try:
        config = RunConfig.from_dict({"goal": record.goal.tolist(), **values})
    except InvalidInputError as err:
        raise InvalidInputError("run_dir", f"{summary_path}: its config does not make a run: {err}") from err
    return SavedRun(record, config, run_dir.resolve().name)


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
        out_dir if out_dir is not None else run_dir, record, arm, options=options, title=title, progress=progress
    )


def write_demo(
    out_dir: Path,
    *,
    rate_hz: int = DEFAULT_RATE_HZ,
    options: MediaOptions | None = None,
    progress: ProgressCallback | None = None,
    arm: ArmSpec = BUILTIN_ARM,
) -> tuple[MediaResult, ...]:
    """Runs the report's four scenarios on ``arm`` and writes each one's run and media to ``out_dir/<name>/``.

    Each folder gets ``record.npz`` and ``summary.json`` (so ``iiwa-mj render``
    can redraw it) and :data:`MEDIA_FILES`.

    Args:
        out_dir: Parent folder; created if missing.
        rate_hz: Control rate of the runs [Hz].
        options: Sizes, frame rate and speed; defaults if None.
        progress: Called as in :func:`write_media`, per scenario (``done``
            restarts at 1 for each), with ``what`` as ``"<name>: <file>"``.
        arm: The arm driven from its own start pose, with its own tip, to
            the report's goals; the built-in iiwa 14 by default. The
            figures of another arm are titled with its name.

    Returns:
        One result per scenario, in the report's order.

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
        for s in SCENARIOS:
            result = simulate(s.config(rate_hz=rate_hz, arm=arm), loaded)
            folder = out_dir / s.name
            save_run(folder, result.record, result.summary, result.config.to_dict())

            def named(done: int, total: int, what: str, name: str = s.name) -> None:
                if progress is not None:
                    progress(done, total, f"{name}: {what}")

            metrics = run_metrics(result.record)  # once, for the renderer and the figures
            if renderer is None:  # one GL context for the four runs
                renderer = RunRenderer(
                    loaded,
                    result.record,
                    width=options.width,
                    height=options.height,
                    metrics=metrics,
                    ellipsoid_scale_rad=options.ellipsoid_scale_rad,
                )
            results.append(
                write_media(
                    folder,
                    result.record,
                    loaded,
                    options=options,
                    title=s.name if arm.builtin else f"{arm.name} {s.name}",
                    progress=named,
                    renderer=renderer,
                    metrics=metrics,
                )
            )
    finally:
        if renderer is not None:
            renderer.close()
    return tuple(results)
