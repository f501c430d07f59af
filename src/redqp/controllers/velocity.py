"""Inner loops: the model-based velocity controller of eq. (11) and PD + gravity compensation."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from redqp.controllers.dynamics import DynamicsSource
from redqp.errors import InputError
from redqp.resolvers.gains import positive_gain

FloatArray = NDArray[np.float64]


def tracking_acceleration(
    v_d: FloatArray, previous: FloatArray | None, control_period: float, kv: FloatArray, qd: FloatArray
) -> FloatArray:
    r"""The bracket of eq. (11), over any leading batch axes: ``a = v̇_d + K_v (v_d − q̇)`` [rad/s²] (…, n).

    ``v̇_d = (v_d − v_prev)/T`` is the backward difference of the outer loop's output over the
    control period ``T`` [s], 0 without a previous command (``previous`` ``None``); ``K_v``
    (n,) or (…, n) [1/s], ``q̇`` the measured joint velocities [rad/s].
    """
    acc = kv * (v_d - qd)
    if previous is not None:
        acc += (v_d - previous) / control_period
    return acc


def computed_torque(
    rigid: FloatArray, acc: FloatArray, passive: FloatArray | None, implicit: FloatArray | None
) -> FloatArray:
    r"""Eq. (11)'s torque from the model's rigid-body terms, over any leading batch axes: (…, n) [N m].

    .. math:: \tau = \underbrace{M(q)\,a + C(q, \dot q)\,\dot q + g(q)}_{\text{rigid}} - \tau_p + h D\,a

    ``rigid`` is the inverse dynamics at ``a`` (``acc`` [rad/s²]), ``τ_p`` the passive torques
    to compensate and ``h D`` [kg m²] the damping the integrator applies implicitly (either
    ``None``: not compensated; see :class:`ModelBasedVelocityController`).
    """
    tau = rigid if passive is None else rigid - passive
    if implicit is not None:
        tau = tau + implicit * acc
    return tau


class InnerLoop(ABC):
    """A joint-torque controller called once per control period, built on a dynamics source."""

    def __init__(self, dynamics: DynamicsSource) -> None:
        self.dynamics = dynamics

    @abstractmethod
    def torque(self, q: FloatArray, qd: FloatArray, v_d: FloatArray) -> FloatArray:
        """Commanded joint torque [N m] (n,) from the measured ``q``, ``q̇`` and the outer command."""

    def reset(self) -> None:  # noqa: B027 - optional hook
        """Forget state kept between calls."""


class ModelBasedVelocityController(InnerLoop):
    r"""Eq. (11): computed-torque velocity tracking, with the model's passive torques compensated.

    .. math::
        a = \dot v_d + K_v (v_d - \dot q), \qquad
        \tau = M(q)\,a + C(q, \dot q)\,\dot q + g(q) - \tau_p(q, \dot q) + h D\,a

    ``τ_p`` are the passive joint torques of the dynamics source (``passive_torque(q, q̇)``,
    MuJoCo's ``qfrc_passive``: ``−D q̇ − K (q − q_ref)`` for joint damping and springs, plus any
    gravity compensation or fluid forces), so that the closed loop is the rigid-body one of
    eq. (11) on an arm with damping and springs. ``h D a`` (``implicit_damping()`` of the source)
    is the damping the integrator applies implicitly: MuJoCo's Euler and implicit integrators
    solve ``(M + h D) q̈ = …``, so the arm's damping torque is ``−D (q̇ + h q̈)``; without this term
    a joint of damping ``D`` and inertia ``M`` reaches only ``M/(M + h D)`` of the commanded
    acceleration. Dry friction (``frictionloss``, a constraint in MuJoCo) is not compensated. A
    source without passive terms (the analytic paper arm, a MuJoCo model without damping or
    springs) costs nothing extra; ``passive=False`` leaves ``τ_p`` and ``h D a`` out, for
    model-mismatch studies.

    ``v̇_d`` is the backward difference of the outer loop's output over the control period ``T``:
    ``v̇_d,k = (v_d,k − v_d,k−1)/T``, taken as 0 at the first call after :meth:`reset` (no
    previous command). With an exact model this gives ``d/dt ṽ = −K_v ṽ`` between samples.

    Args:
        dynamics: Source of ``M(q)``, ``C q̇ + g`` and, optionally, ``τ_p`` (analytic, MuJoCo,
            or perturbed MuJoCo).
        n: Number of joints.
        kv: ``K_v``, scalar or (n,) [1/s].
        control_period: Control period ``T`` [s].
        passive: Compensate the source's passive torques ``τ_p`` (read once, here: whether the
            source has any).
    """

    def __init__(
        self, dynamics: DynamicsSource, n: int, kv: ArrayLike, control_period: float = 1e-3, passive: bool = True
    ) -> None:
        super().__init__(dynamics)
        self.kv = positive_gain(kv, n, "inner-loop gain Kv")
        self.control_period = float(positive_gain(control_period, 1, "control period")[0])
        self.passive = passive
        source_passive = getattr(dynamics, "passive_torque", None)
        active = passive and source_passive is not None and getattr(dynamics, "has_passive_torque", True)
        self._passive_torque: Callable[[FloatArray, FloatArray], FloatArray] | None = source_passive if active else None
        implicit = getattr(dynamics, "implicit_damping", None)
        self._implicit_damping: FloatArray | None = implicit() if passive and implicit is not None else None
        self._previous: FloatArray | None = None

    def reset(self) -> None:
        self._previous = None

    @property
    def compensates_passive(self) -> bool:
        """Whether ``τ_p`` is subtracted (``passive`` and a source with passive torques)."""
        return self._passive_torque is not None

    @property
    def implicit_damping(self) -> FloatArray | None:
        """The ``h D`` [kg m²] (n,) added as ``h D a``, or ``None``: not compensated or absent."""
        return self._implicit_damping

    def torque(self, q: FloatArray, qd: FloatArray, v_d: FloatArray) -> FloatArray:
        """``τ`` of eq. (11) [N m].

        A dynamics source with ``inverse_dynamics(q, q̇, q̈)`` (a MuJoCo
        :class:`~redqp.robots.model.RobotModel`: one Newton-Euler pass) computes
        ``M(q) q̈ + C(q, q̇) q̇ + g(q)`` with ``q̈`` the bracket of eq. (11) directly; any other
        source through ``mass_matrix`` and ``bias``; :func:`tracking_acceleration` and
        :func:`computed_torque` are the law, as the batched engine applies it to a batch.
        """
        acc = tracking_acceleration(v_d, self._previous, self.control_period, self.kv, qd)
        self._previous = np.array(v_d, dtype=float)
        inverse_dynamics = getattr(self.dynamics, "inverse_dynamics", None)
        if inverse_dynamics is not None:
            rigid: FloatArray = inverse_dynamics(q, qd, acc)
        else:
            rigid = self.dynamics.mass_matrix(q) @ acc + self.dynamics.bias(q, qd)
        passive = None if self._passive_torque is None else self._passive_torque(q, qd)
        return computed_torque(rigid, acc, passive, self._implicit_damping)


class PDGravityController(InnerLoop):
    r"""Joint-space regulation for the approach phase: PD plus gravity compensation.

    .. math:: \tau = K_p (q_d - q) - K_d \dot q + g(q)

    The outer command ``v_d`` is ignored; the set point ``q_d`` [rad] is fixed at construction.

    Args:
        dynamics: Source of ``g(q)``.
        target: Set point ``q_d`` [rad] (n,).
        kp: Proportional gain [N m/rad], scalar or (n,).
        kd: Derivative gain [N m s/rad], scalar or (n,).
    """

    def __init__(self, dynamics: DynamicsSource, target: ArrayLike, kp: ArrayLike, kd: ArrayLike) -> None:
        super().__init__(dynamics)
        self.target = np.asarray(target, dtype=float)
        if not np.all(np.isfinite(self.target)):
            raise InputError(f"approach target must be finite, got {self.target.tolist()}")
        n = self.target.size
        self.kp = positive_gain(kp, n, "approach gain kp")
        self.kd = positive_gain(kd, n, "approach gain kd")

    def torque(self, q: FloatArray, qd: FloatArray, v_d: FloatArray) -> FloatArray:
        """``τ`` [N m] of the PD + gravity law."""
        return self.kp * (self.target - q) - self.kd * qd + self.dynamics.gravity(q)
