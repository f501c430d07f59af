"""redqp: redundancy resolution for robot manipulators, compared on a MuJoCo plant.

The library's names are importable from here (``from redqp import run_config, build, QPResolver``);
all but the exceptions are imported on first use, so ``import redqp`` stays cheap (no MuJoCo, no
solver backends) until one is asked for.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

from redqp.errors import (
    ConfigError,
    InputError,
    ModelError,
    RedqpError,
    ResultsError,
    SimulationError,
    SolverError,
)
from redqp.version import __version__

if TYPE_CHECKING:
    from redqp.api import load_config, run_config, simulate
    from redqp.batched import simulate_batch
    from redqp.compose.build import RunSetup, build
    from redqp.config.comparison import load_plan
    from redqp.config.schema import RunConfig
    from redqp.controllers import ModelBasedVelocityController
    from redqp.costs import (
        Cost,
        CustomCost,
        JointLimitDistance,
        Manipulability,
        PlanarManipulability3,
        PotentialEnergy,
        cost_from_name,
    )
    from redqp.experiments import paper_run
    from redqp.resolvers.base import OuterStep, Resolver
    from redqp.resolvers.pseudoinverse import DampedPseudoinverseResolver, PseudoinverseResolver
    from redqp.resolvers.qp import (
        AccelerationLimit,
        CustomFormulation,
        Limit,
        PositionLimit,
        QPResolver,
        QPWeights,
        VelocityDamper,
        VelocityLimit,
    )
    from redqp.robots import PlanarPosition, Pose, Position3D, RobotModel
    from redqp.simulation import Plant, Trace
    from redqp.simulation.sensors import JointSensor
    from redqp.trajectories import Circle, FixedPoint, Line, Trajectory


#: Where each lazily imported name lives.
_LAZY = {
    "load_config": "redqp.api",
    "run_config": "redqp.api",
    "simulate": "redqp.api",
    "simulate_batch": "redqp.batched",
    "RunSetup": "redqp.compose.build",
    "build": "redqp.compose.build",
    "load_plan": "redqp.config.comparison",
    "RunConfig": "redqp.config.schema",
    "ModelBasedVelocityController": "redqp.controllers",
    "Cost": "redqp.costs",
    "CustomCost": "redqp.costs",
    "JointLimitDistance": "redqp.costs",
    "Manipulability": "redqp.costs",
    "PlanarManipulability3": "redqp.costs",
    "PotentialEnergy": "redqp.costs",
    "cost_from_name": "redqp.costs",
    "paper_run": "redqp.experiments",
    "OuterStep": "redqp.resolvers.base",
    "Resolver": "redqp.resolvers.base",
    "DampedPseudoinverseResolver": "redqp.resolvers.pseudoinverse",
    "PseudoinverseResolver": "redqp.resolvers.pseudoinverse",
    "AccelerationLimit": "redqp.resolvers.qp",
    "CustomFormulation": "redqp.resolvers.qp",
    "Limit": "redqp.resolvers.qp",
    "PositionLimit": "redqp.resolvers.qp",
    "QPResolver": "redqp.resolvers.qp",
    "QPWeights": "redqp.resolvers.qp",
    "VelocityDamper": "redqp.resolvers.qp",
    "VelocityLimit": "redqp.resolvers.qp",
    "PlanarPosition": "redqp.robots",
    "Pose": "redqp.robots",
    "Position3D": "redqp.robots",
    "RobotModel": "redqp.robots",
    "Plant": "redqp.simulation",
    "Trace": "redqp.simulation",
    "JointSensor": "redqp.simulation.sensors",
    "Circle": "redqp.trajectories",
    "FixedPoint": "redqp.trajectories",
    "Line": "redqp.trajectories",
    "Trajectory": "redqp.trajectories",
}

__all__ = [
    "AccelerationLimit",
    "Circle",
    "ConfigError",
    "Cost",
    "CustomCost",
    "CustomFormulation",
    "DampedPseudoinverseResolver",
    "FixedPoint",
    "InputError",
    "JointLimitDistance",
    "JointSensor",
    "Limit",
    "Line",
    "Manipulability",
    "ModelBasedVelocityController",
    "ModelError",
    "OuterStep",
    "PlanarManipulability3",
    "PlanarPosition",
    "Plant",
    "Pose",
    "Position3D",
    "PositionLimit",
    "PotentialEnergy",
    "PseudoinverseResolver",
    "QPResolver",
    "QPWeights",
    "RedqpError",
    "Resolver",
    "ResultsError",
    "RobotModel",
    "RunConfig",
    "RunSetup",
    "SimulationError",
    "SolverError",
    "Trace",
    "Trajectory",
    "VelocityDamper",
    "VelocityLimit",
    "__version__",
    "build",
    "cost_from_name",
    "load_config",
    "load_plan",
    "paper_run",
    "run_config",
    "simulate",
    "simulate_batch",
]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'redqp' has no attribute {name!r}")
    value = getattr(import_module(module), name)
    globals()[name] = value  # imported once
    return value


def __dir__() -> list[str]:
    return list(__all__)
