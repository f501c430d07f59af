"""Building a secondary cost from its configuration name."""

from __future__ import annotations

from typing import Any

import numpy as np

from redqp.costs.base import Cost, FloatArray
from redqp.errors import InputError
from redqp.registry import COSTS
from redqp.robots.model import RobotModel

#: Names accepted by :func:`cost_from_name`, in the paper's order (4), (5), (6).
COST_NAMES = tuple(COSTS)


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
    cost = spec.factory(**params)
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
