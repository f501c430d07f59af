"""A secondary cost of your own, for ``custom_cost.yaml``: keep the elbow (joint 2) at an angle.

    H(q) = −½ (q₂ − θ)²        [rad²]
    ∇H(q) = (0, −(q₂ − θ), 0)  [rad]

with θ = ``elbow_deg`` in radians. H is largest (0) with joint 2 at θ; the null-space term
α (I − J†J) ∇H of eq. (10) climbs it for α > 0 while the tool tracks the circle.

A config names it as ``outer.cost: {python: "custom_cost:elbow_cost", params: {elbow_deg: 90}}``:
redqp imports this module from the config file's folder and calls ``elbow_cost(robot, **params)``
once when the run is built. The cost is a :class:`redqp.costs.CustomCost`, its value and its
gradient as two Python functions of ``q`` [rad]. Check your gradient against finite differences
first: redqp trusts it.
"""

from __future__ import annotations

import math

import numpy as np

from redqp.costs import CustomCost
from redqp.robots.model import RobotModel


def elbow_cost(robot: RobotModel, elbow_deg: float = 90.0, joint: int = 1) -> CustomCost:
    """``H(q) = −½ (q_joint − elbow_deg)²`` [rad²] and its gradient, for ``robot``'s ``n`` joints.

    Args:
        robot: The controller's robot model (its joint count ``robot.n``).
        elbow_deg: The angle the cost prefers [deg].
        joint: Index of the joint it acts on (0-based; 1 is the paper arm's joint 2).
    """
    target = math.radians(float(elbow_deg))
    n = robot.n

    def value(q: np.ndarray) -> float:
        return -0.5 * float(q[joint] - target) ** 2

    def gradient(q: np.ndarray) -> np.ndarray:
        g = np.zeros(n)
        g[joint] = -(q[joint] - target)
        return g

    return CustomCost(value, gradient, name="elbow_at_angle", unit="rad²")
