"""The view tests' fixtures: short runs to a fixed and a moving goal, a renderer on each, media's renderer spied on."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.sim.config import RunConfig
from iiwa_mj.sim.record import RunRecord
from iiwa_mj.sim.scenarios import scenario
from iiwa_mj.sim.simulate import RunResult, simulate, start_on_trajectory
from iiwa_mj.sim.trajectory import TrajectorySpec
from iiwa_mj.view import media as media_module
from iiwa_mj.view.renderer import RunRenderer
from tests.view.helpers import HEIGHT, WIDTH, Spy


@pytest.fixture(scope="module")
def short_run(arm: ArmModel) -> RunResult:
    """A-close for 0.3 s (150 ticks at 500 Hz): the tip moves about 10 cm."""
    return simulate(scenario("A-close").config(max_time_s=0.3), arm)


@pytest.fixture(scope="module")
def short_record(short_run: RunResult) -> RunRecord:
    record = short_run.record
    assert record is not None
    return record


@pytest.fixture(scope="module")
def run_renderer(arm: ArmModel, short_record: RunRecord) -> Iterator[RunRenderer]:
    with RunRenderer(arm, short_record, width=WIDTH, height=HEIGHT) as renderer:
        yield renderer


@pytest.fixture(scope="module")
def moving_record(arm: ArmModel) -> RunRecord:
    """A goal moving 63 mm along a line in 0.4 s, tracked from the tip on it, then 0.2 s at rest: 300 ticks."""
    line = TrajectorySpec.from_waypoints([0.0, 0.4], [(0.5, -0.03, 0.5), (0.5, 0.03, 0.52)])
    config = start_on_trajectory(RunConfig(trajectory=line, max_time_s=0.2), arm)
    record = simulate(config, arm).record
    assert record is not None
    return record


@pytest.fixture(scope="module")
def moving_renderer(arm: ArmModel, moving_record: RunRecord) -> Iterator[RunRenderer]:
    with RunRenderer(arm, moving_record, width=WIDTH, height=HEIGHT) as renderer:
        yield renderer


@pytest.fixture
def spy(monkeypatch: pytest.MonkeyPatch) -> type[Spy]:
    """media's RunRenderer replaced by :class:`Spy`, its list of renderers made emptied."""
    monkeypatch.setattr(media_module, "RunRenderer", Spy)
    monkeypatch.setattr(Spy, "made", [])
    return Spy
