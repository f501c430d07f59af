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
from redqp.resolvers.gains import finite_scalar, positive_gain
from redqp.resolvers.pseudoinverse import task_velocity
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
        self.gain = positive_gain(gain, robot.m, "outer-loop gain K")
        self.alpha = finite_scalar(alpha, "alpha")
        if self.alpha != 0.0 and cost is None:
            raise InputError(f"alpha = {self.alpha} needs a secondary cost; give cost=... or alpha=0")
        self.cost = cost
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

    def reset(self) -> None:
        """Forget the warm-start solutions and the last error."""
        self._previous.clear()
        self.last_error = None
        reset = getattr(self.solver, "reset", None)
        if callable(reset):
            reset()

    def secondary_velocity(self, q: FloatArray) -> FloatArray:
        """``s = α ∇H(q)`` [rad/s] (n,), zero without a cost."""
        if self.cost is None or self.alpha == 0.0:
            return np.zeros(self.robot.n)
        return self.alpha * self.cost.gradient(self.robot, q)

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
