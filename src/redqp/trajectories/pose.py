r"""Pose references: a position path with an orientation profile, for the :class:`~redqp.robots.Pose` task.

A pose reference has coordinates ``x_d = (p_d, q_d)`` (7,): position [m] and unit quaternion
``(w, x, y, z)`` of the tool frame in the world, and velocity ``ẋ_d = (ṗ_d, ω_d)`` (6,): linear
velocity [m/s] and world-frame angular velocity [rad/s]. This velocity pairs with the pose task's
error (the world-frame rotation vector of ``R_d Rᵀ``) and its Jacobian ``[Jp; Jr]``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import mujoco
import numpy as np
from numpy.typing import ArrayLike

from redqp.errors import InputError
from redqp.identity import Identified
from redqp.numerics import finite_scalar
from redqp.trajectories.base import FloatArray, Trajectory, TrajectorySample
from redqp.trajectories.curves import time_law


def unit_quaternion(value: ArrayLike, what: str) -> FloatArray:
    """``value`` as a unit quaternion ``(w, x, y, z)`` (normalised), or raise :class:`InputError`."""
    quat = np.asarray(value, dtype=float).reshape(-1)
    norm = float(np.linalg.norm(quat)) if quat.shape == (4,) and np.all(np.isfinite(quat)) else 0.0
    if norm < 1e-9:
        raise InputError(
            f"{what} must be a quaternion (w, x, y, z) of 4 finite numbers, not all zero, got {quat.tolist()}"
        )
    return quat / norm


class Orientation(Identified, ABC):
    """An orientation reference ``q_d(t)`` with its world angular velocity ``ω_d(t)``."""

    @abstractmethod
    def sample(self, t: float) -> tuple[FloatArray, FloatArray]:
        """Unit quaternion (4,) and world angular velocity [rad/s] (3,) at tracking time ``t`` [s]."""


class ConstantOrientation(Orientation):
    """A fixed orientation ``q_d(t) = q₀``, ``ω_d = 0``."""

    def __init__(self, quat: ArrayLike) -> None:
        self.quat = unit_quaternion(quat, "constant orientation")

    identity_fields = ("quat",)

    def sample(self, t: float) -> tuple[FloatArray, FloatArray]:
        return self.quat.copy(), np.zeros(3)


class SlerpOrientation(Orientation):
    r"""Spherical linear interpolation from ``q_a`` to ``q_b`` in ``duration`` seconds, then rest.

    .. math::
        q_d(t) = q_a \otimes \exp\!\big(\tfrac12 \sigma(\tau)\,\theta u\big), \qquad
        \omega_d(t) = \frac{\dot\sigma(\tau)}{D}\, R_a\,\theta u,

    with ``θu`` the rotation vector of ``q_a⁻¹ q_b`` in ``q_a``'s frame (the shorter way round),
    ``τ = (t − t₀)/D`` clipped to [0, 1] and the time law ``σ`` of
    :class:`~redqp.trajectories.curves.Line`. The axis ``R_a u`` is fixed in the world, so
    ``ω_d`` keeps its direction.
    """

    def __init__(
        self, start: ArrayLike, end: ArrayLike, duration: float, start_time: float = 0.0, law: str = "smooth"
    ) -> None:
        self.start = unit_quaternion(start, "slerp start orientation")
        self.end = unit_quaternion(end, "slerp end orientation")
        self.duration = finite_scalar(duration, "slerp duration")
        if self.duration <= 0:
            raise InputError(f"slerp duration must be finite and > 0, got {duration}")
        self.start_time = finite_scalar(start_time, "slerp start time")
        time_law(law, 0.0)  # raises InputError for an unknown law
        self.law = law
        local = np.empty(3)
        mujoco.mju_subQuat(local, self.end, self.start)  # rotation vector of q_a⁻¹ q_b, q_a's frame
        self._local = local
        world = np.empty(3)
        mujoco.mju_rotVecQuat(world, local, self.start)
        self._world = world

    identity_fields = ("start", "end", "duration", "start_time", "law")

    def sample(self, t: float) -> tuple[FloatArray, FloatArray]:
        raw = (t - self.start_time) / self.duration
        sigma, dsigma = time_law(self.law, min(max(raw, 0.0), 1.0))
        quat = self.start.copy()
        mujoco.mju_quatIntegrate(quat, self._local, sigma)
        rate = dsigma / self.duration if 0.0 <= raw < 1.0 else 0.0
        return quat, self._world * rate


class PoseTrajectory(Trajectory):
    """A 3-D position path and an orientation profile, sampled at the same time.

    Args:
        position: Reference for the position [m] (dimension 3).
        orientation: Reference for the orientation.
    """

    def __init__(self, position: Trajectory, orientation: Orientation) -> None:
        if position.dim != 3:
            raise InputError(f"a pose reference needs a 3-D position path, got {position.dim} coordinates")
        self.position = position
        self.orientation = orientation
        self.start_time = position.start_time

    identity_fields = ("position", "orientation")

    @property
    def dim(self) -> int:
        return 7

    @property
    def velocity_dim(self) -> int:
        return 6

    def sample(self, t: float) -> TrajectorySample:
        ref = self.position.sample(t)
        quat, omega = self.orientation.sample(t)
        return TrajectorySample(t, np.concatenate([ref.x_d, quat]), np.concatenate([ref.xd_dot, omega]))
