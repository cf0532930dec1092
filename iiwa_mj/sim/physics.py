"""The physics around the loop: its rate, the holding command at the start, and MuJoCo's warnings turned into errors."""

from __future__ import annotations

import contextlib
import logging
import math
from collections.abc import Iterator

import mujoco
import numpy as np

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.errors import InvalidInputError, SimulationError

logger = logging.getLogger(__name__)

_any = np.logical_or.reduce  # what ndarray.any calls, without its Python layer (once a tick)

PHYSICS_RATE_HZ = 1000
"""Physics rate for control rates up to 1 kHz [Hz]; faster control steps physics at its own rate."""


def physics_rate_for(rate_hz: int) -> int:
    """The physics rate [Hz] used under control at ``rate_hz``."""
    return max(PHYSICS_RATE_HZ, rate_hz)


def holding_command(arm: ArmModel, data: mujoco.MjData, q: np.ndarray) -> np.ndarray:
    """The servo command that holds the arm at rest at ``q`` under gravity.

    The arm is at rest at ``q0`` when a run starts, as a real arm holding its
    pose is: its position servos then command ``q + tau_g / kp``, ahead of the
    pose by the static sag. Sets ``data``'s arm joints to ``q`` at rest (every
    joint of the model at rest).

    Args:
        arm: The loaded model.
        data: Data to compute the gravity torques in.
        q: The pose [rad], (n,).

    Returns:
        The command [rad], (n,), clipped to the joint limits: one entry per
        arm actuator (``arm.ctrl_adr``).
    """
    data.qpos[arm.qpos_adr] = q
    data.qvel[:] = 0.0
    mujoco.mj_forward(arm.model, data)
    gravity = data.qfrc_bias[arm.dof_adr]  # at rest: gravity only
    return np.clip(q + gravity / arm.kp, arm.q_lower, arm.q_upper)


_RESETTING_WARNINGS = frozenset(
    {mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQACC}
)
"""The warnings after which MuJoCo resets the state to the model's defaults (unless auto-reset is disabled)."""

MAX_WARNING_TEXTS = 16
"""MuJoCo warning texts kept per run (the first ones: the cause)."""


@contextlib.contextmanager
def capture_mujoco_warnings() -> Iterator[list[str]]:
    """Routes MuJoCo's warning texts into a list (and the log) instead of its own print to stderr.

    MuJoCo's handler is process-wide: the previous one is put back on exit.

    Yields:
        The list the texts are appended to (at most ``MAX_WARNING_TEXTS``).
    """
    texts: list[str] = []

    def handler(text: str) -> None:
        if len(texts) < MAX_WARNING_TEXTS:
            texts.append(text.strip())
        logger.debug("MuJoCo: %s", text.strip())

    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(handler)
    try:
        yield texts
    finally:
        mujoco.set_mju_user_warning(previous)


class PhysicsWatch:
    """Turns a MuJoCo warning or a non-finite tip into :class:`SimulationError`, checked once a tick.

    MuJoCo answers a NaN, infinite or huge position, speed or acceleration
    (``mjWARN_BADQPOS``, ``mjWARN_BADQVEL``, ``mjWARN_BADQACC``: "the simulation
    is unstable") by resetting the whole state to the model's defaults and
    carrying on, silently to a caller that only reads the state. It does count
    each warning in ``data.warning``, reset or not; this watch reads those
    counters (a live view: one ``any()`` a tick) so that no warning, and no
    reset, goes unnoticed. Every MuJoCo warning voids a run here (bad control,
    full constraint or contact buffers, singular inertia as well).

    Args:
        data: The run's data.
        dt: Control period [s], to say when it happened.
        texts: MuJoCo's warning texts, from :func:`capture_mujoco_warnings`.
    """

    def __init__(self, data: mujoco.MjData, dt: float, texts: list[str] | None = None) -> None:
        self._data = data
        self._counts = data.warning.number  # a live view of MuJoCo's counters, (mjNWARNING,)
        self._dt = dt
        self._texts = texts if texts is not None else []

    def check(self, error_m: float, tick: int) -> None:
        """Raises if MuJoCo has warned or the tip error is not finite.

        Args:
            error_m: This tick's tip error [m] (NaN when the state is).
            tick: The tick index, to say when it happened.

        Raises:
            SimulationError: Naming the warning (or the non-finite state) and the time.
            InvalidInputError: If the error is not finite while the state is:
                then the goal is not a point the arm can mean (field 'goal'),
                and the physics is not to blame.
        """
        if _any(self._counts) or not math.isfinite(error_m):
            self._fail(error_m, tick)

    def _fail(self, error_m: float, tick: int) -> None:
        t = tick * self._dt
        warned = [mujoco.mjtWarning(int(i)) for i in np.flatnonzero(self._counts)]
        data = self._data
        if not warned and np.isfinite(data.qpos).all() and np.isfinite(data.qvel).all():
            raise InvalidInputError(
                "goal",
                f"the tip's distance to the goal is {error_m} at t = {t:.4f} s while the arm's state is finite; "
                "accepted: a goal the arm can mean (within ten times its reach, for a run's goal)",
            )
        if not warned:
            raise SimulationError(
                f"non-finite state at t = {t:.4f} s (tip error {error_m}): the physics diverged; the run is void"
            )
        names = ", ".join(w.name for w in warned)
        reset = " and MuJoCo reset the state" if any(w in _RESETTING_WARNINGS for w in warned) else ""
        said = f" ('{self._texts[0]}')" if self._texts else ""
        raise SimulationError(
            f"MuJoCo warning {names}{said} by t = {t:.4f} s: the physics diverged{reset}; the run is void "
            "(a smaller force, or a smaller physics step, may keep it stable)"
        )
