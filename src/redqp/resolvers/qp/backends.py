"""Persistent, warm-started backend workspaces for DAQP, OSQP and ProxQP, bound to a QP workspace.

:class:`~.solvers.QpsolversSolver` solves a :class:`~.workspace.QPWorkspace` through one of these
when its backend has one (the registry's ``BackendSpec.persistent``; the class: :data:`PERSISTENT`),
instead of building a :class:`qpsolvers.Problem` and letting :mod:`qpsolvers` convert it (and, for
OSQP and ProxQP, set the solver up) at every step. Each class is created once per workspace from
the backend settings qpsolvers would have received, and then per step only copies the new values
into the backend:

- :class:`DaqpWorkspace` calls ``daqp.solve`` on the workspace's own arrays, which are laid
  out as DAQP takes them (rows ``[G; A]``, bounds ``[ub; h; b]`` and ``[lb; −∞; b]``, equality
  senses): no copy at all. DAQP keeps no state between calls.
- :class:`OsqpWorkspace` sets one ``osqp.OSQP`` up (builtin algebra: no probe for GPU or MKL
  backends) with dense sparsity patterns, and per step updates ``q``, ``l``, ``u`` and the
  changing matrix entries; it warm-starts from the previous solution (its dual from its own
  previous iterate), or cold-starts (zero primal and dual) when the resolver has none.
- :class:`ProxqpWorkspace` keeps one ``proxsuite.proxqp.dense.QP`` (bounds as inequality
  rows, as qpsolvers passes them), updated per step without recomputing the preconditioner,
  warm-started with the previous primal solution (``WARM_START``, which is what qpsolvers'
  ``initvals`` does). Two ProxQP hazards avoided: ``WARM_START_WITH_PREVIOUS_RESULT`` segfaults
  before the first solve, and on a sequence of unrelated problems it ran 15 million iterations
  (30 s) where the primal warm start needs 20.

A persistent workspace keeps what its backend computed for earlier problems (OSQP its Ruiz
scaling and adapted step size, ProxQP its preconditioner): when a solve fails,
:meth:`~.solvers.QpsolversSolver.solve_workspace` sets a new one up on the current problem and
solves once more from cold, which is exactly a fresh solve. (On the degenerate second level of
``qp_hierarchy``, a single feasible point, a persistent OSQP stopped "solved inaccurate" after
1e5 iterations where a fresh one converged in 100.) A backend's solution is always copied out
(ProxQP returns a view of its own memory).
"""

# ruff: noqa: N806  (P, A, G: the QP's conventional matrix names)

from __future__ import annotations

from collections.abc import Callable
from ctypes import c_int
from functools import partial
from typing import Any

import numpy as np
import scipy.sparse as spa
from numpy.typing import NDArray

from redqp.resolvers.qp.workspace import QPWorkspace

FloatArray = NDArray[np.float64]


class UnsupportedSettingsError(Exception):
    """The settings cannot be mapped onto the persistent workspace (solve through qpsolvers instead)."""


class DaqpWorkspace:
    """``daqp.solve`` on the workspace's own arrays (see the module docstring).

    Without a primal start: on the benchmark's closed-loop trajectories DAQP's warm start made
    every step about 1.5 µs slower (n = 3 to 30), and a strictly convex QP's solution does not
    depend on it.
    """

    def __init__(self, ws: QPWorkspace, settings: dict[str, Any]) -> None:
        import daqp

        self.settings = dict(settings)
        self.sense = np.zeros(ws.hi.size, dtype=c_int)
        self.sense[ws.hi.size - ws.n_eq :] = 5  # equality rows
        #: ``daqp.solve`` bound to the workspace's arrays: called, it solves their current values and
        #: returns ``(x, f, exitflag, info)``, a solution when ``exitflag > 0`` (loops over many
        #: workspaces, :class:`~redqp.batched.qp.BatchQP`, call it directly).
        self.call: Callable[[], tuple[FloatArray, float, int, dict[str, Any]]] = partial(
            daqp.solve, ws.P, ws.q, ws.rows, ws.hi, ws.lo, self.sense, **self.settings
        )

    def solve(self, ws: QPWorkspace, initvals: FloatArray | None) -> FloatArray | None:
        x, _, flag, _ = self.call()  # (this backend is its workspace's: ws is the bound one)
        return x if flag > 0 else None


def _dense_csc(mask: NDArray[np.bool_]) -> spa.csc_matrix:
    """A CSC matrix whose stored entries are exactly ``mask``'s True entries (explicit zeros kept)."""
    rows, cols = np.nonzero(mask)
    mat = spa.csc_matrix((np.zeros(rows.size), (rows, cols)), shape=mask.shape)
    mat.sort_indices()
    return mat


class OsqpWorkspace:
    """One persistent ``osqp.OSQP`` per QP workspace (see the module docstring).

    Constraint rows are the workspace's ``C = [I; G; A]`` with ``l = lo``, ``u = hi``
    (infinities clamped to OSQP's ``OSQP_INFTY``, as its Python interface does).
    """

    def __init__(self, ws: QPWorkspace, settings: dict[str, Any]) -> None:
        import osqp

        settings = dict(settings)
        settings.pop("raise_error", None)  # failure is read from the status
        settings.setdefault("verbose", False)
        nx, nb = ws.nx, ws.n_box
        p_mask = np.triu(np.ones((nx, nx), dtype=bool))
        a_mask = np.ones(ws.C.shape, dtype=bool)
        a_mask[:nb] = np.eye(nx, dtype=bool)[:nb]
        P = _dense_csc(p_mask)
        A = _dense_csc(a_mask)
        # each stored entry's position in the dense, row-major P and C it is gathered from
        pr, pc = _csc_coordinates(P)
        self._p_src = pr * nx + pc
        ar, ac = _csc_coordinates(A)
        self._a_src = ar * nx + ac
        self._varying_a = ws.C.shape[0] > nb  # the identity rows never change
        self._px = np.zeros(self._p_src.size)
        self._ax = np.zeros(self._a_src.size)
        self.l = np.zeros(ws.lo.size)
        self.u = np.zeros(ws.hi.size)
        self.osqp = osqp.OSQP(algebra="builtin")
        self.infinity = float(self.osqp.constant("OSQP_INFTY"))
        self._fill(ws)
        P.data[:] = ws.P.ravel()[self._p_src]
        A.data[:] = self._ax
        try:
            self.osqp.setup(P=P, q=ws.q, A=A, l=self.l, u=self.u, **settings)
        except ValueError as exc:  # unknown setting names
            raise UnsupportedSettingsError(str(exc)) from exc
        self._solved_status = int(osqp.SolverStatus.OSQP_SOLVED)
        ext = getattr(self.osqp, "_solver", None)
        needed = ("update_data_vec", "update_data_mat", "warm_start", "solve", "info", "solution")
        # osqp's extension object, when it has the members used here: skips the Python wrapper's
        # per-call conversions and its result namespace (about 10 µs per step)
        self._ext = ext if ext is not None and all(hasattr(ext, a) for a in needed) else None
        self._zeros_x = np.zeros(nx)
        self._zeros_y = np.zeros(ws.lo.size)

    def _fill(self, ws: QPWorkspace) -> None:
        np.maximum(ws.lo, -self.infinity, out=self.l)
        np.minimum(ws.hi, self.infinity, out=self.u)
        np.take(ws.C.ravel(), self._a_src, out=self._ax)

    def solve(self, ws: QPWorkspace, initvals: FloatArray | None) -> FloatArray | None:
        self._fill(ws)
        px = None if ws.constant_P else np.take(ws.P.ravel(), self._p_src, out=self._px)
        ax = self._ax if self._varying_a else None
        ext = self._ext
        if ext is not None:
            ext.update_data_vec(q=ws.q, l=self.l, u=self.u)
            if px is not None or ax is not None:
                ext.update_data_mat(P_x=px, P_i=None, A_x=ax, A_i=None)
        else:
            kwargs: dict[str, Any] = {"q": ws.q, "l": self.l, "u": self.u}
            if px is not None:
                kwargs["Px"] = px
            if ax is not None:
                kwargs["Ax"] = ax
            self.osqp.update(**kwargs)
        if ext is not None:
            if initvals is None:
                ext.warm_start(self._zeros_x, self._zeros_y)
            else:
                ext.warm_start(initvals, None)
            ext.solve()
            if ext.info.status_val != self._solved_status:
                return None
            return np.array(ext.solution.x, dtype=float)
        if initvals is None:
            self.osqp.warm_start(x=self._zeros_x, y=self._zeros_y)
        else:
            self.osqp.warm_start(x=initvals)
        res = self.osqp.solve(raise_error=False)
        if res.info.status_val != self._solved_status:
            return None
        return np.array(res.x, dtype=float)


def _csc_coordinates(mat: spa.csc_matrix) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Row and column of each stored entry, in storage order."""
    cols = np.repeat(np.arange(mat.shape[1]), np.diff(mat.indptr))
    return mat.indices.astype(np.intp), cols.astype(np.intp)


class ProxqpWorkspace:
    """One persistent ``proxsuite.proxqp.dense.QP`` per QP workspace (see the module docstring).

    Inequalities are the workspace's rows ``[I; G]`` with bounds ``lo``, ``hi`` (views, no
    copy), as qpsolvers passes them: ProxQP's own box constraints did not converge with infinite
    bounds (a ``qp_slack`` problem ran for 30 s).
    """

    #: Settings passed to ``init`` rather than set on ``QP.settings``.
    _INIT_ARGS = ("rho", "mu_eq", "mu_in", "compute_preconditioner")

    def __init__(self, ws: QPWorkspace, settings: dict[str, Any]) -> None:
        from proxsuite import proxqp

        self._solved = proxqp.QPSolverOutput.PROXQP_SOLVED
        nx, me = ws.nx, ws.n_eq
        rows = ws.n_box + ws.n_in
        self.qp = proxqp.dense.QP(nx, me, rows)
        init_args = {k: settings[k] for k in self._INIT_ARGS if k in settings}
        for key, value in settings.items():
            if key in self._INIT_ARGS:
                continue
            if key in ("x", "y", "z", "initial_guess") or not hasattr(self.qp.settings, key):
                raise UnsupportedSettingsError(f"ProxQP setting {key!r} has no persistent equivalent")
            setattr(self.qp.settings, key, value)
        self.C = ws.C[:rows] if rows else None
        self.l = ws.lo[:rows] if rows else None
        self.u = ws.hi[:rows] if rows else None
        self._rows_vary = ws.n_in > 0  # the identity rows of a box never change
        self.qp.init(ws.P, ws.q, ws.A, ws.b, self.C, self.l, self.u, **init_args)
        self._cold = proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
        self._warm = proxqp.InitialGuess.WARM_START

    def solve(self, ws: QPWorkspace, initvals: FloatArray | None) -> FloatArray | None:
        qp = self.qp
        qp.update(
            H=None if ws.constant_P else ws.P,
            g=ws.q,
            A=ws.A,
            b=ws.b,
            C=self.C if self._rows_vary else None,
            l=self.l,
            u=self.u,
            update_preconditioner=False,
        )
        if initvals is None:
            qp.settings.initial_guess = self._cold
            qp.solve()
        else:
            qp.settings.initial_guess = self._warm
            qp.solve(initvals, None, None)
        if qp.results.info.status != self._solved:
            return None
        return np.array(qp.results.x, dtype=float)


#: The workspace class of each backend the registry marks persistent
#: (:data:`redqp.registry.PERSISTENT_BACKENDS`; which of them carry state: ``BackendSpec.stateful``).
PERSISTENT: dict[str, type] = {"daqp": DaqpWorkspace, "osqp": OsqpWorkspace, "proxqp": ProxqpWorkspace}
