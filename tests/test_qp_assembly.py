"""One resolve path: a user's Problem builder goes through a workspace like the built-in formulations.

Also the stage hook of QPResolver, and joints without a range (continuous) under the limits.
"""

from __future__ import annotations

import numpy as np
import pytest
import qpsolvers
import scipy.sparse as spa

from qp_helpers import AsProblems
from redqp.costs.custom import CustomCost
from redqp.resolvers.qp import (
    FORMULATIONS,
    CustomFormulation,
    LimitSet,
    PositionLimit,
    QPInputs,
    QPResolver,
    QpsolversSolver,
    VelocityLimit,
    qp,
    qp_hierarchy_level1,
)
from redqp.resolvers.qp.assembly import ProblemAssembler
from redqp.robots.arm7 import arm7
from redqp.robots.model import RobotModel
from redqp.robots.paper_arm import paper_arm
from redqp.trajectories.base import TrajectorySample

BACKEND = "daqp" if "daqp" in qpsolvers.available_solvers else qpsolvers.available_solvers[0]


def _ref(state, u) -> TrajectorySample:
    return TrajectorySample(0.0, state.x.copy(), np.asarray(u, dtype=float))


def _walk(robot: RobotModel, steps: int, seed: int):
    """States along a random walk inside the joint ranges, with random task commands and velocities."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(robot.lower, robot.upper)
    for _ in range(steps):
        q = np.clip(q + rng.normal(scale=0.05, size=robot.n), robot.lower, robot.upper)
        state = robot.kinematics(q)
        yield state, _ref(state, rng.normal(scale=0.4, size=robot.m)), rng.normal(scale=0.2, size=robot.n)


def _sparse_lower_only(inputs: QPInputs) -> qpsolvers.Problem:
    """``qp``'s problem with sparse P and A, and only the lower side of the box (the upper as rows)."""
    p = qp(inputs)
    n = inputs.n
    G = np.vstack([p.G, np.eye(n)]) if p.G is not None else np.eye(n)  # noqa: N806
    h = np.concatenate([p.h, p.ub]) if p.h is not None else p.ub
    return qpsolvers.Problem(spa.csc_matrix(p.P), p.q, G, h, spa.csc_matrix(p.A), p.b, p.lb, None)


def _resolver(robot, formulation, **kwargs) -> QPResolver:
    s = np.linspace(-0.4, 0.4, robot.n)
    cost = CustomCost(lambda q: float(s @ q), lambda q: s.copy(), name="linear")
    limits = LimitSet([PositionLimit(), VelocityLimit(0.4)])
    return QPResolver(robot, formulation, gain=1.0, alpha=1.0, cost=cost, limits=limits, solver=BACKEND, **kwargs)


@pytest.mark.parametrize("name", ["qp", "qp_soft", "qp_slack", "qp_hierarchy"])
def test_a_problem_builder_resolves_like_the_built_in_formulation(name):
    """The built-ins' own Problem builders, given as a user formulation: the same v, status and slack."""
    robot = arm7()
    user, builtin = _resolver(robot, AsProblems(FORMULATIONS[name])), _resolver(robot, name)
    assert isinstance(user._assembler()[0], ProblemAssembler)
    assert not isinstance(builtin._assembler()[0], ProblemAssembler)
    statuses = set()
    for state, ref, qd in _walk(robot, 60, seed=50):
        a, b = user.resolve(state, ref, qd), builtin.resolve(state, ref, qd)
        assert a.status == b.status
        statuses.add(a.status)
        np.testing.assert_allclose(a.v, b.v, atol=1e-12)
        assert a.slack == pytest.approx(b.slack, abs=1e-12)
    assert "ok" in statuses


def test_sparse_matrices_and_a_one_sided_box_are_copied_into_the_workspace():
    """A builder returning sparse P, A and only lb: the solver sees dense arrays and ub = +inf; v as qp's."""
    robot = paper_arm()
    seen = []

    def recording(problem, initvals):
        seen.append(problem)
        return qpsolvers.solve_problem(problem, BACKEND).x

    user = QPResolver(
        robot, CustomFormulation("sparse", _sparse_lower_only), gain=1.0, limits=PositionLimit(), solver=recording
    )
    reference = QPResolver(robot, "qp", gain=1.0, limits=PositionLimit(), solver=BACKEND)
    for state, ref, qd in _walk(robot, 20, seed=51):
        a, b = user.resolve(state, ref, qd), reference.resolve(state, ref, qd)
        assert a.status == b.status
        if a.status == "ok":
            np.testing.assert_allclose(a.v, b.v, atol=1e-9)
    problem = seen[-1]
    assert isinstance(problem.P, np.ndarray)
    assert isinstance(problem.A, np.ndarray)
    np.testing.assert_array_equal(problem.ub, np.full(robot.n, np.inf))


def test_a_user_extraction_returning_nan_takes_the_fallback():
    """A formulation whose extract misbehaves: fallback:bad_solution with the documented message."""
    robot = paper_arm()
    bad = CustomFormulation("bad", qp, lambda x, inputs: (np.full(inputs.n, np.nan), 0.0))
    res = QPResolver(robot, bad, limits=PositionLimit(), solver=BACKEND)
    state = robot.kinematics(np.radians([300.0, 40.0, 60.0]))
    step = res.resolve(state, _ref(state, [0.1, 0.0]), np.zeros(3))
    assert step.failed
    assert step.status == "fallback:bad_solution"
    assert np.all(np.isfinite(step.v))
    assert res.last_error == "the formulation extracted a non-finite velocity or one of shape (3,) != (3,)"


def test_a_refinement_that_raises_keeps_the_first_stage():
    """A staged user formulation whose second stage cannot be built: partial:invalid_problem, v of stage 0."""

    class Broken(AsProblems):
        def __init__(self, formulation):
            super().__init__(formulation)
            self.refine = self.broken

        def broken(self, inputs, x, stage):
            raise ValueError("no second level today")

    robot = paper_arm()
    broken = _resolver(robot, Broken(FORMULATIONS["qp_hierarchy"]))
    state, ref, qd = next(_walk(robot, 1, seed=52))
    step = broken.resolve(state, ref, qd)
    assert step.status == "partial:invalid_problem"
    assert not step.failed
    assert broken.last_error == "building stage 1 of 'user_qp_hierarchy' failed: no second level today"
    x1 = QpsolversSolver(BACKEND).solve(qp_hierarchy_level1(broken.inputs(state, ref, qd)), None)
    np.testing.assert_allclose(step.v, x1, atol=1e-9)


def test_the_stage_hook_reports_each_part_of_the_step_in_order():
    """on_stage gets STAGES in order (the QP parts once per stage); none by default; a fallback stops early."""
    robot = paper_arm()
    state = robot.kinematics(np.radians([300.0, 40.0, 60.0]))
    ref = _ref(state, [0.1, 0.0])
    names: list[str] = []
    res = QPResolver(robot, "qp", limits=PositionLimit(), solver=BACKEND)
    assert res.on_stage is None
    res.on_stage = names.append
    res.resolve(state, ref, np.zeros(3))
    assert tuple(names) == QPResolver.STAGES
    names.clear()
    res = QPResolver(robot, "qp_hierarchy", limits=PositionLimit(), solver=BACKEND)
    res.on_stage = names.append
    assert res.resolve(state, ref, np.zeros(3)).status == "ok"
    qp_part = ["assembly", "validation", "solve"]
    assert names == ["limits", "task and secondary", *qp_part, *qp_part, "check and result"]
    names.clear()
    res = QPResolver(robot, "qp", limits=PositionLimit(), solver=lambda problem, x0: None)
    res.on_stage = names.append
    assert res.resolve(state, ref, np.zeros(3)).status == "fallback:no_solution"
    assert names == ["limits", "task and secondary", "assembly", "validation", "solve"]  # no result
