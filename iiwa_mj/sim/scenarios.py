"""The four scenarios of the report (Table 3, section 5)."""

from __future__ import annotations

import dataclasses

from iiwa_mj.sim.config import RunConfig

CLOSE_GOAL = (-0.5, 0.0, 0.1)
FAR_GOAL = (0.3, 0.5, 0.7)


@dataclasses.dataclass(frozen=True)
class Scenario:
    """A named run of the report.

    Attributes:
        name: 'A-close', 'A-far', 'B-close' or 'B-far'.
        goal: Tip goal [m].
        r: Axis weight (0 for Part A, 1 for Part B).
        description: One line for tables.
    """

    name: str
    goal: tuple[float, float, float]
    r: float
    description: str

    def config(self, **overrides: object) -> RunConfig:
        """The run config of this scenario, with overrides.

        The start and the tip are the arm's: for the built-in iiwa 14 the
        report's q0 and 0.1 m along the flange axis (``arm=`` drives another arm
        to the report's goals from its own start pose).
        """
        base: dict[str, object] = {"goal": self.goal, "r": self.r}
        base.update(overrides)
        return RunConfig(**base)  # type: ignore[arg-type]


SCENARIOS: tuple[Scenario, ...] = (
    Scenario("A-close", CLOSE_GOAL, 0.0, "position only, close goal"),
    Scenario("A-far", FAR_GOAL, 0.0, "position only, far goal"),
    Scenario("B-close", CLOSE_GOAL, 1.0, "position + tool axis, close goal"),
    Scenario("B-far", FAR_GOAL, 1.0, "position + tool axis, far goal"),
)


def scenario(name: str) -> Scenario:
    """The scenario called ``name``.

    Raises:
        KeyError: If there is none; the message lists the names.
    """
    for s in SCENARIOS:
        if s.name == name:
            return s
    raise KeyError(f"no scenario {name!r}; accepted: {[s.name for s in SCENARIOS]}")
