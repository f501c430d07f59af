"""The solver layer: a pluggable backend solving a checked QP (:mod:`.checks`).

A solver is anything satisfying :class:`QPSolver` (``name`` and ``solve(problem, initvals)``
returning ``x`` or ``None``), or a plain callable ``f(problem, initvals) -> x | None``
(:func:`as_solver` wraps it). :class:`QpsolversSolver` drives any installed :mod:`qpsolvers`
backend by name; for DAQP, OSQP and ProxQP it also solves a preallocated
:class:`~.workspace.QPWorkspace` through a persistent, warm-started backend workspace
(:mod:`.backends`, :meth:`QpsolversSolver.solve_workspace`), which is what
:class:`~redqp.resolvers.qp.QPResolver` uses for its built-in formulations.
"""

# ruff: noqa: N806  (P, G, A: the QP's conventional matrix names)

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
import qpsolvers
from numpy.typing import NDArray
from scipy.linalg.lapack import dposv

from redqp.errors import InputError, SolverError
from redqp.numerics import all_finite
from redqp.registry import BACKEND_PREFERENCE, backend_spec
from redqp.resolvers.qp.backends import PERSISTENT, UnsupportedSettingsError
from redqp.resolvers.qp.workspace import QPWorkspace

FloatArray = NDArray[np.float64]


def default_backend() -> str:
    """The first installed backend of :data:`redqp.registry.BACKEND_PREFERENCE` (else any installed one)."""
    for name in BACKEND_PREFERENCE:
        if name in qpsolvers.available_solvers:
            return name
    if qpsolvers.available_solvers:
        return str(qpsolvers.available_solvers[0])
    raise SolverError("no QP backend is installed; install e.g. daqp or quadprog")


# -- solvers ------------------------------------------------------------------------------------


@runtime_checkable
class QPSolver(Protocol):
    """A QP backend: ``solve`` returns the primal solution ``x``, or ``None`` when none was found.

    ``initvals`` is a warm-start guess (the previous step's solution), or ``None``. Raising
    :class:`SolverError` is also allowed; the resolver treats it like ``None``.
    """

    name: str

    def solve(self, problem: qpsolvers.Problem, initvals: FloatArray | None) -> FloatArray | None:
        """Solve ``problem``."""
        ...


class QpsolversSolver:
    """Any installed :mod:`qpsolvers` backend, by name, with tight default tolerances.

    A problem without any constraint (``qp_soft`` without limits) is a linear system ``P x = −q``;
    by default it is solved by Cholesky rather than by the backend, because the backends only add
    failure modes there: qpsolvers hands it to SciPy's LSQR for clarabel (and mosek, scs), whose
    "unbounded below" check rejects stiff well-posed problems (``W_t = 1e8``), and ProxQP stops
    short of 1e-10 on them. ``None`` is returned when ``P`` is not positive definite.

    Variables pinned by their bounds (``lb_i = ub_i``, which :class:`~.limits.LimitSet` produces
    when two limits conflict) are substituted out before the backend sees the problem
    (:func:`eliminate_fixed_variables`): a zero-width box is degenerate for every backend, and
    quadprog reports such problems infeasible.

    Persistent workspaces (:meth:`solve_workspace`): for ``daqp``, ``osqp`` and ``proxqp`` a
    :class:`~.workspace.QPWorkspace` is solved by a backend workspace kept from step to step
    (:mod:`.backends`): set up once with the same settings, updated in place, warm-started. Other
    backends, settings the persistent workspace cannot take, and ``persistent=False`` solve the
    workspace's problem through :meth:`solve` instead.

    Args:
        name: A name in ``qpsolvers.available_solvers``.
        closed_form_unconstrained: Solve unconstrained problems by Cholesky (see above).
        eliminate_fixed: Substitute pinned variables out (see above).
        persistent: Keep persistent backend workspaces where available (see above).
        **settings: Backend settings passed through to ``qpsolvers.solve_problem``; they
            override the backend's tuned ones (:attr:`redqp.registry.BackendSpec.settings`).

    Raises:
        InputError: The backend is unknown or not installed (the message lists those that are).
    """

    def __init__(
        self,
        name: str,
        closed_form_unconstrained: bool = True,
        eliminate_fixed: bool = True,
        persistent: bool = True,
        **settings: Any,
    ) -> None:
        if name not in qpsolvers.available_solvers:
            raise InputError(
                f"QP backend {name!r} is not available; installed backends: {sorted(qpsolvers.available_solvers)}"
            )
        self.name = name
        spec = backend_spec(name)
        self.settings: dict[str, Any] = {**(spec.settings or {}), **settings}
        self.warm_start = spec.warm_start
        self.closed_form_unconstrained = bool(closed_form_unconstrained)
        self.eliminate_fixed = bool(eliminate_fixed)
        self.persistent = bool(persistent) and spec.persistent
        self.stateful = spec.stateful
        # identifies this solver's backend workspaces (kept on each QPWorkspace); a new token
        # after reset() orphans them all
        self._token = object()

    def reset(self) -> None:
        """Drop the persistent backend workspaces (the next solves set up new ones, cold)."""
        self._token = object()

    def solve_workspace(self, ws: QPWorkspace, initvals: FloatArray | None = None) -> FloatArray | None:
        """Solve the problem held by ``ws``; ``None`` when the backend finds no solution.

        ``ws`` must have passed :meth:`QPWorkspace.validate` without pinned variables (the
        resolver sends those to :meth:`solve`, which substitutes them out). Unconstrained
        problems are solved by Cholesky as in :meth:`solve`.

        Raises:
            SolverError: The backend raised (wrapped, with the original as ``__cause__``).
        """
        if self.closed_form_unconstrained and ws.unconstrained:
            return _cholesky(ws.P, ws.q)
        if not self.persistent:
            return self.solve(ws.problem(copy=True), initvals)
        guess = initvals if self.warm_start else None
        cached = ws.backend
        if cached is not None and cached[0] is self._token:
            backend = cached[1]
        else:
            try:
                backend = PERSISTENT[self.name](ws, self.settings)
            except UnsupportedSettingsError:
                self.persistent = False
                return self.solve(ws.problem(copy=True), initvals)
            except Exception as exc:
                raise SolverError(f"QP backend {self.name!r} raised {type(exc).__name__}: {exc}") from exc
            ws.backend = (self._token, backend)
        try:
            x = backend.solve(ws, guess)
            if x is None and self.stateful and cached is not None:
                # what the workspace kept from earlier problems may be what failed: a fresh one
                backend = PERSISTENT[self.name](ws, self.settings)
                ws.backend = (self._token, backend)
                x = backend.solve(ws, None)
        except Exception as exc:
            ws.backend = None  # a backend that raised may be in any state
            raise SolverError(f"QP backend {self.name!r} raised {type(exc).__name__}: {exc}") from exc
        return x

    def solve(self, problem: qpsolvers.Problem, initvals: FloatArray | None = None) -> FloatArray | None:
        """Solve with the backend; ``None`` when it reports no solution.

        Raises:
            SolverError: The backend raised (wrapped, with the original as ``__cause__``).
        """
        guess = initvals if self.warm_start else None
        if (
            self.eliminate_fixed
            and problem.lb is not None
            and problem.ub is not None
            and (problem.lb == problem.ub).any()
        ):
            reduced = eliminate_fixed_variables(problem)
            if reduced.problem is None:  # every variable pinned, or a constraint on pinned ones only
                return reduced.expand(np.zeros(0)) if reduced.feasible else None
            x_free = self._solve(reduced.problem, None if guess is None else guess[reduced.free])
            return None if x_free is None else reduced.expand(x_free)
        return self._solve(problem, guess)

    def _solve(self, problem: qpsolvers.Problem, guess: FloatArray | None) -> FloatArray | None:
        if self.closed_form_unconstrained and problem.is_unconstrained:
            return _cholesky_solve(problem)
        try:
            with warnings.catch_warnings():
                # backends warn on failure and on dense→sparse conversion; failure is read from `found`
                warnings.simplefilter("ignore")
                solution = qpsolvers.solve_problem(problem, self.name, initvals=guess, **self.settings)
        except Exception as exc:
            raise SolverError(f"QP backend {self.name!r} raised {type(exc).__name__}: {exc}") from exc
        if not solution.found or solution.x is None:
            return None
        return np.asarray(solution.x, dtype=float)

    def __repr__(self) -> str:
        return f"QpsolversSolver({self.name!r})"


@dataclass(frozen=True)
class ReducedProblem:
    """A problem with its pinned variables substituted out (:func:`eliminate_fixed_variables`).

    Attributes:
        problem: The problem in the free variables, or ``None`` when nothing is left to solve.
        free: Mask of the free variables (nx,).
        values: The pinned variables' values (their common bound), shape (nx,), 0 where free.
        feasible: False when a constraint on pinned variables only is violated.
    """

    problem: qpsolvers.Problem | None
    free: NDArray[np.bool_]
    values: FloatArray
    feasible: bool = True

    def expand(self, x_free: FloatArray) -> FloatArray:
        """The full solution from the free variables' values."""
        x = self.values.copy()
        x[self.free] = x_free
        return x


def eliminate_fixed_variables(problem: qpsolvers.Problem, tol: float = 1e-12) -> ReducedProblem:
    r"""Substitute the variables with ``lb_i = ub_i`` by their value ``c``.

    With ``F`` the pinned and ``R`` the free variables:
    ``P_RR x_R + (q_R + P_RF c)``, ``G_R x_R ≤ h − G_F c``, ``A_R x_R = b − A_F c``, and the free
    variables keep their bounds. Rows left without any free coefficient are dropped when met
    (within ``tol``) and make the problem infeasible otherwise.
    """
    P, q, G, h, A, b, lb, ub = problem.unpack_as_dense()
    if lb is None or ub is None:
        raise SolverError("eliminate_fixed_variables needs both lb and ub")
    dense_p = np.asarray(P, dtype=float)
    fixed = lb == ub
    free = ~fixed
    values = np.where(fixed, lb, 0.0)
    c = values[fixed]
    feasible = True

    def reduce_rows(mat: Any, rhs: FloatArray, equality: bool) -> tuple[FloatArray | None, FloatArray | None]:
        nonlocal feasible
        dense = np.asarray(mat, dtype=float)
        rhs_r = rhs - dense[:, fixed] @ c
        mat_r = dense[:, free]
        empty = ~np.any(mat_r != 0.0, axis=1)
        if empty.any():
            met = np.abs(rhs_r[empty]) <= tol if equality else rhs_r[empty] >= -tol
            feasible = feasible and bool(met.all())
            mat_r, rhs_r = mat_r[~empty], rhs_r[~empty]
        return (mat_r, rhs_r) if rhs_r.size else (None, None)

    G_r, h_r = reduce_rows(G, h, equality=False) if G is not None and h is not None else (None, None)
    A_r, b_r = reduce_rows(A, b, equality=True) if A is not None and b is not None else (None, None)
    if not free.any() or not feasible:
        return ReducedProblem(None, free, values, feasible)
    lb_r, ub_r = lb[free], ub[free]
    box = bool(np.isfinite(lb_r).any() or np.isfinite(ub_r).any())
    reduced = qpsolvers.Problem(
        dense_p[np.ix_(free, free)],
        q[free] + dense_p[np.ix_(free, fixed)] @ c,
        G_r,
        h_r,
        A_r,
        b_r,
        lb_r if box else None,
        ub_r if box else None,
    )
    return ReducedProblem(reduced, free, values, feasible)


def _cholesky_solve(problem: qpsolvers.Problem) -> FloatArray | None:
    """``x = −P⁻¹ q`` for a positive-definite ``P``; ``None`` when ``P`` is not."""
    P = np.asarray(problem.unpack_as_dense()[0], dtype=float)
    return _cholesky(P, np.asarray(problem.q, dtype=float))


def _cholesky(P: FloatArray, q: FloatArray) -> FloatArray | None:  # noqa: N803 - the QP's P
    """``−P⁻¹ q`` by LAPACK's Cholesky solve ``dposv``; ``None`` unless ``P`` is positive definite.

    (``numpy.linalg``'s cholesky and two triangular solves cost ~10 µs in error-state set-up alone.)
    """
    _, x, info = dposv(P, -q, lower=True)
    if info != 0 or not all_finite(x):
        return None
    return np.asarray(x, dtype=float)


class CallableSolver:
    """A plain function ``f(problem, initvals) -> x | None`` as a :class:`QPSolver`.

    Args:
        func: The function.
        name: Label; default the function's ``__name__``.
    """

    def __init__(
        self, func: Callable[[qpsolvers.Problem, FloatArray | None], FloatArray | None], name: str | None = None
    ):
        if not callable(func):
            raise InputError(f"a solver function must be callable, got {type(func).__name__}")
        self.func = func
        self.name: str = name or str(getattr(func, "__name__", "custom"))

    def solve(self, problem: qpsolvers.Problem, initvals: FloatArray | None = None) -> FloatArray | None:
        """Call the function; any exception it raises becomes a :class:`SolverError` (the fallback)."""
        try:
            x = self.func(problem, initvals)
        except SolverError:
            raise
        except Exception as exc:  # a user's solver: whatever it raises must reach the documented fallback
            raise SolverError(f"solver {self.name!r} raised {type(exc).__name__}: {exc}") from exc
        return None if x is None else np.asarray(x, dtype=float)

    def __repr__(self) -> str:
        return f"CallableSolver({self.name!r})"


SolverSpec = str | QPSolver | Callable[[qpsolvers.Problem, "FloatArray | None"], "FloatArray | None"] | None


def as_solver(spec: SolverSpec = None, settings: dict[str, Any] | None = None) -> QPSolver:
    """A :class:`QPSolver` from a backend name, a protocol object, or a plain callable.

    ``None`` selects :func:`default_backend`.

    Raises:
        InputError: Unknown backend, or ``settings`` given with something other than a name.
    """
    if spec is None or isinstance(spec, str):
        return QpsolversSolver(spec or default_backend(), **(settings or {}))
    if settings:
        raise InputError("solver_settings only apply to a backend given by name; configure your solver object directly")
    if isinstance(spec, QpsolversSolver):
        return spec
    if isinstance(spec, QPSolver):  # a user's solver object: guarded like a plain function
        return CallableSolver(spec.solve, name=spec.name)
    if callable(spec):
        return CallableSolver(spec)
    raise InputError(f"solver must be a backend name, a QPSolver or a callable, got {type(spec).__name__}")
