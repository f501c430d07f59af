"""The outer-loop interface: a resolver maps the measured state and the reference to ``v_d``."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from redqp.costs.base import Cost
from redqp.errors import InputError
from redqp.numerics import finite_scalar
from redqp.resolvers.gains import positive_gain
from redqp.robots.model import KinematicState, RobotModel
from redqp.trajectories.base import TrajectorySample

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class OuterStep:
    """What one outer-loop step returns.

    Attributes:
        v: Desired joint velocity ``v_d`` [rad/s], shape (n,). Always finite.
        status: ``"ok"``, or a short word naming the fallback taken (e.g. ``"fallback"``).
        solve_time: Wall time spent computing ``v`` [s].
        slack: Norm of the task slack (QP with slack), 0 otherwise.
        failed: True when the primary method failed and a fallback produced ``v``.
    """

    v: FloatArray
    status: str = "ok"
    solve_time: float = 0.0
    slack: float = 0.0
    failed: bool = False


class Resolver(ABC):
    """An outer kinematic loop closed on the measured joints.

    Subclasses implement :meth:`resolve`; :attr:`method` is the name used in configs/results.
    """

    method: ClassVar[str]

    def __init__(self, robot: RobotModel) -> None:
        self.robot = robot

    @abstractmethod
    def resolve(self, state: KinematicState, ref: TrajectorySample, qd: FloatArray) -> OuterStep:
        """Desired joint velocity from the measured kinematic state, the reference and ``q̇``."""

    def _set_task_law(self, gain: ArrayLike, alpha: float, cost: Cost | None) -> None:
        """Validate and store the CLIK parameters every built-in resolver shares.

        ``K`` (m,) [1/s] strictly positive, ``α`` finite, and a cost whenever ``α ≠ 0``.
        """
        self.gain = positive_gain(gain, self.robot.m, "outer-loop gain K")
        self.alpha = finite_scalar(alpha, "alpha")
        if self.alpha != 0.0 and cost is None:
            raise InputError(f"alpha = {self.alpha} needs a secondary cost; give cost=... or alpha=0")
        self.cost = cost

    def secondary_velocity(self, q: FloatArray) -> FloatArray:
        """``q̇₀ = α ∇H(q)`` [rad/s] (n,), zero without a cost."""
        if self.cost is None or self.alpha == 0.0:
            return np.zeros(self.robot.n)
        return self.alpha * self.cost.gradient(self.robot, q)

    def reset(self) -> None:  # noqa: B027 - optional hook, nothing to reset by default
        """Forget any state kept between steps (warm starts, previous solutions)."""
