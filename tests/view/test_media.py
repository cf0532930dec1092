"""A run's media for real: every file written, renderers reused or refused, saved runs and the demo redrawn."""

from __future__ import annotations

import json
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from iiwa_mj.arm.loader import load_arm, load_model
from iiwa_mj.arm.model import ArmModel
from iiwa_mj.arm.profile import load_profile
from iiwa_mj.arm.spec import BUILTIN_ARM
from iiwa_mj.errors import IiwaMjError
from iiwa_mj.sim.record import RunRecord, save_run
from iiwa_mj.sim.saved import load_run
from iiwa_mj.sim.scenarios import SCENARIOS, Scenario
from iiwa_mj.sim.simulate import RunResult
from iiwa_mj.sim.trajectory import TrajectorySpec
from iiwa_mj.view import media as media_module
from iiwa_mj.view.gif import MAX_GIF_BYTES
from iiwa_mj.view.media import (
    DEMO_PATHS,
    MEDIA_FILES,
    DemoPath,
    MediaOptions,
    demo_folders,
    write_demo,
    write_media,
    write_run_media,
)
from iiwa_mj.view.renderer import RunRenderer
from tests.arms import ARMS_DIR
from tests.view.helpers import HEIGHT, WIDTH, Spy, needs_gl, profile_run, start_tip


def test_media_options_refuse_bad_values() -> None:
    """Sizes, rates and speeds out of range are refused, naming the field."""
    for field, value in (("width", 0), ("height", 5000), ("fps", 0.0), ("speedup", float("nan")), ("max_frames", 1)):
        with pytest.raises(IiwaMjError, match=field):
            MediaOptions(**{field: value})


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
    """write_demo leaves each scenario's and the eight's record, summary and six media files, through one renderer.

    The eight starts with the tip on its first point and its goal moves.
    """
    made: list[RunRenderer] = []

    class Counted(RunRenderer):
        def __init__(self, *args: object, **kwargs: object) -> None:
            super().__init__(*args, **kwargs)  # type: ignore[arg-type]
            made.append(self)

    monkeypatch.setattr(media_module, "RunRenderer", Counted)
    results = write_demo(tmp_path, options=MediaOptions(width=64, height=48, max_frames=2, hold_s=0.0))
    assert len(made) == 1
    assert [r.out_dir.name for r in results] == [s.name for s in SCENARIOS] + ["eight"] == list(demo_folders())
    for result in results:
        names = {p.name for p in result.out_dir.iterdir()}
        assert names == set(MEDIA_FILES) | {"record.npz", "summary.json"}
        assert result.frames == 2
        assert json.loads((result.out_dir / "summary.json").read_text())["summary"]["status"] == "converged"
    eight, _, _ = load_run(tmp_path / "eight")
    assert eight.goal_moving.any()
    assert np.linalg.norm(eight.tip[0] - DEMO_PATHS[0].trajectory.trajectory().start) < 1e-4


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


@needs_gl
def test_render_of_a_saved_run_behind_a_box_draws_the_arm_where_the_record_says(tmp_path: Path, spy: type[Spy]) -> None:
    """write_run_media of a run whose arm is at qpos 7..12 poses it as the record has it, the free box as the keyframe.

    Every posed state's arm joints are the record's row, its tip is the
    recorded tip, and the box's free joint (qpos 0..6) is the keyframe's.
    """
    arm, run = profile_run("ur5e_behind_box", max_time_s=0.2)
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
def test_an_old_saved_run_without_an_arm_renders_as_the_iiwa(
    short_run: RunResult, tmp_path: Path, spy: type[Spy]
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


@needs_gl
def test_demo_drives_the_arm_it_is_given(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, spy: type[Spy]) -> None:
    """write_demo(arm=...) runs the scenarios on that arm and saves runs that name it and redraw as it."""
    spec = load_profile(ARMS_DIR / "ur5e_like.toml")
    goal = tuple(start_tip(load_arm(spec)) + np.array([0.05, 0.05, -0.05]))
    monkeypatch.setattr(media_module, "SCENARIOS", (Scenario("near", goal, 0.0, "a reachable goal"),))
    monkeypatch.setattr(media_module, "DEMO_PATHS", ())
    (result,) = write_demo(tmp_path, options=MediaOptions(width=64, height=48, max_frames=2, hold_s=0.0), arm=spec)
    (renderer,) = spy.made
    assert renderer.arm.spec == spec
    _, config, _ = load_run(result.out_dir)
    assert config.arm == spec
    assert json.loads((result.out_dir / "summary.json").read_text())["summary"]["status"] == "converged"


@needs_gl
def test_demo_leaves_out_a_path_the_arm_cannot_start_on(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    """A tracked path whose first point no start pose reaches is left out with a warning; the others are written."""
    far = DemoPath("far", TrajectorySpec.named("circle", center=(2.5, 0.0, 0.5), size=0.1), "out of reach")
    near = DemoPath("near", TrajectorySpec.from_waypoints([0.0, 0.2], [(0.5, 0.0, 0.5), (0.5, 0.02, 0.5)]), "near")
    monkeypatch.setattr(media_module, "SCENARIOS", ())
    monkeypatch.setattr(media_module, "DEMO_PATHS", (far, near))
    with caplog.at_level("WARNING", logger="iiwa_mj.view.media"):
        results = write_demo(tmp_path, options=MediaOptions(width=64, height=48, max_frames=2, hold_s=0.0))
    assert [r.out_dir.name for r in results] == ["near"]
    assert not (tmp_path / "far").exists()
    assert any("far left out" in r.getMessage() and "q0" in r.getMessage() for r in caplog.records)
