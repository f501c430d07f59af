"""The QP outer loop: formulations, limits, the solver layer and QPResolver.

Backends are the installed :mod:`qpsolvers` backends that handle equality constraints. Per-backend
tolerances (absolute, rad/s) for comparisons with an independent reference *under active limits*
are in ``CONSTRAINED_TOL``: daqp and quadprog solve to round-off (1e-9); the others get 1e-6:
interior-point and ADMM backends (clarabel, piqp, proxqp, osqp) stop at ~1e-10 residuals or gaps,
which leaves up to ~2e-7 in ``v`` on active bounds, and HiGHS's QP solver keeps a 1e-7 dual
tolerance (2e-7 in the hierarchy's level-1 residual). Comparisons allow 10x these. Agreement
with eq. (10) when nothing binds is required to 1e-7 for every backend.
"""

from __future__ import annotations

import itertools
from functools import cache

import numpy as np
import pytest
import qpsolvers
from scipy.optimize import lsq_linear

from qp_helpers import FixedBox, small_problem
from redqp.costs.custom import CustomCost
from redqp.errors import InputError, SolverError
from redqp.resolvers.pseudoinverse import PseudoinverseResolver, right_pseudoinverse
from redqp.resolvers.qp import (
    FORMULATIONS,
    AccelerationLimit,
    Bounds,
    CallableSolver,
    CustomFormulation,
    LimitSet,
    PositionLimit,
    QPInputs,
    QPResolver,
    QpsolversSolver,
    QPWeights,
    VelocityDamper,
    VelocityLimit,
    as_solver,
    check_solution,
    fallback_velocity,
    formulation_from_name,
    qp,
    qp_hierarchy,
    qp_hierarchy_level1,
    qp_slack,
    qp_soft,
    validate_problem,
)
from redqp.robots.arm7 import arm7
from redqp.robots.model import KinematicState, RobotModel
from redqp.robots.paper_arm import paper_arm
from redqp.trajectories.base import TrajectorySample

#: qpsolvers backends that accept equality constraints (intersected with the installed ones).
EQUALITY_BACKENDS = (
    "clarabel",
    "cvxopt",
    "daqp",
    "gurobi",
    "highs",
    "hpipm",
    "kvxopt",
    "mosek",
    "osqp",
    "piqp",
    "proxqp",
    "qpalm",
    "qpoases",
    "qpswift",
    "quadprog",
    "scs",
)
BACKENDS = sorted(set(EQUALITY_BACKENDS) & set(qpsolvers.available_solvers))
#: Tolerance [rad/s] on ``v`` against an independent reference when limits are active.
CONSTRAINED_TOL = {"daqp": 1e-9, "quadprog": 1e-9}
DEFAULT_CONSTRAINED_TOL = 1e-6
EQ10_TOL = 1e-7
N_STATES = 500


def constrained_tol(backend: str) -> float:
    return CONSTRAINED_TOL.get(backend, DEFAULT_CONSTRAINED_TOL)


@cache
def robot(name: str) -> RobotModel:
    return paper_arm() if name == "paper_arm" else arm7()


ROBOTS = ("paper_arm", "arm7")


@cache
def random_states(name: str, count: int = N_STATES, seed: int = 0) -> tuple[tuple[np.ndarray, ...], ...]:
    """``(q, J, u, s)`` at random configurations inside the joint ranges, random commands."""
    rob = robot(name)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        q = rng.uniform(rob.lower, rob.upper)
        jac = rob.kinematics(q).jacobian
        out.append((q, jac, rng.normal(scale=0.2, size=rob.m), rng.normal(scale=0.5, size=rob.n)))
    return tuple(out)


def eq10(jac: np.ndarray, u: np.ndarray, s: np.ndarray) -> np.ndarray:
    j_pinv = right_pseudoinverse(jac)
    return j_pinv @ u + s - j_pinv @ (jac @ s)


def solve(problem: qpsolvers.Problem, backend: str) -> np.ndarray:
    validate_problem(problem)
    x = QpsolversSolver(backend).solve(problem, None)
    assert x is not None, f"{backend} found no solution"
    return x


def box_active_set_reference(jac, target, s, lb, ub) -> np.ndarray | None:
    """Min ½‖v − s‖² s.t. J v = target, lb ≤ v ≤ ub, by enumerating active sets (KKT check).

    Returns None when no active set satisfies the KKT conditions (infeasible problem).
    """
    n = jac.shape[1]
    best = None
    for assignment in itertools.product((0, -1, 1), repeat=n):
        a = np.array(assignment)
        fixed = a != 0
        free = ~fixed
        v = np.where(a < 0, lb, np.where(a > 0, ub, 0.0))
        jr = jac[:, free]
        if np.linalg.matrix_rank(jr) < jac.shape[0]:
            continue
        r = target - jac[:, fixed] @ v[fixed]
        lam = np.linalg.solve(jr @ jr.T, jr @ s[free] - r)
        v[free] = s[free] - jr.T @ lam
        if np.any(v < lb - 1e-12) or np.any(v > ub + 1e-12):
            continue
        mu = -(v - s + jac.T @ lam)  # bound multipliers: ≥ 0 at upper, ≤ 0 at lower, 0 if free
        if np.all(mu[a > 0] >= -1e-10) and np.all(mu[a < 0] <= 1e-10):
            best = v
            break
    return best


def kinematic_state(rob: RobotModel, q: np.ndarray) -> KinematicState:
    return rob.kinematics(q)


def ref_for(state: KinematicState, u: np.ndarray) -> TrajectorySample:
    """A reference whose CLIK command is exactly ``u`` (x_d = f(q), ẋ_d = u)."""
    return TrajectorySample(t=0.0, x_d=state.x.copy(), xd_dot=np.asarray(u, dtype=float))


def constant_cost(s: np.ndarray) -> CustomCost:
    """A cost whose gradient is ``s`` everywhere (so ``α = 1`` gives the secondary velocity ``s``)."""
    return CustomCost(lambda q: float(s @ q), lambda q: s.copy(), name="linear")


# -- qp = eq. (10) when nothing binds ----------------------------------------------------------


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", ROBOTS)
def test_qp_equals_eq10_without_active_constraints(backend, name):
    """Over 500 random states, the strict QP with W = I equals eq. (10) to 1e-7 (no limits / wide box)."""
    n = robot(name).n
    wide = Bounds(np.full(n, -100.0), np.full(n, 100.0))
    solver = QpsolversSolver(backend)
    worst = 0.0
    for k, (_, jac, u, s) in enumerate(random_states(name)):
        problem = qp(QPInputs(jac, u, s, wide if k % 2 else None))
        validate_problem(problem)
        x = check_solution(problem, solver.solve(problem, None), tol=1e-8)
        worst = max(worst, float(np.max(np.abs(x - eq10(jac, u, s)))))
    assert worst < EQ10_TOL, f"{backend}: max |v_qp − v_eq10| = {worst:.2e}"


def test_qp_formulation_kkt_is_eq10_and_weighted_pseudoinverse():
    """The Problem's KKT system gives eq. (10) for W = I, the W-weighted pseudoinverse otherwise."""
    rng = np.random.default_rng(3)
    for _, jac, u, s in random_states("arm7", 50):
        n, m = jac.shape[1], jac.shape[0]
        for w in (None, rng.uniform(0.5, 3.0, size=n)):
            weights = QPWeights() if w is None else QPWeights(joint=w)
            p = qp(QPInputs(jac, u, s, weights=weights))
            kkt = np.block([[p.P, p.A.T], [p.A, np.zeros((m, m))]])
            v = np.linalg.solve(kkt, np.concatenate([-p.q, p.b]))[:n]
            if w is None:
                expected = eq10(jac, u, s)
            else:
                winv = np.diag(1.0 / w)
                expected = s + winv @ jac.T @ np.linalg.solve(jac @ winv @ jac.T, u - jac @ s)
            np.testing.assert_allclose(v, expected, atol=1e-10)


@pytest.mark.parametrize("name", ROBOTS)
def test_resolver_qp_matches_pseudoinverse_resolver(name):
    """QPResolver('qp') and PseudoinverseResolver give the same v_d from the same measured state."""
    rob = robot(name)
    rng = np.random.default_rng(4)
    s = rng.normal(size=rob.n)
    cost = constant_cost(s)
    qp_res = QPResolver(rob, "qp", gain=35.0, alpha=0.7, cost=cost, solver=BACKENDS[0])
    pinv_res = PseudoinverseResolver(rob, gain=35.0, alpha=0.7, cost=cost)
    for q, _, u, _ in random_states(name, 40, seed=5):
        state = rob.kinematics(q)
        ref = TrajectorySample(0.0, state.x + rng.normal(scale=1e-3, size=rob.m), u)
        a = qp_res.resolve(state, ref, np.zeros(rob.n))
        b = pinv_res.resolve(state, ref, np.zeros(rob.n))
        assert a.status == "ok"
        assert not a.failed
        np.testing.assert_allclose(a.v, b.v, atol=1e-9)
    assert qp_res.method == "qp"


# -- qp_soft → qp ------------------------------------------------------------------------------


@pytest.mark.parametrize("backend", BACKENDS)
def test_qp_soft_approaches_qp_as_task_weight_grows(backend):
    """The soft task residual decreases monotonically over W_t = 1e0 … 1e8 and v → v_qp."""
    tol = constrained_tol(backend)
    for name in ROBOTS:
        for _, jac, u, s in random_states(name, 15, seed=6):
            residuals = []
            for k in range(9):
                x = solve(qp_soft(QPInputs(jac, u, s, weights=QPWeights(task=10.0**k))), backend)
                residuals.append(float(np.linalg.norm(jac @ x - u)))
            diffs = np.diff(residuals)
            assert np.all(diffs <= tol), f"{backend}: residuals not decreasing {residuals}"
            assert residuals[-1] < 1e-5 * max(1.0, residuals[0])
            # ‖J#(λ) − J†‖ ≤ λ²/σ_min³ with λ² = 1/W_t
            sigma = np.linalg.svd(jac, compute_uv=False)[-1]
            bound = 1e-8 / sigma**3 * np.linalg.norm(u - jac @ s) + 10 * tol
            assert np.linalg.norm(x - eq10(jac, u, s)) <= bound


def test_qp_soft_unconstrained_closed_form():
    """Without limits, qp_soft is damped least squares around s with λ² = 1/W_t (and μ)."""
    for _, jac, u, s in random_states("paper_arm", 30, seed=7):
        for wt, mu in ((1e4, 0.0), (50.0, 0.3)):
            p = qp_soft(QPInputs(jac, u, s, weights=QPWeights(task=wt, damping=mu)))
            v = np.linalg.solve(p.P, -p.q)
            expected = s + np.linalg.solve(wt * jac.T @ jac + (1 + mu) * np.eye(3), wt * jac.T @ (u - jac @ s) - mu * s)
            np.testing.assert_allclose(v, expected, atol=1e-10)


# -- active limits against independent references ----------------------------------------------


def _tight_box(jac, u, s, scale):
    v = eq10(jac, u, s)
    c = scale * np.max(np.abs(v))
    return -np.full(v.shape, c), np.full(v.shape, c)


@pytest.mark.parametrize("backend", BACKENDS)
def test_qp_soft_with_active_limits_matches_bvls(backend):
    """qp_soft under a binding box: bounds hold and v, ‖Jv − u‖ equal scipy's bounded least squares."""
    tol = constrained_tol(backend)
    active = 0
    for name in ROBOTS:
        for _, jac, u, s in random_states(name, 40, seed=8):
            lb, ub = _tight_box(jac, u, s, 0.6)
            wt = 1e3
            x = solve(qp_soft(QPInputs(jac, u, s, Bounds(lb, ub), QPWeights(task=wt))), backend)
            ref = lsq_linear(
                np.vstack([np.sqrt(wt) * jac, np.eye(jac.shape[1])]),
                np.concatenate([np.sqrt(wt) * u, s]),
                bounds=(lb, ub),
                method="bvls",
                tol=1e-14,
            ).x
            assert np.all(x >= lb - tol)
            assert np.all(x <= ub + tol)
            np.testing.assert_allclose(x, ref, atol=10 * tol)
            assert abs(np.linalg.norm(jac @ x - u) - np.linalg.norm(jac @ ref - u)) < 10 * tol
            active += int(np.any(np.isclose(ref, lb, atol=1e-9) | np.isclose(ref, ub, atol=1e-9)))
    assert active > 40  # the limits really bind


@pytest.mark.parametrize("backend", BACKENDS)
def test_qp_with_active_limits_matches_active_set_reference(backend):
    """Strict qp under a binding but feasible box: bounds hold, J v = u, v equals an enumerated KKT solve."""
    tol = constrained_tol(backend)
    checked = 0
    for name, count in (("paper_arm", 60), ("arm7", 12)):
        for _, jac, u, s in random_states(name, count, seed=9):
            lb, ub = _tight_box(jac, u, s, 0.85)
            ref = box_active_set_reference(jac, u, s, lb, ub)
            if ref is None:  # J v = u unreachable inside this box
                continue
            x = solve(qp(QPInputs(jac, u, s, Bounds(lb, ub))), backend)
            assert np.all(x >= lb - tol)
            assert np.all(x <= ub + tol)
            assert np.linalg.norm(jac @ x - u) < 1e-7
            np.testing.assert_allclose(x, ref, atol=10 * tol)
            checked += 1
    assert checked >= 30


@pytest.mark.parametrize("backend", BACKENDS)
def test_qp_hierarchy_never_tracks_worse_than_level1(backend):
    """Through QPResolver: the hierarchy's task residual ≤ level 1 alone's, which equals the BVLS optimum."""
    tol = constrained_tol(backend)
    rob = robot("arm7")
    infeasible = 0
    for q, jac, u, s in random_states("arm7", 30, seed=10):
        lb, ub = _tight_box(jac, u, s, 0.4)
        state = rob.kinematics(q)
        common = {"gain": 1.0, "alpha": 1.0, "cost": constant_cost(s), "limits": [FixedBox(lb, ub)], "solver": backend}
        hier = QPResolver(rob, "qp_hierarchy", **common).resolve(state, ref_for(state, u), np.zeros(rob.n))
        lvl1 = QPResolver(rob, CustomFormulation("level1", qp_hierarchy_level1), **common)
        one = lvl1.resolve(state, ref_for(state, u), np.zeros(rob.n))
        assert lvl1.method == "level1"
        assert not hier.failed
        assert not one.failed
        assert hier.status in ("ok", "partial:no_solution", "partial:bad_solution", "partial:solver_error")
        r_h, r_1 = np.linalg.norm(jac @ hier.v - u), np.linalg.norm(jac @ one.v - u)
        assert r_h <= r_1 + 10 * tol
        eps = QPWeights().level1_regularization
        bvls = lsq_linear(
            np.vstack([jac, np.sqrt(eps) * np.eye(7)]),
            np.concatenate([u, np.sqrt(eps) * s]),
            (lb, ub),
            "bvls",
            tol=1e-14,
        ).x
        assert abs(r_1 - np.linalg.norm(jac @ bvls - u)) < 10 * tol
        assert np.all(hier.v >= lb - tol)
        assert np.all(hier.v <= ub + tol)
        infeasible += int(r_1 > 1e-4)
    assert infeasible >= 10  # many states cannot track the task inside the box


@pytest.mark.parametrize("backend", BACKENDS)
def test_qp_hierarchy_level2_is_exact_secondary(backend):
    """When level 1 cannot reach u, level 2 is min ‖v − s‖ on {J v = J v₁} ∩ box (enumerated reference)."""
    tol = constrained_tol(backend)
    checked = level1_failures = 0
    for _, jac, u, s in random_states("paper_arm", 40, seed=11):
        lb, ub = _tight_box(jac, u, s, 0.5)
        inputs = QPInputs(jac, u, s, Bounds(lb, ub))
        level1, level2 = qp_hierarchy(inputs)
        v1 = QpsolversSolver(backend).solve(level1, None)
        if v1 is None:  # osqp hits its iteration limit on 1 in ~160 stiff level-1 problems
            level1_failures += 1
            continue
        p2 = level2(v1)
        ref = box_active_set_reference(jac, p2.b, s, lb, ub)
        if ref is None:
            continue
        v2 = QpsolversSolver(backend).solve(p2, None)
        if v2 is None:  # degenerate level 2 (a single feasible point): the resolver keeps v1
            continue
        np.testing.assert_allclose(v2, ref, atol=10 * tol)
        np.testing.assert_allclose(jac @ v2, p2.b, atol=10 * tol)
        checked += 1
    assert checked >= 10
    assert level1_failures <= 2


def test_qp_hierarchy_equals_qp_when_nothing_binds():
    """With the task reachable, level 2 snaps to J v = u, so the hierarchy is eq. (10) exactly."""
    rob = robot("paper_arm")
    for q, jac, u, s in random_states("paper_arm", 30, seed=12):
        state = rob.kinematics(q)
        res = QPResolver(rob, "qp_hierarchy", gain=1.0, alpha=1.0, cost=constant_cost(s), solver="quadprog")
        step = res.resolve(state, ref_for(state, u), np.zeros(3))
        assert step.status == "ok"
        np.testing.assert_allclose(step.v, eq10(jac, u, s), atol=1e-9)


# -- qp_slack ----------------------------------------------------------------------------------


def test_qp_slack_records_slack_when_limits_prevent_tracking():
    """qp_slack: tiny slack when trackable; otherwise w = u − J v, its norm in OuterStep.slack."""
    rob = robot("paper_arm")
    for q, jac, u, s in random_states("paper_arm", 20, seed=13):
        state = rob.kinematics(q)
        common = {"gain": 1.0, "alpha": 1.0, "cost": constant_cost(s), "solver": "quadprog"}
        free = QPResolver(rob, "qp_slack", **common).resolve(state, ref_for(state, u), np.zeros(3))
        assert free.slack < 1e-4 * np.linalg.norm(u - jac @ s)
        np.testing.assert_allclose(free.slack, np.linalg.norm(u - jac @ free.v), rtol=1e-6, atol=1e-12)
        tight = QPResolver(rob, "qp_slack", limits=VelocityLimit(1e-3), **common)
        step = tight.resolve(state, ref_for(state, u), np.zeros(3))
        assert step.status == "ok"
        assert np.all(np.abs(step.v) <= 1e-3 + 1e-9)
        np.testing.assert_allclose(step.slack, np.linalg.norm(u - jac @ step.v), rtol=1e-6)
        assert step.slack > 0.5 * np.linalg.norm(u)
    p = qp_slack(QPInputs(jac, u, s))
    assert p.P.shape == (5, 5)
    assert p.A.shape == (2, 5)


# -- the alternative-solver API ----------------------------------------------------------------


def kkt_solve(problem, initvals):
    """An equality-only QP solver: one KKT solve. Returns None when there are inequalities."""
    if problem.G is not None or problem.lb is not None or problem.ub is not None:
        return None
    n = problem.q.shape[0]
    if problem.A is None:
        return np.linalg.solve(problem.P, -problem.q)
    m = problem.A.shape[0]
    kkt = np.block([[problem.P, problem.A.T], [problem.A, np.zeros((m, m))]])
    return np.linalg.solve(kkt, np.concatenate([-problem.q, problem.b]))[:n]


class RecordingSolver:
    """A QPSolver (protocol object) that records the warm starts it is given."""

    name = "recording-kkt"

    def __init__(self):
        self.initvals = []

    def solve(self, problem, initvals):
        self.initvals.append(None if initvals is None else initvals.copy())
        return kkt_solve(problem, initvals)


def test_alternative_solver_callable_and_protocol_object():
    """A plain function and a protocol object both drive QPResolver; the previous x is the warm start."""
    rob = robot("arm7")
    s = np.linspace(-0.5, 0.5, 7)
    as_func = QPResolver(rob, "qp", alpha=1.0, cost=constant_cost(s), solver=kkt_solve)
    recorder = RecordingSolver()
    as_obj = QPResolver(rob, "qp", alpha=1.0, cost=constant_cost(s), solver=recorder)
    assert as_func.solver.name == "kkt_solve"
    assert isinstance(as_func.solver, CallableSolver)
    assert isinstance(as_obj.solver, CallableSolver)
    assert as_obj.solver.func == recorder.solve  # the object is used through a guard
    previous = None
    for q, _, u, _ in random_states("arm7", 5, seed=14):
        state = rob.kinematics(q)
        ref = ref_for(state, u)
        a, b = as_func.resolve(state, ref, np.zeros(7)), as_obj.resolve(state, ref, np.zeros(7))
        np.testing.assert_allclose(a.v, eq10(state.jacobian, u, s), atol=1e-10)
        np.testing.assert_allclose(b.v, a.v, atol=1e-12)
        if previous is None:
            assert recorder.initvals[-1] is None
        else:
            np.testing.assert_array_equal(recorder.initvals[-1], previous)
        previous = b.v
    as_obj.reset()
    as_obj.resolve(state, ref, np.zeros(7))
    assert recorder.initvals[-1] is None


def test_alternative_solver_failures_go_to_fallback():
    """A solver returning None, raising SolverError, or returning garbage → fallback with failed=True."""
    rob = robot("paper_arm")
    q, _, u, _ = random_states("paper_arm", 1, seed=15)[0]
    state = rob.kinematics(q)

    def raises(problem, initvals):
        raise SolverError("backend exploded")

    cases = {
        "fallback:no_solution": lambda p, x0: None,
        "fallback:solver_error": raises,
        "fallback:bad_solution": lambda p, x0: np.full(p.q.shape, np.nan),
    }
    for status, func in cases.items():
        res = QPResolver(rob, "qp", gain=1.0, limits=[FixedBox(-np.ones(3), np.ones(3))], solver=func)
        step = res.resolve(state, ref_for(state, u), np.zeros(3))
        assert step.failed
        assert step.status == status
        assert np.all(np.isfinite(step.v))
        assert res.last_error
        if status == "fallback:solver_error":
            assert res.last_error == "backend exploded"


# -- bad names and the fallback ---------------------------------------------------------------


def test_unknown_backend_and_formulation_messages():
    """Unknown names list the valid choices."""
    with pytest.raises(InputError, match=r"QP backend 'nosuch' is not available; installed backends: \["):
        QpsolversSolver("nosuch")
    with pytest.raises(InputError) as info:
        formulation_from_name("qp_magic")
    assert str(info.value) == f"unknown QP formulation 'qp_magic'; available: {sorted(FORMULATIONS)}"
    with pytest.raises(InputError, match="solver_settings only apply"):
        as_solver(kkt_solve, {"eps_abs": 1e-3})
    with pytest.raises(InputError, match=r"unknown QP weight 'sigma'; allowed: \['damping', "):
        QPResolver(robot("paper_arm"), weights={"sigma": 1.0})
    with pytest.raises(InputError, match="QP weight 'slack' is given twice"):
        QPResolver(robot("paper_arm"), weights={"rho": 1.0, "slack": 2.0})
    res = QPResolver(robot("paper_arm"), "qp_slack", weights={"rho": 1e3, "Wt": 10.0, "W": [1.0, 2.0, 3.0]})
    assert res.weights == QPWeights(slack=1e3, task=10.0, joint=[1.0, 2.0, 3.0])
    with pytest.raises(InputError, match="QP weight 'joint' \\(W\\) must be positive definite"):
        QPResolver(robot("paper_arm"), weights=QPWeights(joint=-np.eye(3)))


@pytest.mark.parametrize("backend", BACKENDS)
def test_infeasible_strict_qp_goes_to_fallback(backend):
    """J v = u out of reach of tight speed limits: fallback, failed=True, finite v inside the box."""
    rob = robot("paper_arm")
    q = np.radians([300.0, 40.0, 60.0])
    state = rob.kinematics(q)
    u = np.array([10.0, -10.0])
    res = QPResolver(rob, "qp", gain=1.0, limits=[VelocityLimit(1e-3)], solver=backend)
    step = res.resolve(state, ref_for(state, u), np.zeros(3))
    assert step.failed
    assert step.status in ("fallback:no_solution", "fallback:bad_solution", "fallback:solver_error")
    assert np.all(np.isfinite(step.v))
    assert np.all(np.abs(step.v) <= 1e-3)
    expected = fallback_velocity(res.inputs(state, ref_for(state, u), np.zeros(3)), res.fallback_damping)
    np.testing.assert_allclose(step.v, expected)
    assert res.last_error


def test_non_finite_state_goes_to_fallback_never_nan():
    """A NaN joint velocity makes the bounds NaN: invalid problem, v = 0 (clip of 0), never NaN."""
    rob = robot("paper_arm")
    q = np.radians([300.0, 40.0, 60.0])
    state = rob.kinematics(q)
    res = QPResolver(rob, "qp_soft", limits=[AccelerationLimit(10.0)], solver=BACKENDS[0])
    step = res.resolve(state, ref_for(state, np.zeros(2)), np.array([0.0, np.nan, 0.0]))
    assert step.failed
    assert step.status == "fallback:invalid_problem"
    np.testing.assert_array_equal(step.v, np.zeros(3))
    assert "'lb'" in res.last_error
    # inconsistent bounds handed to the fallback directly: 0 clipped to the consistent entries
    inputs = QPInputs(
        state.jacobian, np.ones(2), np.zeros(3), Bounds(np.array([0.5, 1.0, -1.0]), np.array([1.0, 0.0, 1.0]))
    )
    np.testing.assert_array_equal(fallback_velocity(inputs, 0.05), [0.5, 0.0, 0.0])


@pytest.mark.parametrize("formulation", ["qp_soft", "qp_slack", "qp_hierarchy"])
def test_limits_inside_resolver_hold_at_solution(formulation):
    """QPResolver with a LimitSet: every backend's v satisfies the evaluated bounds, pinned joints included."""
    rob = robot("arm7")
    limits = LimitSet([PositionLimit(), VelocityDamper(), VelocityLimit(0.5), AccelerationLimit(20.0)])
    for backend in BACKENDS:
        rng = np.random.default_rng(18)
        res = QPResolver(rob, formulation, limits=limits, solver=backend)
        for q, _, u, _ in random_states("arm7", 10, seed=19):
            qd = rng.normal(scale=0.3, size=7)
            state = rob.kinematics(q)
            step = res.resolve(state, ref_for(state, 5 * u), qd)
            b = limits.evaluate(rob, q, qd, res.control_period)
            assert not step.failed, f"{backend}: {res.last_error}"
            assert step.status == "ok" or (formulation == "qp_hierarchy" and step.status.startswith("partial:"))
            tol = constrained_tol(backend)
            assert np.all(step.v >= b.lb - tol)
            assert np.all(step.v <= b.ub + tol)
            if formulation == "qp_slack":
                np.testing.assert_allclose(step.slack, np.linalg.norm(5 * u - state.jacobian @ step.v), atol=10 * tol)


def test_custom_formulation_plugs_in():
    """A user formulation (here: qp plus an extra joint-velocity penalty) runs under its own name."""

    def penalised(inputs):
        p = qp(inputs)
        return qpsolvers.Problem(p.P + 0.1 * np.eye(inputs.n), p.q, p.G, p.h, p.A, p.b, p.lb, p.ub)

    rob = robot("paper_arm")
    res = QPResolver(rob, penalised, solver=BACKENDS[0])
    assert res.method == "penalised"
    q, jac, u, _ = random_states("paper_arm", 1, seed=20)[0]
    state = rob.kinematics(q)
    step = res.resolve(state, ref_for(state, u), np.zeros(3))
    assert step.status == "ok"
    np.testing.assert_allclose(step.v, right_pseudoinverse(jac) @ u, atol=1e-8)  # s = 0: min-norm solution


@pytest.mark.parametrize("backend", BACKENDS)
def test_pinned_joints_are_substituted_out(backend):
    """lb_i = ub_i (a LimitSet conflict) is solved exactly by every backend: v_i = c, the rest optimal."""
    tol = constrained_tol(backend)
    for _, jac, u, s in random_states("arm7", 10, seed=21):
        lb, ub = _tight_box(jac, u, s, 0.6)
        lb[[1, 4]] = ub[[1, 4]] = [0.05, -0.02]
        wt = 1e3
        x = solve(qp_soft(QPInputs(jac, u, s, Bounds(lb, ub), QPWeights(task=wt))), backend)
        free = lb < ub
        ref = np.where(free, 0.0, lb)
        ref[free] = lsq_linear(  # the reduced bounded least squares, pinned joints substituted by hand
            np.vstack([np.sqrt(wt) * jac[:, free], np.eye(5)]),
            np.concatenate([np.sqrt(wt) * (u - jac[:, ~free] @ lb[~free]), s[free]]),
            bounds=(lb[free], ub[free]),
            method="bvls",
            tol=1e-14,
        ).x
        np.testing.assert_array_equal(x[[1, 4]], [0.05, -0.02])
        np.testing.assert_allclose(x, ref, atol=10 * tol)
    # everything pinned: no solve; a violated equality on pinned variables only: no solution
    solver = QpsolversSolver(backend)
    p_all = small_problem(A=None, b=None, lb=np.full(3, 0.2), ub=np.full(3, 0.2))
    np.testing.assert_array_equal(solver.solve(p_all, None), np.full(3, 0.2))
    assert solver.solve(small_problem(lb=np.full(3, 0.2), ub=np.full(3, 0.2)), None) is None  # 0.6 ≠ 1


def test_a_user_solver_that_raises_takes_the_fallback():
    """Whatever a user's solver raises (here RuntimeError) reaches the documented fallback, never the caller."""
    robot = paper_arm()

    def broken(problem, initvals):
        raise RuntimeError("license expired")

    resolver = QPResolver(robot, solver=broken)
    state = robot.kinematics(np.radians([300.0, 40.0, 60.0]))
    step = resolver.resolve(state, TrajectorySample(0.0, state.x, np.zeros(2)), np.zeros(3))
    assert step.failed
    assert step.status.startswith("fallback:")
    assert np.all(np.isfinite(step.v))
