"""Off-screen frames for real: the scene, the goal marker, the ellipsoid, the buffer and the context's life."""

from __future__ import annotations

import numpy as np
import pytest

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.sim.record import RunRecord
from iiwa_mj.sim.scenarios import scenario
from iiwa_mj.sim.simulate import simulate
from iiwa_mj.view.renderer import RunRenderer
from tests.view.helpers import HEIGHT, WIDTH, draw, needs_gl, profile_run


@needs_gl
def test_frame_is_not_blank(run_renderer: RunRenderer) -> None:
    """The first frame shows a scene: many distinct colours, not one flat fill."""
    frame = draw(run_renderer, 0)
    assert frame.shape == (HEIGHT, WIDTH, 3)
    assert frame.dtype == np.uint8
    assert frame.std() > 10.0
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 50


@needs_gl
def test_frames_change_as_the_arm_moves(run_renderer: RunRenderer, short_record: RunRecord) -> None:
    """Without trail or caption, the first and final frames differ where the arm moved."""
    first = draw(run_renderer, 0, trail=False, caption=False)
    last = draw(run_renderer, short_record.ticks, trail=False, caption=False)
    again = draw(run_renderer, 0, trail=False, caption=False)
    changed = np.any(first != last, axis=2)
    assert changed.mean() > 0.002
    # ...and the same state renders the same picture.
    np.testing.assert_array_equal(first, again)


@needs_gl
def test_goal_marker_is_visible_at_its_projected_pixel(run_renderer: RunRenderer, short_record: RunRecord) -> None:
    """Rendering with and without the goal differs right where the camera projects the goal, in red."""
    with_goal = draw(run_renderer, 0, caption=False, trail=False)
    col, row = run_renderer.project(short_record.goal)
    without_goal = draw(run_renderer, 0, caption=False, trail=False, goal=False)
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
    plain = draw(run_renderer, 0, caption=False)
    with_ellipsoid = draw(run_renderer, 0, caption=False, ellipsoid=True)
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
def test_a_reloaded_renderer_draws_what_a_new_one_draws(arm: ArmModel, short_record: RunRecord) -> None:
    """A renderer kept open and loaded with another run draws that run's frames exactly as a fresh one does."""
    other = simulate(scenario("B-far").config(max_time_s=0.4), arm).record  # 200 ticks: a trail stride of 2
    with RunRenderer(arm, other, width=WIDTH, height=HEIGHT) as fresh:
        expected = [draw(fresh, state, ellipsoid=True) for state in (0, other.ticks // 2, other.ticks)]
    with RunRenderer(arm, short_record, width=WIDTH, height=HEIGHT) as reused:
        draw(reused, short_record.ticks)
        reused.load(other)
        assert reused.states == other.ticks + 1
        got = [draw(reused, state, ellipsoid=True) for state in (0, other.ticks // 2, other.ticks)]
    for want, have in zip(expected, got, strict=True):
        np.testing.assert_array_equal(have, want)


@needs_gl
def test_gripper_fingers_are_drawn_as_the_keyframe_opens_them() -> None:
    """The gripper's finger joints, which the run never drives, are drawn at the keyframe's opening, not at qpos0."""
    arm, run = profile_run("panda_gripper", max_time_s=0.05)
    fingers = np.setdiff1d(np.arange(arm.model.nq), arm.qpos_adr)
    key_fingers = arm.model.key_qpos[arm.keyframe][fingers]
    assert np.all(key_fingers != arm.model.qpos0[fingers])  # else this test could not tell them apart
    with RunRenderer(arm, run.record, width=64, height=48) as renderer:
        for state in (0, run.record.ticks):
            renderer.update_scene(state)
            np.testing.assert_array_equal(renderer.data.qpos[fingers], key_fingers)
