"""Random QP inputs of one tick, for the problem and solver tests."""

from __future__ import annotations

import numpy as np

from iiwa_mj.arm.spec import QDOT_MAX

Q_UPPER = np.deg2rad([170, 120, 170, 120, 170, 120, 175])
Q_LOWER = -Q_UPPER


def random_tick(rng: np.random.Generator, dt: float = 1 / 500, near_limits: bool = False) -> dict[str, np.ndarray]:
    """Measured tip, axis and Jacobians, a goal from 0.05 mm to 1.4 m away, and a command inside the limits.

    Args:
        rng: The generator.
        dt: Control period [s], for ``near_limits``.
        near_limits: Put every joint within a step (``qdot_max dt``) of one of its limits.
    """
    axis = rng.normal(size=3)
    tick = {
        "tip": rng.uniform(-0.8, 0.8, size=3),
        "tool_axis": axis / np.linalg.norm(axis),
        "jac_pos": rng.normal(scale=0.4, size=(3, 7)),
        "jac_rot": rng.normal(size=(3, 7)),
        "goal": rng.uniform(-0.8, 0.8, size=3),
        "q_cmd": rng.uniform(Q_LOWER, Q_UPPER),
    }
    if near_limits:
        step = QDOT_MAX * dt
        tick["q_cmd"] = np.where(
            rng.random(7) < 0.5, Q_UPPER - rng.uniform(0, 1, 7) * step, Q_LOWER + rng.uniform(0, 1, 7) * step
        )
    return tick


def step_target(tick: dict[str, np.ndarray], gain: float, max_step_m: float) -> np.ndarray:
    """The tip step a tick asks for, written from the SPEC: ``g (t - p)``, shortened to ``max_step_m`` [m]."""
    target = gain * (tick["tip"] - tick["goal"])
    norm = np.linalg.norm(target)
    if norm > max_step_m:
        target *= max_step_m / norm
    return target
