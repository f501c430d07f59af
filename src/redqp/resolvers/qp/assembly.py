r"""In-place assembly of the built-in formulations into a :class:`~.workspace.QPWorkspace`.

The pure builders of :mod:`.formulations` allocate a new :class:`qpsolvers.Problem` per step;
the assemblers here write the same matrices into preallocated buffers: what does not change
between steps (``P = W`` of ``qp``, the identity block and slack weight of ``qp_slack``, the
infinite bounds of the slack variables) is written once, when the workspace is created, and the
weight matrices are checked once, at construction. ``tests/test_bench.py`` checks that each
assembler produces exactly the arrays of its pure builder.

:func:`assembler_for` returns the assembler of a built-in formulation and ``None`` for any
other (user formulations keep the general path: build, validate, solve, check).
"""

# ruff: noqa: N806  (P, W, G, A: the QP's conventional matrix names)

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np
from numpy.typing import NDArray

from redqp.resolvers.qp.formulations import (
    CustomFormulation,
    Formulation,
    HierarchyFormulation,
    QPWeights,
    qp,
    qp_slack,
    qp_soft,
    velocity_and_slack,
    velocity_only,
    weight_matrix,
)
from redqp.resolvers.qp.limits import Bounds
from redqp.resolvers.qp.workspace import QPWorkspace

FloatArray = NDArray[np.float64]


def _diagonal(weight: FloatArray) -> FloatArray | None:
    """The diagonal of ``weight`` when it is a diagonal matrix, else ``None``."""
    d = np.diag(weight).copy()
    return d if np.array_equal(weight, np.diag(d)) else None


class Assembler(ABC):
    """Writes one built-in formulation's stages into workspaces.

    Args:
        n: Number of joints.
        m: Number of task rows.
        weights: The formulation weights (checked by the resolver).
    """

    #: Number of stages (problems solved per step).
    stages = 1
    #: Whether the formulation's variable is ``(v, w)`` with a slack ``w`` whose norm is reported.
    has_slack = False

    def __init__(self, n: int, m: int, weights: QPWeights) -> None:
        self.n, self.m, self.weights = n, m, weights

    @abstractmethod
    def size(self, stage: int) -> tuple[int, int]:
        """``(nx, n_eq)`` of the problem of ``stage``."""

    def workspace(self, stage: int, box: bool, n_in: int) -> QPWorkspace:
        """A new workspace for ``stage`` with or without a box and ``n_in`` rows, constants filled."""
        nx, n_eq = self.size(stage)
        ws = QPWorkspace(nx, n_eq, n_in, box)
        if box:  # the joint velocities' part of the box, where limits can be written directly
            assert ws.lb is not None
            assert ws.ub is not None
            ws.head_lb, ws.head_ub = ws.lb[: self.n], ws.ub[: self.n]
        self.fill_constants(ws, stage)
        return ws

    def fill_constants(self, ws: QPWorkspace, stage: int) -> None:  # noqa: B027 - optional hook
        """Write what never changes (called once per workspace)."""

    @abstractmethod
    def assemble(
        self,
        ws: QPWorkspace,
        stage: int,
        jac: FloatArray,
        u: FloatArray,
        s: FloatArray,
        bounds: Bounds | None,
        previous: FloatArray | None,
    ) -> None:
        """Write the problem of ``stage`` for this step (``previous``: the last stage's solution)."""

    def extract(self, x: FloatArray) -> tuple[FloatArray, float]:
        """``(v, slack norm)`` from a solution: as :func:`~.formulations.velocity_only`."""
        return x[: self.n], 0.0

    def _box_and_rows(self, ws: QPWorkspace, bounds: Bounds | None) -> None:
        """Copy the velocity limits into the first ``n`` variables' box and the rows ``G, h``."""
        if ws.box:
            assert bounds is not None
            if bounds.lb is not ws.head_lb:  # not already written in place by the limits
                ws.head_lb[:] = bounds.lb
                ws.head_ub[:] = bounds.ub
        if ws.n_in:
            assert bounds is not None
            assert bounds.G is not None
            assert ws.G is not None
            assert ws.h is not None
            ws.G[:, : self.n] = bounds.G
            ws.h[:] = bounds.h


class _StrictTask(Assembler):
    """``P = W``, ``q = −W s``, ``A = J``, ``b = u`` (``qp``, and level 2 of the hierarchy)."""

    def __init__(self, n: int, m: int, weights: QPWeights) -> None:
        super().__init__(n, m, weights)
        self.W = weight_matrix(weights.joint, n, "QP weight 'joint' (W)")
        self._minus_w = None if (d := _diagonal(self.W)) is None else -d

    def size(self, stage: int) -> tuple[int, int]:
        return self.n, self.m

    def fill_constants(self, ws: QPWorkspace, stage: int) -> None:
        ws.P[:] = self.W
        ws.constant_P = True

    def _strict(self, ws: QPWorkspace, jac: FloatArray, s: FloatArray, b: FloatArray, bounds: Bounds | None) -> None:
        assert ws.A is not None
        assert ws.b is not None
        if self._minus_w is not None:
            np.multiply(self._minus_w, s, out=ws.q)
        else:
            np.matmul(self.W, s, out=ws.q)
            np.negative(ws.q, out=ws.q)
        ws.A[:] = jac
        ws.b[:] = b
        self._box_and_rows(ws, bounds)

    def assemble(
        self,
        ws: QPWorkspace,
        stage: int,
        jac: FloatArray,
        u: FloatArray,
        s: FloatArray,
        bounds: Bounds | None,
        previous: FloatArray | None,
    ) -> None:
        self._strict(ws, jac, s, u, bounds)


class StrictAssembler(_StrictTask):
    """In-place :func:`~.formulations.qp`."""


class SoftAssembler(Assembler):
    """In-place :func:`~.formulations.qp_soft`: ``P = Jᵀ W_t J + W_r (+ μ I)``, symmetrised."""

    def __init__(self, n: int, m: int, weights: QPWeights) -> None:
        super().__init__(n, m, weights)
        self.Wt = weight_matrix(weights.task, m, "QP weight 'task' (Wt)")
        self.Wr = weight_matrix(weights.regularization, n, "QP weight 'regularization' (Wr)")
        self.damping = float(weights.damping)
        self._mu_eye = self.damping * np.eye(n) if self.damping > 0.0 else None
        self._jt_wt = np.zeros((n, m))
        self._sym = np.zeros((n, n))
        self._wr_s = np.zeros(n)

    def size(self, stage: int) -> tuple[int, int]:
        return self.n, 0

    def assemble(
        self,
        ws: QPWorkspace,
        stage: int,
        jac: FloatArray,
        u: FloatArray,
        s: FloatArray,
        bounds: Bounds | None,
        previous: FloatArray | None,
    ) -> None:
        jt_wt = np.matmul(jac.T, self.Wt, out=self._jt_wt)
        P = np.matmul(jt_wt, jac, out=self._sym)
        P += self.Wr
        if self._mu_eye is not None:
            P += self._mu_eye
        np.add(P, P.T, out=ws.P)
        ws.P *= 0.5
        np.matmul(jt_wt, u, out=ws.q)
        np.negative(ws.q, out=ws.q)
        ws.q -= np.matmul(self.Wr, s, out=self._wr_s)
        self._box_and_rows(ws, bounds)


class SlackAssembler(_StrictTask):
    """In-place :func:`~.formulations.qp_slack`: ``x = (v, w)``, ``A = [J I]``, ``P = diag(W, ρ I)``."""

    has_slack = True

    def size(self, stage: int) -> tuple[int, int]:
        return self.n + self.m, self.m

    def fill_constants(self, ws: QPWorkspace, stage: int) -> None:
        n, m = self.n, self.m
        ws.P[:] = 0.0
        ws.P[:n, :n] = self.W
        ws.P[n:, n:] = self.weights.slack * np.eye(m)
        ws.constant_P = True
        assert ws.A is not None
        ws.A[:, n:] = np.eye(m)
        if ws.box:
            assert ws.lb is not None
            assert ws.ub is not None
            ws.lb[n:] = -np.inf
            ws.ub[n:] = np.inf
        if ws.n_in:
            assert ws.G is not None
            ws.G[:, n:] = 0.0

    def assemble(
        self,
        ws: QPWorkspace,
        stage: int,
        jac: FloatArray,
        u: FloatArray,
        s: FloatArray,
        bounds: Bounds | None,
        previous: FloatArray | None,
    ) -> None:
        n = self.n
        assert ws.A is not None
        assert ws.b is not None
        q = ws.q[:n]
        if self._minus_w is not None:
            np.multiply(self._minus_w, s, out=q)
        else:
            np.matmul(self.W, s, out=q)
            np.negative(q, out=q)
        ws.q[n:] = 0.0
        ws.A[:, :n] = jac
        ws.b[:] = u
        self._box_and_rows(ws, bounds)

    def extract(self, x: FloatArray) -> tuple[FloatArray, float]:
        return x[: self.n], float(np.linalg.norm(x[self.n :]))


class HierarchyAssembler(_StrictTask):
    """In-place :func:`~.formulations.qp_hierarchy_level1` (stage 0) and ``level2`` (stage 1)."""

    stages = 2

    def __init__(self, n: int, m: int, weights: QPWeights) -> None:
        super().__init__(n, m, weights)
        self.eps = float(weights.level1_regularization)
        self._eps_eye = self.eps * np.eye(n)
        self._jtj = np.zeros((n, n))
        self._eps_s = np.zeros(n)
        self._target = np.zeros(m)
        self._v_hat = np.zeros(n)

    def size(self, stage: int) -> tuple[int, int]:
        return (self.n, 0) if stage == 0 else (self.n, self.m)

    def fill_constants(self, ws: QPWorkspace, stage: int) -> None:
        if stage == 1:
            super().fill_constants(ws, stage)

    def assemble(
        self,
        ws: QPWorkspace,
        stage: int,
        jac: FloatArray,
        u: FloatArray,
        s: FloatArray,
        bounds: Bounds | None,
        previous: FloatArray | None,
    ) -> None:
        if stage == 1:
            assert previous is not None
            self._strict(ws, jac, s, self.target(jac, u, bounds, previous), bounds)
            return
        jtj = np.matmul(jac.T, jac, out=self._jtj)
        jtj += self._eps_eye
        np.add(jtj, jtj.T, out=ws.P)  # JᵀJ is symmetric up to round-off: make it exactly so
        ws.P *= 0.5
        np.matmul(jac.T, u, out=ws.q)
        np.negative(ws.q, out=ws.q)
        ws.q -= np.multiply(self.eps, s, out=self._eps_s)
        self._box_and_rows(ws, bounds)

    def target(self, jac: FloatArray, u: FloatArray, bounds: Bounds | None, v1: FloatArray) -> FloatArray:
        """:func:`~.formulations.hierarchy_target` without allocating (``bounds=None``: unbounded)."""
        v_hat = v1 if bounds is None else np.clip(v1, bounds.lb, bounds.ub, out=self._v_hat)
        achieved = np.matmul(jac, v_hat, out=self._target)
        if np.max(np.abs(achieved - u), initial=0.0) <= self.weights.level1_snap:
            return u
        return achieved


def assembler_for(formulation: Formulation, n: int, m: int, weights: QPWeights) -> Assembler | None:
    """The in-place assembler of a built-in formulation, ``None`` for any other.

    Recognised: a :class:`~.formulations.CustomFormulation` wrapping the very builder
    :func:`~.formulations.qp`, :func:`~.formulations.qp_soft` or :func:`~.formulations.qp_slack`
    with its default extraction, and a :class:`~.formulations.HierarchyFormulation` (exact type).
    """
    if type(formulation) is HierarchyFormulation:
        return HierarchyAssembler(n, m, weights)
    if type(formulation) is not CustomFormulation:
        return None
    build, extract = formulation._build, formulation._extract
    if build is qp and extract is velocity_only:
        return StrictAssembler(n, m, weights)
    if build is qp_soft and extract is velocity_only:
        return SoftAssembler(n, m, weights)
    if build is qp_slack and extract is velocity_and_slack:
        return SlackAssembler(n, m, weights)
    return None
