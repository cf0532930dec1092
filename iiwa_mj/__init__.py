"""iiwa_mj: a simulated arm (the iiwa 14 built in, or any MuJoCo arm) driven to a goal by a per-tick OSQP increment."""

from iiwa_mj._version import __version__
from iiwa_mj.arm.loader import load_arm, load_model
from iiwa_mj.arm.model import ArmModel
from iiwa_mj.arm.profile import load_profile
from iiwa_mj.arm.spec import ArmSpec
from iiwa_mj.errors import IiwaMjError, InvalidInputError, SimulationError, SolverError
from iiwa_mj.sim.config import RunConfig
from iiwa_mj.sim.simulate import RunResult, simulate

__all__ = [
    "ArmModel",
    "ArmSpec",
    "IiwaMjError",
    "InvalidInputError",
    "RunConfig",
    "RunResult",
    "SimulationError",
    "SolverError",
    "__version__",
    "load_arm",
    "load_model",
    "load_profile",
    "simulate",
]
