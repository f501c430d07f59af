r"""What a QP formulation is built from: the weights and the inputs of one control step.

Notation: ``J`` (m, n) the task Jacobian, ``u = ẋ_d + K x̃`` (m,) [m/s] the CLIK task command,
``s = α ∇H(q)`` (n,) [rad/s] the secondary (gradient-projection) velocity, the velocity limits
:class:`~.limits.Bounds`, and the weights of :class:`QPWeights`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from redqp.errors import InputError
from redqp.identity import Identified
from redqp.resolvers.qp.limits import Bounds

FloatArray = NDArray[np.float64]
WeightLike = float | ArrayLike


def weight_matrix(value: WeightLike, size: int, what: str) -> FloatArray:
    """A weight as a symmetric positive-definite matrix (size, size).

    A scalar ``w`` gives ``w I``, a vector the diagonal matrix; a matrix is checked for symmetry
    and positive definiteness (Cholesky).

    Raises:
        InputError: Wrong shape, non-finite, not symmetric or not positive definite.
    """
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if 0.0 < value < np.inf:  # the common case, kept cheap: it runs at every control step
            return float(value) * np.eye(size)
        raise InputError(f"{what} must be > 0 and finite, got {value}")
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(size, float(arr))
    if arr.ndim == 1:
        if arr.shape != (size,) or not np.all(np.isfinite(arr)) or np.any(arr <= 0.0):
            raise InputError(f"{what} must be > 0 and finite with {size} diagonal entries, got {arr.tolist()}")
        return np.diag(arr)
    if arr.shape != (size, size) or not np.all(np.isfinite(arr)):
        raise InputError(f"{what} must be a finite ({size}, {size}) matrix, got shape {arr.shape}")
    if not np.allclose(arr, arr.T, rtol=0.0, atol=1e-12 * max(1.0, float(np.abs(arr).max()))):
        raise InputError(f"{what} must be symmetric")
    try:
        np.linalg.cholesky(arr)
    except np.linalg.LinAlgError as exc:
        raise InputError(f"{what} must be positive definite") from exc
    return arr.copy()


@dataclass(frozen=True)
class QPWeights(Identified):
    """Weights of the QP formulations (each formulation's docstring says which it uses).

    Matrix weights accept a scalar (times identity), a vector (diagonal) or an SPD matrix.

    Attributes:
        joint: ``W`` (n, n), metric of ``‖v − s‖`` in ``qp``, ``qp_slack`` and hierarchy level 2.
        task: ``W_t`` (m, m), weight of the task residual ``‖J v − u‖`` in ``qp_soft``. With
            ``W_t = w I`` and ``W_r = I`` the unconstrained ``qp_soft`` is damped least squares
            around ``s`` with damping ``λ² = 1/w``; the default ``1e4`` is ``λ = 0.01`` m/rad.
        regularization: ``W_r`` (n, n), weight of ``‖v − s‖`` in ``qp_soft``.
        slack: ``ρ`` > 0, weight of ``‖w‖²`` in ``qp_slack``.
        damping: ``μ`` ≥ 0, extra ``½ μ ‖v‖²`` in ``qp_soft``.
        level1_regularization: ``ε`` > 0 of hierarchy level 1 (makes its Hessian definite).
        level1_snap: Absolute tolerance [task units/s]: when level 1 achieves ``‖J v₁ − u‖∞`` within
            it, level 2 enforces ``J v = u`` exactly rather than ``J v = J v₁``.
    """

    joint: WeightLike = 1.0
    task: WeightLike = 1e4
    regularization: WeightLike = 1.0
    slack: float = 1e6
    damping: float = 0.0
    level1_regularization: float = 1e-8
    level1_snap: float = 1e-6

    identity_fields = (  # (not annotated: a class attribute, not a dataclass field)
        "joint", "task", "regularization", "slack", "damping", "level1_regularization", "level1_snap",
    )  # fmt: skip

    def __post_init__(self) -> None:
        for name in ("slack", "level1_regularization", "level1_snap"):
            value = float(getattr(self, name))
            if not np.isfinite(value) or value <= 0.0:
                raise InputError(f"QP weight {name!r} must be finite and > 0, got {value}")
        damping = float(self.damping)
        if not np.isfinite(damping) or damping < 0.0:
            raise InputError(f"QP weight 'damping' must be finite and ≥ 0, got {damping}")

    def check(self, n: int, m: int) -> None:
        """Raise :class:`InputError` unless the matrix weights fit ``n`` joints and ``m`` task rows."""
        weight_matrix(self.joint, n, "QP weight 'joint' (W)")
        weight_matrix(self.task, m, "QP weight 'task' (Wt)")
        weight_matrix(self.regularization, n, "QP weight 'regularization' (Wr)")


@dataclass(frozen=True)
class QPInputs:
    """Everything a formulation needs at one control step.

    Attributes:
        jacobian: ``J`` (m, n).
        u: Task command ``u = ẋ_d + K x̃`` (m,).
        secondary: Secondary velocity ``s = α ∇H(q)`` [rad/s] (n,).
        bounds: Velocity limits; ``None`` for none.
        weights: The formulation weights.
    """

    jacobian: FloatArray
    u: FloatArray
    secondary: FloatArray
    bounds: Bounds | None = None
    weights: QPWeights = field(default_factory=QPWeights)

    def __post_init__(self) -> None:
        jac = np.asarray(self.jacobian, dtype=float)
        if jac.ndim != 2:
            raise InputError(f"jacobian must be a matrix (m, n), got shape {jac.shape}")
        m, n = jac.shape
        if np.shape(self.u) != (m,):
            raise InputError(f"u must have shape ({m},) to match the jacobian {jac.shape}, got {np.shape(self.u)}")
        if np.shape(self.secondary) != (n,):
            raise InputError(
                f"secondary must have shape ({n},) to match the jacobian {jac.shape}, got {np.shape(self.secondary)}"
            )
        if self.bounds is not None and self.bounds.n != n:
            raise InputError(f"bounds are for {self.bounds.n} joints but the jacobian has {n} columns")

    @property
    def n(self) -> int:
        """Number of joints."""
        return int(self.jacobian.shape[1])

    @property
    def m(self) -> int:
        """Number of task rows."""
        return int(self.jacobian.shape[0])

    @property
    def limits(self) -> Bounds:
        """The bounds, unbounded when none were given."""
        return self.bounds if self.bounds is not None else Bounds.unbounded(self.n)
