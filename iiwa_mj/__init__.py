"""iiwa_mj: a simulated KUKA LBR iiwa 14 driven to a goal by a per-tick OSQP increment."""

from iiwa_mj.errors import IiwaMjError, InvalidInputError, SimulationError, SolverError
from iiwa_mj.model import ArmModel, load_model
from iiwa_mj.simulation import RunConfig, RunResult, simulate

__version__ = "0.1.0"

__all__ = [
    "ArmModel",
    "IiwaMjError",
    "InvalidInputError",
    "RunConfig",
    "RunResult",
    "SimulationError",
    "SolverError",
    "__version__",
    "load_model",
    "simulate",
]
