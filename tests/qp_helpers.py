"""Test limits and formulations shared by the QP tests (imported by them; not a test module)."""

from __future__ import annotations

import numpy as np
import qpsolvers

from redqp.resolvers.qp import Bounds, Limit


class FixedBox(Limit):
    """A limit returning a given box, for tests."""

    def __init__(self, lb: np.ndarray, ub: np.ndarray) -> None:
        self.lb, self.ub = np.asarray(lb, float), np.asarray(ub, float)

    def evaluate(self, robot, q, qd, dt):
        return Bounds(self.lb.copy(), self.ub.copy())


class Rows(Limit):
    """A box and one inequality row ``Σ v ≤ h``, for the in-place assembly of rows."""

    def __init__(self, n: int, h: float = 0.3) -> None:
        self.n, self.h = n, h

    def evaluate(self, robot, q, qd, dt):
        return Bounds(np.full(self.n, -1.0), np.full(self.n, 1.0), np.ones((1, self.n)), np.array([self.h]))


class AsProblems:
    """A built-in formulation seen only through its Problem builders (``build``, ``refine``, ``extract``)."""

    def __init__(self, formulation):
        self.name, self._f = f"user_{formulation.name}", formulation
        if hasattr(formulation, "refine"):
            self.refine = formulation.refine

    def build(self, inputs):
        return self._f.build(inputs)

    def extract(self, x, inputs):
        return self._f.extract(x, inputs)


def small_problem(**changes) -> qpsolvers.Problem:
    """A feasible 3-variable problem (P = I, Σx = 1, |x| ≤ 1) with the given fields changed."""
    fields = {
        "P": np.eye(3),
        "q": np.zeros(3),
        "G": None,
        "h": None,
        "A": np.ones((1, 3)),
        "b": np.ones(1),
        "lb": -np.ones(3),
        "ub": np.ones(3),
    }
    fields.update(changes)
    return qpsolvers.Problem(**fields)
