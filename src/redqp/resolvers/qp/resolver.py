"""The QP outer loop: one QP per control step, closed on the measured joints."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Mapping
from typing import Any

import numpy as np
import qpsolvers
from numpy.typing import ArrayLike

from redqp.costs.base import Cost
from redqp.errors import InputError, SolverError
from redqp.resolvers.base import OuterStep, Resolver
from redqp.resolvers.gains import positive_gain
from redqp.resolvers.pseudoinverse import task_velocity
from redqp.resolvers.qp.assembly import Assembler, assembler_for
from redqp.resolvers.qp.formulations import (
    FloatArray,
    Formulation,
    QPInputs,
    QPWeights,
    StagedFormulation,
    as_formulation,
)
from redqp.resolvers.qp.limits import Bounds, Limit, LimitSet, as_limit_set
from redqp.resolvers.qp.solvers import QPSolver, SolverSpec, as_solver, check_solution, validate_problem
from redqp.resolvers.qp.workspace import QPWorkspace
from redqp.robots.model import KinematicState, RobotModel
from redqp.trajectories.base import TrajectorySample

#: What building a formulation's problem may raise on bad numbers (caught: the step falls back).
_BUILD_ERRORS = (InputError, ValueError, np.linalg.LinAlgError, qpsolvers.ProblemError)


#: Short names accepted in a weights mapping (configs), with the :class:`QPWeights` field they set.
WEIGHT_ALIASES = {
    "W": "joint",
    "Wt": "task",
    "Wr": "regularization",
    "rho": "slack",
    "mu": "damping",
    "epsilon": "level1_regularization",
}


def weights_from_mapping(values: Mapping[str, Any]) -> QPWeights:
    """:class:`QPWeights` from a mapping of field names or their :data:`WEIGHT_ALIASES`.

    Raises:
        InputError: Unknown key, or a key given twice (field and alias).
    """
    fields = set(QPWeights.__dataclass_fields__)
    out: dict[str, Any] = {}
    for key, value in values.items():
        name = WEIGHT_ALIASES.get(key, key)
        if name not in fields:
            allowed = sorted(fields) + sorted(WEIGHT_ALIASES)
            raise InputError(f"unknown QP weight {key!r}; allowed: {allowed}")
        if name in out:
            raise InputError(f"QP weight {name!r} is given twice (as a field name and as an alias)")
        out[name] = value
    return QPWeights(**out)


def fallback_velocity(inputs: QPInputs, damping: float) -> FloatArray:
    r"""The deterministic fallback: damped least squares around ``s``, clipped to the box.

    .. math::
        v = \operatorname{clip}\big(s + J^T (J J^T + \lambda^2 I)^{-1} (u - J s),\ lb,\ ub\big)

    (``= J^# u + (I − J^# J) s`` with the damped inverse ``J^#``). Inequality rows ``G v ≤ h``
    are not enforced. If ``J``, ``u`` or ``s`` is not finite, the unclipped term is 0; where the
    bounds themselves are inconsistent (NaN, or ``lb > ub`` anywhere) ``v`` is 0 clipped to the
    consistent entries' bounds and 0 on the others. The result is always finite.
    """
    n = inputs.n
    jac, u, s = inputs.jacobian, inputs.u, inputs.secondary
    v = np.zeros(n)
    if np.all(np.isfinite(jac)) and np.all(np.isfinite(u)) and np.all(np.isfinite(s)):
        gram = jac @ jac.T + damping**2 * np.eye(inputs.m)
        try:
            cand = s + jac.T @ np.linalg.solve(gram, u - jac @ s)
        except np.linalg.LinAlgError:
            cand = np.zeros(n)
        if np.all(np.isfinite(cand)):
            v = cand
    lb, ub = inputs.limits.lb, inputs.limits.ub
    with np.errstate(invalid="ignore"):
        consistent = ~(np.isnan(lb) | np.isnan(ub) | (lb > ub))
    if not np.all(consistent):
        v = np.zeros(n)
    clipped = np.clip(v, np.where(consistent, lb, -np.inf), np.where(consistent, ub, np.inf))
    return np.where(np.isfinite(clipped), clipped, 0.0)


class QPResolver(Resolver):
    r"""Outer loop solving one QP per control step (formulations in :mod:`.formulations`).

    Each step, from the measured ``q`` (through ``state``) and ``q̇``:

    1. ``u = ẋ_d + K x̃`` (:func:`redqp.resolvers.pseudoinverse.task_velocity`) and
       ``s = α ∇H(q)`` [rad/s];
    2. the limits' velocity bounds at ``(q, q̇)`` for control period ``dt``;
    3. the formulation's problem, :func:`~.solvers.validate_problem`, the solve (warm-started
       with the previous step's solution when the backend uses it), and
       :func:`~.solvers.check_solution` with tolerance ``feasibility_tol``; staged formulations
       (``qp_hierarchy``) repeat this per stage.

    With ``formulation="qp"``, ``W = I`` and no active limit, ``v`` equals eq. (10).

    In place: for the built-in formulations (``qp``, ``qp_soft``, ``qp_slack``, ``qp_hierarchy``)
    step 3 writes the problem into preallocated workspaces (:mod:`.assembly`, one per stage and
    constraint structure) instead of building a new :class:`qpsolvers.Problem`; the checks are
    the same (:meth:`~.workspace.QPWorkspace.validate` and
    :meth:`~.workspace.QPWorkspace.residual`, with the full functions run for the message when
    they fail), and a solver with ``solve_workspace`` (:class:`~.solvers.QpsolversSolver`) solves
    the workspace with a persistent backend workspace. Other formulations and solvers take the
    general path (a solver then receives a :class:`qpsolvers.Problem` of copies).

    Fallback (``failed=True``, status ``"fallback:<reason>"``, reason one of ``invalid_problem``,
    ``solver_error``, ``no_solution``, ``bad_solution``): when the first stage's problem fails
    validation, the backend raises or finds nothing, or its answer fails the check, ``v`` is
    :func:`fallback_velocity` (damped least squares with ``λ = fallback_damping``, clipped to the
    limits' box). When a later stage fails, the previous stage's ``v`` is kept with status
    ``"partial:<reason>"`` and ``failed=False`` (for ``qp_hierarchy``: level 1 only, which tracks
    as well as the limits allow). The message of the last failure is in :attr:`last_error`.
    ``v`` is never NaN. Bad inputs are not failures of the QP and still raise: a wrong-shaped
    ``q̇``, or a cost rejecting a non-finite ``q`` (:class:`~redqp.errors.InputError`); a
    non-finite ``q̇`` only makes the bounds NaN and so falls back (``v`` = 0 clipped).

    Args:
        robot: Model used for the kinematics, the limits and the cost.
        formulation: ``"qp"``, ``"qp_soft"``, ``"qp_slack"``, ``"qp_hierarchy"``, a
            :class:`~.formulations.Formulation`, or a builder ``f(inputs) -> Problem``; its name
            becomes :attr:`method`.
        gain: ``K``, scalar or (m,) [1/s].
        alpha: Gradient-projection gain ``α`` (``s = α ∇H``).
        cost: Secondary cost ``H``; ``None`` (or ``α = 0``) for ``s = 0``.
        limits: A :class:`~.limits.LimitSet`, a limit, a list of limits, or ``None``.
        dt: Control period [s] (the default horizon of position and acceleration limits).
        solver: A backend name (default :func:`~.solvers.default_backend`), a
            :class:`~.solvers.QPSolver`, or a callable ``f(problem, initvals) -> x | None``.
        solver_settings: Backend settings, only with a backend name.
        weights: :class:`~.formulations.QPWeights`, or a mapping of its fields or their short
            names ``W``, ``Wt``, ``Wr``, ``rho``, ``mu``, ``epsilon`` (:data:`WEIGHT_ALIASES`).
        feasibility_tol: Absolute tolerance of the solution check.
        fallback_damping: ``λ`` [m/rad] of the fallback's damped least squares.
        warm_start: Pass the previous solution as ``initvals``.
    """

    method = "qp"

    def __init__(
        self,
        robot: RobotModel,
        formulation: str | Formulation | Callable[[QPInputs], qpsolvers.Problem] = "qp",
        gain: ArrayLike = 35.0,
        alpha: float = 0.0,
        cost: Cost | None = None,
        limits: LimitSet | Limit | Iterable[Limit] | None = None,
        dt: float = 1e-3,
        solver: SolverSpec = None,
        solver_settings: Mapping[str, Any] | None = None,
        weights: QPWeights | Mapping[str, Any] | None = None,
        feasibility_tol: float = 1e-6,
        fallback_damping: float = 0.05,
        warm_start: bool = True,
    ) -> None:
        super().__init__(robot)
        self.formulation = as_formulation(formulation)
        # isinstance against a runtime-checkable Protocol costs ~10 µs: decide once
        self._staged = isinstance(self.formulation, StagedFormulation)
        self.method = self.formulation.name  # type: ignore[misc]  # per-instance method name
        self._set_task_law(gain, alpha, cost)
        self.limits = as_limit_set(limits)
        self.dt = float(positive_gain(dt, 1, "control period dt")[0])
        self.solver: QPSolver = as_solver(solver, dict(solver_settings) if solver_settings else None)
        if weights is None:
            weights = QPWeights()
        elif isinstance(weights, Mapping):
            weights = weights_from_mapping(weights)
        weights.check(robot.n, robot.m)
        self.weights = weights
        self.feasibility_tol = float(positive_gain(feasibility_tol, 1, "feasibility_tol")[0])
        self.fallback_damping = float(positive_gain(fallback_damping, 1, "fallback_damping")[0])
        self.warm_start = bool(warm_start)
        self.last_error: str | None = None
        self._previous: dict[int, FloatArray] = {}
        self._plan: tuple[Formulation, QPWeights, Assembler | None] | None = None
        self._workspaces: dict[tuple[int, bool, int], QPWorkspace] = {}

    def reset(self) -> None:
        """Forget the warm-start solutions and the last error."""
        self._previous.clear()
        self.last_error = None
        reset = getattr(self.solver, "reset", None)
        if callable(reset):
            reset()

    def _assembler(self) -> Assembler | None:
        """The in-place assembler of the current formulation and weights (``None``: general path)."""
        plan = self._plan
        if plan is None or plan[0] is not self.formulation or plan[1] is not self.weights:
            assembler = assembler_for(self.formulation, self.robot.n, self.robot.m, self.weights)
            plan = self._plan = (self.formulation, self.weights, assembler)
            self._workspaces.clear()
        return plan[2]

    def inputs(self, state: KinematicState, ref: TrajectorySample, qd: FloatArray) -> QPInputs:
        """The formulation inputs at this step (task command, secondary velocity, limits)."""
        bounds: Bounds | None = self.limits.evaluate(self.robot, state.q, qd, self.dt) if len(self.limits) else None
        return QPInputs(
            jacobian=state.jacobian,
            u=task_velocity(self.robot, state, ref, self.gain),
            secondary=self.secondary_velocity(state.q),
            bounds=bounds,
            weights=self.weights,
        )

    def _solve_stage(self, problem: qpsolvers.Problem, stage: int) -> tuple[FloatArray | None, str]:
        """Validate, solve and check one problem: ``(x, "")`` or ``(None, reason)``."""
        x, reason = self._attempt(problem, stage)
        if x is None:
            self._previous.pop(stage, None)
        else:
            self._previous[stage] = x
        return x, reason

    def _attempt(self, problem: qpsolvers.Problem, stage: int) -> tuple[FloatArray | None, str]:
        try:
            validate_problem(problem)
        except SolverError as exc:
            self.last_error = str(exc)
            return None, "invalid_problem"
        prev = self._previous.get(stage) if self.warm_start else None
        if prev is not None and prev.shape != np.shape(problem.q):
            prev = None
        try:
            x = self.solver.solve(problem, prev)
        except SolverError as exc:
            self.last_error = str(exc)
            return None, "solver_error"
        if x is None:
            self.last_error = f"backend {self.solver.name!r} found no solution"
            return None, "no_solution"
        try:
            x = check_solution(problem, x, self.feasibility_tol)
        except SolverError as exc:
            self.last_error = f"backend {self.solver.name!r}: {exc}"
            return None, "bad_solution"
        return x, ""

    def resolve(self, state: KinematicState, ref: TrajectorySample, qd: FloatArray) -> OuterStep:
        """``v_d`` from the measured state: the QP solution, or the documented fallback."""
        t0 = time.perf_counter()
        assembler = self._assembler()
        if assembler is not None:
            robot = self.robot
            jac = state.jacobian
            bounds: Bounds | None = None
            if self.limits.limits:
                ws = self._workspaces.get((0, True, 0)) or self._workspace(assembler, 0, True, 0)
                lb, ub = ws.head_lb, ws.head_ub  # the limits are written straight into the box
                if self.limits.evaluate_into(robot, state.q, qd, self.dt, lb, ub):
                    bounds = Bounds(lb, ub)
                else:  # limits with rows G v ≤ h
                    bounds = self.limits.evaluate(robot, state.q, qd, self.dt)
            u = task_velocity(robot, state, ref, self.gain)
            s = self.secondary_velocity(state.q)
            n, m = robot.n, robot.m
            if (
                jac.shape == (m, n)
                and u.shape == (m,)
                and s.shape == (n,)
                and (bounds is None or (bounds.lb.shape == (n,) and bounds.ub.shape == (n,)))
            ):
                return self._resolve_in_place(assembler, jac, u, s, bounds, t0)
        return self._resolve_general(state, ref, qd, t0)

    def _resolve_in_place(
        self, assembler: Assembler, jac: FloatArray, u: FloatArray, s: FloatArray, bounds: Bounds | None, t0: float
    ) -> OuterStep:
        box = bounds is not None and bounds.has_box
        n_in = bounds.G.shape[0] if bounds is not None and bounds.has_rows else 0  # type: ignore[union-attr]
        x, reason = self._stage_in_place(assembler, 0, jac, u, s, bounds, box, n_in, None)
        if x is None:
            self._previous.clear()
            v = fallback_velocity(QPInputs(jac, u, s, bounds, self.weights), self.fallback_damping)
            return OuterStep(v=v, status=f"fallback:{reason}", solve_time=time.perf_counter() - t0, failed=True)
        v, slack = assembler.extract(x)
        status = "ok"
        for stage in range(1, assembler.stages):
            x_next, reason = self._stage_in_place(assembler, stage, jac, u, s, bounds, box, n_in, x)
            if x_next is None:
                status = f"partial:{reason}"
                break
            x = x_next
            v, slack = assembler.extract(x)
        return OuterStep(v=v, status=status, solve_time=time.perf_counter() - t0, slack=slack)

    def _workspace(self, assembler: Assembler, stage: int, box: bool, n_in: int) -> QPWorkspace:
        key = (stage, box, n_in)
        ws = self._workspaces.get(key)
        if ws is None:
            ws = self._workspaces[key] = assembler.workspace(stage, box, n_in)
        return ws

    def _stage_in_place(
        self,
        assembler: Assembler,
        stage: int,
        jac: FloatArray,
        u: FloatArray,
        s: FloatArray,
        bounds: Bounds | None,
        box: bool,
        n_in: int,
        previous: FloatArray | None,
    ) -> tuple[FloatArray | None, str]:
        """Assemble, validate, solve and check one stage in its workspace: ``(x, "")`` or ``(None, reason)``.

        The warm start of ``stage`` is updated (kept on success, dropped on failure).
        """
        ws = self._workspaces.get((stage, box, n_in)) or self._workspace(assembler, stage, box, n_in)
        try:
            assembler.assemble(ws, stage, jac, u, s, bounds, previous)
        except _BUILD_ERRORS as exc:
            what = f"the {self.method!r} problem" if stage == 0 else f"stage {stage} of {self.method!r}"
            self.last_error = f"building {what} failed: {exc}"
            return self._failed(stage, "invalid_problem")
        verdict = ws.validate()
        if verdict == "invalid":
            try:
                validate_problem(ws.problem())
            except SolverError as exc:
                self.last_error = str(exc)
                return self._failed(stage, "invalid_problem")
            # a false alarm (a sum of squares overflowing): valid after all
            verdict = "pinned" if ws.box and bool(np.any(ws.lb == ws.ub)) else ""
        prev = self._previous.get(stage) if self.warm_start else None
        if prev is not None and prev.shape[0] != ws.nx:
            prev = None
        solver = self.solver
        try:
            if verdict or (solve_ws := getattr(solver, "solve_workspace", None)) is None:
                x = solver.solve(ws.problem(copy=True), prev)  # pinned variables, or a general solver
            else:
                x = solve_ws(ws, prev)
        except SolverError as exc:
            self.last_error = str(exc)
            return self._failed(stage, "solver_error")
        if x is None:
            self.last_error = f"backend {solver.name!r} found no solution"
            return self._failed(stage, "no_solution")
        if type(x) is not np.ndarray or x.dtype != np.float64 or x.shape != (ws.nx,):
            x = np.asarray(x, dtype=float)
            if x.shape != (ws.nx,):
                return self._rejected(ws, x, stage)
        if not ws.residual(x) <= self.feasibility_tol:  # NaN fails too
            return self._rejected(ws, x, stage)
        self._previous[stage] = x
        return x, ""

    def _failed(self, stage: int, reason: str) -> tuple[None, str]:
        self._previous.pop(stage, None)
        return None, reason

    def _rejected(self, ws: QPWorkspace, x: FloatArray, stage: int) -> tuple[FloatArray | None, str]:
        """The full :func:`~.solvers.check_solution` of an answer the cheap check rejected."""
        try:
            x = check_solution(ws.problem(), x, self.feasibility_tol)
        except SolverError as exc:
            self.last_error = f"backend {self.solver.name!r}: {exc}"
            return self._failed(stage, "bad_solution")
        self._previous[stage] = x
        return x, ""

    #: The stages :meth:`profile_stages` times.
    PROFILE_STAGES = ("limits", "task and secondary", "assembly", "validation", "solve", "check and result")

    def profile_stages(self, state: KinematicState, ref: TrajectorySample, qd: FloatArray, stamps: list[int]) -> None:
        """One in-place step of the first stage, appending a clock reading after each of :data:`PROFILE_STAGES`.

        For the benchmark's breakdown only: it follows :meth:`resolve`'s path for a valid
        problem that solves (no fallback handling) and updates the warm start like it.
        """
        clock = time.perf_counter_ns
        stamps.append(clock())
        assembler = self._assembler()
        if assembler is None:
            raise InputError(f"formulation {self.method!r} has no in-place assembly to profile")
        robot = self.robot
        bounds = None
        if self.limits.limits:
            ws = self._workspace(assembler, 0, True, 0)
            self.limits.evaluate_into(robot, state.q, qd, self.dt, ws.head_lb, ws.head_ub)
            bounds = Bounds(ws.head_lb, ws.head_ub)
        box = bounds is not None and bounds.has_box
        n_in = bounds.G.shape[0] if bounds is not None and bounds.has_rows else 0  # type: ignore[union-attr]
        stamps.append(clock())
        u = task_velocity(robot, state, ref, self.gain)
        s = self.secondary_velocity(state.q)
        stamps.append(clock())
        ws = self._workspace(assembler, 0, box, n_in)
        assembler.assemble(ws, 0, state.jacobian, u, s, bounds, None)
        stamps.append(clock())
        ws.validate()
        stamps.append(clock())
        prev = self._previous.get(0) if self.warm_start else None
        solve_ws = getattr(self.solver, "solve_workspace", None)
        x = solve_ws(ws, prev) if solve_ws is not None else self.solver.solve(ws.problem(copy=True), prev)
        stamps.append(clock())
        x = np.asarray(x, dtype=float)
        ok = ws.residual(x) <= self.feasibility_tol
        self._previous[0] = x
        v, slack = assembler.extract(x)
        OuterStep(v=v, status="ok" if ok else "bad", solve_time=0.0, slack=slack)
        stamps.append(clock())

    def _resolve_general(self, state: KinematicState, ref: TrajectorySample, qd: FloatArray, t0: float) -> OuterStep:
        """The general path: build the formulation's problem, validate, solve, check."""
        inputs = self.inputs(state, ref, qd)
        try:
            problem: qpsolvers.Problem | None = self.formulation.build(inputs)
        except _BUILD_ERRORS as exc:
            self.last_error = f"building the {self.method!r} problem failed: {exc}"
            problem = None
        x, reason = (None, "invalid_problem") if problem is None else self._solve_stage(problem, 0)
        if x is None:
            self._previous.clear()
            v = fallback_velocity(inputs, self.fallback_damping)
            return OuterStep(v=v, status=f"fallback:{reason}", solve_time=time.perf_counter() - t0, failed=True)
        v, slack = self.formulation.extract(x, inputs)
        status = "ok"
        if self._staged:
            staged: StagedFormulation = self.formulation  # type: ignore[assignment]
            stage = 0
            while True:
                try:
                    nxt = staged.refine(inputs, x, stage)
                except _BUILD_ERRORS as exc:
                    self.last_error = f"building stage {stage + 1} of {self.method!r} failed: {exc}"
                    status = "partial:invalid_problem"
                    break
                if nxt is None:
                    break
                stage += 1
                x_next, reason = self._solve_stage(nxt, stage)
                if x_next is None:
                    status = f"partial:{reason}"
                    break
                x = x_next
                v, slack = self.formulation.extract(x, inputs)
        v = np.asarray(v, dtype=float)
        if v.shape != (self.robot.n,) or not np.all(np.isfinite(v)):  # a custom extract misbehaving
            self.last_error = (
                f"the formulation extracted a non-finite velocity or one of shape {v.shape} != ({self.robot.n},)"
            )
            v = fallback_velocity(inputs, self.fallback_damping)
            return OuterStep(v=v, status="fallback:bad_solution", solve_time=time.perf_counter() - t0, failed=True)
        return OuterStep(v=v, status=status, solve_time=time.perf_counter() - t0, slack=slack)

    def __repr__(self) -> str:
        return (
            f"QPResolver(method={self.method!r}, solver={self.solver.name!r}, alpha={self.alpha}, "
            f"limits={self.limits!r})"
        )
