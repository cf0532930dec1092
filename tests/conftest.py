"""Shared fixtures: one loaded model, and the four scenarios run once per rate."""

from __future__ import annotations

import pytest

from iiwa_mj.arm.loader import load_model
from iiwa_mj.arm.model import ArmModel
from iiwa_mj.sim.scenarios import SCENARIOS
from iiwa_mj.sim.simulate import RunResult, simulate

SCENARIO_RATES_HZ = (200, 500, 1000)


@pytest.fixture(scope="session")
def arm() -> ArmModel:
    return load_model()


@pytest.fixture(scope="session")
def scenario_runs(arm: ArmModel) -> dict[tuple[str, int], RunResult]:
    """Every scenario at every rate of the issue, run once for the whole session."""
    return {(s.name, rate): simulate(s.config(rate_hz=rate), arm) for s in SCENARIOS for rate in SCENARIO_RATES_HZ}
