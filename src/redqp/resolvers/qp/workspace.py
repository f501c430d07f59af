r"""A preallocated QP of fixed structure, refilled in place at every control step.

A :class:`QPWorkspace` holds the arrays of

.. math::
    \min_x \tfrac12 x^T P x + q^T x \quad \text{s.t.}\quad A x = b,\ G x \le h,\ lb \le x \le ub

for fixed sizes (``nx`` variables, ``n_eq`` equality rows, ``n_in`` inequality rows, a box or
not). Shapes are therefore checked once, at construction; what can change from step to step are
the values, and :meth:`QPWorkspace.validate` and :meth:`QPWorkspace.residual` check exactly
those with a few vectorised operations on the preassembled buffers. Whenever a cheap check
fails, the full :func:`~redqp.resolvers.qp.checks.validate_problem` /
:func:`~redqp.resolvers.qp.checks.check_solution` runs on :meth:`QPWorkspace.problem` for the
verdict and its message.

The arrays are the workspace's own: a :class:`qpsolvers.Problem` from :meth:`problem` holds
views of them, valid until the next step overwrites them.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import qpsolvers
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


class QPWorkspace:
    r"""The arrays of one QP structure, and cheap checks of their values.

    Layout: every constraint is a two-sided row ``lo ≤ C x ≤ hi`` of

    .. math::
        C = \begin{bmatrix} I \\ G \\ A \end{bmatrix}, \quad
        lo = \begin{bmatrix} lb \\ -\infty \\ b \end{bmatrix}, \quad
        hi = \begin{bmatrix} ub \\ h \\ b \end{bmatrix}

    (the identity block only with a box). One buffer holds ``[P | q | C]``, all of which must be
    finite, so one dot product checks it; ``lb``, ``ub``, ``h`` and ``b`` are views of ``lo``
    and ``hi``. DAQP takes ``C`` without its identity block, ``hi`` and ``lo`` as they are, and
    the feasibility check is ``max(C x − hi, lo − C x) ≤ tol``.

    Args:
        nx: Number of variables.
        n_eq: Number of equality rows (0 for none).
        n_in: Number of inequality rows (0 for none).
        box: Whether the problem has bounds ``lb ≤ x ≤ ub``.
        buffers: ``(finite, lo, hi)`` to hold the arrays instead of new ones (one row of a
            :class:`WorkspaceStack`), of sizes :meth:`sizes`; ``lo``, ``hi`` are reset.
    """

    def __init__(
        self, nx: int, n_eq: int = 0, n_in: int = 0, box: bool = False,
        buffers: tuple[FloatArray, FloatArray, FloatArray] | None = None,
    ) -> None:  # fmt: skip
        self.nx, self.n_eq, self.n_in, self.box = nx, n_eq, n_in, box
        nb = self.n_box = nx if box else 0
        rows = nb + n_in + n_eq
        p_end = nx * nx
        finite, lo, hi = buffers if buffers is not None else (np.zeros(p_end + nx + rows * nx), None, None)
        self._finite = finite
        self.P: FloatArray = self._finite[:p_end].reshape(nx, nx)
        self.q: FloatArray = self._finite[p_end : p_end + nx]
        #: All constraint rows ``[I; G; A]`` (rows, nx).
        self.C: FloatArray = self._finite[p_end + nx :].reshape(rows, nx)
        #: ``C`` without its identity block: ``[G; A]`` (what DAQP takes besides the bounds).
        self.rows: FloatArray = self.C[nb:]
        self.lo = np.empty(rows) if lo is None else lo
        self.hi = np.empty(rows) if hi is None else hi
        self.lo[:] = -np.inf
        self.hi[:] = np.inf
        eq = nb + n_in
        self.G: FloatArray | None = self.C[nb:eq] if n_in else None
        self.h: FloatArray | None = self.hi[nb:eq] if n_in else None
        self.A: FloatArray | None = self.C[eq:] if n_eq else None
        self.b: FloatArray | None = self.hi[eq:] if n_eq else None
        self._b_low = self.lo[eq:]
        self._b_high = self.hi[eq:]  # = b, typed as always present
        self.lb: FloatArray | None = self.lo[:nb] if box else None
        self.ub: FloatArray | None = self.hi[:nb] if box else None
        if box:
            self.C[:nb] = np.eye(nx)
        self.unconstrained = rows == 0
        #: Views of the first entries of ``lb`` and ``ub`` set by an assembler (the joint
        #: velocities' bounds when ``x`` has more variables than joints), else empty.
        self.head_lb: FloatArray = self.lo[:0]
        self.head_ub: FloatArray = self.hi[:0]
        #: True when ``P`` is written once and never changes (backends then skip refactoring it).
        self.constant_P = False
        #: ``(owner token, backend workspace)`` of the solver that last solved this workspace.
        self.backend: tuple[object, Any] | None = None
        self._scratch: dict[str, FloatArray] = {}
        # differences hi − lo of the box and inequality rows (equality rows: b checked by a dot)
        self._gap = np.zeros(nb + n_in)
        self._hi_checked = self.hi[: nb + n_in]
        self._lo_checked = self.lo[: nb + n_in]
        self._gap_box = self._gap[:nb]
        self._gap_rest = self._gap[nb:]
        self._r = np.zeros(rows)
        self._t = np.zeros(2 * rows)  # [C x − hi; lo − C x]
        self._t_above = self._t[:rows]
        self._t_below = self._t[rows:]

    def buffer(self, name: str, *shape: int) -> FloatArray:
        """An assembler's temporary array ``name`` of this shape, kept with the workspace it fills."""
        buf = self._scratch.get(name)
        if buf is None:
            buf = self._scratch[name] = np.zeros(shape)
        return buf

    @staticmethod
    def sizes(nx: int, n_eq: int, n_in: int, box: bool) -> tuple[int, int]:
        """``(len(finite), rows)``: the sizes of the buffers of a workspace of this structure."""
        rows = (nx if box else 0) + n_in + n_eq
        return nx * nx + nx + rows * nx, rows

    @property
    def key(self) -> tuple[int, int, int, bool]:
        """``(nx, n_eq, n_in, box)``: workspaces with equal keys are interchangeable."""
        return (self.nx, self.n_eq, self.n_in, self.box)

    @staticmethod
    def structure(problem: qpsolvers.Problem) -> tuple[int, int, int, bool]:
        """``(nx, n_eq, n_in, box)`` of a problem: the arguments of the workspace that can hold it."""
        n_eq = 0 if problem.A is None else int(problem.A.shape[0])
        n_in = 0 if problem.G is None else int(problem.G.shape[0])
        return int(np.shape(problem.q)[0]), n_eq, n_in, problem.lb is not None or problem.ub is not None

    @classmethod
    def of(cls, problem: qpsolvers.Problem) -> QPWorkspace:
        """A new workspace holding a copy of ``problem``, whose shapes must fit (``check_structure``).

        :meth:`validate` has run (it refreshes ``lo``); its verdict is not kept.
        """
        ws = cls(*cls.structure(problem))
        ws.load(problem)
        ws.validate()
        return ws

    def load(self, problem: qpsolvers.Problem) -> None:
        """Copy a problem of this workspace's :meth:`structure` into the buffers (sparse densified).

        A missing side of the box becomes infinite bounds.
        """
        P, q, G, h, A, b, lb, ub = problem.unpack_as_dense()  # noqa: N806 - the QP's names
        self.P[:] = P
        self.q[:] = q
        if self.G is not None and self.h is not None:
            self.G[:] = G
            self.h[:] = h
        if self.A is not None and self.b is not None:
            self.A[:] = A
            self.b[:] = b
        if self.lb is not None and self.ub is not None:
            self.lb[:] = -np.inf if lb is None else lb
            self.ub[:] = np.inf if ub is None else ub

    def problem(self, copy: bool = False) -> qpsolvers.Problem:
        """The current problem as a :class:`qpsolvers.Problem`: views of the buffers, or copies."""
        fields = (self.P, self.q, self.G, self.h, self.A, self.b, self.lb, self.ub)
        if copy:
            fields = tuple(None if f is None else f.copy() for f in fields)  # type: ignore[assignment]
        return qpsolvers.Problem(*fields)

    # Kept twin (2 of 3): validate and residual are WorkspaceStack.validate and .feasible for one
    # workspace, in scalar arithmetic on its buffers: on a stack of one those cost 32 + 11 µs
    # against 7 + 5 µs here, per QP step of a run. tests/test_qp_workspace.py holds each stack
    # verdict equal to its workspace's.
    def validate(self) -> str:
        """Cheap check of the values: ``""`` when valid, ``"pinned"`` or ``"invalid"`` otherwise.

        Valid: ``P``, ``q``, ``A``, ``G``, ``b`` finite (finite sums of squares), and
        ``hi − lo ≥ 0`` on the other rows, which alone rules out NaN or ``−inf`` in ``h`` and NaN
        bounds, ``lb = +inf``, ``ub = −inf`` or ``lb > ub`` (their differences are NaN or
        negative). ``"pinned"``: valid, but some ``lb_i = ub_i`` (the
        general solver path substitutes them out). ``P`` is symmetric by construction of the
        assemblers. ``"invalid"`` may be a false alarm (a sum of squares overflowing); run
        :func:`~redqp.resolvers.qp.checks.validate_problem` for the verdict and its message.
        Also refreshes ``lo``'s copy of ``b``.
        """
        f = self._finite
        if self.n_eq:
            b = self._b_high
            if not math.isfinite(f.dot(f) + b.dot(b)):
                return "invalid"
            np.copyto(self._b_low, b)
        elif not math.isfinite(f.dot(f)):
            return "invalid"
        if not self._gap.size:
            return ""
        np.subtract(self._hi_checked, self._lo_checked, out=self._gap)
        if self._gap_rest.size and not self._gap_rest.min() >= 0.0:
            return "invalid"
        if self._gap_box.size:
            low = self._gap_box.min()
            if not low > 0.0:
                return "pinned" if low == 0.0 else "invalid"
        return ""

    def residual(self, x: FloatArray) -> float:
        """The worst primal violation of ``x`` (nx,): ``max(|A x − b|, G x − h, lb − x, x − ub)``.

        NaN or ``+inf`` when ``x`` is not finite: every row of ``C`` is dense or a row of ``I`` that
        covers every variable, so a NaN entry of ``x`` makes some row NaN, and an infinite one
        makes some row ``±inf``, hence one of the two differences ``+inf`` or NaN. ``-inf``
        (feasible) for a finite ``x`` of a problem without constraints. Compare with
        ``not residual <= tol``. Call after :meth:`validate` (which refreshes ``lo``).
        """
        if not self._r.size:
            return -math.inf if math.isfinite(x.dot(x)) else math.nan
        r = np.dot(self.C, x, out=self._r)
        np.subtract(r, self.hi, out=self._t_above)
        np.subtract(self.lo, r, out=self._t_below)
        return float(self._t.max())  # NaN propagates

    def residuals(self, x: FloatArray) -> tuple[float, float, float]:
        """The violations of ``x`` by kind: ``(max |A x − b|, max(G x − h, 0), max(lb − x, x − ub, 0))``.

        0 where a kind of constraint is absent. As :meth:`residual`, after :meth:`validate`.
        """
        if not self._r.size:
            return 0.0, 0.0, 0.0
        self.residual(x)
        nb, eq = self.n_box, self.n_box + self.n_in

        def worst(start: int, stop: int) -> float:
            if start == stop:
                return 0.0
            return max(0.0, float(self._t_above[start:stop].max()), float(self._t_below[start:stop].max()))

        return worst(eq, self._r.size), worst(nb, eq), worst(0, nb)

    def __repr__(self) -> str:
        return f"QPWorkspace(nx={self.nx}, n_eq={self.n_eq}, n_in={self.n_in}, box={self.box})"


class WorkspaceStack:
    r"""``B`` workspaces of one structure whose arrays are the rows of stacked (B, …) arrays.

    Each of :attr:`workspaces` is an ordinary :class:`QPWorkspace` (what a backend solves), and
    :attr:`P` (B, nx, nx), :attr:`q` (B, nx), :attr:`C` (B, rows, nx), :attr:`A`, :attr:`b`,
    :attr:`G`, :attr:`h`, :attr:`lb`, :attr:`ub`, :attr:`lo`, :attr:`hi` are the same memory seen
    with a leading batch axis: an assembler writes the ``B`` problems of a control step with one
    vectorised call (:meth:`~.assembly.StructuredAssembler.assemble_stack`), and
    :meth:`validate` and :meth:`feasible` check them together by the tests of
    :meth:`QPWorkspace.validate` and :meth:`QPWorkspace.residual`.

    Args:
        nsim: ``B``.
        nx, n_eq, n_in, box: The structure, as :class:`QPWorkspace`.
    """

    #: :meth:`validate`'s verdicts, per workspace.
    VALID, PINNED, INVALID = 0, 1, 2

    def __init__(self, nsim: int, nx: int, n_eq: int = 0, n_in: int = 0, box: bool = False) -> None:
        self.nsim, self.nx, self.n_eq, self.n_in, self.box = nsim, nx, n_eq, n_in, box
        size, rows = QPWorkspace.sizes(nx, n_eq, n_in, box)
        nb = self.n_box = nx if box else 0
        self.finite = np.zeros((nsim, size))
        self.lo = np.empty((nsim, rows))
        self.hi = np.empty((nsim, rows))
        self.workspaces = [
            QPWorkspace(nx, n_eq, n_in, box, (self.finite[i], self.lo[i], self.hi[i])) for i in range(nsim)
        ]
        p_end, eq = nx * nx, nb + n_in
        self.P: FloatArray = self.finite[:, :p_end].reshape(nsim, nx, nx)
        self.q: FloatArray = self.finite[:, p_end : p_end + nx]
        self.C: FloatArray = self.finite[:, p_end + nx :].reshape(nsim, rows, nx)
        self.G: FloatArray | None = self.C[:, nb:eq] if n_in else None
        self.h: FloatArray | None = self.hi[:, nb:eq] if n_in else None
        self.A: FloatArray | None = self.C[:, eq:] if n_eq else None
        self.b: FloatArray | None = self.hi[:, eq:] if n_eq else None
        self.lb: FloatArray | None = self.lo[:, :nb] if box else None
        self.ub: FloatArray | None = self.hi[:, :nb] if box else None
        #: The joint velocities' part of the box (B, n), set by the assembler.
        self.head_lb: FloatArray = self.lo[:, :0]
        self.head_ub: FloatArray = self.hi[:, :0]
        self._scratch: dict[str, FloatArray] = {}

    def buffer(self, name: str, *shape: int) -> FloatArray:
        """:meth:`QPWorkspace.buffer` with the leading batch axis: (B, *shape)."""
        buf = self._scratch.get(name)
        if buf is None:
            buf = self._scratch[name] = np.zeros((self.nsim, *shape))
        return buf

    def validate(self) -> NDArray[np.int8]:
        """Per workspace, :meth:`QPWorkspace.validate`'s verdict as :attr:`VALID`, :attr:`PINNED` or :attr:`INVALID`.

        Also refreshes ``lo``'s copy of ``b``.
        """
        f = self.finite
        total = np.einsum("ij,ij->i", f, f)
        if self.b is not None:
            total += np.einsum("ij,ij->i", self.b, self.b)
            np.copyto(self.lo[:, self.n_box + self.n_in :], self.b)
        verdict = np.where(np.isfinite(total), self.VALID, self.INVALID).astype(np.int8)
        nb, checked = self.n_box, self.n_box + self.n_in
        if checked:
            gap = self.hi[:, :checked] - self.lo[:, :checked]
            if self.n_in:
                verdict[~(gap[:, nb:].min(axis=1) >= 0.0)] = self.INVALID
            if nb:
                low = gap[:, :nb].min(axis=1)
                verdict[(low == 0.0) & (verdict == self.VALID)] = self.PINNED
                verdict[~(low >= 0.0)] = self.INVALID
        return verdict

    def feasible(self, x: FloatArray, tol: FloatArray | float) -> NDArray[np.bool_]:
        """Per workspace, whether ``x`` (B, nx) passes :meth:`QPWorkspace.residual` ``≤ tol`` (NaN fails).

        Call after :meth:`validate`.
        """
        if not self.C.shape[1]:
            return np.asarray(np.isfinite(np.einsum("ij,ij->i", x, x)))
        r = np.einsum("brn,bn->br", self.C, x)
        worst = np.maximum(r - self.hi, self.lo - r).max(axis=1)
        return np.asarray(worst <= tol)

    def __repr__(self) -> str:
        return f"WorkspaceStack(nsim={self.nsim}, nx={self.nx}, n_eq={self.n_eq}, n_in={self.n_in}, box={self.box})"
