r"""The QP outer loop over a batch: limits, task law, assembly and checks vectorised, one backend call per run.

A step of :class:`~redqp.resolvers.qp.QPResolver` (formulation ``qp``, ``qp_soft`` or ``qp_slack``)
is, per simulation ``i``,

.. math::
    v_{d,i} = \arg\min_v \tfrac12 v^T P_i v + q_i^T v \quad\text{s.t.}\quad A_i v = b_i,\ lb_i \le v \le ub_i

with ``P_i, q_i, A_i, b_i`` from ``J_i``, ``u_i = ẋ_{d,i} + K_i x̃_i`` and ``s_i = α_i ∇H_i(q_i)``,
the box from the runs' joint limits at ``(q_i, q̇_i)``, and the rows ``G_i v ≤ h_i`` of their
collision limits. :class:`BatchQP` evaluates the limits of all simulations at once (the box by
:meth:`~redqp.resolvers.qp.limit_set.LimitSet.evaluate_stack`, the rows by
:class:`~redqp.batched.collision.BatchCollisionRows`: one row per pair, a pair beyond the
influence distance a row ``0 · v ≤ +∞`` that changes neither the feasible set nor the solution),
writes the ``B`` problems into one :class:`~redqp.resolvers.qp.workspace.WorkspaceStack` with the
formulation's own assembler (the same code as a run's, on arrays with a batch axis), validates them
together, solves DAQP's first iterate for all of them at once (:meth:`BatchQP._first_iterate`: the
solution wherever it satisfies the box and the rows), calls each remaining run's own DAQP on its
row (a stateless active-set solve, so the result is the run's: rows that cannot bind are never
added to its working set), and checks the ``B`` solutions'
feasibility together. A simulation whose
problem is not plainly valid (pinned variables, non-finite data), whose solve fails or whose
solution fails the check takes the step through its own resolver instead, which gives it the
per-run engine's fallback, status and message.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from redqp.batched.collision import BatchCollisionRows, same_layout
from redqp.batched.models import ControllerBatch
from redqp.batched.outer import BatchOuterLoop, BatchStep, BatchTaskLaw
from redqp.errors import RedqpError, SolverError
from redqp.resolvers.base import Resolver
from redqp.resolvers.qp.assembly import StructuredAssembler, assembler_for
from redqp.resolvers.qp.backends import DaqpWorkspace
from redqp.resolvers.qp.collision import CollisionLimit
from redqp.resolvers.qp.limits import Bounds
from redqp.resolvers.qp.resolver import QPResolver
from redqp.resolvers.qp.solvers import QpsolversSolver
from redqp.resolvers.qp.workspace import WorkspaceStack

FloatArray = NDArray[np.float64]

#: How a step of :class:`BatchQP` was solved (:attr:`BatchQP.solved_by`).
SOLVED_BY = ("first_iterate", "backend", "resolver")

#: Backends whose solution depends on the problem alone (no state kept between solves, no warm
#: start used), so that a run's solve on a row of the stack is the solve of its own workspace.
STATELESS_BACKENDS = frozenset({"daqp"})


def _assembler(resolver: QPResolver) -> StructuredAssembler | None:
    robot = resolver.robot
    return assembler_for(resolver.formulation, robot.n, robot.m, resolver.weights)


def stackable(resolvers: Sequence[Resolver]) -> bool:
    """Whether :class:`BatchQP` can step these resolvers: one stackable QP method, on stateless backends.

    All must be :class:`QPResolver` with the same built-in single-stage formulation (``qp``,
    ``qp_soft``, ``qp_slack``) and weights, the same built-in limits (equal
    :meth:`~redqp.identity.Identified.identity` of the weights and of the limit sets: joint
    limits and collision limits) and control period, no stage timing, and a persistent
    :class:`~redqp.resolvers.qp.solvers.QpsolversSolver` on a :data:`STATELESS_BACKENDS`
    backend; with a collision limit, robot models of one layout (:func:`~redqp.batched.collision.same_layout`).
    Gains, ``α``, costs, joint ranges, tolerances and the fallback's damping are each run's own.
    """
    first = resolvers[0]
    if not isinstance(first, QPResolver):
        return False
    assembler = _assembler(first)
    if assembler is None or not assembler.stackable or not first.limits.stackable:
        return False
    if any(limit.rows_only and not isinstance(limit, CollisionLimit) for limit in first.limits):
        return False
    if any(limit.rows_only for limit in first.limits) and not same_layout([r.robot.mj_model for r in resolvers]):
        return False
    weights, limits = first.weights.identity(), first.limits.identity()
    for r in resolvers:
        if not (
            isinstance(r, QPResolver)
            and r.formulation is first.formulation
            and r.on_stage is None
            and r.control_period == first.control_period
            and r.limits.identity() == limits
            and r.weights.identity() == weights
            and isinstance(r.solver, QpsolversSolver)
            and r.solver.persistent
            and r.solver.name in STATELESS_BACKENDS
        ):
            return False
    return True


class BatchQP(BatchOuterLoop):
    """The QP outer loop of every simulation in one pass (see the module docstring).

    Args:
        resolvers: One :class:`QPResolver` per simulation, :func:`stackable`.
    """

    def __init__(self, resolvers: Sequence[QPResolver]) -> None:
        super().__init__(resolvers)
        first = resolvers[0]
        self.qp_resolvers = list(resolvers)
        self.law = BatchTaskLaw(resolvers)
        assembler = _assembler(first)
        assert assembler is not None
        self.assembler = assembler
        self.limits, self.control_period = first.limits, first.control_period
        self.box = self.limits.has_box
        #: Per collision limit (in the limit set's order, as a run's rows come), its batched rows.
        self.collision = [
            BatchCollisionRows([r.limits.limits[j] for r in resolvers], [r.robot for r in resolvers])  # type: ignore[misc]
            for j, limit in enumerate(self.limits)
            if isinstance(limit, CollisionLimit)
        ]
        n_in = sum(rows.count for rows in self.collision)
        self.stack: WorkspaceStack = assembler.workspace_stack(0, self.box, self.nsim, n_in)
        self.lower = np.stack([r.robot.lower for r in resolvers])
        self.upper = np.stack([r.robot.upper for r in resolvers])
        self.tol = np.array([r.feasibility_tol for r in resolvers])
        self.solvers = [r.solver for r in resolvers]
        # per row, DAQP bound to its arrays with the run's settings (what solve_workspace would call)
        self._calls = (
            None
            if self.stack.C.shape[1] == 0  # unconstrained: the solvers' closed form
            else [
                DaqpWorkspace(ws, solver.settings).call  # type: ignore[attr-defined]
                for ws, solver in zip(self.stack.workspaces, self.solvers, strict=True)
            ]
        )
        nx = self.stack.nx
        self._zero_s = np.zeros((self.nsim, self.n))
        self._x = np.zeros((self.nsim, nx))
        constant = self.stack.workspaces[0]
        self._p_inv = np.linalg.inv(constant.P) if constant.constant_P and self.stack.n_eq else None
        # each run's warm start as its resolver would keep it (its last successful solution)
        self._last = np.zeros((self.nsim, nx))
        self._kept = np.zeros(self.nsim, dtype=bool)
        #: Per simulation, its steps so far by how they were solved: DAQP's first iterate
        #: (vectorised), the backend, or the run's own resolver (a problem or a solution that
        #: needed its checks), each (B,).
        self.solved_by = {name: np.zeros(self.nsim, dtype=np.int64) for name in SOLVED_BY}

    def reset(self) -> None:
        super().reset()
        self._kept[:] = False
        for counts in self.solved_by.values():
            counts[:] = 0

    def resolve(
        self, t: float, q: FloatArray, x: FloatArray, jac: FloatArray, x_d: FloatArray, xd_dot: FloatArray,
        qd: FloatArray, active: NDArray[np.int_],
    ) -> BatchStep:  # fmt: skip
        t0 = time.perf_counter()
        stack, nsim = self.stack, self.nsim
        finite: NDArray[np.bool_] | None = None
        try:
            bounds = None
            if self.box:
                self.limits.evaluate_stack(
                    self.lower, self.upper, q, qd, self.control_period, stack.head_lb, stack.head_ub
                )
                bounds = Bounds(stack.head_lb, stack.head_ub)
            if self.collision:
                finite = np.asarray(np.isfinite(q).all(axis=1))
                bounds = Bounds(stack.head_lb, stack.head_ub, *self._rows(q, active, finite))
            u = self.law.command(x_d, xd_dot, x)
            s = self.law.secondary_velocity(q)
            self.assembler.assemble_stack(stack, jac, u, self._zero_s if s is None else s, bounds)
        except (RedqpError, np.linalg.LinAlgError, ValueError):
            self.solved_by["resolver"][active] += 1
            return self._each(t, q, x, jac, x_d, xd_dot, qd, active)  # the runs' own errors, one by one
        plain = stack.validate() == WorkspaceStack.VALID
        if self.box:  # a run whose box is infinite everywhere solves a problem without one
            plain &= np.isfinite(stack.head_lb).any(axis=1) | np.isfinite(stack.head_ub).any(axis=1)
        if finite is not None:  # (a non-finite q: the run's own limit makes its problem invalid)
            plain &= finite
        solved, first = self._solve(active[plain[active]].tolist())
        xs = self._x
        ok = solved & stack.feasible(xs, self.tol)
        self.solved_by["first_iterate"] += ok & first
        self.solved_by["backend"] += ok & ~first
        v_all, slack_all = self.assembler.extract(xs)
        v = np.where(ok[:, None], v_all, 0.0)
        slack = np.where(ok, slack_all, 0.0)
        self._last[ok] = xs[ok]
        self._kept |= ok
        share = (time.perf_counter() - t0) / max(1, int(ok.sum()))
        solve_time = np.where(ok, share, 0.0)
        failed = np.zeros(nsim, dtype=bool)
        errors: list[Exception | None] = [None] * nsim
        rest = active[~ok[active]]
        if rest.size:
            self.solved_by["resolver"][rest] += 1
            step = self._each(t, q, x, jac, x_d, xd_dot, qd, rest)
            v[rest], failed[rest], solve_time[rest], slack[rest] = (
                step.v[rest], step.failed[rest], step.solve_time[rest], step.slack[rest]
            )  # fmt: skip
            for i in rest.tolist():
                errors[i] = step.errors[i]
        return BatchStep(v, failed, solve_time, slack, errors)

    def read_kinematics(self, controller: ControllerBatch) -> bool:
        """Let the collision rows read the kinematics of ``controller``'s pass, when that is exact; whether they do.

        ``controller`` evaluates every simulation at the measured ``q`` of each :meth:`resolve`
        before the call (the engine's order), so where its models are the rows' own and no
        simulation reads the plants' pass (:attr:`ControllerBatch.shared`), the rows need no
        pass of their own (:meth:`BatchCollisionRows.read_from`).
        """
        if not self.collision or controller.shared.any():
            return False
        return all([rows.read_from(controller.batch, controller.models) for rows in self.collision])

    def _rows(
        self, q: FloatArray, active: NDArray[np.int_], finite: NDArray[np.bool_]
    ) -> tuple[FloatArray, FloatArray]:
        """The collision limits' rows ``(G (B, n_in, n), h (B, n_in))`` of the finite simulations of ``active``."""
        sims = active[finite[active]]
        q = q if finite.all() else np.where(finite[:, None], q, 0.0)  # (stand-ins the rows of which are not used)
        parts = [rows.evaluate(q, sims, self.control_period) for rows in self.collision]
        if len(parts) == 1:
            return parts[0]
        return np.concatenate([g for g, _ in parts], axis=1), np.concatenate([h for _, h in parts], axis=1)

    def _first_iterate(self, sims: NDArray[np.int_]) -> NDArray[np.bool_]:
        r"""DAQP's first iterate for the rows ``sims``, vectorised, kept where it is the solution.

        From the working set of the equality rows alone (where DAQP starts) the iterate is the
        solution of the KKT system

        .. math::
            \begin{bmatrix} P & A^T \\ A & 0 \end{bmatrix} \begin{bmatrix} x \\ \lambda \end{bmatrix}
            = \begin{bmatrix} -q \\ b \end{bmatrix}

        and, ``P`` being positive definite on the null space of ``A``, it is the QP's unique
        solution whenever it satisfies the box ``lb ≤ x ≤ ub`` and the rows ``G x ≤ h`` (no
        inequality is active, so no multiplier can be negative): DAQP stops there. When ``P`` is
        the formulation's constant (``qp``, ``qp_slack``: ``P⁻¹`` computed once) it is solved
        through the Schur complement, an ``m × m`` system per run:

        .. math::
            y = -P^{-1} q, \qquad x = y + P^{-1} A^T (A P^{-1} A^T)^{-1} (b - A y)

        else as the whole system (without any constraint, ``P x = −q``: the solution the runs'
        solvers compute by Cholesky). Those rows are written into ``_x``; the others (a bound or a
        row would be violated, or the systems are singular) are left to the backend.
        """
        accepted = np.zeros(self.nsim, dtype=bool)
        stack, nx = self.stack, self.stack.nx
        rows = slice(None) if sims.size == self.nsim else sims  # (every simulation: views, not copies)
        try:
            if self._p_inv is not None and stack.A is not None and stack.b is not None:
                a = stack.A[rows]
                y = -(stack.q[rows] @ self._p_inv)  # P⁻¹ is symmetric
                a_p = a @ self._p_inv
                lam = np.linalg.solve(
                    a_p @ np.swapaxes(a, -1, -2), (stack.b[rows] - np.einsum("bmn,bn->bm", a, y))[..., None]
                )
                x = y + np.einsum("bmn,bm->bn", a_p, lam[..., 0])
            else:
                size = nx + stack.n_eq
                kkt = np.zeros((sims.size, size, size))
                kkt[:, :nx, :nx] = stack.P[rows]
                rhs = np.empty((sims.size, kkt.shape[1], 1))
                rhs[:, :nx, 0] = -stack.q[rows]
                if stack.A is not None and stack.b is not None:
                    a = stack.A[rows]
                    kkt[:, :nx, nx:] = np.swapaxes(a, -1, -2)
                    kkt[:, nx:, :nx] = a
                    rhs[:, nx:, 0] = stack.b[rows]
                x = np.linalg.solve(kkt, rhs)[:, :nx, 0]
        except np.linalg.LinAlgError:
            return accepted
        inside = np.isfinite(x).all(axis=1)
        if stack.lb is not None and stack.ub is not None:
            inside &= ((stack.lb[rows] <= x) & (x <= stack.ub[rows])).all(axis=1)
        if stack.G is not None and stack.h is not None:
            inside &= (np.einsum("brn,bn->br", stack.G[rows], x) <= stack.h[rows]).all(axis=1)
        self._x[sims[inside]] = x[inside]
        accepted[sims[inside]] = True
        return accepted

    def _solve(self, sims: list[int]) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
        """Solve the rows ``sims`` of the stack into ``_x``: which were solved, and which by the first iterate (B,)."""
        xs, calls = self._x, self._calls
        first = self._first_iterate(np.array(sims, dtype=int))
        solved = first.copy()
        sims = [i for i in sims if not first[i]]
        if calls is None:
            nx, workspaces, solvers = self.stack.nx, self.stack.workspaces, self.solvers
            for i in sims:
                try:
                    sol = solvers[i].solve_workspace(workspaces[i], None)  # type: ignore[attr-defined]
                except SolverError:
                    continue
                if type(sol) is np.ndarray and sol.dtype == np.float64 and sol.shape == (nx,):
                    xs[i] = sol
                    solved[i] = True
            return solved, first
        for i in sims:
            try:
                sol, _, flag, _ = calls[i]()
            except Exception:  # the run's own resolver reports it (solver_error)
                continue
            if flag > 0:
                xs[i] = sol
                solved[i] = True
        return solved, first

    def _each(
        self, t: float, q: FloatArray, x: FloatArray, jac: FloatArray, x_d: FloatArray, xd_dot: FloatArray,
        qd: FloatArray, sims: NDArray[np.int_],
    ) -> BatchStep:  # fmt: skip
        """The step of ``sims`` through their own resolvers, their warm starts carried over both ways."""
        for i in sims.tolist():
            self.qp_resolvers[i].keep_warm_start(0, self._last[i].copy() if self._kept[i] else None)
        step = super().resolve(t, q, x, jac, x_d, xd_dot, qd, sims)
        for i in sims.tolist():
            kept = self.qp_resolvers[i].warm_start_of(0)
            self._kept[i] = kept is not None
            if kept is not None:
                self._last[i] = kept
        return step
