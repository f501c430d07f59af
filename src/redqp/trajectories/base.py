"""The reference-trajectory interface: ``x_d(t)`` and ``ẋ_d(t)``."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from redqp.identity import Identified

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class TrajectorySample:
    """The reference at one instant.

    Attributes:
        t: Time [s].
        x_d: Desired task coordinates (coord_dim,).
        xd_dot: Desired task velocity (m,) [m/s, rad/s].
    """

    t: float
    x_d: FloatArray
    xd_dot: FloatArray


class Trajectory(Identified, ABC):
    """A reference for the task coordinates, defined for all ``t``.

    ``x_d`` has the task's coordinates (``dim``, e.g. 7 for a pose: position and quaternion) and
    ``ẋ_d`` the task's rows (``velocity_dim``, 6 for a pose: linear and angular velocity).

    Before ``start_time`` the reference holds its initial value with zero velocity.

    The batched engine samples references of equal :meth:`~redqp.identity.Identified.identity`
    once per period (a trajectory class declares its parameters in ``identity_fields``; one that
    does not is sampled for its own runs).
    """

    start_time: float = 0.0

    @abstractmethod
    def sample(self, t: float) -> TrajectorySample:
        """Reference position and velocity at time ``t`` [s]."""

    @property
    @abstractmethod
    def dim(self) -> int:
        """Length of ``x_d`` (the task's ``coord_dim``)."""

    @property
    def velocity_dim(self) -> int:
        """Length of ``ẋ_d`` (the task's ``m``): ``dim`` where the coordinates are a vector space."""
        return self.dim
