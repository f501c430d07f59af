"""The secondary costs of a batch: each simulation's own, evaluated together where they are alike."""

from __future__ import annotations

from collections.abc import Hashable, Sequence

import numpy as np
from numpy.typing import NDArray

from redqp.costs.base import Cost
from redqp.identity import freeze
from redqp.robots.model import RobotModel

FloatArray = NDArray[np.float64]


class BatchCosts:
    """``H`` and ``∇H`` of ``B`` simulations, one vectorised call per group of equal costs.

    Simulations whose costs have equal :meth:`~redqp.identity.Identified.identity` (the same kind
    and parameters; a cost without declared parameters, such as a plugin's, only itself) on robots
    with the same joint ranges form a group, evaluated by :meth:`~redqp.costs.base.Cost.values` and
    :meth:`~redqp.costs.base.Cost.gradients` of its first member on the rows of the group; a
    simulation without a cost has ``H = nan`` and ``∇H = 0``.

    Args:
        costs: Each simulation's cost (``None``: none).
        robots: Each simulation's controller model (the cost reads its ranges and kinematics).
    """

    def __init__(self, costs: Sequence[Cost | None], robots: Sequence[RobotModel]) -> None:
        self.nsim = len(costs)
        self.n = robots[0].n
        keys: dict[Hashable, int] = {}
        self.groups: list[tuple[Cost, RobotModel, NDArray[np.int_]]] = []
        members: list[list[int]] = []
        for i, (cost, robot) in enumerate(zip(costs, robots, strict=True)):
            if cost is None:
                continue
            key = (cost.identity(), freeze(robot.lower), freeze(robot.upper))
            if key not in keys:
                keys[key] = len(members)
                members.append([])
                self.groups.append((cost, robot, np.empty(0, dtype=int)))
            members[keys[key]].append(i)
        self.groups = [(c, r, np.array(idx)) for (c, r, _), idx in zip(self.groups, members, strict=True)]
        self.whole = len(self.groups) == 1 and len(members[0]) == self.nsim
        # a group of consecutive simulations is a slice of the rows (a view, not a copy)
        self._rows: list[slice | NDArray[np.int_]] = [
            slice(int(idx[0]), int(idx[-1]) + 1) if np.array_equal(idx, np.arange(idx[0], idx[-1] + 1)) else idx
            for _, _, idx in self.groups
        ]

    def values(self, q: FloatArray) -> FloatArray:
        """``H(q_i)`` (B,) at the rows of ``q`` (B, n)."""
        if self.whole:
            cost, robot, _ = self.groups[0]
            return cost.values(robot, q)
        out = np.full(self.nsim, np.nan)
        for (cost, robot, _), rows in zip(self.groups, self._rows, strict=True):
            out[rows] = cost.values(robot, q[rows])
        return out

    def gradients(self, q: FloatArray) -> FloatArray:
        """``∇H(q_i)`` (B, n) at the rows of ``q`` (B, n)."""
        if self.whole:
            cost, robot, _ = self.groups[0]
            return cost.gradients(robot, q)
        out = np.zeros((self.nsim, self.n))
        for (cost, robot, _), rows in zip(self.groups, self._rows, strict=True):
            out[rows] = cost.gradients(robot, q[rows])
        return out
