"""redqp: redundancy resolution for robot manipulators, compared on a MuJoCo plant."""

from redqp.errors import (
    ConfigError,
    InputError,
    ModelError,
    RedqpError,
    ResultsError,
    SimulationError,
    SolverError,
)

__version__ = "0.1.0"

__all__ = [
    "ConfigError",
    "InputError",
    "ModelError",
    "RedqpError",
    "ResultsError",
    "SimulationError",
    "SolverError",
    "__version__",
]
