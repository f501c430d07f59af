"""Reference trajectories: circle, straight line (two time laws) and fixed point."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from redqp.errors import InputError
from redqp.numerics import finite_scalar
from redqp.trajectories.base import FloatArray, Trajectory, TrajectorySample

#: Time laws ``σ(τ)`` of a segment: constant speed, or the quintic with zero end velocity and acceleration.
TIME_LAWS = ("constant", "smooth")


def _check_time_law(law: str) -> None:
    if law not in TIME_LAWS:
        raise InputError(f"unknown time law {law!r}; allowed: {list(TIME_LAWS)}")


def time_law(law: str, tau: float) -> tuple[float, float]:
    """``σ(τ)`` and ``dσ/dτ`` for ``τ`` in [0, 1]: ``τ`` (``"constant"``) or ``10τ³ − 15τ⁴ + 6τ⁵`` (``"smooth"``)."""
    _check_time_law(law)
    if law == "constant":
        return tau, 1.0
    return 10 * tau**3 - 15 * tau**4 + 6 * tau**5, 30 * tau**2 - 60 * tau**3 + 30 * tau**4


def _vector(value: ArrayLike, what: str, size: int | None = None) -> FloatArray:
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{what} must be a vector of numbers, got {value!r}") from exc
    if size is not None and arr.shape != (size,):
        raise InputError(f"{what} must have {size} entries, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{what} must be finite, got {arr.tolist()}")
    return arr


def _positive(value: float, what: str) -> float:
    out = finite_scalar(value, what)
    if out <= 0:
        raise InputError(f"{what} must be finite and > 0, got {value}")
    return out


class FixedPoint(Trajectory):
    """A constant reference ``x_d(t) = x₀``, ``ẋ_d = 0`` (regulation)."""

    def __init__(self, point: ArrayLike, velocity_dim: int | None = None) -> None:
        self.point = _vector(point, "fixed point")
        self._vdim = self.point.size if velocity_dim is None else velocity_dim

    identity_fields = ("point", "_vdim")

    @property
    def dim(self) -> int:
        return self.point.size

    @property
    def velocity_dim(self) -> int:
        return self._vdim

    def sample(self, t: float) -> TrajectorySample:
        return TrajectorySample(t, self.point.copy(), np.zeros(self._vdim))


class Circle(Trajectory):
    r"""A circle traversed at constant angular rate.

    .. math::
        x_d(t) = c + r\,(\cos\theta(t)\,e_1 + \sin\theta(t)\,e_2), \quad
        \theta(t) = \theta_0 + 2\pi (t - t_0)/T

    with centre ``c`` [m], radius ``r`` [m], period ``T`` [s], start angle ``θ₀`` [rad] and start
    time ``t₀`` [s]; ``e₁, e₂`` span the circle's plane (default: the first two coordinates).
    Before ``t₀`` the reference rests at the start point.
    """

    def __init__(
        self,
        center: ArrayLike,
        radius: float,
        period: float,
        start_angle: float = 0.0,
        start_time: float = 0.0,
        axes: tuple[ArrayLike, ArrayLike] | None = None,
    ) -> None:
        self.center = _vector(center, "circle centre")
        self.radius = _positive(radius, "circle radius")
        self.period = _positive(period, "circle period")
        self.start_angle = finite_scalar(start_angle, "circle start angle")
        self.start_time = finite_scalar(start_time, "circle start time")
        d = self.center.size
        if axes is None:
            if d < 2:
                raise InputError("a circle needs at least 2 coordinates")
            e1, e2 = np.eye(d)[0], np.eye(d)[1]
        else:
            e1, e2 = _vector(axes[0], "circle axis 1", d), _vector(axes[1], "circle axis 2", d)
            if np.linalg.norm(e1) < 1e-9:
                raise InputError("circle axis 1 must not be zero")
            e1 = e1 / np.linalg.norm(e1)
            e2 = e2 - e1 * (e1 @ e2)
            if np.linalg.norm(e2) < 1e-9:
                raise InputError("circle axes must not be parallel")
            e2 = e2 / np.linalg.norm(e2)
        self.e1, self.e2 = e1, e2

    identity_fields = ("center", "radius", "period", "start_angle", "start_time", "e1", "e2")

    @property
    def dim(self) -> int:
        return self.center.size

    def sample(self, t: float) -> TrajectorySample:
        omega = 2.0 * np.pi / self.period
        tau = max(t - self.start_time, 0.0)
        theta = self.start_angle + omega * tau
        c, s = math.cos(theta), math.sin(theta)  # numpy's scalar cos/sin cost ~1 µs each
        x = self.center + self.radius * (c * self.e1 + s * self.e2)
        rate = omega if t >= self.start_time else 0.0
        xd = self.radius * rate * (-s * self.e1 + c * self.e2)
        return TrajectorySample(t, x, xd)


class Line(Trajectory):
    r"""A straight segment from ``a`` to ``b`` in ``duration`` seconds, then rest at ``b``.

    ``x_d(t) = a + σ(τ)(b − a)``, ``τ = (t − t₀)/D`` clipped to [0, 1], with the time law
    ``σ(τ) = τ`` (``"constant"``: constant speed ``‖b − a‖/D``, velocity steps at both ends) or
    ``σ(τ) = 10τ³ − 15τ⁴ + 6τ⁵`` (``"smooth"``: quintic, zero velocity and acceleration at both
    ends).
    """

    TIME_LAWS = TIME_LAWS

    def __init__(
        self,
        start: ArrayLike,
        end: ArrayLike,
        duration: float,
        start_time: float = 0.0,
        time_law: str = "constant",
    ) -> None:
        self.start = _vector(start, "line start")
        self.end = _vector(end, "line end", self.start.size)
        self.duration = _positive(duration, "line duration")
        self.start_time = finite_scalar(start_time, "line start time")
        _check_time_law(time_law)
        self.time_law = time_law

    identity_fields = ("start", "end", "duration", "start_time", "time_law")

    @property
    def dim(self) -> int:
        return self.start.size

    def sample(self, t: float) -> TrajectorySample:
        raw = (t - self.start_time) / self.duration
        tau = min(max(raw, 0.0), 1.0)
        sigma, dsigma = time_law(self.time_law, tau)
        moving = 0.0 <= raw < 1.0
        delta = self.end - self.start
        xd = delta * (dsigma / self.duration) if moving else np.zeros_like(delta)
        return TrajectorySample(t, self.start + sigma * delta, xd)
