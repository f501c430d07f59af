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
from redqp.trajectories.base import TrajectorySample

FloatArray = NDArray[np.float64]


def task_velocity(robot: RobotModel, state: KinematicState, ref: TrajectorySample, gain: FloatArray) -> FloatArray:
    """CLIK task-space command ``u = ẋ_d + K x̃`` [m/s], with ``x̃ = x_d ⊖ f(q)`` (m,)."""
    return ref.xd_dot + gain * robot.task.error(ref.x_d, state.x)


def null_space_projector(jacobian: FloatArray, j_pinv: FloatArray) -> FloatArray:
    """``N = I − J†J`` (n, n): the orthogonal projector onto the null space of ``J``."""
    n = jacobian.shape[1]
    return np.eye(n) - j_pinv @ jacobian


def solve_linear(a: FloatArray, b: FloatArray) -> FloatArray:
    """``a⁻¹ b`` by LU with partial pivoting (LAPACK ``dgesv``), for a square ``a`` and a matrix ``b``.

    The factorisation of :func:`numpy.linalg.solve`, called directly: numpy's wrapper spends
    about 3 µs per call setting up its floating-point error state, more than the solve itself
    for the small systems of a control step. Equal to numpy's result up to round-off.

    Raises:
        numpy.linalg.LinAlgError: ``a`` is singular (as :func:`numpy.linalg.solve`).
    """
    _, _, x, info = dgesv(a, b)
    if info > 0:
        raise np.linalg.LinAlgError("Singular matrix")
    if info < 0:  # an argument LAPACK rejects (e.g. a non-finite entry on some builds): let numpy decide
        return np.asarray(np.linalg.solve(a, b), dtype=np.float64)
    return np.asarray(x, dtype=np.float64)


def right_pseudoinverse(jacobian: FloatArray) -> FloatArray:
    """``J† = Jᵀ (J Jᵀ)⁻¹`` (n, m) for a full-row-rank ``J``, via an LU solve.

    Raises:
        SolverError: ``J Jᵀ`` is exactly singular (``J`` lost rank: a singular configuration),
            where eq. (10) is undefined.
    """
    try:
        return solve_linear(jacobian @ jacobian.T, jacobian).T
    except np.linalg.LinAlgError as exc:
        raise SolverError(
            "J Jᵀ is singular (the Jacobian lost rank at a singular configuration); eq. (10) is undefined "
            "there: use damped_pseudoinverse"
        ) from exc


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
        j_pinv = self._pinv(jac)
        u = task_velocity(self.robot, state, ref, self.gain)
        q0 = self.secondary_velocity(state.q)
        v = j_pinv @ u + (q0 - j_pinv @ (jac @ q0))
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
        """The damping ``λ²`` [m²/rad²] for this Jacobian, per the law above."""
        sigma_min = float(np.linalg.svd(jacobian, compute_uv=False)[-1])
        if sigma_min >= self.epsilon:
            return 0.0
        return self.max_damping**2 * (1.0 - (sigma_min / self.epsilon) ** 2)

    def _pinv(self, jacobian: FloatArray) -> FloatArray:
        lam2 = self.damping(jacobian)
        gram = jacobian @ jacobian.T + lam2 * np.eye(jacobian.shape[0])
        return solve_linear(gram, jacobian).T
