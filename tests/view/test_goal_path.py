"""A goal that moves, in frames and figures: its path drawn only when it moved, the marker at the frame's tick."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import mujoco
import numpy as np
import pytest

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.sim.record import RunRecord
from iiwa_mj.view.cameras import close_up_camera
from iiwa_mj.view.markers import (
    GOAL_MARKER_RADIUS_M,
    GOAL_RGBA,
    MAX_PATH_SEGMENTS,
    MAX_TRAIL_SEGMENTS,
    PATH_AHEAD_RGBA,
    PATH_BEHIND_M,
    PATH_TRAVELLED_RGBA,
    add_sphere,
    add_trail,
)
from iiwa_mj.view.metrics import run_metrics
from iiwa_mj.view.plots import goal_motion, metrics_figure
from iiwa_mj.view.renderer import GOAL_GEOM_GROUP, RunRenderer, goal_path_ticks
from tests.view.helpers import draw, needs_gl

GEOM_FIELDS = (
    "type", "dataid", "matid", "texid", "texcoord", "size", "pos", "mat", "rgba",
    "emission", "specular", "shininess", "reflectance", "castshadow",
)  # fmt: skip
"""What of a geom decides its pixels (``mjv_initGeom`` leaves object, category, transparency unset)."""


def _geoms(scene: mujoco.MjvScene) -> list[mujoco.MjvGeom]:
    return [scene.geoms[i] for i in range(scene.ngeom)]


def _lines(scene: mujoco.MjvScene, rgba: np.ndarray) -> list[mujoco.MjvGeom]:
    """The scene's GL lines of colour ``rgba``."""
    return [g for g in _geoms(scene) if g.type == mujoco.mjtGeom.mjGEOM_LINE and np.array_equal(g.rgba, rgba)]


def _goal_spheres(scene: mujoco.MjvScene) -> list[mujoco.MjvGeom]:
    return [
        g
        for g in _geoms(scene)
        if g.type == mujoco.mjtGeom.mjGEOM_SPHERE
        and np.array_equal(g.rgba, GOAL_RGBA)
        and np.allclose(g.size, GOAL_MARKER_RADIUS_M)
    ]


def _where_drawn(scene: mujoco.MjvScene, lines: list[mujoco.MjvGeom]) -> np.ndarray:
    """Both ends of each path line, moved back toward the camera by the path's push-back [m], (2 k, 3)."""
    eye = np.asarray(mujoco.mjv_averageCamera(scene.camera[0], scene.camera[1]).pos, dtype=float)
    ends = []
    for g in lines:
        start = np.asarray(g.pos, dtype=float)
        ends += [start, start + np.asarray(g.mat, dtype=float).reshape(3, 3)[:, 2] * float(g.size[2])]
    ends = np.array(ends).reshape(-1, 3)
    sight = ends - eye
    return ends - PATH_BEHIND_M * sight / np.linalg.norm(sight, axis=1, keepdims=True)


def _distance_to(points: np.ndarray, cloud: np.ndarray) -> np.ndarray:
    """Each point's distance to the nearest of ``cloud`` [m]."""
    return np.min(np.linalg.norm(points[:, None, :] - cloud[None, :, :], axis=2), axis=1)


def _pathless_scene(renderer: RunRenderer, record: RunRecord, state: int) -> mujoco.MjvScene:
    """The scene of ``state`` as the renderer built it before goals moved, from MuJoCo's calls and the markers.

    The model's geoms (goal group shown) from the workspace camera, then the
    goal marker at ``record.goal``, then the tip's trail; no path.
    """
    model, data = renderer.arm.model, renderer.data  # data as update_scene posed it
    option = mujoco.MjvOption()
    option.geomgroup[GOAL_GEOM_GROUP] = 1
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
    camera.fixedcamid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, renderer.camera)
    scene = mujoco.MjvScene(model, maxgeom=model.ngeom + MAX_TRAIL_SEGMENTS + 8)
    mujoco.mjv_updateScene(model, data, option, None, camera, mujoco.mjtCatBit.mjCAT_ALL, scene)
    add_sphere(scene, record.goal, GOAL_MARKER_RADIUS_M, GOAL_RGBA)
    trail_ticks = np.arange(0, record.ticks, max(1, int(np.ceil(record.ticks / MAX_TRAIL_SEGMENTS))))
    tip = record.final_tip if state == record.ticks else record.tip[state]
    add_trail(scene, np.vstack([record.tip[trail_ticks[trail_ticks <= state]], tip]))
    return scene


def test_a_fixed_goal_has_no_path_and_a_moving_one_has_one(short_record: RunRecord, moving_record: RunRecord) -> None:
    """goal_path_ticks is None for the fixed goal; for the moving one it runs from tick 0 to where the goal stopped."""
    assert not short_record.goal_moving.any()
    assert goal_path_ticks(short_record) is None
    ticks = goal_path_ticks(moving_record)
    assert ticks is not None
    last_change = np.flatnonzero(np.any(np.diff(moving_record.goal_pos, axis=0) != 0, axis=1))[-1] + 1
    assert ticks[0] == 0 and ticks[-1] == last_change
    assert np.all(np.diff(ticks) > 0)
    assert len(ticks) - 1 <= MAX_PATH_SEGMENTS + 1


def test_a_goal_set_anew_draws_its_jumps_as_the_path(short_record: RunRecord) -> None:
    """A goal that never says it moves but jumps at ticks 40 and 90 (a live goal) has the path 0 -> 40 -> 90."""
    goal_pos = np.array(short_record.goal_pos)
    goal_pos[40:] += (0.05, 0.0, 0.0)
    goal_pos[90:] += (0.0, 0.05, 0.0)
    jumped = dataclasses.replace(short_record, goal_pos=goal_pos, goal=goal_pos[-1])
    np.testing.assert_array_equal(goal_path_ticks(jumped), [0, 40, 90])
    assert goal_motion(jumped) == ([], pytest.approx([40, 90]))


def test_a_long_path_is_thinned_to_its_segment_budget(moving_record: RunRecord) -> None:
    """Asked for at most 7 segments, the path keeps at most 8 ticks, the first and the last change among them."""
    full = goal_path_ticks(moving_record, max_segments=10_000)
    thin = goal_path_ticks(moving_record, max_segments=7)
    assert full is not None and thin is not None
    assert len(thin) - 1 <= 8
    assert thin[0] == full[0] and thin[-1] == full[-1]
    assert set(thin) <= set(full)


@needs_gl
def test_a_fixed_goals_scene_is_what_it_was_before_paths(run_renderer: RunRenderer, short_record: RunRecord) -> None:
    """Every geom of a fixed-goal frame equals the scene built without any notion of a path, at three states."""
    for state in (0, short_record.ticks // 2, short_record.ticks):
        run_renderer.update_scene(state)
        expected = _pathless_scene(run_renderer, short_record, state)
        got = _geoms(run_renderer.scene)
        assert len(got) == expected.ngeom
        for have, want in zip(got, _geoms(expected), strict=True):
            for field in GEOM_FIELDS:
                np.testing.assert_array_equal(getattr(have, field), getattr(want, field), err_msg=field)
        assert not _lines(run_renderer.scene, PATH_TRAVELLED_RGBA) and not _lines(run_renderer.scene, PATH_AHEAD_RGBA)


@needs_gl
def test_a_fixed_goals_frame_does_not_change_with_the_path_switch(
    run_renderer: RunRenderer, short_record: RunRecord
) -> None:
    """A fixed goal's frames have as many geoms and the same pixels with path=True and path=False."""
    for state in (0, short_record.ticks):
        with_path = draw(run_renderer, state)
        ngeom = run_renderer.scene.ngeom
        without = draw(run_renderer, state, path=False)
        assert run_renderer.scene.ngeom == ngeom
        np.testing.assert_array_equal(with_path, without)


@needs_gl
def test_an_old_saved_run_renders_as_the_run_itself(
    arm: ArmModel, short_record: RunRecord, run_renderer: RunRenderer, tmp_path: Path
) -> None:
    """A record saved before goals moved (no goal_pos in the file) loads and draws the same frames as the run."""
    short_record.save_npz(tmp_path / "record.npz")
    with np.load(tmp_path / "record.npz") as saved:
        old = {k: saved[k] for k in saved.files if k not in ("goal_pos", "goal_vel", "goal_moving")}
    np.savez(tmp_path / "old.npz", **old)
    loaded = RunRecord.load_npz(tmp_path / "old.npz")
    with RunRenderer(arm, loaded, width=run_renderer.width, height=run_renderer.height) as renderer:
        for state in (0, short_record.ticks):
            np.testing.assert_array_equal(draw(renderer, state), draw(run_renderer, state))


@needs_gl
def test_a_moving_goals_path_is_drawn_travelled_and_ahead(
    moving_renderer: RunRenderer, moving_record: RunRecord
) -> None:
    """Red lines run through the goal's positions up to the frame's tick, pale ones through those after it, none off.

    At the first state nothing is travelled yet, at the final one nothing is
    ahead, and with path=False no path line is drawn.
    """
    assert moving_renderer.goal_moves
    goal_pos = moving_record.goal_pos
    middle = moving_record.ticks // 3
    for state in (0, middle, moving_record.ticks):
        moving_renderer.update_scene(state)
        scene = moving_renderer.scene
        travelled, ahead = _lines(scene, PATH_TRAVELLED_RGBA), _lines(scene, PATH_AHEAD_RGBA)
        if state == 0:
            assert not travelled and len(ahead) > 10
        elif state == moving_record.ticks:
            assert len(travelled) > 10 and not ahead
        else:
            assert len(travelled) > 10 and len(ahead) > 10
        if travelled:
            assert _distance_to(_where_drawn(scene, travelled), goal_pos[: state + 1]).max() < 1e-5
        if ahead:
            assert _distance_to(_where_drawn(scene, ahead), goal_pos[state:]).max() < 1e-5
        moving_renderer.update_scene(state, path=False)
        assert not _lines(moving_renderer.scene, PATH_TRAVELLED_RGBA)
        assert not _lines(moving_renderer.scene, PATH_AHEAD_RGBA)


@needs_gl
def test_the_goal_marker_sits_at_the_goal_of_the_frames_tick(
    moving_renderer: RunRenderer, moving_record: RunRecord
) -> None:
    """The red marker and the model's goal body are at goal_pos of the frame's tick (the last goal at the end)."""
    middle = moving_record.ticks // 3
    assert np.linalg.norm(moving_record.goal_pos[middle] - moving_record.goal_pos[0]) > 0.01
    mocap = moving_renderer.arm.goal_mocap_id
    for state, goal in ((0, moving_record.goal_pos[0]), (middle, moving_record.goal_pos[middle])):
        moving_renderer.update_scene(state)
        (marker,) = _goal_spheres(moving_renderer.scene)
        np.testing.assert_allclose(marker.pos, goal, atol=1e-6)
        np.testing.assert_array_equal(moving_renderer.goal_at(state), goal)
        if mocap >= 0:
            np.testing.assert_array_equal(moving_renderer.data.mocap_pos[mocap], goal)
    moving_renderer.update_scene(moving_record.ticks)
    (marker,) = _goal_spheres(moving_renderer.scene)
    np.testing.assert_allclose(marker.pos, moving_record.goal, atol=1e-6)


@needs_gl
def test_the_path_is_seen_along_the_goals_projected_positions(
    moving_renderer: RunRenderer, moving_record: RunRecord
) -> None:
    """From the close-up, the pixels the path changes lie within 4 px of where the goal's positions project."""
    camera = close_up_camera(moving_record)
    for state in (0, moving_record.ticks):
        with_path = draw(moving_renderer, state, camera=camera, trail=False, caption=False)
        without = draw(moving_renderer, state, camera=camera, trail=False, caption=False, path=False)
        rows, cols = np.nonzero(np.any(with_path != without, axis=2))
        assert rows.size > 50
        projected = np.array([moving_renderer.project(p) for p in moving_record.goal_pos[::2]])
        changed = np.stack([cols + 0.5, rows + 0.5], axis=1)
        assert _distance_to(changed, projected).max() < 4.0


def test_the_error_figure_shades_the_ticks_the_goal_moved(short_record: RunRecord, moving_record: RunRecord) -> None:
    """goal_motion spans the moving ticks; the moving goal's figure says so in its legend, the fixed one's does not."""
    spans, jumps = goal_motion(moving_record)
    moving_ticks = np.flatnonzero(moving_record.goal_moving)
    assert spans == [(int(moving_ticks[0]), int(moving_ticks[-1]))] and jumps.size == 0
    assert goal_motion(short_record)[0] == [] and goal_motion(short_record)[1].size == 0
    for record, shown in ((moving_record, True), (short_record, False)):
        figure = metrics_figure(record, run_metrics(record))
        labels = [t.get_text() for t in figure.axes[0].get_legend().get_texts()]
        assert ("goal moving" in labels) is shown
        assert ("tip error to the moving goal" in labels) is shown
