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
from redqp.resolvers.qp.assembly import Assembler, bind
from redqp.resolvers.qp.checks import check_solution, validate_problem
from redqp.resolvers.qp.formulations import FORMULATIONS, as_formulation
from redqp.resolvers.qp.inputs import FloatArray, QPInputs, QPWeights
from redqp.resolvers.qp.limit_set import LimitSet, as_limit_set
from redqp.resolvers.qp.limits import Bounds, Limit
from redqp.resolvers.qp.plugins import Formulation
from redqp.resolvers.qp.solvers import QPSolver, SolverSpec, as_solver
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

    1. the limits' velocity bounds at ``(q, q̇)`` for the control period ``T``
       (:meth:`~.limits.LimitSet.evaluate_into`, written into the workspace's box);
    2. ``u = ẋ_d + K x̃`` (:func:`redqp.resolvers.pseudoinverse.task_velocity`) and
       ``s = α ∇H(q)`` [rad/s];
    3. per stage of the formulation (two for ``qp_hierarchy``): its problem in a preallocated
       workspace (:meth:`~.assembly.Assembler.prepare`: the built-in formulations write it in
       place, a formulation building a :class:`qpsolvers.Problem` has it validated and copied),
       :meth:`~.workspace.QPWorkspace.validate`, the solve (warm-started with the previous step's
       solution when the backend uses it; a solver with ``solve_workspace``,
       :class:`~.solvers.QpsolversSolver`, keeps a persistent backend workspace, any other
       receives the workspace's problem as copies), and the feasibility check
       :meth:`~.workspace.QPWorkspace.residual` ``≤ feasibility_tol`` (the full
       :func:`~.checks.validate_problem` / :func:`~.checks.check_solution` run for the verdict
       and the message when a cheap check fails).

    With ``formulation="qp"``, ``W = I`` and no active limit, ``v`` equals eq. (10).

    Stage timing: :attr:`on_stage`, when set, is called with each name of :data:`STAGES` as that
    part of the step ends (per QP stage for the last four); ``None`` (the default) costs a
    comparison per stage.

    Fallback (``failed=True``, status ``"fallback:<reason>"``, reason one of ``invalid_problem``,
    ``solver_error``, ``no_solution``, ``bad_solution``): when the first stage's problem fails
    validation, the backend raises or finds nothing, or its answer fails the check, ``v`` is
    :func:`fallback_velocity` (damped least squares with ``λ = fallback_damping``, clipped to the
    limits' box). When the limits have rows ``G v ≤ h`` (collision limits), which that clipping
    cannot keep, the fallback first solves the task in least squares under every limit
    (:func:`~.formulations.qp_hierarchy_level1`: always feasible when the limits are, e.g. a strict
    ``qp`` whose task a collision row forbids); the step still counts as a fallback. When a later
    stage fails, the previous stage's ``v`` is kept with status ``"partial:<reason>"`` and
    ``failed=False`` (for ``qp_hierarchy``: level 1 only, which tracks as well as the limits
    allow). A user formulation's extraction returning a non-finite ``v`` or one of the wrong shape
    is ``fallback:bad_solution``. The message of the last failure is in :attr:`last_error`. ``v``
    is never NaN. Bad inputs are not failures of the QP and still raise: a wrong-shaped ``q̇``, or a
    cost rejecting a non-finite ``q`` (:class:`~redqp.errors.InputError`); a non-finite ``q̇`` only
    makes the bounds NaN and so falls back (``v`` = 0 clipped).

    Args:
        robot: Model used for the kinematics, the limits and the cost.
        formulation: ``"qp"``, ``"qp_soft"``, ``"qp_slack"``, ``"qp_hierarchy"``, a
            :class:`~.plugins.Formulation`, or a builder ``f(inputs) -> Problem``; its name
            becomes :attr:`method`.
        gain: ``K``, scalar or (m,) [1/s].
        alpha: Gradient-projection gain ``α`` (``s = α ∇H``).
        cost: Secondary cost ``H``; ``None`` (or ``α = 0``) for ``s = 0``.
        limits: A :class:`~.limits.LimitSet`, a limit, a list of limits, or ``None``.
        control_period: ``T`` [s] (the default horizon of position and acceleration limits).
        solver: A backend name (default :func:`~.solvers.default_backend`), a
            :class:`~.solvers.QPSolver`, or a callable ``f(problem, initvals) -> x | None``.
        solver_settings: Backend settings, only with a backend name.
        weights: :class:`~.inputs.QPWeights`, or a mapping of its fields or their short
            names ``W``, ``Wt``, ``Wr``, ``rho``, ``mu``, ``epsilon`` (:data:`WEIGHT_ALIASES`).
        feasibility_tol: Absolute tolerance of the solution check.
        fallback_damping: ``λ`` [m/rad] of the fallback's damped least squares.
        warm_start: Pass the previous solution as ``initvals``.
    """

    method = "qp"

    #: The parts of a step reported to :attr:`on_stage`, in order.
    STAGES = ("limits", "task and secondary", "assembly", "validation", "solve", "check and result")

    def __init__(
        self,
        robot: RobotModel,
        formulation: str | Formulation | Callable[[QPInputs], qpsolvers.Problem] = "qp",
        gain: ArrayLike = 35.0,
        alpha: float = 0.0,
        cost: Cost | None = None,
        limits: LimitSet | Limit | Iterable[Limit] | None = None,
        control_period: float = 1e-3,
        solver: SolverSpec = None,
        solver_settings: Mapping[str, Any] | None = None,
        weights: QPWeights | Mapping[str, Any] | None = None,
        feasibility_tol: float = 1e-6,
        fallback_damping: float = 0.05,
        warm_start: bool = True,
    ) -> None:
        super().__init__(robot)
        self.formulation = as_formulation(formulation)
        self.method = self.formulation.name  # type: ignore[misc]  # per-instance method name
        self._set_task_law(gain, alpha, cost)
        self.limits = as_limit_set(limits)
        for limit in self.limits:
            limit.bind(robot)
        self.control_period = float(positive_gain(control_period, 1, "control period")[0])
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
        #: Called with each name of :data:`STAGES` as that part of a step ends (``None``: not).
        self.on_stage: Callable[[str], object] | None = None
        self._previous: dict[int, FloatArray] = {}
        self._bound: tuple[Formulation, QPWeights, Assembler, tuple[FloatArray, FloatArray]] | None = None
        self._relaxed: Assembler | None = None  # the fallback's problem (see _fallback)

    def reset(self) -> None:
        """Forget the warm-start solutions and the last error."""
        self._previous.clear()
        self.last_error = None
        reset = getattr(self.solver, "reset", None)
        if callable(reset):
            reset()

    def warm_start_of(self, stage: int) -> FloatArray | None:
        """The solution kept as the warm start of ``stage`` (its last successful solve), or ``None``."""
        return self._previous.get(stage)

    def keep_warm_start(self, stage: int, x: FloatArray | None) -> None:
        """Keep ``x`` as the warm start of ``stage``, as a successful solve does (``None``: forget it)."""
        if x is None:
            self._previous.pop(stage, None)
        else:
            self._previous[stage] = x

    def _assembler(self) -> tuple[Assembler, tuple[FloatArray, FloatArray]]:
        """The assembler of the current formulation and weights (bound again when either changes).

        With its buffers for the limits' box.
        """
        bound = self._bound
        if bound is None or bound[0] is not self.formulation or bound[1] is not self.weights:
            assembler = bind(self.formulation, self.robot.n, self.robot.m, self.weights)
            bound = self._bound = (self.formulation, self.weights, assembler, assembler.limit_buffers())
        return bound[2], bound[3]

    def inputs(self, state: KinematicState, ref: TrajectorySample, qd: FloatArray) -> QPInputs:
        """The formulation inputs at this step (task command, secondary velocity, limits)."""
        bounds: Bounds | None = (
            self.limits.evaluate(self.robot, state.q, qd, self.control_period) if len(self.limits) else None
        )
        return QPInputs(
            jacobian=state.jacobian,
            u=task_velocity(self.robot.task, self.gain, ref.x_d, ref.xd_dot, state.x),
            secondary=self.secondary_velocity(state.q),
            bounds=bounds,
            weights=self.weights,
        )

    def resolve(self, state: KinematicState, ref: TrajectorySample, qd: FloatArray) -> OuterStep:
        """``v_d`` from the measured state: the QP solution, or the documented fallback."""
        t0 = time.perf_counter()
        mark = self.on_stage
        assembler, buffers = self._assembler()
        robot = self.robot
        jac = state.jacobian
        bounds: Bounds | None = None
        if self.limits.limits:
            lb, ub = buffers
            if self.limits.evaluate_into(robot, state.q, qd, self.control_period, lb, ub):
                bounds = Bounds(lb, ub)
            else:
                rows = self.limits.rows
                bounds = Bounds(lb, ub, np.vstack([g for g, _ in rows]), np.concatenate([h for _, h in rows]))
        if mark is not None:
            mark("limits")
        u = task_velocity(robot.task, self.gain, ref.x_d, ref.xd_dot, state.x)
        s = self.secondary_velocity(state.q)
        n, m = robot.n, robot.m
        if jac.shape != (m, n) or u.shape != (m,) or s.shape != (n,):
            QPInputs(jac, u, s, bounds, self.weights)  # raises the InputError naming the shapes
            raise InputError(f"the step's jacobian {jac.shape} does not fit the robot's ({m}, {n})")
        if mark is not None:
            mark("task and secondary")
        assembler.start(jac, u, s, bounds)
        x: FloatArray | None = None
        v: FloatArray | None = None
        slack = 0.0
        status = "ok"
        stage = 0
        while stage < assembler.stages:
            x_next, reason = self._stage(assembler, stage, x, mark)
            if x_next is not None:
                try:
                    v, slack = assembler.extract(x_next)
                except SolverError as exc:  # a user formulation's extraction misbehaving
                    self.last_error = str(exc)
                    stage, reason = 0, "bad_solution"
                else:
                    x = x_next
                    stage += 1
                    continue
            if not reason:  # the formulation has no further stage
                break
            self._previous.pop(stage, None)
            if stage == 0:
                self._previous.clear()
                v = self._fallback(QPInputs(jac, u, s, bounds, self.weights))
                return OuterStep(v=v, status=f"fallback:{reason}", solve_time=time.perf_counter() - t0, failed=True)
            status = f"partial:{reason}"
            break
        if mark is not None:
            mark("check and result")
        assert v is not None
        return OuterStep(v=v, status=status, solve_time=time.perf_counter() - t0, slack=slack)

    def _fallback(self, inputs: QPInputs) -> FloatArray:
        """The failed step's command: under rows ``G v ≤ h``, the task in least squares under every limit.

        With rows (collision limits), :func:`~.formulations.qp_hierarchy_level1` (the task as well
        as the limits allow) solved by this resolver's backend, its answer checked; when it has no
        rows, or that solve fails too, :func:`fallback_velocity` (which does not enforce rows:
        :attr:`last_error` then says so).
        """
        bounds = inputs.bounds
        if bounds is not None and bounds.has_rows:
            if self._relaxed is None:
                self._relaxed = bind(FORMULATIONS["qp_hierarchy"], self.robot.n, self.robot.m, self.weights)
            try:
                self._relaxed.start(inputs.jacobian, inputs.u, inputs.secondary, bounds)
                ws = self._relaxed.prepare(0, None)
                if ws is not None and ws.validate() != "invalid":
                    x = self.solver.solve(ws.problem(copy=True), None)
                    if x is not None:
                        return check_solution(ws, x, self.feasibility_tol)
            except (SolverError, *_BUILD_ERRORS):
                pass
            self.last_error = f"{self.last_error}; the fallback could not keep the limits' rows G v <= h"
        return fallback_velocity(inputs, self.fallback_damping)

    def _stage(
        self, assembler: Assembler, stage: int, previous: FloatArray | None, mark: Callable[[str], object] | None
    ) -> tuple[FloatArray | None, str]:
        """Assemble, validate, solve and check one stage: ``(x, "")`` or ``(None, reason)``.

        ``(None, "")`` when the formulation has no such stage. The warm start of ``stage`` is kept
        on success (the caller drops it on failure).
        """
        try:
            ws = assembler.prepare(stage, previous)
        except SolverError as exc:  # a built problem failing validation
            self.last_error = str(exc)
            return None, "invalid_problem"
        except _BUILD_ERRORS as exc:
            what = f"the {self.method!r} problem" if stage == 0 else f"stage {stage} of {self.method!r}"
            self.last_error = f"building {what} failed: {exc}"
            return None, "invalid_problem"
        if ws is None:
            return None, ""
        if mark is not None:
            mark("assembly")
        verdict = ws.validate()
        if verdict == "invalid":
            try:
                validate_problem(ws.problem())
            except SolverError as exc:
                self.last_error = str(exc)
                return None, "invalid_problem"
            # a false alarm (a sum of squares overflowing): valid after all
            verdict = "pinned" if ws.box and bool(np.any(ws.lb == ws.ub)) else ""
        if mark is not None:
            mark("validation")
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
            return None, "solver_error"
        if mark is not None:
            mark("solve")
        if x is None:
            self.last_error = f"backend {solver.name!r} found no solution"
            return None, "no_solution"
        exact = type(x) is np.ndarray and x.dtype == np.float64 and x.shape == (ws.nx,)
        if not (exact and ws.residual(x) <= self.feasibility_tol):  # NaN fails too
            try:  # the full check, for the verdict and its message
                x = check_solution(ws, x, self.feasibility_tol)
            except SolverError as exc:
                self.last_error = f"backend {solver.name!r}: {exc}"
                return None, "bad_solution"
        self.keep_warm_start(stage, x)
        return x, ""

    def __repr__(self) -> str:
        return (
            f"QPResolver(method={self.method!r}, solver={self.solver.name!r}, alpha={self.alpha}, "
            f"limits={self.limits!r})"
        )
