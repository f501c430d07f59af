"""Gravitational potential energy, the paper's secondary cost (5)."""

from __future__ import annotations

from redqp.costs.base import Cost, FloatArray
from redqp.robots.model import RobotModel


class PotentialEnergy(Cost):
    r"""The robot's gravitational potential energy and its gradient, the gravity torques.

    .. math::

        H(q) = U(q) = -\sum_j m_j\, \mathbf{g}^\top \mathbf{c}_j(q), \qquad \nabla H(q) = g(q),

    with ``m_j`` [kg] and ``c_j`` [m] the mass and world centre of mass of body ``j`` and ``𝐠``
    [m/s²] the model's gravity; ``U`` [J] is zero with every centre of mass at the world origin.
    The gradient is the gravity-torque vector ``g(q)`` [N m] of the dynamics (7), MuJoCo's bias
    force at zero velocity. ``α < 0`` lowers the arm, ``α > 0`` raises it.
    """

    name = "potential_energy"
    unit = "J"
    identity_fields = ()

    def value(self, robot: RobotModel, q: FloatArray) -> float:
        return robot.potential_energy(robot.check_q(q))

    def gradient(self, robot: RobotModel, q: FloatArray) -> FloatArray:
        return robot.gravity(robot.check_q(q))

    def values(self, robot: RobotModel, q: FloatArray) -> FloatArray:
        return robot.stacked.potential_energy(q)

    def gradients(self, robot: RobotModel, q: FloatArray) -> FloatArray:
        return robot.stacked.gravity(q)

    def __repr__(self) -> str:
        return "PotentialEnergy()"
