"""The workspace camera: the iiwa keeps its own, and an arm without one is framed from the same direction."""

from __future__ import annotations

import copy
import dataclasses

import mujoco
import numpy as np
import pytest

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.sim.record import RunRecord
from iiwa_mj.view.cameras import WORKSPACE_AZIMUTH_DEG, WORKSPACE_ELEVATION_DEG, workspace_camera
from iiwa_mj.view.renderer import RunRenderer
from tests.view.helpers import HEIGHT, WIDTH, draw, needs_gl, profile_run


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
    np.testing.assert_array_equal(draw(run_renderer, 0), draw(run_renderer, 0, camera="workspace"))


@needs_gl
def test_an_arm_without_a_camera_is_framed_in_the_middle_of_the_frame() -> None:
    """A UR5e-like arm (no camera in its model) fills a fair share of the frame around its middle; tip and goal in view.

    The arm's geoms are painted magenta in a copy of the model, so that its
    pixels can be told from the floor, the sky and the markers.
    """
    arm, run = profile_run("ur5e_like")
    record = run.record
    assert arm.camera is None
    model = copy.deepcopy(arm.model)
    root = model.body_rootid[model.site_bodyid[arm.flange_site_id]]
    links = np.flatnonzero((model.body_rootid[model.geom_bodyid] == root) & (model.geom_group <= 2))
    model.geom_rgba[links] = (1.0, 0.0, 1.0, 1.0)
    painted = dataclasses.replace(arm, model=model)
    with RunRenderer(painted, record, width=WIDTH, height=HEIGHT) as renderer:
        assert isinstance(renderer.camera, mujoco.MjvCamera)
        frame = draw(renderer, record.ticks, caption=False, trail=False).astype(int)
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
