"""Building a secondary cost from its configuration name."""

from __future__ import annotations

from typing import Any

import numpy as np

from redqp.costs.base import Cost
from redqp.costs.joint_limits import JointLimitDistance
from redqp.costs.manipulability import Manipulability, PlanarManipulability3
from redqp.costs.potential_energy import PotentialEnergy
from redqp.errors import InputError
from redqp.robots.model import RobotModel

#: Names accepted by :func:`cost_from_name`, in the paper's order (4), (5), (6).
COST_NAMES = ("joint_limits", "potential_energy", "manipulability")

_PARAMS: dict[str, tuple[str, ...]] = {
    "joint_limits": ("lower", "upper"),
    "potential_energy": (),
    "manipulability": ("link_lengths",),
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
    if name not in _PARAMS:
        allowed = ", ".join(repr(n) for n in COST_NAMES)
        raise InputError(f"unknown cost {name!r}; allowed: {allowed}")
    unknown = sorted(set(params) - set(_PARAMS[name]))
    if unknown:
        raise InputError(f"unknown parameter(s) {unknown} for cost {name!r}; allowed: {list(_PARAMS[name])}")
    cost: Cost
    if name == "joint_limits":
        cost = JointLimitDistance(params.get("lower"), params.get("upper"))
    elif name == "potential_energy":
        cost = PotentialEnergy()
    elif "link_lengths" in params:
        cost = PlanarManipulability3(params["link_lengths"])
    else:
        cost = Manipulability()
    if robot is not None:
        finite = np.isfinite(robot.lower) & np.isfinite(robot.upper)
        q_ref = np.clip(np.zeros(robot.n), robot.lower, robot.upper)
        q_ref[finite] = 0.5 * (robot.lower[finite] + robot.upper[finite])
        cost.gradient(robot, q_ref)
    return cost
