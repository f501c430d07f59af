"""Checks of a QP before and after the backend: exact messages naming the field and the defect."""

from __future__ import annotations

import numpy as np
import pytest

from qp_helpers import small_problem
from redqp.errors import SolverError
from redqp.resolvers.qp import check_solution, validate_problem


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
