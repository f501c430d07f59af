"""Checks of a QP before and after the backend: exact messages naming the field and the defect."""

from __future__ import annotations

import numpy as np
import pytest
import qpsolvers

from qp_helpers import small_problem
from redqp.errors import SolverError
from redqp.resolvers.qp import CustomFormulation, QPResolver, check_solution, primal_residuals, validate_problem
from redqp.robots.paper_arm import paper_arm
from redqp.trajectories.base import TrajectorySample


def test_validate_problem_messages():
    """Non-finite data, wrong shapes, lb > ub, asymmetric P: SolverError naming the field."""
    validate_problem(small_problem())
    cases = [
        (small_problem(q=np.array([0.0, np.nan, 0.0])), "QP field 'q' has invalid (NaN or infinite) entries at [1]"),
        (
            small_problem(P=np.diag([1.0, np.inf, 1.0])),
            "QP field 'P' has invalid (NaN or infinite) entries at [(1, 1)]",
        ),
        (small_problem(A=np.ones((1, 4))), "QP field 'A' has shape (1, 4), expected (1, 3) to match 'b', 'q'"),
        (small_problem(P=np.eye(2)), "QP field 'P' has shape (2, 2), expected (3, 3) to match 'q'"),
        (small_problem(lb=-np.ones(2)), "QP field 'lb' has shape (2,), expected (3,)"),
        (
            small_problem(lb=np.array([0.0, 1.0, 0.0]), ub=np.array([1.0, 0.0, 1.0])),
            "QP bounds are inconsistent: lb > ub at indices [1] (lb = [1.0], ub = [0.0])",
        ),
        (
            small_problem(ub=np.array([1.0, -np.inf, 1.0])),
            "QP field 'ub' has invalid (NaN or infinite) entries at [1] (only inf is allowed besides finite values)",
        ),
        (small_problem(G=np.ones((1, 3))), "QP field 'G' is given without 'h'"),
        (small_problem(P=np.array([[1.0, 0.5, 0], [0, 1, 0], [0, 0, 1]])), "QP field 'P' is not symmetric"),
    ]
    for problem, message in cases:
        with pytest.raises(SolverError) as info:
            validate_problem(problem)
        assert str(info.value).startswith(message), str(info.value)
    # infinities that mean "no bound" are fine
    validate_problem(small_problem(lb=np.full(3, -np.inf), ub=np.full(3, np.inf)))


def test_check_solution_messages():
    """check_solution rejects missing, misshaped, non-finite and infeasible answers with exact messages."""
    p = small_problem()
    check_solution(p, np.array([1 / 3, 1 / 3, 1 / 3]))
    cases = [
        (None, "the solver returned no solution"),
        (np.zeros(2), "the solution has shape (2,), expected (3,)"),
        (np.array([np.nan, 0.0, 1.0]), "the solution is not finite at indices [0]"),
        (np.zeros(3), "the solution violates the equality constraints: max |A x − b| = 1.000e+00 > tolerance 1.0e-06"),
        (
            np.array([2.0, -0.5, -0.5]),
            "the solution violates the bounds: max(lb − x, x − ub) = 1.000e+00 > tolerance 1.0e-06",
        ),
    ]
    for x, message in cases:
        with pytest.raises(SolverError) as info:
            check_solution(p, x)
        assert str(info.value) == message


def test_primal_residuals_are_the_violations_by_kind():
    """The violations by kind: max |A x − b|, max(G x − h, 0), max(lb − x, x − ub, 0), on random points."""
    rng = np.random.default_rng(60)
    for _ in range(50):
        G, A = rng.normal(size=(2, 4)), rng.normal(size=(1, 4))  # noqa: N806
        h, b, lb, ub = rng.normal(size=2), rng.normal(size=1), -rng.uniform(0, 1, 4), rng.uniform(0, 1, 4)
        lb[0] = -np.inf
        x = rng.normal(size=4)
        res = primal_residuals(qpsolvers.Problem(np.eye(4), np.zeros(4), G, h, A, b, lb, ub), x)
        assert res.equality == pytest.approx(np.abs(A @ x - b).max(), abs=1e-15)
        assert res.inequality == pytest.approx(max(0.0, (G @ x - h).max()), abs=1e-15)
        assert res.bounds == pytest.approx(max(0.0, (lb - x).max(), (x - ub).max()), abs=1e-15)
    assert primal_residuals(qpsolvers.Problem(np.eye(2), np.zeros(2)), np.ones(2)).worst == 0.0


def test_a_user_problem_with_bad_values_takes_the_fallback_with_the_field_named():
    """A builder returning NaN in q or an asymmetric P: fallback:invalid_problem, validate_problem's message."""
    robot = paper_arm()
    state = robot.kinematics(np.radians([300.0, 40.0, 60.0]))
    ref = TrajectorySample(0.0, state.x.copy(), np.array([0.1, 0.0]))
    cases = {
        "QP field 'q' has invalid (NaN or infinite) entries at [1]": lambda i: qpsolvers.Problem(
            np.eye(3), np.array([0.0, np.nan, 0.0]), None, None, i.jacobian, i.u
        ),
        "QP field 'P' is not symmetric": lambda i: qpsolvers.Problem(
            np.eye(3) + np.triu(np.ones((3, 3)), 1), np.zeros(3), None, None, i.jacobian, i.u
        ),
    }
    for message, build in cases.items():
        res = QPResolver(robot, CustomFormulation("bad", build), solver="daqp")
        step = res.resolve(state, ref, np.zeros(3))
        assert step.status == "fallback:invalid_problem"
        assert res.last_error.startswith(message), res.last_error
