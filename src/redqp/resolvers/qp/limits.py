r"""Joint limits as constraints on the commanded joint velocity ``v`` [rad/s].

Every limit maps the measured state ``(q, q̇)`` and the control period ``dt`` [s] to
:class:`Bounds`: a box ``lb ≤ v ≤ ub`` (n,) and optional rows ``G v ≤ h``. Any formulation of
:mod:`redqp.resolvers.qp.formulations` accepts the result, so limits and formulations combine
freely. A :class:`~.limit_set.LimitSet` intersects several limits into one :class:`Bounds`.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from redqp.errors import InputError
from redqp.identity import Identified
from redqp.robots.model import RobotModel

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Bounds:
    """Velocity constraints ``lb ≤ v ≤ ub`` and ``G v ≤ h``.

    Attributes:
        lb: Lower velocity bounds [rad/s], shape (n,); ``-inf`` where unbounded.
        ub: Upper velocity bounds [rad/s], shape (n,); ``+inf`` where unbounded.
        G: Inequality rows, shape (k, n), or ``None``.
        h: Right-hand side of the rows, shape (k,), or ``None``.
    """

    lb: FloatArray
    ub: FloatArray
    G: FloatArray | None = None
    h: FloatArray | None = None

    @classmethod
    def unbounded(cls, n: int) -> Bounds:
        """No constraint at all on ``n`` joint velocities."""
        return cls(np.full(n, -np.inf), np.full(n, np.inf))

    @property
    def n(self) -> int:
        """Number of joint velocities bounded."""
        return int(self.lb.shape[0])

    @property
    def has_box(self) -> bool:
        """True when at least one box bound is finite (:meth:`box_in`)."""
        return self.box_in(None)

    def box_in(self, scratch: NDArray[np.bool_] | None) -> bool:
        """:attr:`has_box`, with ``scratch`` (a bool array of shape (n,), or ``None``) as work space."""
        return bool(np.isfinite(self.lb, out=scratch).any() or np.isfinite(self.ub, out=scratch).any())

    @property
    def has_rows(self) -> bool:
        """True when there is at least one inequality row."""
        return self.G is not None and self.G.shape[0] > 0


def positive_scalar(value: float, what: str, allow_zero: bool = False) -> float:
    """``value`` as a finite float ``> 0`` (``≥ 0`` with ``allow_zero``), or InputError naming ``what``."""
    try:
        out = float(value)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{what} must be a number, got {value!r}") from exc
    if not np.isfinite(out) or out < 0.0 or (out == 0.0 and not allow_zero):
        bound = "≥ 0" if allow_zero else "> 0"
        raise InputError(f"{what} must be finite and {bound}, got {out}")
    return out


def _positive_vector(value: ArrayLike, what: str) -> FloatArray:
    arr = np.array(value, dtype=float)
    if arr.ndim > 1:
        raise InputError(f"{what} must be a scalar or a vector, got shape {arr.shape}")
    if arr.size == 0 or not np.all(np.isfinite(arr)) or np.any(arr <= 0.0):
        raise InputError(f"{what} must be finite and > 0, got {arr.tolist()}")
    arr.setflags(write=False)
    return arr


def _broadcast(arr: FloatArray, n: int, what: str) -> FloatArray:
    if arr.ndim == 0:
        return np.full(n, float(arr))
    if arr.shape != (n,):
        raise InputError(f"{what} has {arr.shape[0]} entries but the robot has {n} joints")
    return arr


def _fmt(arr: FloatArray) -> str:
    return str(float(arr)) if arr.ndim == 0 else str(arr.tolist())


class Limit(Identified, ABC):
    """A constraint on the joint velocity command, evaluated at each control step.

    Attributes:
        never_empty: True when :meth:`evaluate` provably returns ``lb ≤ ub`` wherever neither is
            NaN (a :class:`LimitSet` then skips its empty-interval repair for this limit).

    Runs share one stacked QP only when their limits have equal
    :meth:`~redqp.identity.Identified.identity` (a limit class with parameters declares them in
    ``identity_fields``).
    """

    never_empty: ClassVar[bool] = False
    #: True when :meth:`box_stack` evaluates the box of many states at once (the built-in limits).
    stackable: ClassVar[bool] = False
    #: True when the box is always unbounded (``−∞ ≤ v ≤ +∞``) and the limit constrains ``v``
    #: through its rows ``G v ≤ h`` alone: a stacked QP evaluates those rows itself
    #: (:class:`~redqp.batched.collision.BatchCollisionRows`), and
    #: :meth:`~.limit_set.LimitSet.evaluate_stack` leaves the limit out of the box.
    rows_only: ClassVar[bool] = False

    @abstractmethod
    def evaluate(self, robot: RobotModel, q: FloatArray, qd: FloatArray, dt: float) -> Bounds:
        """Bounds on ``v`` at the measured ``q`` [rad], ``q̇`` [rad/s], for control period ``dt`` [s]."""

    def bind(self, robot: RobotModel) -> None:
        """Check the limit against the robot it will constrain, once, before the first step.

        A resolver calls it when it is built, so that a limit that cannot serve ``robot`` (e.g. a
        collision pair naming a body the model does not have) fails then rather than in the loop.
        The joint limits need nothing.

        Raises:
            InputError: The limit cannot constrain ``robot``.
        """

    def box_stack(
        self, lower: FloatArray, upper: FloatArray, q: FloatArray, qd: FloatArray, dt: float, lb: FloatArray,
        ub: FloatArray,
    ) -> None:  # fmt: skip
        """The box of :meth:`evaluate` for states stacked along leading axes, written into ``lb``, ``ub``.

        ``lower``, ``upper`` are the joint ranges [rad] and ``q``, ``q̇`` the states, all of the
        shape of ``lb`` (…, n): each row is evaluated as :meth:`evaluate` would with a robot of
        that row's ranges, by the same element-wise arithmetic. Only limits that are
        :attr:`stackable` (without rows ``G v ≤ h``) have it.

        Raises:
            InputError: The limit is not stackable.
        """
        raise InputError(f"{self!r} cannot evaluate stacked states (only the built-in limits can)")

    def box_into(
        self, robot: RobotModel, q: FloatArray, qd: FloatArray, dt: float, lb: FloatArray, ub: FloatArray
    ) -> tuple[FloatArray, FloatArray] | None:
        """:meth:`evaluate` with its box written into ``lb``, ``ub`` (n,); returns its rows ``(G, h)`` or ``None``.

        Limits that compute their box in place override it (and derive :meth:`evaluate` from it).

        Raises:
            InputError: The limit's bounds do not have shape (n,), or its rows are inconsistent.
        """
        part = self.evaluate(robot, q, qd, dt)
        n = lb.shape[0]
        if np.shape(part.lb) != (n,) or np.shape(part.ub) != (n,):
            raise InputError(
                f"{self!r} returned bounds of shapes {np.shape(part.lb)}, {np.shape(part.ub)}; expected ({n},)"
            )
        lb[:] = part.lb
        ub[:] = part.ub
        if part.G is None:
            return None
        G, h = part.G, part.h  # noqa: N806 - the QP's conventional name
        if h is None or G.ndim != 2 or G.shape[1] != n or np.shape(h) != (G.shape[0],):
            raise InputError(f"{self!r} returned inconsistent rows G, h")
        return G, h


class ElementwiseLimit(Limit):
    """A limit whose box is element-wise in the ranges and the state: :meth:`box_stack` defines it.

    :meth:`evaluate` is :meth:`box_stack` with the robot's ranges, so one expression serves a run
    and a stack of runs (the built-in limits).
    """

    stackable = True

    def evaluate(self, robot: RobotModel, q: FloatArray, qd: FloatArray, dt: float) -> Bounds:
        lb, ub = np.empty(robot.n), np.empty(robot.n)
        self.box_stack(robot.lower, robot.upper, q, qd, dt, lb, ub)
        return Bounds(lb, ub)

    @abstractmethod
    def box_stack(
        self, lower: FloatArray, upper: FloatArray, q: FloatArray, qd: FloatArray, dt: float, lb: FloatArray,
        ub: FloatArray,
    ) -> None:  # fmt: skip
        """As :meth:`Limit.box_stack` (every element-wise limit has it)."""


class PositionLimit(ElementwiseLimit):
    r"""Joint position limits ``q_min ≤ q ≤ q_max`` (the MJCF ranges) as a velocity box.

    .. math::
        \frac{\gamma}{T}\,(q_{min} - q) \;\le\; v \;\le\; \frac{\gamma}{T}\,(q_{max} - q)

    so that one explicit Euler step ``q + v T`` covers at most the fraction ``γ`` of the distance
    to either limit: from inside the range it never leaves it, from outside it returns toward it.
    Joints without a range are unbounded.

    Args:
        gain: ``γ`` in (0, 1] (dimensionless).
        horizon: ``T`` [s]; ``None`` uses the control period ``dt``.
    """

    def __init__(self, gain: float = 0.95, horizon: float | None = None) -> None:
        self.gain = positive_scalar(gain, "PositionLimit gain")
        if self.gain > 1.0:
            raise InputError(f"PositionLimit gain must be in (0, 1], got {self.gain}")
        self.horizon = None if horizon is None else positive_scalar(horizon, "PositionLimit horizon")
        self._ranged: tuple[RobotModel, bool] | None = None

    identity_fields = ("gain", "horizon")

    #: ``q_min ≤ q_max`` and rounding is monotonic, so ``fl(r fl(q_min − q)) ≤ fl(r fl(q_max − q))``.
    never_empty = True

    def box_into(
        self, robot: RobotModel, q: FloatArray, qd: FloatArray, dt: float, lb: FloatArray, ub: FloatArray
    ) -> None:
        """The box in place; a joint without range (continuous, ``±inf``) stays unbounded: no constraint."""
        # inf − inf (an infinite q on a joint without range) is the one operation that warns
        if self._all_ranged(robot) or math.isfinite(np.dot(q, q)):
            self._box(robot.lower, robot.upper, q, dt, lb, ub)
        else:
            with np.errstate(invalid="ignore"):
                self._box(robot.lower, robot.upper, q, dt, lb, ub)
        return None

    def box_stack(
        self, lower: FloatArray, upper: FloatArray, q: FloatArray, qd: FloatArray, dt: float, lb: FloatArray,
        ub: FloatArray,
    ) -> None:  # fmt: skip
        with np.errstate(invalid="ignore"):
            self._box(lower, upper, q, dt, lb, ub)

    def _box(
        self, lower: FloatArray, upper: FloatArray, q: FloatArray, dt: float, lb: FloatArray, ub: FloatArray
    ) -> None:
        rate = self.gain / (self.horizon if self.horizon is not None else dt)
        np.subtract(lower, q, out=lb)
        np.subtract(upper, q, out=ub)
        lb *= rate
        ub *= rate

    def _all_ranged(self, robot: RobotModel) -> bool:
        """Whether every joint of ``robot`` has a finite range (cached for the last robot seen)."""
        cached = self._ranged
        if cached is None or cached[0] is not robot:
            cached = self._ranged = (robot, bool(np.isfinite(robot.lower).all() and np.isfinite(robot.upper).all()))
        return cached[1]

    def __repr__(self) -> str:
        return f"PositionLimit(gain={self.gain}, horizon={self.horizon})"


class VelocityDamper(ElementwiseLimit):
    r"""Faverjon–Tournassoud velocity damper on the joint position limits.

    With ``d = q − q_min`` (resp. ``q_max − q``) the distance [rad] to a limit, a joint closer than
    the influence distance ``d_i`` may approach that limit no faster than

    .. math::
        v \ge -\xi\,\frac{d - d_s}{d_i - d_s} \quad (\text{lower}),\qquad
        v \le \xi\,\frac{d - d_s}{d_i - d_s} \quad (\text{upper})

    so the approach speed decays to zero at the safety distance ``d_s``, and a joint inside
    ``d_s`` is pushed back out. Joints farther than ``d_i``, or without a range, are unbounded.

    Args:
        influence: ``d_i`` [rad], > ``safety``.
        safety: ``d_s`` [rad], ≥ 0.
        gain: ``ξ`` [rad/s], > 0.
    """

    def __init__(self, influence: float = 0.3, safety: float = 0.05, gain: float = 0.5) -> None:
        self.influence = positive_scalar(influence, "VelocityDamper influence distance")
        self.safety = positive_scalar(safety, "VelocityDamper safety distance", allow_zero=True)
        self.gain = positive_scalar(gain, "VelocityDamper gain")
        if self.safety >= self.influence:
            raise InputError(
                f"VelocityDamper safety distance ({self.safety}) must be smaller than the influence "
                f"distance ({self.influence})"
            )

    identity_fields = ("influence", "safety", "gain")

    def box_stack(
        self, lower: FloatArray, upper: FloatArray, q: FloatArray, qd: FloatArray, dt: float, lb: FloatArray,
        ub: FloatArray,
    ) -> None:  # fmt: skip
        scale = self.gain / (self.influence - self.safety)
        with np.errstate(invalid="ignore"):
            d_low = q - lower
            d_up = upper - q
            lb[...] = np.where(d_low < self.influence, -scale * (d_low - self.safety), -np.inf)
            ub[...] = np.where(d_up < self.influence, scale * (d_up - self.safety), np.inf)

    def __repr__(self) -> str:
        return f"VelocityDamper(influence={self.influence}, safety={self.safety}, gain={self.gain})"


class VelocityLimit(ElementwiseLimit):
    r"""Joint speed limits ``|v| ≤ v_max``.

    .. math::
        -v_{max} \le v \le v_{max}

    Args:
        vmax: ``v_max`` [rad/s], scalar or (n,), finite and > 0.
    """

    #: ``v_max > 0``.
    never_empty = True

    def __init__(self, vmax: ArrayLike) -> None:
        self.vmax = _positive_vector(vmax, "VelocityLimit vmax")

    identity_fields = ("vmax",)

    def box_stack(
        self, lower: FloatArray, upper: FloatArray, q: FloatArray, qd: FloatArray, dt: float, lb: FloatArray,
        ub: FloatArray,
    ) -> None:  # fmt: skip
        vmax = _broadcast(self.vmax, lb.shape[-1], "VelocityLimit vmax")
        lb[...] = -vmax
        ub[...] = vmax

    def __repr__(self) -> str:
        return f"VelocityLimit(vmax={_fmt(self.vmax)})"


class AccelerationLimit(ElementwiseLimit):
    r"""Joint acceleration limits, relative to the *measured* joint velocity ``q̇``.

    .. math::
        \dot q - a_{max} T \;\le\; v \;\le\; \dot q + a_{max} T

    Args:
        amax: ``a_max`` [rad/s²], scalar or (n,), finite and > 0.
        period: ``T`` [s]; ``None`` uses the control period ``dt``.
    """

    #: ``a_max T ≥ 0`` and rounding is monotonic.
    never_empty = True

    def __init__(self, amax: ArrayLike, period: float | None = None) -> None:
        self.amax = _positive_vector(amax, "AccelerationLimit amax")
        self.period = None if period is None else positive_scalar(period, "AccelerationLimit period")

    identity_fields = ("amax", "period")

    def box_stack(
        self, lower: FloatArray, upper: FloatArray, q: FloatArray, qd: FloatArray, dt: float, lb: FloatArray,
        ub: FloatArray,
    ) -> None:  # fmt: skip
        step = _broadcast(self.amax, lb.shape[-1], "AccelerationLimit amax") * (
            self.period if self.period is not None else dt
        )
        np.subtract(qd, step, out=lb)
        np.add(qd, step, out=ub)

    def __repr__(self) -> str:
        return f"AccelerationLimit(amax={_fmt(self.amax)}, period={self.period})"
