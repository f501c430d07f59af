r"""How a formulation's problem reaches its :class:`~.workspace.QPWorkspace`: the one resolve path.

:class:`~redqp.resolvers.qp.QPResolver` binds its formulation once (:func:`bind`) to an
:class:`Assembler`, and at every step asks it for each stage's workspace (:meth:`Assembler.prepare`)
and for ``(v, slack)`` from a stage's solution (:meth:`Assembler.extract`). Two kinds:

- a :class:`StructuredAssembler` writes the problem straight into preallocated workspaces, one
  per stage and constraint structure, what never changes written once (the built-in
  formulations of :mod:`.formulations`, and any formulation with an ``assembler`` method,
  :class:`InPlaceFormulation`);
- a :class:`ProblemAssembler` wraps a formulation that builds a :class:`qpsolvers.Problem`
  (``build(inputs)``, :class:`~.plugins.Formulation`): its shapes are checked
  (:func:`~.checks.check_structure`) and it is copied into a workspace of its structure.

Either way the resolver then validates, solves and checks the workspace the same way.
"""

from __future__ import annotations

import sys
from abc import ABC, abstractmethod
from typing import Any, Protocol, runtime_checkable

import numpy as np
import qpsolvers
from numpy.typing import NDArray

from redqp.errors import SolverError
from redqp.numerics import all_finite
from redqp.resolvers.qp.checks import check_structure, validate_problem
from redqp.resolvers.qp.inputs import QPInputs, QPWeights
from redqp.resolvers.qp.limits import Bounds
from redqp.resolvers.qp.workspace import QPWorkspace, WorkspaceStack

FloatArray = NDArray[np.float64]


class Assembler(ABC):
    """A formulation bound to ``n`` joints, ``m`` task rows and its weights, writing workspaces.

    Args:
        n: Number of joints.
        m: Number of task rows.
        weights: The formulation weights (checked by the resolver).
    """

    #: The most stages a step can have (:meth:`prepare` may still end the step earlier).
    stages = 1

    def __init__(self, n: int, m: int, weights: QPWeights) -> None:
        self.n, self.m, self.weights = n, m, weights
        # this step's J, u, s and limits, set by start()
        self.jac, self.u, self.s = np.zeros((m, n)), np.zeros(m), np.zeros(n)
        self.bounds: Bounds | None = None

    @abstractmethod
    def limit_buffers(self) -> tuple[FloatArray, FloatArray]:
        """Two (n,) arrays the velocity box of the limits may be written into, for :meth:`start`."""

    def start(self, jac: FloatArray, u: FloatArray, s: FloatArray, bounds: Bounds | None) -> None:
        """Begin a step: ``J`` (m, n), ``u`` (m,), ``s`` (n,) and the limits, for every stage of it."""
        self.jac, self.u, self.s, self.bounds = jac, u, s, bounds

    @abstractmethod
    def prepare(self, stage: int, previous: FloatArray | None) -> QPWorkspace | None:
        """The workspace holding the problem of ``stage`` (``previous``: the last stage's solution).

        Called with ``stage = 0, 1, …`` (below :attr:`stages`) after :meth:`start`; ``None`` when
        the formulation is done.

        Raises:
            SolverError: The problem is invalid (the message names the field).
            InputError, ValueError, LinAlgError, ProblemError: Building it failed.
        """

    @abstractmethod
    def extract(self, x: FloatArray) -> tuple[FloatArray, float]:
        """``(v, slack norm)`` from the solution of the last prepared stage.

        Raises:
            SolverError: ``v`` is not a finite (n,) vector.
        """


class StructuredAssembler(Assembler):
    """Writes a formulation's stages into preallocated workspaces of fixed structure.

    Subclasses give the sizes (:meth:`size`), the constant parts (:meth:`fill_constants`) and the
    per-step values (:meth:`assemble`).
    """

    def __init__(self, n: int, m: int, weights: QPWeights) -> None:
        super().__init__(n, m, weights)
        self._workspaces: dict[tuple[int, bool, int], QPWorkspace] = {}
        #: ``(box, n_in)`` of this step's workspaces (set by :meth:`start`).
        self.structure = (False, 0)
        self._flags = np.zeros(n, dtype=bool)

    @abstractmethod
    def size(self, stage: int) -> tuple[int, int]:
        """``(nx, n_eq)`` of the problem of ``stage``."""

    def workspace(self, stage: int, box: bool, n_in: int) -> QPWorkspace:
        """A new workspace for ``stage`` with or without a box and ``n_in`` rows, constants filled."""
        nx, n_eq = self.size(stage)
        return self._filled(QPWorkspace(nx, n_eq, n_in, box), stage)

    def workspace_stack(self, stage: int, box: bool, nsim: int, n_in: int = 0) -> WorkspaceStack:
        """:meth:`workspace` for ``nsim`` problems at once, with ``n_in`` rows ``G`` each: constants filled."""
        nx, n_eq = self.size(stage)
        stack = WorkspaceStack(nsim, nx, n_eq, n_in, box)
        for ws in stack.workspaces:
            self._filled(ws, stage)
        if box:
            assert stack.lb is not None
            assert stack.ub is not None
            stack.head_lb, stack.head_ub = stack.lb[:, : self.n], stack.ub[:, : self.n]
        return stack

    def _filled(self, ws: QPWorkspace, stage: int) -> QPWorkspace:
        if ws.box:  # the joint velocities' part of the box, where limits can be written directly
            assert ws.lb is not None
            assert ws.ub is not None
            ws.head_lb, ws.head_ub = ws.lb[: self.n], ws.ub[: self.n]
        self.fill_constants(ws, stage)
        return ws

    def cached(self, stage: int, box: bool, n_in: int) -> QPWorkspace:
        """The workspace of ``stage`` and this structure, created on first use and kept."""
        ws = self._workspaces.get((stage, box, n_in))
        if ws is None:
            ws = self._workspaces[(stage, box, n_in)] = self.workspace(stage, box, n_in)
        return ws

    def limit_buffers(self) -> tuple[FloatArray, FloatArray]:
        ws = self.cached(0, True, 0)  # the limits are written straight into the box
        return ws.head_lb, ws.head_ub

    def fill_constants(self, ws: QPWorkspace, stage: int) -> None:
        """Write what never changes (called once per workspace)."""

    @abstractmethod
    def assemble(self, ws: QPWorkspace, stage: int, previous: FloatArray | None) -> None:
        """Write the problem of ``stage`` for the step begun by :meth:`start` into ``ws``.

        The single-stage formulations write element-wise over leading axes, so that the same
        code fills a :class:`~.workspace.WorkspaceStack` (:meth:`assemble_stack`).
        """

    #: Whether :meth:`assemble` and :meth:`extract` also take stacked arrays (:meth:`assemble_stack`).
    stackable = False

    def assemble_stack(
        self, stack: WorkspaceStack, jac: FloatArray, u: FloatArray, s: FloatArray, bounds: Bounds | None
    ) -> None:
        """Write the single-stage problems of ``B`` steps into ``stack``: ``J`` (B, m, n), ``u`` (B, m), ``s`` (B, n).

        ``bounds`` holds (B, n) boxes (:meth:`~.limit_set.LimitSet.evaluate_stack`), ideally
        written straight into ``stack.head_lb`` and ``stack.head_ub``, and, when ``stack`` has
        rows, ``G`` (B, n_in, n) and ``h`` (B, n_in). Row ``i`` of ``stack``
        then holds what :meth:`start` and :meth:`prepare` with row ``i``'s inputs write.

        Raises:
            SolverError: The formulation is not :attr:`stackable`.
        """
        if not self.stackable:
            raise SolverError(f"{type(self).__name__} cannot assemble stacked problems")
        self.jac, self.u, self.s, self.bounds = jac, u, s, bounds
        self.assemble(stack, 0, None)  # type: ignore[arg-type]  # the same arrays with a batch axis

    def start(self, jac: FloatArray, u: FloatArray, s: FloatArray, bounds: Bounds | None) -> None:
        self.jac, self.u, self.s, self.bounds = jac, u, s, bounds
        # (box, n_in) of the workspaces: a finite box bound at all, and the limits' rows
        if bounds is None:
            self.structure = (False, 0)
        else:
            self.structure = (bounds.box_in(self._flags), 0 if bounds.G is None else int(bounds.G.shape[0]))

    def prepare(self, stage: int, previous: FloatArray | None) -> QPWorkspace | None:
        if stage >= self.stages:
            return None
        box, n_in = self.structure
        ws = self._workspaces.get((stage, box, n_in)) or self.cached(stage, box, n_in)
        self.assemble(ws, stage, previous)
        return ws

    def extract(self, x: FloatArray) -> tuple[FloatArray, float]:
        """``(v, slack norm)``: ``x[:n]`` (per row of a stack) and no slack (:func:`~.formulations.velocity_only`)."""
        return x[..., : self.n], 0.0

    def _box_and_rows(self, ws: QPWorkspace) -> None:
        """Copy the velocity limits into the first ``n`` variables' box and the rows ``G, h``."""
        bounds = self.bounds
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
            ws.G[..., : self.n] = bounds.G  # (the columns of v, in a stack's rows too)
            ws.h[...] = bounds.h


def problem_of(
    assembler: StructuredAssembler, inputs: QPInputs, stage: int = 0, previous: FloatArray | None = None
) -> qpsolvers.Problem:
    """The :class:`qpsolvers.Problem` of ``stage`` assembled into a new workspace (its own arrays)."""
    assembler.start(inputs.jacobian, inputs.u, inputs.secondary, inputs.bounds)
    ws = assembler.workspace(stage, *assembler.structure)
    assembler.assemble(ws, stage, previous)
    return ws.problem()


@runtime_checkable
class InPlaceFormulation(Protocol):
    """A formulation that writes its problem into workspaces itself (no :class:`qpsolvers.Problem`)."""

    name: str

    def assembler(self, n: int, m: int, weights: QPWeights) -> StructuredAssembler:
        """The assembler of this formulation for ``n`` joints and ``m`` task rows."""
        ...


class ProblemAssembler(Assembler):
    """A formulation given as ``build(inputs) -> Problem`` (and ``refine`` for later stages).

    Each stage's problem has its shapes checked (:func:`~.checks.check_structure`) and is copied
    into a workspace of its structure (sparse matrices densified; an asymmetric ``P`` goes through
    :func:`~.checks.validate_problem`; the other values are checked like any workspace's), kept
    per stage and structure so that persistent backends and warm starts work as for the built-in
    formulations. A solver then receives the workspace's problem: dense arrays, and a box
    ``(lb, ub)`` with infinite entries when the builder gave only one side.

    Args:
        formulation: The formulation (:class:`~.formulations.Formulation`, possibly staged).
        n, m, weights: As :class:`Assembler`.
    """

    def __init__(self, formulation: Any, n: int, m: int, weights: QPWeights) -> None:
        super().__init__(n, m, weights)
        self.formulation = formulation
        self._refine = getattr(formulation, "refine", None)
        self.stages = 1 if self._refine is None else sys.maxsize  # a staged one ends with refine → None
        self._workspaces: dict[tuple[int, tuple[int, int, int, bool]], QPWorkspace] = {}
        self._lb, self._ub = np.empty(n), np.empty(n)
        self._inputs: QPInputs | None = None

    def limit_buffers(self) -> tuple[FloatArray, FloatArray]:
        return self._lb, self._ub

    def start(self, jac: FloatArray, u: FloatArray, s: FloatArray, bounds: Bounds | None) -> None:
        self._inputs = QPInputs(jac, u, s, bounds, self.weights)

    def prepare(self, stage: int, previous: FloatArray | None) -> QPWorkspace | None:
        if stage == 0:
            problem = self.formulation.build(self._inputs)
        else:
            assert self._refine is not None
            problem = self._refine(self._inputs, previous, stage - 1)
            if problem is None:
                return None
        check_structure(problem)
        key = (stage, QPWorkspace.structure(problem))
        ws = self._workspaces.get(key)
        if ws is None:
            ws = self._workspaces[key] = QPWorkspace(*key[1])
        ws.load(problem)
        if not np.array_equal(ws.P, ws.P.T):  # the values are checked with the workspace; symmetry here
            validate_problem(problem)
        return ws

    def extract(self, x: FloatArray) -> tuple[FloatArray, float]:
        v, slack = self.formulation.extract(x, self._inputs)
        v = np.asarray(v, dtype=float)
        if v.shape != (self.n,) or not all_finite(v):
            raise SolverError(
                f"the formulation extracted a non-finite velocity or one of shape {v.shape} != ({self.n},)"
            )
        return v, slack


def assembler_for(formulation: Any, n: int, m: int, weights: QPWeights) -> StructuredAssembler | None:
    """The in-place assembler of a formulation that has one (:class:`InPlaceFormulation`), else ``None``."""
    if isinstance(formulation, InPlaceFormulation):
        return formulation.assembler(n, m, weights)
    return None


def bind(formulation: Any, n: int, m: int, weights: QPWeights) -> Assembler:
    """The :class:`Assembler` of any formulation: its own in-place one, or a :class:`ProblemAssembler`."""
    return assembler_for(formulation, n, m, weights) or ProblemAssembler(formulation, n, m, weights)
