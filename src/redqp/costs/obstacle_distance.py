r"""Proximity to obstacles, a secondary cost for gradient projection (eq. (10)): avoidance in the null space only."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from redqp.collision.robot_pairs import DEFAULT_PAIRS, RobotPairs
from redqp.costs.base import Cost, FloatArray
from redqp.errors import InputError
from redqp.robots.model import RobotModel


class ObstacleDistance(Cost):
    r"""A smooth barrier of each monitored pair's signed distance, summed over the pairs.

    .. math::
        H(q) = \sum_k b\big(d_k(q)\big), \qquad
        b(d) = \begin{cases} (1 - d/d_i)^3 & d < d_i \\ 0 & d \ge d_i \end{cases}

        \nabla H(q) = \sum_{k:\ d_k < d_i} b'(d_k)\, \frac{\partial d_k}{\partial q}, \qquad
        b'(d) = -\frac{3}{d_i}\,(1 - d/d_i)^2 ,

    with ``d_k`` the signed distance [m] of pair ``k`` (negative: penetration) and
    ``∂d_k/∂q = n̂ᵀ (J₂ − J₁)`` [m/rad] its exact gradient
    (:class:`~redqp.collision.distance.PairDistances`), ``d_i`` the influence distance [m].
    ``H`` is dimensionless: 0 with every pair beyond ``d_i``, 1 per pair in contact, growing with
    penetration; ``b`` is C² at ``d_i`` (``b = b' = b'' = 0`` there), so ``∇H`` [1/rad] is
    continuous and so is the command. Lower is farther from the obstacles: minimise it with
    ``α < 0``, as the joint-limit cost (4). Gradient projection adds ``α (I − J†J) ∇H``: it moves
    away from obstacles only through the self-motion, never at the task's expense, and
    guarantees nothing (the QP limit ``collision`` does).

    Args:
        pairs: Pair groups ``[[A, B], ...]`` (:func:`~redqp.collision.pairs.resolve_pairs`),
            default every robot geom against every obstacle.
        influence: ``d_i`` [m], > 0.
    """

    name = "obstacle_distance"
    unit = "1"

    def __init__(self, pairs: Sequence[Sequence[Any]] = DEFAULT_PAIRS, influence: float = 0.10) -> None:
        self.pairs = [list(pair) for pair in pairs]
        try:
            self.influence = float(influence)
        except (TypeError, ValueError) as exc:
            raise InputError(f"obstacle_distance: influence must be a number [m], got {influence!r}") from exc
        if not (np.isfinite(self.influence) and self.influence > 0.0):
            raise InputError(f"obstacle_distance: influence must be finite and > 0 [m], got {self.influence}")
        self._monitor: RobotPairs | None = None

    def _pairs(self, robot: RobotModel) -> RobotPairs:
        monitor = self._monitor
        if monitor is None or monitor.robot is not robot:
            monitor = self._monitor = RobotPairs(robot, self.pairs, self.influence, "obstacle_distance: pairs")
        return monitor

    def value(self, robot: RobotModel, q: FloatArray) -> float:
        d = self._pairs(robot).at(robot.check_q(q), jacobian=False).distance
        r = np.maximum(1.0 - d / self.influence, 0.0)
        return float(np.sum(r * r * r))

    def gradient(self, robot: RobotModel, q: FloatArray) -> FloatArray:
        distances = self._pairs(robot).at(robot.check_q(q))
        r = np.maximum(1.0 - distances.distance / self.influence, 0.0)
        return (-3.0 / self.influence) * (r * r) @ distances.jacobian

    def __repr__(self) -> str:
        return f"ObstacleDistance(pairs={self.pairs}, influence={self.influence})"
