"""The secondary-cost interface used by gradient projection and the QP resolvers."""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np
from numpy.typing import NDArray

from redqp.identity import Identified
from redqp.robots.model import RobotModel
from redqp.robots.taskspace import TaskSpace

FloatArray = NDArray[np.float64]


class Cost(Identified, ABC):
    """A scalar secondary objective ``H(q)`` and its exact gradient ``∇H(q)`` (n,).

    The sign convention is the paper's: the resolvers add ``α ∇H``, so ``α > 0`` increases
    ``H`` and ``α < 0`` decreases it. Costs never change the robot's state beyond its own
    scratch ``MjData``.

    The batched engine evaluates costs of equal :meth:`~redqp.identity.Identified.identity` in
    one call: a cost class with parameters declares them in ``identity_fields``; one that does not
    is evaluated on its own rows (object identity).
    """

    name: str
    #: Unit of the value, for reports (e.g. ``"J"``, ``"m²"``, ``"1"``).
    unit: str = "1"

    def unit_for(self, task: TaskSpace) -> str:
        """The unit of ``H`` on the task space ``task``: :attr:`unit`, for costs whose unit does not depend on it."""
        return self.unit

    @abstractmethod
    def value(self, robot: RobotModel, q: FloatArray) -> float:
        """``H(q)``."""

    @abstractmethod
    def gradient(self, robot: RobotModel, q: FloatArray) -> FloatArray:
        """``∇H(q)``, shape (n,)."""

    def values(self, robot: RobotModel, q: FloatArray) -> FloatArray:
        """``H`` at each row of ``q`` (k, n): (k,). Costs with a vectorised form override it."""
        return np.array([self.value(robot, row) for row in q])

    def gradients(self, robot: RobotModel, q: FloatArray) -> FloatArray:
        """``∇H`` at each row of ``q`` (k, n): (k, n). Costs with a vectorised form override it."""
        return np.stack([self.gradient(robot, row) for row in q])
