"""Building a secondary cost from its configuration name.

:data:`redqp.registry.COSTS` names every built-in cost once, with its parameters and what a
better value means; :data:`BUILDERS` holds, keyed by the same names, what builds each.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from redqp.costs.base import Cost, FloatArray
from redqp.costs.joint_limits import JointLimitDistance
from redqp.costs.manipulability import Manipulability, PlanarManipulability3
from redqp.costs.obstacle_distance import ObstacleDistance
from redqp.costs.potential_energy import PotentialEnergy
from redqp.errors import InputError
from redqp.registry import COSTS
from redqp.robots.model import RobotModel

#: Names accepted by :func:`cost_from_name`, in the paper's order (4), (5), (6), then the obstacle barrier.
COST_NAMES = tuple(COSTS)


def _joint_limits(**params: Any) -> Cost:
    return JointLimitDistance(params.get("lower"), params.get("upper"))


def _potential_energy(**params: Any) -> Cost:
    return PotentialEnergy()


def _manipulability(**params: Any) -> Cost:
    return PlanarManipulability3(params["link_lengths"]) if "link_lengths" in params else Manipulability()


def _obstacle_distance(**params: Any) -> Cost:
    return ObstacleDistance(**params)


#: What builds each cost of :data:`redqp.registry.COSTS` from its parameters (already checked
#: against the cost's ``params``).
BUILDERS: dict[str, Callable[..., Cost]] = {
    "joint_limits": _joint_limits,
    "potential_energy": _potential_energy,
    "manipulability": _manipulability,
    "obstacle_distance": _obstacle_distance,
}


def cost_from_name(name: str, robot: RobotModel | None = None, **params: Any) -> Cost:
    """Build a secondary cost from its config name and parameters.

    ============================ ==================== =============================================
    name                         parameters           cost
    ============================ ==================== =============================================
    ``joint_limits``             ``lower``, ``upper`` :class:`JointLimitDistance` (robot limits if
                                                      neither is given)
    ``potential_energy``         none                 :class:`PotentialEnergy`
    ``manipulability``           ``link_lengths``     :class:`Manipulability`, or the closed form
                                                      :class:`PlanarManipulability3` when the three
                                                      link lengths [m] are given
    ============================ ==================== =============================================

    Args:
        name: One of :data:`COST_NAMES`.
        robot: When given, the cost is evaluated once at the middle of the robot's joint ranges
            (0 for an unlimited joint), so that a robot the cost cannot serve (a pose task for the
            manipulability, joints without limits, a wrong number of joints) fails here rather
            than in the control loop.
        **params: The cost's parameters, as in the table.

    Raises:
        InputError: Unknown name or parameter, invalid parameter value, or a robot the cost
            cannot be evaluated on.
    """
    spec = COSTS.get(name)
    if spec is None:
        allowed = ", ".join(repr(n) for n in COST_NAMES)
        raise InputError(f"unknown cost {name!r}; allowed: {allowed}")
    unknown = sorted(set(params) - set(spec.params))
    if unknown:
        raise InputError(f"unknown parameter(s) {unknown} for cost {name!r}; allowed: {list(spec.params)}")
    cost = BUILDERS[name](**params)
    if robot is not None:
        check_cost(cost, robot)
    return cost


def check_cost(cost: Cost, robot: RobotModel) -> FloatArray:
    """``∇H`` evaluated once at the middle of the robot's joint ranges (0 for an unlimited joint).

    Raises:
        InputError: The cost cannot be evaluated on ``robot`` (its own message).
    """
    finite = np.isfinite(robot.lower) & np.isfinite(robot.upper)
    q_ref = np.clip(np.zeros(robot.n), robot.lower, robot.upper)
    q_ref[finite] = 0.5 * (robot.lower[finite] + robot.upper[finite])
    return cost.gradient(robot, q_ref)
