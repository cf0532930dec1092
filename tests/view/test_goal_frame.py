"""A goal with an orientation, in frames and figures: the goal and tip frames' axes, the orientation error's panel."""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace

import mujoco
import numpy as np
import pytest

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.control.orientation import CONE_RADIUS_DEG, OrientationGoal
from iiwa_mj.sim.record import RunRecord
from iiwa_mj.view.live import _LiveView
from iiwa_mj.view.markers import (
    FRAME_AXIS_RGBA,
    FRAME_TYPE,
    GOAL_FRAME_LENGTH_M,
    GOAL_FRAME_RADIUS_M,
    GOAL_MARKER_RADIUS_M,
    TIP_FRAME_LENGTH_M,
    TIP_FRAME_RADIUS_M,
    TRAIL_RGBA,
    TRAIL_TYPE,
    add_frame,
)
from iiwa_mj.view.media import MediaOptions, write_media
from iiwa_mj.view.metrics import run_metrics
from iiwa_mj.view.plots import metrics_figure
from iiwa_mj.view.renderer import RunRenderer
from tests.view.helpers import Spy, needs_gl

SIZE = (64, 48)
"""Frames of the renderer tests [px]: the scene's geoms are what they check, not pixels."""

POSE = OrientationGoal.pose((0.3, -0.5, 0.7, 0.4))
"""A full-pose goal with no axis along a world axis."""
AXIS = OrientationGoal.tool_axis((0.2, -0.6, -0.7))
"""A tool-axis goal."""


def _frame_axes(scene: mujoco.MjvScene, radius_m: float) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """The frame axes of ``radius_m`` in ``scene``: axis index (by colour) -> (start, end) [m]; each colour once."""
    found: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    for i in range(scene.ngeom):
        geom = scene.geoms[i]
        if geom.type != FRAME_TYPE or not np.isclose(geom.size[0], radius_m):
            continue
        k = next((k for k in range(3) if np.array_equal(geom.rgba, FRAME_AXIS_RGBA[k])), None)
        if k is None:
            continue
        assert k not in found, f"axis {k} drawn twice"
        # A connector capsule: centred between its ends, its z axis along it, size[2] half its length.
        along = np.asarray(geom.mat).reshape(3, 3)[:, 2]
        half = float(geom.size[2])
        found[k] = (np.asarray(geom.pos) - half * along, np.asarray(geom.pos) + half * along)
    return found


def _assert_frame(
    axes: dict[int, tuple[np.ndarray, np.ndarray]], origin: np.ndarray, matrix: np.ndarray, length_m: float
) -> None:
    """Each axis ``k`` of ``axes`` runs from ``origin`` along ``matrix[:, k]`` for ``length_m``."""
    for k, (start, end) in axes.items():
        np.testing.assert_allclose(start, origin, atol=1e-6)
        np.testing.assert_allclose(end, origin + length_m * matrix[:, k], atol=1e-6)


@pytest.fixture(scope="module")
def scene(arm: ArmModel) -> mujoco.MjvScene:
    """A bare scene (no GL) with room for a few geoms."""
    return mujoco.MjvScene(arm.model, maxgeom=8)


def test_add_frame_draws_each_axis_along_its_column_in_red_green_blue(scene: mujoco.MjvScene) -> None:
    """Axis k of a frame is a capsule from the origin to origin + length * column k, coloured x red, y green, z blue."""
    rng = np.random.default_rng(7)
    for _ in range(20):
        goal = OrientationGoal.pose(rng.normal(size=4))
        origin = rng.uniform(-1.0, 1.0, 3)
        scene.ngeom = 0
        add_frame(scene, origin, goal.matrix, 0.08, 0.004)
        assert scene.ngeom == 3
        axes = _frame_axes(scene, 0.004)
        assert sorted(axes) == [0, 1, 2]
        _assert_frame(axes, origin, goal.matrix, 0.08)
    assert FRAME_AXIS_RGBA[0, 0] > 0.8 > FRAME_AXIS_RGBA[0, 1:3].max()
    assert FRAME_AXIS_RGBA[1, 1] > 0.7 > FRAME_AXIS_RGBA[1, [0, 2]].max()
    assert FRAME_AXIS_RGBA[2, 2] > 0.9 > FRAME_AXIS_RGBA[2, 0:2].max()


def test_add_frame_stops_at_a_full_scene(scene: mujoco.MjvScene) -> None:
    """With two free slots a frame adds x and y and leaves z out, as the other markers do."""
    scene.ngeom = scene.maxgeom - 2
    add_frame(scene, np.zeros(3), np.eye(3), 0.08, 0.004)
    assert scene.ngeom == scene.maxgeom


@pytest.fixture(scope="module")
def pose_renderer(arm: ArmModel, short_record: RunRecord) -> Iterator[RunRenderer]:
    with RunRenderer(arm, short_record, width=SIZE[0], height=SIZE[1], orientation=POSE) as renderer:
        yield renderer


def _tip_matrix(arm: ArmModel, q: np.ndarray) -> np.ndarray:
    """The tip site's rotation at joint angles ``q``, from a fresh MjData."""
    data = mujoco.MjData(arm.model)
    data.qpos[arm.qpos_adr] = q
    mujoco.mj_kinematics(arm.model, data)
    return data.site_xmat[arm.tip_site_id].reshape(3, 3).copy()


@needs_gl
def test_a_pose_goal_draws_its_three_axes_at_the_goal_along_the_goal_matrix(
    pose_renderer: RunRenderer, short_record: RunRecord
) -> None:
    """The goal frame: x, y and z from the goal along the goal matrix's first, second and third columns."""
    for state in (0, short_record.ticks):
        pose_renderer.update_scene(state)
        axes = _frame_axes(pose_renderer.scene, GOAL_FRAME_RADIUS_M)
        assert sorted(axes) == [0, 1, 2]
        _assert_frame(axes, short_record.goal, POSE.matrix, GOAL_FRAME_LENGTH_M)


@needs_gl
def test_the_tip_frame_is_drawn_thinner_at_the_tip_along_the_tip_site_axes(
    arm: ArmModel, pose_renderer: RunRenderer, short_record: RunRecord
) -> None:
    """The tip's own frame: thinner than the goal's, at the recorded tip, along the tip site's axes at that state."""
    assert TIP_FRAME_RADIUS_M < GOAL_FRAME_RADIUS_M
    for state in (0, short_record.ticks // 2, short_record.ticks):
        final = state == short_record.ticks
        q = short_record.final_q if final else short_record.q[state]
        tip = short_record.final_tip if final else short_record.tip[state]
        pose_renderer.update_scene(state)
        axes = _frame_axes(pose_renderer.scene, TIP_FRAME_RADIUS_M)
        assert sorted(axes) == [0, 1, 2]
        _assert_frame(axes, tip, _tip_matrix(arm, q), TIP_FRAME_LENGTH_M)
    pose_renderer.update_scene(0, tip_frame=False)
    assert _frame_axes(pose_renderer.scene, TIP_FRAME_RADIUS_M) == {}


@needs_gl
def test_the_goal_frame_goes_with_the_goal_marker(pose_renderer: RunRenderer) -> None:
    """goal=False leaves out the goal frame with the marker (the tip's frame stays)."""
    pose_renderer.update_scene(0, goal=False)
    assert _frame_axes(pose_renderer.scene, GOAL_FRAME_RADIUS_M) == {}
    assert sorted(_frame_axes(pose_renderer.scene, TIP_FRAME_RADIUS_M)) == [0, 1, 2]


@needs_gl
def test_an_axis_goal_draws_only_z_along_the_axis(
    arm: ArmModel, pose_renderer: RunRenderer, short_record: RunRecord
) -> None:
    """A tool-axis goal's frame is its z axis alone, along the goal axis; the tip's frame is its z alone too."""
    pose_renderer.load(short_record, orientation=AXIS)
    try:
        pose_renderer.update_scene(0)
        goal_axes = _frame_axes(pose_renderer.scene, GOAL_FRAME_RADIUS_M)
        tip_axes = _frame_axes(pose_renderer.scene, TIP_FRAME_RADIUS_M)
    finally:
        pose_renderer.load(short_record, orientation=POSE)
    assert sorted(goal_axes) == [2] and sorted(tip_axes) == [2]
    start, end = goal_axes[2]
    np.testing.assert_allclose(start, short_record.goal, atol=1e-6)
    np.testing.assert_allclose(end, short_record.goal + GOAL_FRAME_LENGTH_M * np.asarray(AXIS.axis), atol=1e-6)
    _assert_frame(tip_axes, short_record.tip[0], _tip_matrix(arm, short_record.q[0]), TIP_FRAME_LENGTH_M)


@needs_gl
def test_a_position_goal_adds_only_the_marker_and_the_trail(run_renderer: RunRenderer, short_record: RunRecord) -> None:
    """With no orientation goal the scene gains the goal sphere and the trail's lines: no frame axis, no angle."""
    assert run_renderer.orientation is None
    state = short_record.ticks // 2
    run_renderer.update_scene(state, trail=False)
    marker = run_renderer.scene.ngeom - 1  # the goal marker is the last geom: nothing after it
    sphere = run_renderer.scene.geoms[marker]
    assert sphere.type == mujoco.mjtGeom.mjGEOM_SPHERE and np.allclose(sphere.size, GOAL_MARKER_RADIUS_M)
    run_renderer.update_scene(state)
    scene = run_renderer.scene
    trail = [scene.geoms[i] for i in range(marker + 1, scene.ngeom)]
    assert len(trail) > 2
    assert all(g.type == TRAIL_TYPE and np.array_equal(g.rgba, TRAIL_RGBA) for g in trail)
    for radius in (GOAL_FRAME_RADIUS_M, TIP_FRAME_RADIUS_M):
        assert _frame_axes(scene, radius) == {}
    assert "deg" not in run_renderer.caption


@needs_gl
def test_the_caption_gives_the_orientation_error_of_the_drawn_pose(
    arm: ArmModel, pose_renderer: RunRenderer, short_record: RunRecord
) -> None:
    """A pose goal's caption ends with the tip's angle to the goal frame at that state, to 0.01 degree."""
    for state in (0, short_record.ticks):
        q = short_record.final_q if state == short_record.ticks else short_record.q[state]
        pose_renderer.update_scene(state)
        match = re.search(r"rot (\d+\.\d\d) deg$", pose_renderer.caption)
        assert match is not None
        assert float(match.group(1)) == pytest.approx(POSE.error_deg(_tip_matrix(arm, q)), abs=0.006)


def test_the_live_viewer_draws_the_goal_frame_after_the_marker_and_before_the_trail(arm: ArmModel) -> None:
    """In the viewer's scene: the goal sphere in slot 0, the goal frame's axes next, the trail's ring after them;
    a position goal's ring starts at slot 1 as it always did."""
    goal = np.array([0.5, 0.1, 0.4])
    for orientation, axes in ((POSE, [0, 1, 2]), (AXIS, [2]), (None, [])):
        live = _LiveView(None, sync_hz=60.0, select_goal=False, script=None, orientation=orientation)  # type: ignore[arg-type]
        scene = mujoco.MjvScene(arm.model, maxgeom=50)
        loop = SimpleNamespace(
            controller=SimpleNamespace(goal=goal), true_tip=np.array([0.4, 0.0, 0.6]), orientation=orientation
        )
        for _ in range(3):  # the first frame only notes where the tip is: two segments
            loop.true_tip = loop.true_tip + 0.01
            live._draw(scene, loop)  # type: ignore[arg-type]
        assert scene.geoms[0].type == mujoco.mjtGeom.mjGEOM_SPHERE
        found = _frame_axes(scene, GOAL_FRAME_RADIUS_M)
        assert sorted(found) == axes
        if orientation is not None:
            _assert_frame(found, goal, orientation.matrix, GOAL_FRAME_LENGTH_M)
        base = 1 + len(axes)
        assert scene.ngeom == base + 2
        assert all(scene.geoms[i].type == TRAIL_TYPE for i in range(base, scene.ngeom))


def _with_orientation(record: RunRecord, errors_deg: np.ndarray | None) -> RunRecord:
    return dataclasses.replace(record, orientation_error_deg=errors_deg)


def test_the_figure_has_an_orientation_panel_only_with_the_record_s_orientation_error(
    short_record: RunRecord,
) -> None:
    """A record with ``orientation_error_deg`` gets a fourth axis, the error per tick with the tolerance and the 1
    degree cone; one without (None) keeps the three axes."""
    metrics = run_metrics(short_record)
    plain = metrics_figure(_with_orientation(short_record, None), metrics)
    assert len(plain.axes) == 3
    assert [ax.get_ylabel() for ax in plain.axes][0] == "distance error [mm]"
    errors = np.geomspace(90.0, 0.05, short_record.ticks)
    figure = metrics_figure(_with_orientation(short_record, errors), metrics, orientation_tolerance_deg=0.2)
    assert len(figure.axes) == 4
    ax_rot = figure.axes[1]
    assert ax_rot.get_ylabel() == "orientation error [deg]"
    assert ax_rot.get_yscale() == "log"
    curve, *levels = ax_rot.get_lines()
    np.testing.assert_array_equal(curve.get_xdata(), np.arange(short_record.ticks))
    np.testing.assert_allclose(curve.get_ydata(), errors)
    assert sorted(float(line.get_ydata()[0]) for line in levels) == [0.2, CONE_RADIUS_DEG]
    assert [ax.get_ylabel() for ax in figure.axes[2:]] == [ax.get_ylabel() for ax in plain.axes[1:]]


@needs_gl
def test_write_media_hands_the_orientation_to_its_renderer(
    spy: type[Spy], tmp_path: Path, arm: ArmModel, short_record: RunRecord
) -> None:
    """write_media draws with the orientation goal it is given, and with none by default."""
    options = MediaOptions(width=32, height=24, max_frames=2, hold_s=0.0)
    write_media(tmp_path / "pose", short_record, arm, options=options, orientation=POSE)
    write_media(tmp_path / "position", short_record, arm, options=options)
    assert [made.orientation for made in spy.made] == [POSE, None]


def test_the_live_viewer_draws_the_goal_frame_as_the_goal_turns(arm: ArmModel) -> None:
    """A goal orientation that turned (the loop's, after Ctrl + left-drag) is drawn, not the one the run began with."""
    goal = np.array([0.5, 0.1, 0.4])
    live = _LiveView(None, sync_hz=60.0, select_goal=False, script=None, orientation=POSE)  # type: ignore[arg-type]
    turned = OrientationGoal.pose((0.0, 0.7071068, 0.7071068, 0.0))
    scene = mujoco.MjvScene(arm.model, maxgeom=50)
    tip = np.array([0.4, 0.0, 0.6])
    loop = SimpleNamespace(controller=SimpleNamespace(goal=goal), true_tip=tip, orientation=turned)
    live._draw(scene, loop)  # type: ignore[arg-type]
    _assert_frame(_frame_axes(scene, GOAL_FRAME_RADIUS_M), goal, turned.matrix, GOAL_FRAME_LENGTH_M)
