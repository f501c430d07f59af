r"""The plug-in interface of the QP outer loop: what a user's formulation provides.

A :class:`Formulation` builds the problem of one step from :class:`~.inputs.QPInputs` as a
:class:`qpsolvers.Problem` and reads ``v`` and the slack norm back from its solution ``x``; a
:class:`StagedFormulation` also builds follow-up problems from a stage's solution (strict
hierarchies). :class:`~redqp.resolvers.qp.QPResolver` copies each such problem into a workspace
(:class:`~.assembly.ProblemAssembler`) and resolves it like the built-in formulations; one that
writes its workspaces itself implements :class:`~.assembly.InPlaceFormulation` instead.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, runtime_checkable

import numpy as np
import qpsolvers

from redqp.errors import InputError
from redqp.resolvers.qp.inputs import FloatArray, QPInputs


@runtime_checkable
class Formulation(Protocol):
    """A QP formulation: builds the problem and reads the velocity back from its solution.

    Attributes:
        name: Method name used in results (``QPResolver.method``).
    """

    name: str

    def build(self, inputs: QPInputs) -> qpsolvers.Problem:
        """The problem for this step."""
        ...

    def extract(self, x: FloatArray, inputs: QPInputs) -> tuple[FloatArray, float]:
        """``(v, slack norm)`` from the solution ``x`` of the problem built by :meth:`build`."""
        ...


@runtime_checkable
class StagedFormulation(Formulation, Protocol):
    """A formulation solved as a sequence of problems (e.g. a strict hierarchy)."""

    def refine(self, inputs: QPInputs, x: FloatArray, stage: int) -> qpsolvers.Problem | None:
        """The next problem from stage ``stage``'s solution ``x`` (0 = :meth:`build`), or ``None``.

        :meth:`extract` reads every stage's solution.
        """
        ...


def velocity_only(x: FloatArray, inputs: QPInputs) -> tuple[FloatArray, float]:
    """Extraction for problems in ``v`` alone (possibly followed by extra variables): no slack."""
    return np.asarray(x[: inputs.n], dtype=float), 0.0


def velocity_and_slack(x: FloatArray, inputs: QPInputs) -> tuple[FloatArray, float]:
    """Extraction for ``x = (v, w)``: ``v`` and ``‖w‖₂``."""
    return np.asarray(x[: inputs.n], dtype=float), float(np.linalg.norm(x[inputs.n :]))


class CustomFormulation:
    """A formulation from plain functions, for user-defined QPs.

    Args:
        name: Method name (must not be empty).
        build: ``build(inputs) -> qpsolvers.Problem``.
        extract: ``extract(x, inputs) -> (v, slack)``; default :func:`velocity_only`.
    """

    def __init__(
        self,
        name: str,
        build: Callable[[QPInputs], qpsolvers.Problem],
        extract: Callable[[FloatArray, QPInputs], tuple[FloatArray, float]] = velocity_only,
    ) -> None:
        if not isinstance(name, str) or not name:
            raise InputError(f"a formulation needs a non-empty name, got {name!r}")
        if not callable(build) or not callable(extract):
            raise InputError("build and extract must be callables")
        self.name = name
        self._build = build
        self._extract = extract

    def build(self, inputs: QPInputs) -> qpsolvers.Problem:
        return self._build(inputs)

    def extract(self, x: FloatArray, inputs: QPInputs) -> tuple[FloatArray, float]:
        return self._extract(x, inputs)

    def __repr__(self) -> str:
        return f"CustomFormulation(name={self.name!r})"
