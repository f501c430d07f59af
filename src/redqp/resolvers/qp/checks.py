"""Checks of a :class:`qpsolvers.Problem` before a backend sees it and of the backend's answer.

The backends are not trusted (``docs/peers.md``, backend hazards): piqp crashes on wrong shapes,
daqp and quadprog return NaN for NaN input, interior-point and ADMM backends return constraint-
violating iterates on infeasible problems, and :mod:`qpsolvers` checks none of this. Hence
:func:`validate_problem` runs before every solve and :func:`check_solution` after, both raising
:class:`redqp.errors.SolverError` with a message naming the field and the defect.
(``qpsolvers.Problem.check_constraints`` checks only the pairing of ``G``/``h`` and ``A``/``b``,
with messages that do not name the field as given; :func:`primal_residuals` splits qpsolvers'
single ``Solution.primal_residual`` into its three parts for the message.)
"""

# ruff: noqa: N806  (P, G, A: the QP's conventional matrix names)

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import qpsolvers
import scipy.sparse as spa
from numpy.typing import NDArray

from redqp.errors import SolverError
from redqp.resolvers.qp.workspace import QPWorkspace

FloatArray = NDArray[np.float64]


def _first(indices: NDArray[np.intp], limit: int = 5) -> list[Any]:
    if indices.ndim == 2 and indices.shape[1] > 1:
        return [tuple(int(i) for i in row) for row in indices[:limit]]
    return [int(i) for i in indices.reshape(-1)[:limit]]


def _entries(value: Any) -> tuple[FloatArray, bool]:
    """The stored entries of a dense or sparse array, and whether it is sparse."""
    if spa.issparse(value):
        return np.asarray(value.data, dtype=float), True
    return np.asarray(value, dtype=float), False


def _check_finite(name: str, value: Any, allow: float | None = None) -> None:
    """Raise unless every entry is finite (``allow`` = +inf or -inf is also accepted)."""
    data, sparse = _entries(value)
    # fast path, one comparison: NaN compares False, so these also reject NaN
    if allow is None:
        if np.isfinite(data).all():
            return
    elif (data < np.inf).all() if allow < 0 else (data > -np.inf).all():
        return
    bad = ~np.isfinite(data)
    if allow is not None:
        bad &= data != allow
    if sparse:
        coo = spa.coo_matrix(value)
        sel = ~np.isfinite(coo.data) if allow is None else ~np.isfinite(coo.data) & (coo.data != allow)
        where = [(int(r), int(c)) for r, c in zip(coo.row[sel][:5], coo.col[sel][:5], strict=True)]
    else:
        where = _first(np.argwhere(bad))
    extra = "" if allow is None else f" (only {allow} is allowed besides finite values)"
    raise SolverError(f"QP field {name!r} has invalid (NaN or infinite) entries at {where}{extra}")


def check_structure(problem: qpsolvers.Problem) -> None:
    """Check the shapes of a problem: what a :class:`~.workspace.QPWorkspace` of its structure needs.

    ``P`` square (nx, nx) with ``nx = len(q)``; ``G``/``h`` and ``A``/``b`` given in pairs with
    matching row counts and ``nx`` columns; ``lb``, ``ub`` of shape (nx,).

    Raises:
        SolverError: The first defect found, naming the field.
    """
    P, q, G, h, A, b, lb, ub = problem.unpack()
    q_arr = np.asarray(q)
    if q_arr.ndim != 1:
        raise SolverError(f"QP field 'q' must be a vector, got shape {q_arr.shape}")
    nx = q_arr.shape[0]
    if P is None or P.shape != (nx, nx):
        shape = None if P is None else P.shape
        raise SolverError(f"QP field 'P' has shape {shape}, expected ({nx}, {nx}) to match 'q'")
    for mat, vec, mname, vname in ((G, h, "G", "h"), (A, b, "A", "b")):
        if (mat is None) != (vec is None):
            given, missing = (mname, vname) if vec is None else (vname, mname)
            raise SolverError(f"QP field {given!r} is given without {missing!r}")
        if mat is None:
            continue
        rows = np.asarray(vec).shape
        if len(rows) != 1:
            raise SolverError(f"QP field {vname!r} must be a vector, got shape {rows}")
        if mat.shape != (rows[0], nx):
            raise SolverError(
                f"QP field {mname!r} has shape {mat.shape}, expected ({rows[0]}, {nx}) to match {vname!r}, 'q'"
            )
    for vec, vname in ((lb, "lb"), (ub, "ub")):
        if vec is not None and np.asarray(vec).shape != (nx,):
            raise SolverError(f"QP field {vname!r} has shape {np.asarray(vec).shape}, expected ({nx},)")


def validate_problem(problem: qpsolvers.Problem) -> None:
    """Check a problem before it reaches a backend.

    :func:`check_structure`; then the values, as :meth:`~.workspace.QPWorkspace.validate` of a
    workspace holding them decides (every entry finite except ``+inf`` in ``h`` and ``ub`` and
    ``-inf`` in ``lb``; ``lb ≤ ub``), the defect located field by field for the message; and
    ``P`` symmetric (to ``1e-9`` relative).

    Raises:
        SolverError: The first defect found, naming the field.
    """
    check_structure(problem)
    ws = QPWorkspace.of(problem)
    if ws.validate() == "invalid":
        _locate_invalid(problem)  # raises, unless the verdict was a sum of squares overflowing
    check_symmetric(ws.P)


def _locate_invalid(problem: qpsolvers.Problem) -> None:
    """Raise the first invalid value of a problem (in field order), naming the field and the indices."""
    P, q, G, h, A, b, lb, ub = problem.unpack()
    _check_finite("P", P)
    _check_finite("q", q)
    if G is not None:
        _check_finite("G", G)
        _check_finite("h", h, allow=np.inf)
    if A is not None:
        _check_finite("A", A)
        _check_finite("b", b)
    if lb is not None:
        _check_finite("lb", lb, allow=-np.inf)
    if ub is not None:
        _check_finite("ub", ub, allow=np.inf)
    if lb is not None and ub is not None and not (lb <= ub).all():
        crossed = np.flatnonzero(~(np.asarray(lb) <= np.asarray(ub)))
        idx = crossed[:5]
        raise SolverError(
            f"QP bounds are inconsistent: lb > ub at indices {idx.tolist()} "
            f"(lb = {np.asarray(lb)[idx].tolist()}, ub = {np.asarray(ub)[idx].tolist()})"
        )


def check_symmetric(P: FloatArray) -> None:  # noqa: N803 - the QP's P
    """Raise unless the dense ``P`` is symmetric to ``1e-9 max(1, max |P|)``."""
    if not np.array_equal(P, P.T):
        asym = float(np.max(np.abs(P - P.T)))
        if asym > 1e-9 * max(1.0, float(np.max(np.abs(P)))):
            raise SolverError(f"QP field 'P' is not symmetric: max |P − Pᵀ| = {asym:.3e}")


# -- checking a solution ------------------------------------------------------------------------


@dataclass(frozen=True)
class PrimalResiduals:
    """Constraint violations of a candidate solution (0 where a constraint is absent or met).

    Attributes:
        equality: ``max |A x − b|``.
        inequality: ``max(G x − h, 0)``.
        bounds: ``max(lb − x, x − ub, 0)``.
    """

    equality: float
    inequality: float
    bounds: float

    @property
    def worst(self) -> float:
        """The largest of the three."""
        return max(self.equality, self.inequality, self.bounds)


def primal_residuals(problem: qpsolvers.Problem | QPWorkspace, x: FloatArray) -> PrimalResiduals:
    """The constraint violations of ``x`` (of the right shape) (:meth:`~.workspace.QPWorkspace.residuals`)."""
    ws = problem if isinstance(problem, QPWorkspace) else QPWorkspace.of(problem)
    return PrimalResiduals(*ws.residuals(x))


def check_solution(problem: qpsolvers.Problem | QPWorkspace, x: Any, tol: float = 1e-6) -> FloatArray:
    """Return ``x`` as a float vector if it is a finite, feasible (within ``tol``) point of ``problem``.

    ``problem`` may be a workspace (after its :meth:`~.workspace.QPWorkspace.validate`).

    Raises:
        SolverError: ``x`` missing, of the wrong shape, non-finite, or violating an equality,
            inequality or bound by more than ``tol`` (absolute).
    """
    if x is None:
        raise SolverError("the solver returned no solution")
    arr = np.asarray(x, dtype=float)
    ws = problem if isinstance(problem, QPWorkspace) else QPWorkspace.of(problem)
    nx = ws.nx
    if arr.shape != (nx,):
        raise SolverError(f"the solution has shape {arr.shape}, expected ({nx},)")
    if not np.all(np.isfinite(arr)):
        raise SolverError(f"the solution is not finite at indices {_first(np.flatnonzero(~np.isfinite(arr)))}")
    res = primal_residuals(ws, arr)
    for what, value, expr in (
        ("equality constraints", res.equality, "max |A x − b|"),
        ("inequality constraints", res.inequality, "max(G x − h)"),
        ("bounds", res.bounds, "max(lb − x, x − ub)"),
    ):
        if value > tol:
            raise SolverError(f"the solution violates the {what}: {expr} = {value:.3e} > tolerance {tol:.1e}")
    return arr
