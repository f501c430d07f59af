"""In-place QP assembly and persistent, warm-started workspaces: the pure formulations, fresh solves.

The fast path of the QP outer loop assembles each formulation into a workspace's own arrays and
keeps daqp, osqp and proxqp warm across steps; these tests hold it to the textbook problems of
the pure builders and to fresh solves.
"""

# ruff: noqa: N806  (P, W, G, A: the QP's conventional matrix names)

import math

import numpy as np
import pytest
import qpsolvers

from qp_helpers import AsProblems, Rows
from redqp.costs.custom import CustomCost
from redqp.registry import PERSISTENT_BACKENDS
from redqp.resolvers.qp import (
    FORMULATIONS,
    AccelerationLimit,
    Bounds,
    CustomFormulation,
    LimitSet,
    PositionLimit,
    QPInputs,
    QPResolver,
    QpsolversSolver,
    QPWeights,
    VelocityLimit,
    primal_residuals,
    qp,
    qp_hierarchy_level1,
    qp_hierarchy_level2,
    qp_slack,
    qp_soft,
    weight_matrix,
)
from redqp.resolvers.qp.assembly import assembler_for
from redqp.resolvers.qp.workspace import QPWorkspace, WorkspaceStack
from redqp.robots.arm7 import arm7
from redqp.robots.model import KinematicState
from redqp.robots.paper_arm import paper_arm
from redqp.trajectories.base import TrajectorySample

PERSISTENT = [b for b in PERSISTENT_BACKENDS if b in qpsolvers.available_solvers]


def _ref(state: KinematicState, u: np.ndarray) -> TrajectorySample:
    return TrajectorySample(0.0, state.x.copy(), np.asarray(u, dtype=float))


# -- in-place assembly = the pure formulations ------------------------------------------------------


def _random_inputs(rng, n, m, kind):
    jac = rng.normal(size=(m, n))
    u = rng.normal(scale=0.3, size=m)
    s = rng.normal(scale=0.3, size=n)
    if kind == "none":
        return jac, u, s, None
    lb, ub = rng.uniform(-1.0, -0.1, n), rng.uniform(0.1, 1.0, n)
    lb[0], ub[-1] = -np.inf, np.inf
    if kind == "rows":
        return jac, u, s, Bounds(lb, ub, rng.normal(size=(2, n)), rng.uniform(0.1, 1.0, 2))
    return jac, u, s, Bounds(lb, ub)


def _assembled(name, inputs, stage=0, previous=None):
    formulation = FORMULATIONS[name]
    b = inputs.bounds
    box = b is not None and b.has_box
    n_in = b.G.shape[0] if b is not None and b.has_rows else 0
    assembler = assembler_for(formulation, inputs.n, inputs.m, inputs.weights)
    assert assembler is not None
    ws = assembler.workspace(stage, box, n_in)
    for _ in range(2):  # twice: what a step leaves behind must not leak into the next
        assembler.start(inputs.jacobian, inputs.u, inputs.secondary, b)
        assembler.assemble(ws, stage, previous)
    return ws


def _assert_same_problem(ws: QPWorkspace, problem: qpsolvers.Problem, rtol: float = 0.0) -> None:
    mine = ws.problem()
    for field in ("P", "q", "G", "h", "A", "b", "lb", "ub"):
        expected, got = getattr(problem, field), getattr(mine, field)
        if expected is None:
            assert got is None, field
        else:
            scale = max(1.0, float(np.abs(expected[np.isfinite(expected)]).max(initial=0.0)))
            np.testing.assert_allclose(got, expected, rtol=0.0, atol=rtol * scale, err_msg=field)


def _textbook(name: str, inputs: QPInputs, v1: np.ndarray | None = None) -> qpsolvers.Problem:
    """Each formulation's problem written again from the formulas of its docstring (the reference)."""
    jac, u, s, b, w = inputs.jacobian, inputs.u, inputs.secondary, inputs.bounds, inputs.weights
    n, m = inputs.n, inputs.m
    W = weight_matrix(w.joint, n, "W")
    lb = ub = G = h = None
    if b is not None and b.has_box:
        lb, ub = b.lb, b.ub
    if b is not None and b.has_rows:
        G, h = b.G, b.h
    if name == "qp":
        return qpsolvers.Problem(W, -W @ s, G, h, jac, u, lb, ub)
    if name == "qp_soft":
        Wt, Wr = weight_matrix(w.task, m, "Wt"), weight_matrix(w.regularization, n, "Wr")
        P = jac.T @ Wt @ jac + Wr + w.damping * np.eye(n)
        return qpsolvers.Problem(P, -jac.T @ Wt @ u - Wr @ s, G, h, None, None, lb, ub)
    if name == "qp_slack":
        P = np.block([[W, np.zeros((n, m))], [np.zeros((m, n)), w.slack * np.eye(m)]])
        q = np.concatenate([-W @ s, np.zeros(m)])
        lb2 = None if lb is None else np.concatenate([lb, np.full(m, -np.inf)])
        ub2 = None if ub is None else np.concatenate([ub, np.full(m, np.inf)])
        G2 = None if G is None else np.hstack([G, np.zeros((G.shape[0], m))])
        return qpsolvers.Problem(P, q, G2, h, np.hstack([jac, np.eye(m)]), u, lb2, ub2)
    eps = w.level1_regularization
    if v1 is None:
        return qpsolvers.Problem(jac.T @ jac + eps * np.eye(n), -jac.T @ u - eps * s, G, h, None, None, lb, ub)
    achieved = jac @ (v1 if b is None else np.clip(v1, b.lb, b.ub))
    target = u if np.abs(achieved - u).max() <= w.level1_snap else achieved
    return qpsolvers.Problem(W, -W @ s, G, h, jac, target, lb, ub)


WEIGHTS = [
    QPWeights(),
    QPWeights(joint=[1.0, 2.0, 0.5, 1.5], task=10.0, regularization=[2.0, 1.0, 1.0, 3.0], damping=0.1, slack=1e3),
    QPWeights(joint=np.diag([1.0, 2.0, 0.5, 1.5]) + 0.1, task=np.array([[2.0, 0.3], [0.3, 1.0]])),
]


@pytest.mark.parametrize("kind", ["none", "box", "rows"])
@pytest.mark.parametrize("weights", range(len(WEIGHTS)))
def test_in_place_assembly_is_the_formulas_and_the_pure_builders(kind, weights):
    """Each formulation's workspace holds its docstring's matrices (to round-off) and is what its pure builder returns.

    qp, qp_soft, qp_slack and both hierarchy levels, each assembled twice into one workspace.
    """
    rng = np.random.default_rng(40 + weights)
    for _ in range(20):
        jac, u, s, bounds = _random_inputs(rng, 4, 2, kind)
        inputs = QPInputs(jac, u, s, bounds, WEIGHTS[weights])
        for name, build in (("qp", qp), ("qp_soft", qp_soft), ("qp_slack", qp_slack)):
            _assert_same_problem(_assembled(name, inputs), _textbook(name, inputs), rtol=1e-14)
            _assert_same_problem(_assembled(name, inputs), build(inputs))
        level1 = _assembled("qp_hierarchy", inputs)
        _assert_same_problem(level1, _textbook("qp_hierarchy", inputs), rtol=1e-14)
        _assert_same_problem(level1, qp_hierarchy_level1(inputs))
        v1 = rng.normal(scale=0.5, size=4)
        level2 = _assembled("qp_hierarchy", inputs, 1, v1)
        _assert_same_problem(level2, _textbook("qp_hierarchy", inputs, v1), rtol=1e-14)
        _assert_same_problem(level2, qp_hierarchy_level2(inputs, v1))


def test_only_the_built_in_builders_get_an_assembler():
    """A user formulation, even one named "qp" or wrapping qp with another extraction, keeps the general path."""
    w = QPWeights()
    assert assembler_for(FORMULATIONS["qp"], 3, 2, w) is not None
    assert assembler_for(CustomFormulation("qp", lambda inputs: qp(inputs)), 3, 2, w) is None
    assert assembler_for(CustomFormulation("mine", qp, lambda x, inputs: (x, 1.0)), 3, 2, w) is None


def test_workspace_checks_agree_with_the_general_ones():
    """validate() flags NaN, inconsistent and pinned bounds; residual() is check_solution's worst violation."""
    rng = np.random.default_rng(41)
    for _ in range(50):
        jac, u, s, bounds = _random_inputs(rng, 4, 2, "rows")
        inputs = QPInputs(jac, u, s, bounds)
        ws = _assembled("qp", inputs)
        assert ws.validate() == ""
        x = rng.normal(size=4)
        expected = primal_residuals(qp(inputs), x)
        assert ws.residual(x) == pytest.approx(max(expected.equality, expected.inequality, expected.bounds), abs=1e-12)
        x[2] = np.nan
        assert math.isnan(ws.residual(x))
        ws.lb[1] = ws.ub[1]
        assert ws.validate() == "pinned"
        ws.lb[1] = ws.ub[1] + 1.0
        assert ws.validate() == "invalid"
        ws.lb[1] = -1.0
        ws.A[0, 0] = np.nan
        assert ws.validate() == "invalid"
        ws.A[0, 0] = 0.0
        ws.h[0] = np.nan
        assert ws.validate() == "invalid"


# -- persistent backend workspaces = fresh solves ---------------------------------------------------


def _persistent_against_fresh(name, formulation, backend, steps=40):
    """The largest |v_persistent − v_fresh|, |v_persistent − v_daqp| and the solved steps with a bound active.

    The states follow a random walk (warm starts see nearby problems); limits bind often, and the
    strict ``qp`` is infeasible at some steps (then every backend falls back; on the boundary of
    feasibility one may still find a point another does not, so only steps both solve are compared).
    """
    robot = paper_arm() if name == "paper_arm" else arm7()
    rng = np.random.default_rng(42)
    s = rng.normal(scale=0.3, size=robot.n)
    cost = CustomCost(lambda q: float(s @ q), lambda q: s.copy(), name="linear")
    limits = LimitSet([PositionLimit(), VelocityLimit(0.4)])

    def resolver(solver):
        return QPResolver(
            robot, FORMULATIONS[formulation], gain=1.0, alpha=1.0, cost=cost, limits=limits, solver=solver
        )

    persistent, exact = resolver(backend), resolver("daqp")
    # the Problem path: the pure builder's problem copied into a workspace, solved by qpsolvers.solve_problem
    fresh = QPResolver(
        robot,
        AsProblems(FORMULATIONS[formulation]),
        gain=1.0,
        alpha=1.0,
        cost=cost,
        limits=limits,
        solver=QpsolversSolver(backend, persistent=False),
    )
    worst_fresh = worst_exact = 0.0
    active = solved = 0
    q = rng.uniform(robot.lower, robot.upper)
    for _ in range(steps):
        q = np.clip(q + rng.normal(scale=0.05, size=robot.n), robot.lower, robot.upper)
        qd = rng.normal(scale=0.2, size=robot.n)
        state = robot.kinematics(q)
        ref = _ref(state, rng.normal(scale=0.15 if formulation == "qp" else 0.4, size=robot.m))
        a, b, c = persistent.resolve(state, ref, qd), fresh.resolve(state, ref, qd), exact.resolve(state, ref, qd)
        solved += a.status == "ok"
        if a.status == b.status == "ok":
            worst_fresh = max(worst_fresh, float(np.abs(a.v - b.v).max()))
        if a.status == c.status == "ok":
            worst_exact = max(worst_exact, float(np.abs(a.v - c.v).max()))
        box = limits.evaluate(robot, q, qd, persistent.control_period)
        if a.status == "ok":
            active += int(np.any(np.isclose(a.v, box.lb, atol=1e-8) | np.isclose(a.v, box.ub, atol=1e-8)))
    assert solved >= steps // 2
    return worst_fresh, worst_exact, active


@pytest.mark.parametrize("backend", PERSISTENT)
@pytest.mark.parametrize("name", ["paper_arm", "arm7"])
def test_persistent_workspaces_match_fresh_solves(backend, name):
    """The strict qp under binding limits: the persistent, warm-started workspace equals a fresh solve to 1e-7.

    (Both are as far from the exact solution as the backend's tolerances allow: 1e-6, as in test_qp.)
    """
    worst_fresh, worst_exact, active = _persistent_against_fresh(name, "qp", backend, steps=120)
    assert worst_fresh <= 1e-7
    assert worst_exact <= (1e-9 if backend == "daqp" else 1e-6)
    assert active >= 10  # the limits really bind


#: How far a persistent workspace's answer may be from daqp's exact one, per formulation and backend.
#: OSQP keeps the Ruiz scaling of the first problem it was set up with: on qp_soft (task weight
#: 1e4) and qp_slack (slack weight 1e6) its answers are as good as its tolerances on that scaling.
OTHER_TOL = {"osqp": {"qp_soft": 1e-6, "qp_slack": 1e-5}, "proxqp": {"qp_soft": 1e-7, "qp_slack": 1e-7}}


@pytest.mark.parametrize("backend", PERSISTENT)
@pytest.mark.parametrize("formulation", ["qp_soft", "qp_slack", "qp_hierarchy"])
@pytest.mark.parametrize("name", ["paper_arm", "arm7"])
def test_persistent_workspaces_solve_the_other_formulations(backend, formulation, name):
    """The other formulations: answers within the documented tolerances of daqp's."""
    _, worst_exact, active = _persistent_against_fresh(name, formulation, backend)
    tol = 1e-7 if backend == "daqp" else OTHER_TOL[backend].get(formulation)
    if tol is not None:  # qp_hierarchy's second level is degenerate: its status may be partial
        assert worst_exact <= tol
    assert active >= 10


def test_rows_and_pinned_joints_take_the_documented_paths():
    """Limit rows G v ≤ h are assembled in place; a pinned joint goes through variable elimination."""
    robot = paper_arm()
    q = np.radians([300.0, 40.0, 60.0])
    state = robot.kinematics(q)
    res = QPResolver(robot, "qp_soft", limits=[Rows(3)], solver=PERSISTENT[0])
    step = res.resolve(state, _ref(state, np.array([0.5, 0.5])), np.zeros(3))
    assert step.status == "ok"
    assert step.v.sum() <= 0.3 + 1e-7
    pinned = QPResolver(robot, "qp_soft", limits=[AccelerationLimit(1e-9, period=1e-9)], solver=PERSISTENT[0])
    step = pinned.resolve(state, _ref(state, np.array([0.5, 0.5])), np.array([0.1, 0.2, 0.3]))
    assert step.status == "ok"
    np.testing.assert_allclose(step.v, [0.1, 0.2, 0.3], atol=1e-12)


@pytest.mark.parametrize("name", ["qp", "qp_soft", "qp_slack"])
@pytest.mark.parametrize("weights", [QPWeights(), QPWeights(joint=[[2.0, 0.5, 0.0], [0.5, 1.0, 0.0], [0.0, 0.0, 3.0]],
                                                            task=[5.0, 7.0], damping=0.1)])  # fmt: skip
def test_a_stack_holds_what_each_run_assembles_and_checks_it_as_each_would(name: str, weights: QPWeights) -> None:
    """assemble_stack writes row i as start/prepare with row i's inputs; validate and feasible judge as each row."""
    n, m, nsim = 3, 2, 12
    rng = np.random.default_rng(3)
    jac, u, s = rng.normal(size=(nsim, m, n)), rng.normal(size=(nsim, m)), rng.normal(size=(nsim, n))
    lb, ub = -rng.uniform(0.1, 1.0, size=(nsim, n)), rng.uniform(0.1, 1.0, size=(nsim, n))
    lb[1, 2] = ub[1, 2] = 0.3  # pinned
    lb[2, 0], ub[2, 0] = 0.5, 0.4  # empty: invalid
    jac[3, 0, 1] = np.nan  # invalid
    stacked = assembler_for(FORMULATIONS[name], n, m, weights)
    assert stacked is not None
    assert stacked.stackable
    stack = stacked.workspace_stack(0, True, nsim)
    stack.head_lb[:], stack.head_ub[:] = lb, ub
    stacked.assemble_stack(stack, jac, u, s, Bounds(stack.head_lb, stack.head_ub))
    verdicts = stack.validate()
    x = rng.normal(scale=0.5, size=(nsim, stack.nx))
    feasible = stack.feasible(x, 1e-6)
    names = {WorkspaceStack.VALID: "", WorkspaceStack.PINNED: "pinned", WorkspaceStack.INVALID: "invalid"}
    for i in range(nsim):
        one = assembler_for(FORMULATIONS[name], n, m, weights)
        assert one is not None
        one.start(jac[i], u[i], s[i], Bounds(lb[i].copy(), ub[i].copy()))
        ws = one.prepare(0, None)
        assert ws is not None
        verdict = ws.validate()  # (which copies b into lo, unless the data is not finite)
        assert names[int(verdicts[i])] == verdict
        for field in ("P", "q", "C", "hi") if verdict == "invalid" else ("P", "q", "C", "lo", "hi"):
            np.testing.assert_allclose(getattr(stack.workspaces[i], field), getattr(ws, field), rtol=1e-15, atol=0)
        assert bool(feasible[i]) == (ws.residual(x[i]) <= 1e-6)
    valid, pinned, invalid = WorkspaceStack.VALID, WorkspaceStack.PINNED, WorkspaceStack.INVALID
    assert list(verdicts[:4]) == [valid, pinned, invalid, invalid]
    v, slack = stacked.extract(x)
    np.testing.assert_array_equal(v, x[:, :n])
    if name == "qp_slack":
        assert slack[5] == pytest.approx(np.linalg.norm(x[5, n:]))
