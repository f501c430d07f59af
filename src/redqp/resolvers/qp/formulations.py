r"""Outer-loop QPs in the joint velocity ``v`` [rad/s], built apart from any solver.

Every formulation is a pure function of :class:`QPInputs` returning a :class:`qpsolvers.Problem`

.. math::
    \min_x \tfrac12 x^T P x + q^T x \quad \text{s.t.}\quad G x \le h,\ A x = b,\ lb \le x \le ub

whose variable ``x`` is ``v`` (n,) or ``v`` stacked with extra variables. Notation: ``J`` (m, n)
the task Jacobian, ``u = ẋ_d + K x̃`` (m,) [m/s] the CLIK task command, ``s = α ∇H(q)`` (n,)
[rad/s] the secondary (gradient-projection) velocity, ``lb, ub, G, h`` the velocity limits of
:mod:`redqp.resolvers.qp.limits`, and the weights of :class:`QPWeights`.

A :class:`Formulation` bundles a builder with how to read ``v`` and the slack norm back from
``x``; a :class:`StagedFormulation` also builds follow-up problems from a stage's solution
(strict hierarchies). :data:`FORMULATIONS` holds the built-in ones by name; any object with the
same members plugs into :class:`redqp.resolvers.qp.QPResolver` without editing redqp.
"""

# ruff: noqa: N806  (P, W, G, A: the QP's conventional matrix names)

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
import qpsolvers
from numpy.typing import ArrayLike, NDArray

from redqp.errors import InputError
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
class QPWeights:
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


def _box(inputs: QPInputs) -> tuple[FloatArray | None, FloatArray | None, FloatArray | None, FloatArray | None]:
    """``(lb, ub, G, h)`` for the Problem, ``None`` for what is absent."""
    b = inputs.limits
    lb, ub = (b.lb, b.ub) if b.has_box else (None, None)
    G, h = (b.G, b.h) if b.has_rows else (None, None)
    return lb, ub, G, h


def qp(inputs: QPInputs) -> qpsolvers.Problem:
    r"""Strict task: the closest velocity to ``s`` that tracks the task exactly, under the limits.

    .. math::
        \min_v \tfrac12 (v - s)^T W (v - s) \quad\text{s.t.}\quad J v = u,\ lb \le v \le ub,\ G v \le h

    i.e. ``P = W``, ``q = −W s``, ``A = J``, ``b = u``.

    Equivalence with eq. (10): with ``W = I`` and no active inequality, the KKT conditions are
    ``v − s + Jᵀλ = 0`` and ``J v = u``. The first gives ``v = s − Jᵀλ``; substituting in the
    second, ``J s − J Jᵀ λ = u`` so ``λ = (J Jᵀ)⁻¹ (J s − u)`` (``J`` full row rank), and

    .. math::
        v = s - J^T (J J^T)^{-1} (J s - u) = J^\dagger u + (I - J^\dagger J)\, s,

    which is eq. (10) with ``s = α ∇H``. For a general ``W`` it is the ``W``-weighted
    pseudoinverse ``v = s + W⁻¹Jᵀ(J W⁻¹ Jᵀ)⁻¹(u − J s)``. Infeasible when the limits exclude
    ``J v = u``: the resolver then falls back (see :class:`redqp.resolvers.qp.QPResolver`).
    """
    W = weight_matrix(inputs.weights.joint, inputs.n, "QP weight 'joint' (W)")
    lb, ub, G, h = _box(inputs)
    return qpsolvers.Problem(W, -W @ inputs.secondary, G, h, inputs.jacobian, inputs.u, lb, ub)


def qp_soft(inputs: QPInputs) -> qpsolvers.Problem:
    r"""Soft task: weighted least squares of the task residual and the secondary, under the limits.

    .. math::
        \min_v \tfrac12 \|J v - u\|^2_{W_t} + \tfrac12 \|v - s\|^2_{W_r} + \tfrac12 \mu \|v\|^2
        \quad\text{s.t.}\quad lb \le v \le ub,\ G v \le h

    i.e. ``P = Jᵀ W_t J + W_r + μ I``, ``q = −Jᵀ W_t u − W_r s``. ``P`` is positive definite, so
    the problem is feasible whenever the limits are (always, for a :class:`LimitSet` box). Without
    active limits ``v = s + (Jᵀ W_t J + W_r + μ I)⁻¹ (Jᵀ W_t (u − J s) − μ s)``; with ``μ = 0``,
    ``W_r = W`` and ``W_t = w I``, ``v → qp`` as ``w → ∞`` (residual ``O(1/w)``).
    """
    w = inputs.weights
    n = inputs.n
    Wt = weight_matrix(w.task, inputs.m, "QP weight 'task' (Wt)")
    Wr = weight_matrix(w.regularization, n, "QP weight 'regularization' (Wr)")
    jt_wt = inputs.jacobian.T @ Wt
    P = jt_wt @ inputs.jacobian + Wr
    if w.damping > 0.0:
        P = P + w.damping * np.eye(n)
    P = 0.5 * (P + P.T)
    q = -(jt_wt @ inputs.u) - Wr @ inputs.secondary
    lb, ub, G, h = _box(inputs)
    return qpsolvers.Problem(P, q, G, h, None, None, lb, ub)


def qp_slack(inputs: QPInputs) -> qpsolvers.Problem:
    r"""Task as an equality relaxed by a penalised slack ``w`` (m,); variable ``x = (v, w)``.

    .. math::
        \min_{v,w} \tfrac12 \|v - s\|^2_W + \tfrac12 \rho \|w\|^2
        \quad\text{s.t.}\quad J v + w = u,\ lb \le v \le ub,\ G v \le h

    i.e. ``P = diag(W, ρ I)``, ``q = (−W s, 0)``, ``A = [J  I]``, ``b = u``, ``w`` unbounded. Always
    feasible when the limits are. Without active limits it equals ``qp_soft`` with ``W_t = ρ I``,
    ``W_r = W``, ``μ = 0``: ``w = u − J v = (I + ρ J W⁻¹ Jᵀ)⁻¹ (u − J s)`` — small for large ``ρ``,
    and large exactly when the limits prevent tracking. ``‖w‖`` is the step's recorded slack.
    """
    n, m = inputs.n, inputs.m
    W = weight_matrix(inputs.weights.joint, n, "QP weight 'joint' (W)")
    P = np.zeros((n + m, n + m))
    P[:n, :n] = W
    P[n:, n:] = inputs.weights.slack * np.eye(m)
    q = np.concatenate([-W @ inputs.secondary, np.zeros(m)])
    A = np.hstack([inputs.jacobian, np.eye(m)])
    b_limits = inputs.limits
    lb = ub = G = h = None
    if b_limits.has_box:
        lb = np.concatenate([b_limits.lb, np.full(m, -np.inf)])
        ub = np.concatenate([b_limits.ub, np.full(m, np.inf)])
    if b_limits.has_rows:
        assert b_limits.G is not None
        G = np.hstack([b_limits.G, np.zeros((b_limits.G.shape[0], m))])
        h = b_limits.h
    return qpsolvers.Problem(P, q, G, h, A, inputs.u, lb, ub)


def qp_hierarchy_level1(inputs: QPInputs) -> qpsolvers.Problem:
    r"""Level 1 of the strict hierarchy: track the task as well as the limits allow.

    .. math::
        \min_v \tfrac12 \|J v - u\|^2 + \tfrac12 \varepsilon \|v - s\|^2
        \quad\text{s.t.}\quad lb \le v \le ub,\ G v \le h

    i.e. ``P = JᵀJ + ε I``, ``q = −Jᵀu − ε s``. The tiny ``ε`` (``QPWeights.level1_regularization``,
    default 1e-8) makes ``P`` definite, as quadprog and DAQP need, and picks among the level-1
    optima the one nearest ``s``; it biases the task residual by ``O(ε/σ_min(J)²)``. The task
    value achieved, ``J v₁``, is what level 2 must preserve (:func:`qp_hierarchy_level2`).
    """
    eps = inputs.weights.level1_regularization
    jac = inputs.jacobian
    P = jac.T @ jac + eps * np.eye(inputs.n)
    q = -(jac.T @ inputs.u) - eps * inputs.secondary
    lb, ub, G, h = _box(inputs)
    return qpsolvers.Problem(P, q, G, h, None, None, lb, ub)


def hierarchy_target(inputs: QPInputs, v1: FloatArray) -> FloatArray:
    r"""The task value level 2 must keep: ``t = J v̂₁``, or ``u`` when level 1 reached it.

    ``v̂₁ = clip(v₁, lb, ub)`` removes the level-1 solver's tolerance-sized bound violations, so
    ``v̂₁`` is feasible for level 2 whenever there are no rows ``G``. If ``‖J v̂₁ − u‖∞`` is within
    ``QPWeights.level1_snap`` the task is taken as achievable and ``t = u``, which removes the
    ``ε`` bias of level 1 (with no active limit the hierarchy then equals ``qp``, i.e. eq. (10)).
    """
    b = inputs.limits
    v_hat = np.clip(v1, b.lb, b.ub)
    achieved = inputs.jacobian @ v_hat
    if np.max(np.abs(achieved - inputs.u), initial=0.0) <= inputs.weights.level1_snap:
        return np.array(inputs.u, dtype=float)
    return achieved


def qp_hierarchy_level2(inputs: QPInputs, v1: FloatArray) -> qpsolvers.Problem:
    r"""Level 2 of the strict hierarchy: the secondary, without degrading level 1.

    .. math::
        \min_v \tfrac12 (v - s)^T W (v - s) \quad\text{s.t.}\quad J v = t,\ lb \le v \le ub,\ G v \le h

    with ``t`` from :func:`hierarchy_target`. Choice made: the level-1 optimum is preserved as the
    equality ``J v = t`` on the achieved task value (a QP, unlike a bound on ``‖J v − u‖``, which
    is quadratic); every level-1 optimum has the same ``J v`` when ``ε → 0``, so this is the exact
    lexicographic second level. Robustness: the equality can be numerically infeasible (``t`` on
    the boundary of the reachable set, rows ``G`` violated by ``v̂₁`` within the solver tolerance,
    a degenerate single-point feasible set that interior-point backends reject); the resolver
    then keeps the level-1 solution ``v₁`` (status ``"partial:..."``, not a failure).
    """
    W = weight_matrix(inputs.weights.joint, inputs.n, "QP weight 'joint' (W)")
    lb, ub, G, h = _box(inputs)
    return qpsolvers.Problem(W, -W @ inputs.secondary, G, h, inputs.jacobian, hierarchy_target(inputs, v1), lb, ub)


def qp_hierarchy(inputs: QPInputs) -> tuple[qpsolvers.Problem, Callable[[FloatArray], qpsolvers.Problem]]:
    """The strict two-level hierarchy: level 1's problem, and a builder of level 2 from ``v₁``.

    See :func:`qp_hierarchy_level1` and :func:`qp_hierarchy_level2`.
    """
    return qp_hierarchy_level1(inputs), lambda v1: qp_hierarchy_level2(inputs, v1)


# -- the plug-in interface ----------------------------------------------------------------------


@runtime_checkable
class Formulation(Protocol):
    """A QP formulation: builds the problem and reads the velocity back from its solution.

    Attributes:
        name: Method name used in results (``QPResolver.method``).
    """

    name: str

    def build(self, inputs: QPInputs) -> qpsolvers.Problem:
        """The problem for this step."""
        ...

    def extract(self, x: FloatArray, inputs: QPInputs) -> tuple[FloatArray, float]:
        """``(v, slack norm)`` from the solution ``x`` of the problem built by :meth:`build`."""
        ...


@runtime_checkable
class StagedFormulation(Formulation, Protocol):
    """A formulation solved as a sequence of problems (e.g. a strict hierarchy)."""

    def refine(self, inputs: QPInputs, x: FloatArray, stage: int) -> qpsolvers.Problem | None:
        """The next problem from stage ``stage``'s solution ``x`` (0 = :meth:`build`), or ``None``.

        :meth:`extract` reads every stage's solution.
        """
        ...


def velocity_only(x: FloatArray, inputs: QPInputs) -> tuple[FloatArray, float]:
    """Extraction for problems in ``v`` alone (possibly followed by extra variables): no slack."""
    return np.asarray(x[: inputs.n], dtype=float), 0.0


def velocity_and_slack(x: FloatArray, inputs: QPInputs) -> tuple[FloatArray, float]:
    """Extraction for ``x = (v, w)``: ``v`` and ``‖w‖₂``."""
    return np.asarray(x[: inputs.n], dtype=float), float(np.linalg.norm(x[inputs.n :]))


class CustomFormulation:
    """A formulation from plain functions, for user-defined QPs.

    Args:
        name: Method name (must not be empty).
        build: ``build(inputs) -> qpsolvers.Problem``.
        extract: ``extract(x, inputs) -> (v, slack)``; default :func:`velocity_only`.
    """

    def __init__(
        self,
        name: str,
        build: Callable[[QPInputs], qpsolvers.Problem],
        extract: Callable[[FloatArray, QPInputs], tuple[FloatArray, float]] = velocity_only,
    ) -> None:
        if not isinstance(name, str) or not name:
            raise InputError(f"a formulation needs a non-empty name, got {name!r}")
        if not callable(build) or not callable(extract):
            raise InputError("build and extract must be callables")
        self.name = name
        self._build = build
        self._extract = extract

    def build(self, inputs: QPInputs) -> qpsolvers.Problem:
        return self._build(inputs)

    def extract(self, x: FloatArray, inputs: QPInputs) -> tuple[FloatArray, float]:
        return self._extract(x, inputs)

    def __repr__(self) -> str:
        return f"CustomFormulation(name={self.name!r})"


class HierarchyFormulation:
    """The strict two-level hierarchy as a :class:`StagedFormulation` (``qp_hierarchy``)."""

    name = "qp_hierarchy"

    def build(self, inputs: QPInputs) -> qpsolvers.Problem:
        return qp_hierarchy_level1(inputs)

    def refine(self, inputs: QPInputs, x: FloatArray, stage: int) -> qpsolvers.Problem | None:
        return qp_hierarchy_level2(inputs, x) if stage == 0 else None

    def extract(self, x: FloatArray, inputs: QPInputs) -> tuple[FloatArray, float]:
        return velocity_only(x, inputs)

    def __repr__(self) -> str:
        return "HierarchyFormulation()"


#: The built-in formulations by name.
FORMULATIONS: dict[str, Formulation] = {
    "qp": CustomFormulation("qp", qp),
    "qp_soft": CustomFormulation("qp_soft", qp_soft),
    "qp_slack": CustomFormulation("qp_slack", qp_slack, velocity_and_slack),
    "qp_hierarchy": HierarchyFormulation(),
}


def formulation_from_name(name: str) -> Formulation:
    """The built-in formulation called ``name``.

    Raises:
        InputError: Unknown name; the message lists :data:`FORMULATIONS`.
    """
    try:
        return FORMULATIONS[name]
    except KeyError:
        raise InputError(f"unknown QP formulation {name!r}; available: {sorted(FORMULATIONS)}") from None


def as_formulation(spec: str | Formulation | Callable[[QPInputs], qpsolvers.Problem]) -> Formulation:
    """A formulation from a registry name, a :class:`Formulation`, or a bare builder function.

    A bare function ``f(inputs) -> Problem`` in ``v`` becomes a :class:`CustomFormulation` named
    after it.
    """
    if isinstance(spec, str):
        return formulation_from_name(spec)
    if isinstance(spec, Formulation):
        if not isinstance(spec.name, str) or not spec.name:
            raise InputError(f"formulation {spec!r} needs a non-empty string name")
        return spec
    if callable(spec):
        return CustomFormulation(getattr(spec, "__name__", "custom_qp"), spec)
    raise InputError(f"formulation must be a name, a Formulation or a callable, got {type(spec).__name__}")
