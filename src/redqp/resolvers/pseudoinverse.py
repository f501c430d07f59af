"""Closed-form outer loops: eq. (10) and its singularity-robust (damped) variant."""

from __future__ import annotations

import time

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg.lapack import dgesv

from redqp.costs.base import Cost
from redqp.errors import SolverError
from redqp.resolvers.base import OuterStep, Resolver
from redqp.resolvers.gains import positive_gain
from redqp.robots.model import KinematicState, RobotModel
from redqp.robots.taskspace import TaskSpace
from redqp.trajectories.base import TrajectorySample

FloatArray = NDArray[np.float64]


def task_velocity(task: TaskSpace, gain: FloatArray, x_d: FloatArray, xd_dot: FloatArray, x: FloatArray) -> FloatArray:
    """CLIK task-space command ``u = ẋ_d + K x̃`` [m/s], ``x̃ = x_d ⊖ x``, over any leading batch axes (…, m).

    ``K`` is (m,) or (…, m) [1/s]; ``x_d`` and ``x`` (…, coord_dim), ``ẋ_d`` (…, m).
    """
    return xd_dot + gain * task.error(x_d, x)


def null_space_projector(jacobian: FloatArray, j_pinv: FloatArray) -> FloatArray:
    """``N = I − J†J`` (n, n): the orthogonal projector onto the null space of ``J``."""
    n = jacobian.shape[1]
    return np.eye(n) - j_pinv @ jacobian


def solve_linear(a: FloatArray, b: FloatArray) -> FloatArray:
    """``a⁻¹ b`` by LU with partial pivoting, for square ``a`` (…, m, m) and matrices ``b`` (…, m, k).

    One system goes to LAPACK's ``dgesv`` directly: numpy's wrapper spends about 3 µs per call
    setting up its floating-point error state, more than the solve itself for the small systems
    of a control step; a stack goes to :func:`numpy.linalg.solve` (the same factorisation).

    Raises:
        numpy.linalg.LinAlgError: ``a`` (some ``a`` of the stack) is singular.
    """
    if a.ndim > 2:
        return np.asarray(np.linalg.solve(a, b), dtype=np.float64)
    _, _, x, info = dgesv(a, b)
    if info > 0:
        raise np.linalg.LinAlgError("Singular matrix")
    if info < 0:  # an argument LAPACK rejects (e.g. a non-finite entry on some builds): let numpy decide
        return np.asarray(np.linalg.solve(a, b), dtype=np.float64)
    return np.asarray(x, dtype=np.float64)


def adaptive_damping(sigma_min: ArrayLike, epsilon: ArrayLike, max_damping: ArrayLike) -> FloatArray:
    r"""The damping ``λ²`` [m²/rad²] of the singularity-robust inverse, element-wise over a batch.

    .. math::
        \lambda^2 = \begin{cases} 0 & \sigma_{min} \ge \varepsilon \\
        \lambda_{max}^2 \,(1 - (\sigma_{min}/\varepsilon)^2) & \sigma_{min} < \varepsilon \end{cases}

    with ``σ_min`` the smallest singular value of ``J`` [m/rad], ``ε`` the threshold [m/rad] and
    ``λ_max`` [m/rad] (Nakamura & Hanafusa's law as modified by Chiaverini).
    """
    sigma, eps = np.asarray(sigma_min, dtype=float), np.asarray(epsilon, dtype=float)
    return np.where(sigma >= eps, 0.0, np.square(max_damping) * (1.0 - np.square(sigma / eps)))


def damped_pseudoinverse(jacobian: FloatArray, damping: FloatArray | float = 0.0) -> FloatArray:
    """``J^# = Jᵀ (J Jᵀ + λ² I)⁻¹`` (…, n, m) of Jacobians (…, m, n) and damping ``λ²`` (…) [m²/rad²].

    With ``λ² = 0`` it is the right pseudoinverse ``J† = Jᵀ (J Jᵀ)⁻¹`` of a full-row-rank ``J``.

    Raises:
        numpy.linalg.LinAlgError: Some ``J Jᵀ + λ² I`` is singular (``J`` lost rank and ``λ² = 0``).
    """
    if jacobian.ndim == 2:  # one Jacobian: plain transposes (numpy's axis handling costs more than the algebra)
        gram = jacobian @ jacobian.T
        if damping:
            gram += float(damping) * np.eye(jacobian.shape[0])
        return solve_linear(gram, jacobian).T
    gram = jacobian @ np.swapaxes(jacobian, -1, -2)
    lam2 = np.asarray(damping, dtype=float)
    if lam2.any():
        gram = gram + lam2[..., None, None] * np.eye(jacobian.shape[-2])
    return np.swapaxes(solve_linear(gram, jacobian), -1, -2)


def right_pseudoinverse(jacobian: FloatArray) -> FloatArray:
    """``J† = Jᵀ (J Jᵀ)⁻¹`` (n, m) for a full-row-rank ``J`` (:func:`damped_pseudoinverse` without damping).

    Raises:
        SolverError: ``J Jᵀ`` is exactly singular (``J`` lost rank: a singular configuration),
            where eq. (10) is undefined.
    """
    try:
        return damped_pseudoinverse(jacobian)
    except np.linalg.LinAlgError as exc:
        raise SolverError(
            "J Jᵀ is singular (the Jacobian lost rank at a singular configuration); eq. (10) is undefined "
            "there: use damped_pseudoinverse"
        ) from exc


def gradient_projection(j_pinv: FloatArray, jacobian: FloatArray, u: FloatArray, q0: FloatArray | None) -> FloatArray:
    r"""Eq. (10) from its parts, over any leading batch axes: ``v_d = J^\# u + (I − J^\# J) q̇₀`` [rad/s] (…, n).

    ``J^\#`` (…, n, m) is :func:`damped_pseudoinverse` of ``J`` (…, m, n), ``u`` (…, m) the task
    command (:func:`task_velocity`) and ``q̇₀ = α ∇H`` (…, n) the secondary velocity (``None``:
    none), projected as ``q̇₀ − J^\# (J q̇₀)`` (no ``n × n`` projector is formed).
    """
    if j_pinv.ndim == 2:  # one run: matrix-vector products
        v = j_pinv @ u
        if q0 is not None:
            v += q0 - j_pinv @ (jacobian @ q0)
        return v
    v = np.matvec(j_pinv, u)
    if q0 is not None:
        v += q0 - np.matvec(j_pinv, np.matvec(jacobian, q0))
    return v


class PseudoinverseResolver(Resolver):
    r"""Eq. (10): CLIK with gradient projection, closed on the measured joints.

    .. math::
        v_d = J^\dagger(q)\,[\dot x_d + K \tilde x] + \alpha\,(I - J^\dagger J)\,\nabla H(q),
        \qquad J^\dagger = J^T (J J^T)^{-1}

    with ``x̃ = x_d − f(q)`` [m], ``K`` diagonal [1/s], ``α`` the gradient-projection gain (units of
    ``H`` per rad² per second: ``α ∇H`` is a joint velocity [rad/s]). ``α > 0`` increases ``H``.
    Near a singularity ``J Jᵀ`` becomes ill-conditioned; use :class:`DampedPseudoinverseResolver`.

    Args:
        robot: Model used for the kinematics and the cost.
        gain: ``K``, scalar or (m,) [1/s].
        alpha: Gradient-projection gain ``α``.
        cost: Secondary cost ``H``; ``None`` (or ``α = 0``) for no secondary task.
    """

    method = "pseudoinverse"

    def __init__(self, robot: RobotModel, gain: ArrayLike = 35.0, alpha: float = 0.0, cost: Cost | None = None) -> None:
        super().__init__(robot)
        self._set_task_law(gain, alpha, cost)

    def _pinv(self, jacobian: FloatArray) -> FloatArray:
        return right_pseudoinverse(jacobian)

    def resolve(self, state: KinematicState, ref: TrajectorySample, qd: FloatArray) -> OuterStep:
        """``v_d`` of eq. (10) from the measured state."""
        t0 = time.perf_counter()
        jac = state.jacobian
        u = task_velocity(self.robot.task, self.gain, ref.x_d, ref.xd_dot, state.x)
        v = gradient_projection(self._pinv(jac), jac, u, self.secondary_velocity(state.q))
        return OuterStep(v=v, solve_time=time.perf_counter() - t0)


class DampedPseudoinverseResolver(PseudoinverseResolver):
    r"""Singularity-robust variant of eq. (10): damped least squares with adaptive damping.

    .. math::
        J^\# = J^T (J J^T + \lambda^2 I)^{-1}, \qquad
        \lambda^2 = \begin{cases} 0 & \sigma_{min} \ge \varepsilon \\
        \lambda_{max}^2 \,(1 - (\sigma_{min}/\varepsilon)^2) & \sigma_{min} < \varepsilon \end{cases}

    where ``σ_min`` is the smallest singular value of ``J`` (Nakamura & Hanafusa's law as modified by
    Chiaverini). Away from singularities (``σ_min ≥ ε``) it equals eq. (10) exactly; near them the
    damping grows smoothly to ``λ_max²``, bounding ``‖v_d‖`` at the price of a task error. The
    null-space term uses ``I − J^# J``.

    Args:
        epsilon: Singular-value threshold ``ε`` below which damping starts [m/rad].
        max_damping: ``λ_max`` [m/rad].
    """

    method = "damped_pseudoinverse"

    def __init__(
        self,
        robot: RobotModel,
        gain: ArrayLike = 35.0,
        alpha: float = 0.0,
        cost: Cost | None = None,
        epsilon: float = 0.02,
        max_damping: float = 0.05,
    ) -> None:
        super().__init__(robot, gain, alpha, cost)
        self.epsilon = float(positive_gain(epsilon, 1, "damping threshold epsilon")[0])
        self.max_damping = float(positive_gain(max_damping, 1, "max_damping")[0])

    def damping(self, jacobian: FloatArray) -> float:
        """The damping ``λ²`` [m²/rad²] for this Jacobian (:func:`adaptive_damping` of its ``σ_min``)."""
        sigma_min = np.linalg.svd(jacobian, compute_uv=False)[-1]
        return float(adaptive_damping(sigma_min, self.epsilon, self.max_damping))

    def _pinv(self, jacobian: FloatArray) -> FloatArray:
        return damped_pseudoinverse(jacobian, self.damping(jacobian))
