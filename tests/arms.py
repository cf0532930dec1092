"""The test arms: profiles of MJCF models written from published figures (models/arms/)."""

from __future__ import annotations

from pathlib import Path

ARMS_DIR = Path(__file__).resolve().parent.parent / "models" / "arms"

ARM_PROFILES: tuple[Path, ...] = tuple(
    ARMS_DIR / f"{name}.toml" for name in ("ur5e_like", "panda_like", "panda_gripper", "ur5e_behind_box")
)
"""A 6-DoF UR5e-like arm, a 7-DoF Panda-like arm, the Panda with a gripper actuator among the arm's, and the
UR5e behind a free box (its joints at qpos 7..12)."""
