"""Secondary costs ``H(q)`` for gradient projection and the QP resolvers, and a factory by name."""

from redqp.costs.base import Cost
from redqp.costs.custom import CustomCost
from redqp.costs.factory import COST_NAMES, cost_from_name
from redqp.costs.joint_limits import JointLimitDistance
from redqp.costs.manipulability import Manipulability, PlanarManipulability3
from redqp.costs.potential_energy import PotentialEnergy

__all__ = [
    "COST_NAMES",
    "Cost",
    "CustomCost",
    "JointLimitDistance",
    "Manipulability",
    "PlanarManipulability3",
    "PotentialEnergy",
    "cost_from_name",
]
