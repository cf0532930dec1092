"""What the view tests share: the frame size, the GL skip mark, one frame drawn, profile arms' runs, a spy renderer."""

from __future__ import annotations

import ctypes.util

import mujoco
import numpy as np
import pytest

from iiwa_mj.arm.loader import load_arm
from iiwa_mj.arm.model import ArmModel
from iiwa_mj.arm.profile import load_profile
from iiwa_mj.sim.config import RunConfig
from iiwa_mj.sim.simulate import RunResult, simulate
from iiwa_mj.view.cameras import start_data
from iiwa_mj.view.renderer import RunRenderer
from tests.arms import ARMS_DIR

WIDTH, HEIGHT = 240, 180

NO_GL_LIBRARY = ctypes.util.find_library("EGL") is None and ctypes.util.find_library("OSMesa") is None
needs_gl = pytest.mark.skipif(
    NO_GL_LIBRARY,
    reason="no libEGL or libOSMesa on this machine, so no off-screen GL backend can exist "
    "(apt-get install libegl1 libgl1-mesa-dri libopengl0, or libosmesa6)",
)


def draw(
    renderer: RunRenderer,
    state: int,
    *,
    camera: str | mujoco.MjvCamera | None = None,
    goal: bool = True,
    path: bool = True,
    trail: bool = True,
    ellipsoid: bool = False,
    caption: bool = True,
) -> np.ndarray:
    """A copy of the frame ``renderer`` draws of ``state`` with these scene options."""
    renderer.update_scene(state, camera=camera, goal=goal, path=path, trail=trail, ellipsoid=ellipsoid, caption=caption)
    return renderer.render().copy()


def start_tip(arm: ArmModel) -> np.ndarray:
    """Where the arm's tip is at the start of a run [m], (3,)."""
    data = mujoco.MjData(arm.model)
    start_data(arm, data)
    data.qpos[arm.qpos_adr] = arm.q_start
    mujoco.mj_kinematics(arm.model, data)
    return data.site_xpos[arm.tip_site_id].copy()


def profile_run(name: str, max_time_s: float = 0.3) -> tuple[ArmModel, RunResult]:
    """The arm of ``models/arms/<name>.toml`` on its way to a goal 0.2 m from its start tip (reachable)."""
    spec = load_profile(ARMS_DIR / f"{name}.toml")
    arm = load_arm(spec)
    goal = start_tip(arm) + np.array([0.1, 0.15, -0.1])
    return arm, simulate(RunConfig(goal=tuple(goal), arm=spec, max_time_s=max_time_s), arm)


class Spy(RunRenderer):
    """A renderer that keeps what each update_scene posed: the state, the qpos, and the tip's world position."""

    made: list[Spy] = []

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self.posed: list[tuple[int, np.ndarray, np.ndarray]] = []
        Spy.made.append(self)

    def update_scene(self, state: int, **kwargs: object) -> None:  # type: ignore[override]
        super().update_scene(state, **kwargs)  # type: ignore[arg-type]
        self.posed.append((state, self.data.qpos.copy(), self.data.site_xpos[self.arm.tip_site_id].copy()))
