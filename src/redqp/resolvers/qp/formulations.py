r"""The built-in outer-loop QPs in the joint velocity ``v`` [rad/s]: qp, qp_soft, qp_slack, qp_hierarchy.

Each is a problem

.. math::
    \min_x \tfrac12 x^T P x + q^T x \quad \text{s.t.}\quad G x \le h,\ A x = b,\ lb \le x \le ub

whose variable ``x`` is ``v`` (n,) or ``v`` stacked with extra variables (notation of
:mod:`.inputs`), written once, as an in-place assembler (:class:`~.assembly.StructuredAssembler`)
that fills preallocated workspaces: what does not change between steps (``P = W`` of ``qp``, the
identity block and slack weight of ``qp_slack``, the slack variables' infinite bounds) is written
when the workspace is created, and the weight matrices are checked once. The pure builders
(:func:`qp`, :func:`qp_soft`, ...) return the same problem as a :class:`qpsolvers.Problem`,
assembled into a new workspace (for custom solvers and as reference).

:data:`FORMULATIONS` holds them by name; :mod:`.plugins` is the interface for users' own.
"""

# ruff: noqa: N806  (P, W, G, A: the QP's conventional matrix names)

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import qpsolvers

from redqp.errors import InputError
from redqp.resolvers.qp.assembly import StructuredAssembler, problem_of
from redqp.resolvers.qp.inputs import FloatArray, QPInputs, QPWeights, weight_matrix
from redqp.resolvers.qp.plugins import CustomFormulation, Formulation, velocity_and_slack, velocity_only
from redqp.resolvers.qp.workspace import QPWorkspace


def _diagonal(weight: FloatArray) -> FloatArray | None:
    """The diagonal of ``weight`` when it is a diagonal matrix, else ``None``."""
    d = np.diag(weight).copy()
    return d if np.array_equal(weight, np.diag(d)) else None


def matvec(matrix: FloatArray, vector: FloatArray, out: FloatArray) -> FloatArray:
    """``out = M v`` for ``v`` (k,) or stacked rows ``v`` (B, k), with one ``M`` (r, k) or one per row (B, r, k)."""
    if vector.ndim == 1:
        return np.matmul(matrix, vector, out=out)
    if matrix.ndim == 2:
        return np.matmul(vector, matrix.T, out=out)
    np.matmul(matrix, vector[..., None], out=out[..., None])
    return out


class StrictAssembler(StructuredAssembler):
    """:func:`qp`: ``P = W``, ``q = −W s``, ``A = J``, ``b = u`` (also level 2 of the hierarchy)."""

    stackable = True

    def __init__(self, n: int, m: int, weights: QPWeights) -> None:
        super().__init__(n, m, weights)
        self.W = weight_matrix(weights.joint, n, "QP weight 'joint' (W)")
        self._minus_w = None if (d := _diagonal(self.W)) is None else -d

    def size(self, stage: int) -> tuple[int, int]:
        return self.n, self.m

    def fill_constants(self, ws: QPWorkspace, stage: int) -> None:
        ws.P[:] = self.W
        ws.constant_P = True

    def _strict(self, ws: QPWorkspace, b: FloatArray) -> None:
        """``J v = b`` and ``min ½ (v − s)ᵀ W (v − s)``."""
        assert ws.A is not None
        assert ws.b is not None
        if self._minus_w is not None:  # q = −W s
            np.multiply(self._minus_w, self.s, out=ws.q)
        else:
            np.negative(matvec(self.W, self.s, ws.q), out=ws.q)
        ws.A[...] = self.jac
        ws.b[...] = b
        self._box_and_rows(ws)

    def assemble(self, ws: QPWorkspace, stage: int, previous: FloatArray | None) -> None:
        self._strict(ws, self.u)


class SoftAssembler(StructuredAssembler):
    """:func:`qp_soft`: ``P = Jᵀ W_t J + W_r (+ μ I)``, symmetrised, ``q = −Jᵀ W_t u − W_r s``."""

    def __init__(self, n: int, m: int, weights: QPWeights) -> None:
        super().__init__(n, m, weights)
        self.Wt = weight_matrix(weights.task, m, "QP weight 'task' (Wt)")
        self.Wr = weight_matrix(weights.regularization, n, "QP weight 'regularization' (Wr)")
        self.damping = float(weights.damping)
        self._mu_eye = self.damping * np.eye(n) if self.damping > 0.0 else None

    stackable = True

    def size(self, stage: int) -> tuple[int, int]:
        return self.n, 0

    def assemble(self, ws: QPWorkspace, stage: int, previous: FloatArray | None) -> None:
        jac, n, m = self.jac, self.n, self.m
        jt_wt = np.matmul(np.swapaxes(jac, -1, -2), self.Wt, out=ws.buffer("jt_wt", n, m))
        P = np.matmul(jt_wt, jac, out=ws.buffer("sym", n, n))
        P += self.Wr
        if self._mu_eye is not None:
            P += self._mu_eye
        np.add(P, np.swapaxes(P, -1, -2), out=ws.P)
        ws.P *= 0.5
        matvec(jt_wt, self.u, ws.q)
        np.negative(ws.q, out=ws.q)
        ws.q -= matvec(self.Wr, self.s, ws.buffer("wr_s", n))
        self._box_and_rows(ws)


class SlackAssembler(StrictAssembler):
    """:func:`qp_slack`: ``x = (v, w)``, ``P = diag(W, ρ I)``, ``q = (−W s, 0)``, ``A = [J I]``, ``b = u``."""

    def size(self, stage: int) -> tuple[int, int]:
        return self.n + self.m, self.m

    def fill_constants(self, ws: QPWorkspace, stage: int) -> None:
        n, m = self.n, self.m
        ws.P[:] = 0.0
        ws.P[:n, :n] = self.W
        ws.P[n:, n:] = self.weights.slack * np.eye(m)
        ws.constant_P = True
        assert ws.A is not None
        ws.A[:, n:] = np.eye(m)
        if ws.box:
            assert ws.lb is not None
            assert ws.ub is not None
            ws.lb[n:] = -np.inf
            ws.ub[n:] = np.inf
        if ws.n_in:
            assert ws.G is not None
            ws.G[:, n:] = 0.0

    def assemble(self, ws: QPWorkspace, stage: int, previous: FloatArray | None) -> None:
        n = self.n
        assert ws.A is not None
        assert ws.b is not None
        q = ws.q[..., :n]
        if self._minus_w is not None:  # q = (−W s, 0)
            np.multiply(self._minus_w, self.s, out=q)
        else:
            np.negative(matvec(self.W, self.s, q), out=q)
        ws.q[..., n:] = 0.0
        ws.A[..., :n] = self.jac
        ws.b[...] = self.u
        self._box_and_rows(ws)

    def extract(self, x: FloatArray) -> tuple[FloatArray, float]:
        """``v = x[:n]`` and ``‖w‖₂`` (as :func:`~.plugins.velocity_and_slack`), per row of a stack too."""
        if x.ndim == 1:
            return x[: self.n], float(np.linalg.norm(x[self.n :]))
        return x[:, : self.n], np.linalg.norm(x[:, self.n :], axis=-1)


class HierarchyAssembler(StrictAssembler):
    """:func:`qp_hierarchy_level1` (stage 0: ``P = JᵀJ + ε I``, ``q = −Jᵀu − ε s``) and level 2 (stage 1)."""

    stages = 2
    stackable = False

    def __init__(self, n: int, m: int, weights: QPWeights) -> None:
        super().__init__(n, m, weights)
        self.eps = float(weights.level1_regularization)
        self._eps_eye = self.eps * np.eye(n)
        self._jtj = np.zeros((n, n))
        self._eps_s = np.zeros(n)
        self._target = np.zeros(m)
        self._v_hat = np.zeros(n)

    def size(self, stage: int) -> tuple[int, int]:
        return (self.n, 0) if stage == 0 else (self.n, self.m)

    def fill_constants(self, ws: QPWorkspace, stage: int) -> None:
        if stage == 1:
            super().fill_constants(ws, stage)

    def assemble(self, ws: QPWorkspace, stage: int, previous: FloatArray | None) -> None:
        if stage == 1:
            assert previous is not None
            self._strict(ws, self.target(previous))
            return
        jac = self.jac
        jtj = np.matmul(jac.T, jac, out=self._jtj)
        jtj += self._eps_eye
        np.add(jtj, jtj.T, out=ws.P)  # JᵀJ is symmetric up to round-off: make it exactly so
        ws.P *= 0.5
        np.matmul(jac.T, self.u, out=ws.q)
        np.negative(ws.q, out=ws.q)
        ws.q -= np.multiply(self.eps, self.s, out=self._eps_s)
        self._box_and_rows(ws)

    def target(self, v1: FloatArray) -> FloatArray:
        """:func:`hierarchy_target` of this step into a buffer of this assembler (no limits: unbounded)."""
        bounds, u = self.bounds, self.u
        v_hat = v1 if bounds is None else np.clip(v1, bounds.lb, bounds.ub, out=self._v_hat)
        achieved = np.matmul(self.jac, v_hat, out=self._target)
        if np.max(np.abs(achieved - u), initial=0.0) <= self.weights.level1_snap:
            return u
        return achieved


# -- the pure builders: each assembled into a new workspace -------------------------------------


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
    return problem_of(StrictAssembler(inputs.n, inputs.m, inputs.weights), inputs)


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
    return problem_of(SoftAssembler(inputs.n, inputs.m, inputs.weights), inputs)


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
    return problem_of(SlackAssembler(inputs.n, inputs.m, inputs.weights), inputs)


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
    return problem_of(HierarchyAssembler(inputs.n, inputs.m, inputs.weights), inputs)


def hierarchy_target(inputs: QPInputs, v1: FloatArray) -> FloatArray:
    r"""The task value level 2 must keep: ``t = J v̂₁``, or ``u`` when level 1 reached it.

    ``v̂₁ = clip(v₁, lb, ub)`` removes the level-1 solver's tolerance-sized bound violations, so
    ``v̂₁`` is feasible for level 2 whenever there are no rows ``G``. If ``‖J v̂₁ − u‖∞`` is within
    ``QPWeights.level1_snap`` the task is taken as achievable and ``t = u``, which removes the
    ``ε`` bias of level 1 (with no active limit the hierarchy then equals ``qp``, i.e. eq. (10)).
    """
    assembler = HierarchyAssembler(inputs.n, inputs.m, inputs.weights)
    assembler.start(inputs.jacobian, inputs.u, inputs.secondary, inputs.bounds)
    return np.array(assembler.target(v1), dtype=float)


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
    return problem_of(HierarchyAssembler(inputs.n, inputs.m, inputs.weights), inputs, 1, v1)


def qp_hierarchy(inputs: QPInputs) -> tuple[qpsolvers.Problem, Callable[[FloatArray], qpsolvers.Problem]]:
    """The strict two-level hierarchy: level 1's problem, and a builder of level 2 from ``v₁``.

    See :func:`qp_hierarchy_level1` and :func:`qp_hierarchy_level2`.
    """
    return qp_hierarchy_level1(inputs), lambda v1: qp_hierarchy_level2(inputs, v1)


# -- the registry -------------------------------------------------------------------------------


class BuiltinFormulation(CustomFormulation):
    """A built-in formulation: a :class:`~.plugins.CustomFormulation` of its pure builder, with its assembler.

    Args:
        name: Method name.
        assembler: The :class:`~.assembly.StructuredAssembler` class.
        build: Its pure builder (the first stage's).
        extract: Its extraction, as :func:`~.plugins.velocity_only`.
    """

    def __init__(
        self,
        name: str,
        assembler: type[StructuredAssembler],
        build: Callable[[QPInputs], qpsolvers.Problem],
        extract: Callable[[FloatArray, QPInputs], tuple[FloatArray, float]] = velocity_only,
    ) -> None:
        super().__init__(name, build, extract)
        self._assembler = assembler

    def assembler(self, n: int, m: int, weights: QPWeights) -> StructuredAssembler:
        """A new in-place assembler for ``n`` joints, ``m`` task rows and ``weights``."""
        return self._assembler(n, m, weights)

    def __repr__(self) -> str:
        return f"BuiltinFormulation({self.name!r})"


class HierarchyFormulation(BuiltinFormulation):
    """The strict two-level hierarchy (``qp_hierarchy``), also a :class:`~.plugins.StagedFormulation`."""

    def __init__(self) -> None:
        super().__init__("qp_hierarchy", HierarchyAssembler, qp_hierarchy_level1)

    def refine(self, inputs: QPInputs, x: FloatArray, stage: int) -> qpsolvers.Problem | None:
        return qp_hierarchy_level2(inputs, x) if stage == 0 else None

    def __repr__(self) -> str:
        return "HierarchyFormulation()"


#: The built-in formulations by name.
FORMULATIONS: dict[str, Formulation] = {
    "qp": BuiltinFormulation("qp", StrictAssembler, qp),
    "qp_soft": BuiltinFormulation("qp_soft", SoftAssembler, qp_soft),
    "qp_slack": BuiltinFormulation("qp_slack", SlackAssembler, qp_slack, velocity_and_slack),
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
