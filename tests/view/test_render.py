"""Off-screen rendering for real: frames, the goal marker, GIFs and figures of a short run."""

from __future__ import annotations

import copy
import ctypes.util
import dataclasses
import json
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import imageio.v3 as iio
import mujoco
import numpy as np
import pytest
from matplotlib.figure import Figure

from iiwa_mj.arm.model import BUILTIN_ARM, ArmModel, load_arm, load_model
from iiwa_mj.arm.profile import load_profile
from iiwa_mj.errors import IiwaMjError
from iiwa_mj.sim.config import RunConfig
from iiwa_mj.sim.record import RunRecord, save_run
from iiwa_mj.sim.scenarios import SCENARIOS, Scenario, scenario
from iiwa_mj.sim.simulate import RunResult, simulate
from iiwa_mj.view import media as media_module
from iiwa_mj.view import renderer as renderer_module
from iiwa_mj.view.media import (
    MAX_GIF_BYTES,
    MEDIA_FILES,
    GifWriter,
    MediaOptions,
    frame_states,
    gif_palette,
    load_run,
    write_demo,
    write_media,
    write_run_media,
)
from iiwa_mj.view.metrics import run_metrics
from iiwa_mj.view.plots import metrics_figure, minor_log_label
from iiwa_mj.view.renderer import (
    WORKSPACE_AZIMUTH_DEG,
    WORKSPACE_ELEVATION_DEG,
    GLBackendError,
    RunRenderer,
    gl_backend,
    start_data,
    workspace_camera,
)

WIDTH, HEIGHT = 240, 180
ARMS_DIR = Path(__file__).resolve().parents[2] / "models" / "arms"

NO_GL_LIBRARY = ctypes.util.find_library("EGL") is None and ctypes.util.find_library("OSMesa") is None
needs_gl = pytest.mark.skipif(
    NO_GL_LIBRARY,
    reason="no libEGL or libOSMesa on this machine, so no off-screen GL backend can exist "
    "(apt-get install libegl1 libgl1-mesa-dri libopengl0, or libosmesa6)",
)


@pytest.fixture(scope="module")
def short_run(arm: ArmModel) -> RunResult:
    """A-close for 0.3 s (150 ticks at 500 Hz): the tip moves about 10 cm."""
    return simulate(scenario("A-close").config(max_time_s=0.3), arm)


@pytest.fixture(scope="module")
def short_record(short_run: RunResult) -> RunRecord:
    return short_run.record


@pytest.fixture(scope="module")
def run_renderer(arm: ArmModel, short_record: RunRecord) -> Iterator[RunRenderer]:
    with RunRenderer(arm, short_record, width=WIDTH, height=HEIGHT) as renderer:
        yield renderer


def _frame(renderer: RunRenderer, state: int, **scene: object) -> np.ndarray:
    renderer.update_scene(state, **scene)  # type: ignore[arg-type]
    return renderer.render().copy()


@needs_gl
def test_frame_is_not_blank(run_renderer: RunRenderer) -> None:
    """The first frame shows a scene: many distinct colours, not one flat fill."""
    frame = _frame(run_renderer, 0)
    assert frame.shape == (HEIGHT, WIDTH, 3)
    assert frame.dtype == np.uint8
    assert frame.std() > 10.0
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 50


@needs_gl
def test_frames_change_as_the_arm_moves(run_renderer: RunRenderer, short_record: RunRecord) -> None:
    """Without trail or caption, the first and final frames differ where the arm moved."""
    first = _frame(run_renderer, 0, trail=False, caption=False)
    last = _frame(run_renderer, short_record.ticks, trail=False, caption=False)
    again = _frame(run_renderer, 0, trail=False, caption=False)
    changed = np.any(first != last, axis=2)
    assert changed.mean() > 0.002
    # ...and the same state renders the same picture.
    np.testing.assert_array_equal(first, again)


@needs_gl
def test_goal_marker_is_visible_at_its_projected_pixel(run_renderer: RunRenderer, short_record: RunRecord) -> None:
    """Rendering with and without the goal differs right where the camera projects the goal, in red."""
    with_goal = _frame(run_renderer, 0, caption=False, trail=False)
    col, row = run_renderer.project(short_record.goal)
    without_goal = _frame(run_renderer, 0, caption=False, trail=False, goal=False)
    diff = np.any(with_goal != without_goal, axis=2)
    assert 0 <= col < WIDTH and 0 <= row < HEIGHT
    rows, cols = np.nonzero(diff)
    assert rows.size > 0
    assert abs(rows.mean() - row) < 3.0 and abs(cols.mean() - col) < 3.0
    assert np.hypot(rows - row, cols - col).max() < 12.0
    r, g, b = with_goal[int(row), int(col)].astype(int)
    assert r > g + 40 and r > b + 40


@needs_gl
def test_ellipsoid_is_drawn_around_the_tip(run_renderer: RunRenderer, short_record: RunRecord) -> None:
    """The linear ellipsoid changes pixels around the projected tip, and only when asked for."""
    plain = _frame(run_renderer, 0, caption=False)
    with_ellipsoid = _frame(run_renderer, 0, caption=False, ellipsoid=True)
    col, row = run_renderer.project(short_record.tip[0])
    rows, cols = np.nonzero(np.any(plain != with_ellipsoid, axis=2))
    assert rows.size > 100
    assert abs(rows.mean() - row) < 15.0 and abs(cols.mean() - col) < 15.0


@needs_gl
def test_renderer_close_is_idempotent_and_final(arm: ArmModel, short_record: RunRecord) -> None:
    """close() may be called twice; after it, update_scene refuses to run."""
    renderer = RunRenderer(arm, short_record, width=64, height=48)
    renderer.close()
    renderer.close()
    with pytest.raises(RuntimeError):
        renderer.update_scene(0)


@needs_gl
def test_render_writes_into_the_given_buffer(run_renderer: RunRenderer) -> None:
    """render(out=buf) draws into buf and returns it."""
    buffer = np.zeros((HEIGHT, WIDTH, 3), dtype=np.uint8)
    run_renderer.update_scene(0)
    assert run_renderer.render(out=buffer) is buffer
    assert buffer.std() > 10.0


@needs_gl
def test_write_media_writes_every_file_with_moving_gifs_under_4_mib(
    arm: ArmModel, short_record: RunRecord, tmp_path: Path
) -> None:
    """All six files appear; each GIF plays real time at 10 frames/s, moves, and is under 4 MiB."""
    calls: list[tuple[int, int, str]] = []
    options = MediaOptions(width=WIDTH, height=HEIGHT, fps=10)
    result = write_media(
        tmp_path, short_record, arm, options=options, title="A-close", progress=lambda *a: calls.append(a)
    )
    assert [p.name for p in result.files] == list(MEDIA_FILES)
    for path in result.files:
        assert path.is_file() and path.stat().st_size > 0
    # 0.3 s at 10 frames/s: t = 0, 0.1, 0.2 (the tick at 0.3 s does not exist) and the final state.
    assert result.frames == 4
    for name in ("motion.gif", "ellipsoid.gif"):
        frames = iio.imread(tmp_path / name, index=None)
        assert frames.shape[:3] == (4, HEIGHT, WIDTH)
        assert np.any(frames[0] != frames[-1])
        assert (tmp_path / name).stat().st_size < MAX_GIF_BYTES
    for name in ("initial.png", "final.png", "metrics.png", "ellipsoids_final.png"):
        assert iio.imread(tmp_path / name).std() > 5.0
    assert [c[0] for c in calls] == list(range(1, len(calls) + 1))
    assert calls[-1][0] == calls[-1][1]


@needs_gl
def test_a_reloaded_renderer_draws_what_a_new_one_draws(arm: ArmModel, short_record: RunRecord) -> None:
    """A renderer kept open and loaded with another run draws that run's frames exactly as a fresh one does."""
    other = simulate(scenario("B-far").config(max_time_s=0.4), arm).record  # 200 ticks: a trail stride of 2
    with RunRenderer(arm, other, width=WIDTH, height=HEIGHT) as fresh:
        expected = [_frame(fresh, state, ellipsoid=True) for state in (0, other.ticks // 2, other.ticks)]
    with RunRenderer(arm, short_record, width=WIDTH, height=HEIGHT) as reused:
        _frame(reused, short_record.ticks)
        reused.load(other)
        assert reused.states == other.ticks + 1
        got = [_frame(reused, state, ellipsoid=True) for state in (0, other.ticks // 2, other.ticks)]
    for want, have in zip(expected, got, strict=True):
        np.testing.assert_array_equal(have, want)


@needs_gl
def test_write_media_refuses_a_renderer_of_another_size_or_tip_before_writing(
    arm: ArmModel, short_record: RunRecord, tmp_path: Path
) -> None:
    """A renderer that does not match the options' size or the arm's tip offset is refused, and no folder is made."""
    other_tip = load_model((0.0, 0.0, 0.2))
    with RunRenderer(arm, short_record, width=WIDTH, height=HEIGHT) as renderer:
        with pytest.raises(ValueError, match="options ask"):
            write_media(tmp_path / "a", short_record, arm, options=MediaOptions(width=96, height=72), renderer=renderer)
        with pytest.raises(ValueError, match="tip offset"):
            write_media(
                tmp_path / "b",
                short_record,
                other_tip,
                options=MediaOptions(width=WIDTH, height=HEIGHT),
                renderer=renderer,
            )
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


@needs_gl
def test_demo_writes_every_scenarios_run_and_media(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """write_demo leaves each scenario's record, summary and six media files in its folder, through one renderer."""
    made: list[RunRenderer] = []

    class Counted(RunRenderer):
        def __init__(self, *args: object, **kwargs: object) -> None:
            super().__init__(*args, **kwargs)  # type: ignore[arg-type]
            made.append(self)

    monkeypatch.setattr(media_module, "RunRenderer", Counted)
    results = write_demo(tmp_path, options=MediaOptions(width=64, height=48, max_frames=2, hold_s=0.0))
    assert len(made) == 1
    assert [r.out_dir.name for r in results] == [s.name for s in SCENARIOS]
    for result in results:
        names = {p.name for p in result.out_dir.iterdir()}
        assert names == set(MEDIA_FILES) | {"record.npz", "summary.json"}
        assert result.frames == 2
        assert json.loads((result.out_dir / "summary.json").read_text())["summary"]["status"] == "converged"


@needs_gl
def test_gif_frames_on_one_palette_stay_true_to_the_render(run_renderer: RunRenderer, tmp_path: Path) -> None:
    """Mapped onto the palette of the first and last frames, every frame stays within a few levels of its render.

    (Measured: a mean error of 2.4 levels in 255, against 1.5-1.8 with a
    palette per frame, and 99 % of pixels within 7 levels.)
    """
    states = np.linspace(0, run_renderer.states - 1, 6).astype(int)
    frames = [_frame(run_renderer, int(state), ellipsoid=True) for state in states]
    path = tmp_path / "palette.gif"
    with GifWriter(path, fps=10, palette=gif_palette([frames[0], frames[-1]])) as gif:
        for frame in frames:
            gif.append(frame)
    written = iio.imread(path, index=None)[..., :3].astype(int)
    assert len(written) == len(frames)
    for frame, back in zip(frames, written, strict=True):
        error = np.abs(back - frame)
        assert error.mean() < 3.0
        assert np.percentile(error, 99) <= 10


@needs_gl
def test_write_run_media_redraws_a_saved_run(short_run: RunResult, tmp_path: Path) -> None:
    """A run saved with save_run is read back with its config and its media written beside it."""
    save_run(tmp_path, short_run.record, short_run.summary, short_run.config.to_dict())
    record, config, _ = load_run(tmp_path)
    assert config == short_run.config
    np.testing.assert_array_equal(record.q, short_run.record.q)
    result = write_run_media(tmp_path, options=MediaOptions(width=96, height=72, max_frames=2))
    assert result.frames == 2
    assert all(path.parent == tmp_path and path.is_file() for path in result.files)


def test_error_axis_is_labelled_in_plain_decades(arm: ArmModel) -> None:
    """A whole run's log error axis carries plain-number labels (no mathtext), one per decade, each its tick's value."""
    record = simulate(scenario("A-close").config(), arm).record
    figure = metrics_figure(record, run_metrics(record))
    figure.canvas.draw()
    axis = figure.axes[0]
    low, high = axis.get_ylim()
    ticks = axis.yaxis.get_major_ticks() + axis.yaxis.get_minor_ticks()
    shown = [(t.get_loc(), t.label1.get_text()) for t in ticks if low <= t.get_loc() <= high and t.label1.get_text()]
    assert len(shown) >= 3
    for where, text in shown:
        assert float(text) == pytest.approx(where)
        assert np.log10(where) == pytest.approx(round(np.log10(where)))


def test_minor_error_ticks_are_labelled_only_within_a_decade() -> None:
    """Spanning less than a decade (say 1.5 to 6 mm) the minor ticks carry the labels; over more, only decades do."""
    figure = Figure()
    axis = figure.add_subplot()
    axis.set_yscale("log")
    axis.set_ylim(1.5, 6.0)
    assert minor_log_label(axis, 2.0) == "2" and minor_log_label(axis, 5.0) == "5"
    axis.set_ylim(0.1, 600.0)
    assert minor_log_label(axis, 2.0) == ""


def test_load_run_of_a_folder_without_a_run_says_how_to_make_one(tmp_path: Path) -> None:
    """A folder with no record.npz is refused, naming the file and the command that writes it."""
    with pytest.raises(IiwaMjError, match=r"record\.npz.*iiwa-mj run --out"):
        load_run(tmp_path)


def test_frame_states_follow_real_time_and_end_on_the_final_state(short_record: RunRecord) -> None:
    """At 10 frames/s in real time a frame shows every 50th tick (500 Hz); the last is the final state."""
    states, speedup = frame_states(short_record, fps=10.0, speedup=1.0, max_frames=100)
    assert speedup == 1.0
    np.testing.assert_array_equal(states, [0, 50, 100, short_record.ticks])
    capped, faster = frame_states(short_record, fps=10.0, speedup=1.0, max_frames=3)
    assert len(capped) == 3 and capped[-1] == short_record.ticks and faster > 1.0


def test_gif_writer_halves_its_frames_until_the_file_fits(tmp_path: Path) -> None:
    """Incompressible frames over the size limit are thinned (keeping the last) until the GIF fits."""
    rng = np.random.default_rng(0)
    frames = rng.integers(0, 256, size=(16, 48, 48, 3), dtype=np.uint8)
    path = tmp_path / "noise.gif"
    with GifWriter(path, fps=10, max_bytes=25_000) as gif:
        for frame in frames:
            gif.append(frame)
    gif.close()
    assert path.stat().st_size <= 25_000
    assert 2 <= gif.frames_written < 16
    assert len(iio.imread(path, index=None)) == gif.frames_written


def test_gif_writer_refuses_frames_that_cannot_fit(tmp_path: Path) -> None:
    """When even two frames exceed the limit, the writer raises and leaves no file."""
    rng = np.random.default_rng(1)
    path = tmp_path / "big.gif"
    gif = GifWriter(path, fps=10, max_bytes=1_000)
    for _ in range(4):
        gif.append(rng.integers(0, 256, size=(64, 64, 3), dtype=np.uint8))
    with pytest.raises(IiwaMjError):
        gif.close()
    assert not path.exists()


def test_no_backend_raises_gl_backend_error_naming_the_packages(monkeypatch: pytest.MonkeyPatch) -> None:
    """With MUJOCO_GL unset and every backend failing, the error names libegl1 and libosmesa6."""
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.setattr(renderer_module, "_probe", lambda backend: f"{backend} is broken")
    gl_backend.cache_clear()
    try:
        with pytest.raises(GLBackendError) as info:
            gl_backend()
    finally:
        gl_backend.cache_clear()
    message = str(info.value)
    assert "egl is broken" in message and "osmesa is broken" in message
    assert "libegl1" in message and "libosmesa6" in message


def test_media_options_refuse_bad_values() -> None:
    """Sizes, rates and speeds out of range are refused, naming the field."""
    for field, value in (("width", 0), ("height", 5000), ("fps", 0.0), ("speedup", float("nan")), ("max_frames", 1)):
        with pytest.raises(IiwaMjError, match=field):
            MediaOptions(**{field: value})


def _run_unset(script: str, **env: str) -> str:
    """Runs ``script`` in a fresh Python with MUJOCO_GL and PYOPENGL_PLATFORM unset (plus ``env``); its stdout."""
    environ = dict(os.environ, **env)
    environ.pop("MUJOCO_GL", None)
    environ.pop("PYOPENGL_PLATFORM", None)
    done = subprocess.run([sys.executable, "-c", script], env=environ, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return done.stdout


_FALLBACK_SCRIPT = """
import os
from iiwa_mj.view.renderer import gl_backend
print(gl_backend(), os.environ["MUJOCO_GL"])
"""


@pytest.mark.skipif(ctypes.util.find_library("OSMesa") is None, reason="libOSMesa is not installed (libosmesa6)")
def test_broken_egl_falls_back_to_osmesa() -> None:
    """With EGL made unusable (no vendor library), the backend chosen is OSMesa."""
    assert _run_unset(_FALLBACK_SCRIPT, __EGL_VENDOR_LIBRARY_FILENAMES=os.devnull).split() == ["osmesa", "osmesa"]


_AHEAD_SCRIPT = """
import os
from iiwa_mj.view import renderer
spawned = []
spawn = renderer._spawn_probe
renderer._spawn_probe = lambda backend: spawned.append(backend) or spawn(backend)
renderer.start_gl_probe()
started = dict(renderer._started_probes)
backend = renderer.gl_backend()
print(",".join(started), ",".join(spawned), backend, os.environ["MUJOCO_GL"], len(renderer._started_probes),
      started["egl"].returncode)
"""


@needs_gl
def test_a_probe_started_ahead_is_the_one_gl_backend_uses() -> None:
    """start_gl_probe launches the EGL probe; gl_backend waits for that child rather than starting another."""
    started, spawned, backend, chosen, left, code = _run_unset(_AHEAD_SCRIPT).split()
    assert started == "egl" and backend == chosen and left == "0"
    assert code != "None"  # the child started ahead was waited for, whichever backend won
    # EGL chosen: one child in all, the one started ahead; else OSMesa was probed after it.
    assert spawned == ("egl" if backend == "egl" else "egl,osmesa")


_LATE_SCRIPT = """
import os
from iiwa_mj.view import renderer
renderer.start_gl_probe()
child = renderer._started_probes["egl"]
os.environ["MUJOCO_GL"] = "egl"
renderer.gl_backend()
print(len(renderer._started_probes), child.returncode is not None)
"""


@needs_gl
def test_a_probe_made_needless_by_mujoco_gl_is_ended() -> None:
    """MUJOCO_GL set after a probe started: gl_backend uses it and ends (and reaps) the probe at once."""
    assert _run_unset(_LATE_SCRIPT).split() == ["0", "True"]


def _start_tip(arm: ArmModel) -> np.ndarray:
    """Where the arm's tip is at the start of a run [m], (3,)."""
    data = mujoco.MjData(arm.model)
    start_data(arm, data)
    data.qpos[arm.qpos_adr] = arm.q_start
    mujoco.mj_kinematics(arm.model, data)
    return data.site_xpos[arm.tip_site_id].copy()


def _profile_run(name: str, max_time_s: float = 0.3) -> tuple[ArmModel, RunResult]:
    """The arm of ``models/arms/<name>.toml`` on its way to a goal 0.2 m from its start tip (reachable)."""
    spec = load_profile(ARMS_DIR / f"{name}.toml")
    arm = load_arm(spec)
    goal = _start_tip(arm) + np.array([0.1, 0.15, -0.1])
    return arm, simulate(RunConfig(goal=tuple(goal), arm=spec, max_time_s=max_time_s), arm)


class _Spy(RunRenderer):
    """A renderer that keeps what each update_scene posed: the state, the qpos, and the tip's world position."""

    made: list[_Spy] = []

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self.posed: list[tuple[int, np.ndarray, np.ndarray]] = []
        _Spy.made.append(self)

    def update_scene(self, state: int, **kwargs: object) -> None:  # type: ignore[override]
        super().update_scene(state, **kwargs)  # type: ignore[arg-type]
        self.posed.append((state, self.data.qpos.copy(), self.data.site_xpos[self.arm.tip_site_id].copy()))


@pytest.fixture
def spy(monkeypatch: pytest.MonkeyPatch) -> type[_Spy]:
    """media's RunRenderer replaced by :class:`_Spy`, its list of renderers made emptied."""
    monkeypatch.setattr(media_module, "RunRenderer", _Spy)
    monkeypatch.setattr(_Spy, "made", [])
    return _Spy


def test_workspace_direction_is_the_iiwa_cameras(arm: ArmModel) -> None:
    """The free workspace camera's azimuth and elevation are those of the iiwa scene's workspace camera's view."""
    data = mujoco.MjData(arm.model)
    mujoco.mj_forward(arm.model, data)
    forward = -data.cam_xmat[arm.model.camera(arm.camera).id].reshape(3, 3)[:, 2]  # cameras look along -z
    assert np.degrees(np.arctan2(forward[1], forward[0])) == pytest.approx(WORKSPACE_AZIMUTH_DEG, abs=0.1)
    assert np.degrees(np.arcsin(forward[2])) == pytest.approx(WORKSPACE_ELEVATION_DEG, abs=0.1)


@needs_gl
def test_the_iiwa_keeps_its_named_workspace_camera(run_renderer: RunRenderer, short_record: RunRecord) -> None:
    """The iiwa is drawn from the scene's 'workspace' camera: the default frame is that camera's."""
    assert workspace_camera(run_renderer.arm, short_record) == "workspace"
    assert run_renderer.camera == "workspace"
    np.testing.assert_array_equal(_frame(run_renderer, 0), _frame(run_renderer, 0, camera="workspace"))


@needs_gl
def test_an_arm_without_a_camera_is_framed_in_the_middle_of_the_frame() -> None:
    """A UR5e-like arm (no camera in its model) fills a fair share of the frame around its middle; tip and goal in view.

    The arm's geoms are painted magenta in a copy of the model, so that its
    pixels can be told from the floor, the sky and the markers.
    """
    arm, run = _profile_run("ur5e_like")
    record = run.record
    assert arm.camera is None
    model = copy.deepcopy(arm.model)
    root = model.body_rootid[model.site_bodyid[arm.flange_site_id]]
    links = np.flatnonzero((model.body_rootid[model.geom_bodyid] == root) & (model.geom_group <= 2))
    model.geom_rgba[links] = (1.0, 0.0, 1.0, 1.0)
    painted = dataclasses.replace(arm, model=model)
    with RunRenderer(painted, record, width=WIDTH, height=HEIGHT) as renderer:
        assert isinstance(renderer.camera, mujoco.MjvCamera)
        frame = _frame(renderer, record.ticks, caption=False, trail=False).astype(int)
        tip = renderer.project(record.final_tip)
        goal = renderer.project(record.goal)
        bodies = [renderer.project(p) for p in renderer.data.xpos[model.body_rootid == root]]
    r, g, b = frame[..., 0], frame[..., 1], frame[..., 2]
    rows, cols = np.nonzero((r > 80) & (b > 80) & (g < 0.6 * np.minimum(r, b)))
    assert rows.size > 0.08 * WIDTH * HEIGHT
    assert abs(rows.mean() - HEIGHT / 2) < HEIGHT / 5 and abs(cols.mean() - WIDTH / 2) < WIDTH / 5
    # Near, not lost in the distance: the arm spans most of the frame's height.
    assert rows.max() - rows.min() > 0.6 * HEIGHT
    for col, row in [tip, goal, *bodies]:
        assert 0 <= col < WIDTH and 0 <= row < HEIGHT


@needs_gl
def test_render_of_a_saved_run_behind_a_box_draws_the_arm_where_the_record_says(
    tmp_path: Path, spy: type[_Spy]
) -> None:
    """write_run_media of a run whose arm is at qpos 7..12 poses it as the record has it, the free box as the keyframe.

    Every posed state's arm joints are the record's row, its tip is the
    recorded tip, and the box's free joint (qpos 0..6) is the keyframe's.
    """
    arm, run = _profile_run("ur5e_behind_box", max_time_s=0.2)
    np.testing.assert_array_equal(arm.qpos_adr, np.arange(7, 13))
    record = run.record
    save_run(tmp_path, record, run.summary, run.config.to_dict())
    result = write_run_media(tmp_path, options=MediaOptions(width=64, height=48, max_frames=2, hold_s=0.0))
    assert result.frames == 2
    (renderer,) = spy.made
    assert renderer.arm.name == "ur5e-behind-box"
    key_qpos = arm.model.key_qpos[arm.keyframe]
    posed_states = {state for state, _, _ in renderer.posed}
    assert {0, record.ticks} <= posed_states
    for state, qpos, tip in renderer.posed:
        final = state == record.ticks
        np.testing.assert_array_equal(qpos[arm.qpos_adr], record.final_q if final else record.q[state])
        np.testing.assert_allclose(tip, record.final_tip if final else record.tip[state], atol=1e-9)
        np.testing.assert_array_equal(qpos[:7], key_qpos[:7])


@needs_gl
def test_gripper_fingers_are_drawn_as_the_keyframe_opens_them() -> None:
    """The gripper's finger joints, which the run never drives, are drawn at the keyframe's opening, not at qpos0."""
    arm, run = _profile_run("panda_gripper", max_time_s=0.05)
    fingers = np.setdiff1d(np.arange(arm.model.nq), arm.qpos_adr)
    key_fingers = arm.model.key_qpos[arm.keyframe][fingers]
    assert np.all(key_fingers != arm.model.qpos0[fingers])  # else this test could not tell them apart
    with RunRenderer(arm, run.record, width=64, height=48) as renderer:
        for state in (0, run.record.ticks):
            renderer.update_scene(state)
            np.testing.assert_array_equal(renderer.data.qpos[fingers], key_fingers)


@needs_gl
def test_an_old_saved_run_without_an_arm_renders_as_the_iiwa(
    short_run: RunResult, tmp_path: Path, spy: type[_Spy]
) -> None:
    """A summary.json written before runs named their arm (no config["arm"]) is read and drawn as the built-in iiwa."""
    save_run(tmp_path, short_run.record, short_run.summary, short_run.config.to_dict())
    summary_path = tmp_path / "summary.json"
    saved = json.loads(summary_path.read_text())
    del saved["config"]["arm"]
    summary_path.write_text(json.dumps(saved))
    _, config, _ = load_run(tmp_path)
    assert config.arm == BUILTIN_ARM
    assert config == short_run.config
    result = write_run_media(tmp_path, options=MediaOptions(width=64, height=48, max_frames=2, hold_s=0.0))
    assert result.frames == 2
    (renderer,) = spy.made
    assert renderer.arm.spec == BUILTIN_ARM and renderer.camera == "workspace"


def test_load_run_of_an_arm_whose_model_is_gone_says_so(short_run: RunResult, tmp_path: Path) -> None:
    """A saved run naming a model file that no longer exists is refused, naming the summary and the file."""
    config = short_run.config.to_dict()
    config["arm"] = dict(config["arm"], model=str(tmp_path / "gone.xml"), qdot_max=[1.0] * 7)  # type: ignore[call-overload]
    save_run(tmp_path, short_run.record, short_run.summary, config)
    with pytest.raises(IiwaMjError, match=r"summary\.json.*gone\.xml is not a file"):
        load_run(tmp_path)


@needs_gl
def test_demo_drives_the_arm_it_is_given(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, spy: type[_Spy]) -> None:
    """write_demo(arm=...) runs the scenarios on that arm and saves runs that name it and redraw as it."""
    spec = load_profile(ARMS_DIR / "ur5e_like.toml")
    goal = tuple(_start_tip(load_arm(spec)) + np.array([0.05, 0.05, -0.05]))
    monkeypatch.setattr(media_module, "SCENARIOS", (Scenario("near", goal, 0.0, "a reachable goal"),))
    (result,) = write_demo(tmp_path, options=MediaOptions(width=64, height=48, max_frames=2, hold_s=0.0), arm=spec)
    (renderer,) = spy.made
    assert renderer.arm.spec == spec
    _, config, _ = load_run(result.out_dir)
    assert config.arm == spec
    assert json.loads((result.out_dir / "summary.json").read_text())["summary"]["status"] == "converged"
