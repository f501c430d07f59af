"""The built-in secondary costs, each one object: its facts and what builds it by name.

A :class:`CostSpec` names a cost (``outer.cost``), its parameters, which values are better, its
unit, and the builder that makes it from its parameters; :data:`COSTS` holds them all, read by
the config schema, the reports (:func:`cost_direction`), ``redqp list`` and
:func:`cost_from_name`. Adding a cost is its :class:`~redqp.costs.base.Cost` file and one
:class:`CostSpec` line here.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from redqp.costs.base import Cost, FloatArray
from redqp.costs.joint_limits import JointLimitDistance
from redqp.costs.manipulability import Manipulability, PlanarManipulability3
from redqp.costs.obstacle_distance import ObstacleDistance
from redqp.costs.potential_energy import PotentialEnergy
from redqp.errors import InputError
from redqp.robots.model import RobotModel


@dataclass(frozen=True)
class CostSpec:
    """A secondary cost ``H(q)`` (``outer.cost``).

    Attributes:
        name: Its name in a config.
        params: The parameter names :func:`cost_from_name` accepts for it.
        better: Which values of ``H`` are better (``None``: neither; the sign of ``α`` chooses).
        unit: The unit of ``H``.
        meaning: What a better ``H`` means, e.g. ``farther from the joint limits``.
        description: One line for humans.
        build: What makes the cost from its parameters (already checked against :attr:`params`).
    """

    name: str
    params: tuple[str, ...]
    better: Literal["lower", "higher"] | None
    unit: str
    meaning: str
    description: str
    build: Callable[..., Cost]


def _joint_limits(**params: Any) -> Cost:
    return JointLimitDistance(params.get("lower"), params.get("upper"))


def _potential_energy(**params: Any) -> Cost:
    return PotentialEnergy()


def _manipulability(**params: Any) -> Cost:
    return PlanarManipulability3(params["link_lengths"]) if "link_lengths" in params else Manipulability()


def _obstacle_distance(**params: Any) -> Cost:
    return ObstacleDistance(**params)


#: Every built-in cost, in the paper's order (4), (5), (6), then the obstacle barrier.
COSTS: dict[str, CostSpec] = {
    spec.name: spec
    for spec in (
        # name, params, better, unit, meaning (of a better H), description, builder
        CostSpec("joint_limits", ("lower", "upper"), "lower", "1", "farther from the joint limits",
                 "distance from the joint limits (4)", _joint_limits),
        CostSpec("potential_energy", (), None, "J", "the sign of α chooses the direction",
                 "gravitational potential energy (5)", _potential_energy),
        CostSpec("manipulability", ("link_lengths",), "higher", "m^k", "farther from singularities",
                 "Yoshikawa's manipulability sqrt(det(J Jᵀ)) (6)", _manipulability),
        CostSpec("obstacle_distance", ("pairs", "influence"), "lower", "1",
                 "farther from the obstacles", "smooth barrier of the monitored pairs' distances", _obstacle_distance),
    )
}  # fmt: skip
#: Names accepted by :func:`cost_from_name`, in :data:`COSTS`' order.
COST_NAMES = tuple(COSTS)


def cost_direction(name: str | None) -> str:
    """Which way ``H`` is better, in words (``''`` for no or an unknown cost).

    ``joint_limits`` → ``lower is farther from the joint limits (better)``; a cost without a
    better direction → ``neither way is better: the sign of α chooses the direction``.
    """
    spec = COSTS.get(name or "")
    if spec is None:
        return ""
    if spec.better is None:
        return f"neither way is better: {spec.meaning}"
    return f"{spec.better} is {spec.meaning} (better)"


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
    cost = spec.build(**params)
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
