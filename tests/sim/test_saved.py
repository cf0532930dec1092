"""Reading a saved run back (iiwa_mj.sim.saved): the errors of a folder that does not make a run."""

from __future__ import annotations

from pathlib import Path

import pytest

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.errors import IiwaMjError
from iiwa_mj.sim.record import save_run
from iiwa_mj.sim.saved import load_run
from iiwa_mj.sim.scenarios import scenario
from iiwa_mj.sim.simulate import RunResult, simulate


@pytest.fixture(scope="module")
def short_run(arm: ArmModel) -> RunResult:
    """A-close for 0.3 s (150 ticks at 500 Hz)."""
    return simulate(scenario("A-close").config(max_time_s=0.3), arm)


def test_load_run_of_a_folder_without_a_run_says_how_to_make_one(tmp_path: Path) -> None:
    """A folder with no record.npz is refused, naming the file and the command that writes it."""
    with pytest.raises(IiwaMjError, match=r"record\.npz.*iiwa-mj run --out"):
        load_run(tmp_path)


def test_load_run_of_an_arm_whose_model_is_gone_says_so(short_run: RunResult, tmp_path: Path) -> None:
    """A saved run naming a model file that no longer exists is refused, naming the summary and the file."""
    config = short_run.config.to_dict()
    config["arm"] = dict(config["arm"], model=str(tmp_path / "gone.xml"), qdot_max=[1.0] * 7)  # type: ignore[call-overload]
    save_run(tmp_path, short_run.record, short_run.summary, config)
    with pytest.raises(IiwaMjError, match=r"summary\.json.*gone\.xml is not a file"):
        load_run(tmp_path)
