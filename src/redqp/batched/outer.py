"""Outer loops over a batch: eq. (10) and its damped variant vectorised, any other resolver per simulation.

Each simulation keeps the resolver its run built (:data:`redqp.resolvers.methods.METHODS`), so gains,
``α``, costs, limits and solver settings are the run's own; a batched outer loop reads them once
and computes ``v_d`` for all simulations together where the law is closed-form, or calls each
simulation's resolver on its own preallocated workspace otherwise (the QP methods).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from redqp.batched.costs import BatchCosts
from redqp.errors import RedqpError
from redqp.resolvers.base import Resolver
from redqp.resolvers.pseudoinverse import (
    DampedPseudoinverseResolver,
    PseudoinverseResolver,
    adaptive_damping,
    damped_pseudoinverse,
    gradient_projection,
    task_velocity,
)
from redqp.robots.model import KinematicState
from redqp.trajectories.base import TrajectorySample

FloatArray = NDArray[np.float64]


class BatchStep(NamedTuple):
    """What one batched outer-loop step returns, per simulation.

    Attributes:
        v: ``v_d`` (B, n) [rad/s].
        failed: The outer loop fell back (B,).
        solve_time: Compute time per simulation (B,) [s] (a vectorised step's time shared equally).
        slack: Task slack norm (B,).
        errors: Per simulation, the error that left it without a command, or ``None``.
    """

    v: FloatArray
    failed: NDArray[np.bool_]
    solve_time: FloatArray
    slack: FloatArray
    errors: list[Exception | None]


class BatchTaskLaw:
    r"""The runs' own task law over a batch: ``u = ẋ_d + K x̃`` (B, m) [m/s] and ``s = α ∇H(q)`` (B, n) [rad/s].

    ``K`` (B, m), ``α`` (B,) and the costs are each run's (the gradients of equal costs in one
    call, :class:`~redqp.batched.costs.BatchCosts`): ``u`` is
    :func:`~redqp.resolvers.pseudoinverse.task_velocity` over the batch, ``s`` what
    :meth:`~redqp.resolvers.base.Resolver.secondary_velocity` is for one run.

    Args:
        resolvers: One per simulation.
    """

    def __init__(self, resolvers: Sequence[Resolver]) -> None:
        self.task = resolvers[0].robot.task
        self.costs = BatchCosts([r.cost for r in resolvers], [r.robot for r in resolvers])
        self.gain = np.stack([r.gain for r in resolvers])
        self.alpha = np.array([r.alpha for r in resolvers])
        #: Whether any run has a secondary objective (else ``s = 0`` for all).
        self.secondary = bool(self.costs.groups) and bool(np.any(self.alpha != 0.0))

    def command(self, x_d: FloatArray, xd_dot: FloatArray, x: FloatArray) -> FloatArray:
        """``u = ẋ_d + K (x_d ⊖ x)`` (B, m)."""
        return task_velocity(self.task, self.gain, x_d, xd_dot, x)

    def secondary_velocity(self, q: FloatArray) -> FloatArray | None:
        """``s = α ∇H(q)`` (B, n), or ``None`` when it is zero for every run."""
        return self.alpha[:, None] * self.costs.gradients(q) if self.secondary else None


class BatchOuterLoop:
    """Calls each simulation's own resolver: the reference for every vectorised outer loop.

    Args:
        resolvers: One per simulation.
    """

    def __init__(self, resolvers: Sequence[Resolver]) -> None:
        self.resolvers = list(resolvers)
        self.nsim = len(self.resolvers)
        self.n = self.resolvers[0].robot.n

    def reset(self) -> None:
        """Reset every simulation's resolver."""
        for resolver in self.resolvers:
            resolver.reset()

    def resolve(
        self, t: float, q: FloatArray, x: FloatArray, jac: FloatArray, x_d: FloatArray, xd_dot: FloatArray,
        qd: FloatArray, active: NDArray[np.int_],
    ) -> BatchStep:  # fmt: skip
        """``v_d`` of the simulations in ``active`` from their measured state and the reference at time ``t`` [s]."""
        v = np.zeros((self.nsim, self.n))
        failed = np.zeros(self.nsim, dtype=bool)
        solve_time, slack = np.zeros(self.nsim), np.zeros(self.nsim)
        errors: list[Exception | None] = [None] * self.nsim
        for i in active.tolist():
            try:
                step = self.resolvers[i].resolve(
                    KinematicState(q[i], x[i], jac[i]), TrajectorySample(t, x_d[i], xd_dot[i]), qd[i]
                )
            except (RedqpError, np.linalg.LinAlgError) as exc:
                errors[i] = exc
                continue
            v[i], failed[i], solve_time[i], slack[i] = step.v, step.failed, step.solve_time, step.slack
        return BatchStep(v, failed, solve_time, slack, errors)


class BatchPseudoinverse(BatchOuterLoop):
    r"""Eq. (10) for every simulation at once (its damped variant when the resolvers are damped).

    .. math::
        v_d = J^\#(\dot x_d + K \tilde x) + \alpha (I - J^\# J) \nabla H, \qquad
        J^\# = J^T (J J^T + \lambda^2 I)^{-1}

    with ``λ² = 0`` for :class:`~redqp.resolvers.pseudoinverse.PseudoinverseResolver` and the
    adaptive damping of :class:`~redqp.resolvers.pseudoinverse.DampedPseudoinverseResolver`
    (``σ_min`` from a batched SVD): the functions each run's resolver calls
    (:func:`~redqp.resolvers.pseudoinverse.adaptive_damping`,
    :func:`~redqp.resolvers.pseudoinverse.damped_pseudoinverse`,
    :func:`~redqp.resolvers.pseudoinverse.gradient_projection`), over the batch axis. ``K`` (B, m),
    ``α`` (B,) and the costs are the runs' own (the gradients of equal costs in one call,
    :class:`~redqp.batched.costs.BatchCosts`). When a Gram
    matrix is singular the step is taken per simulation instead, so that the singular one alone
    gets the per-run engine's error.
    """

    def __init__(self, resolvers: Sequence[PseudoinverseResolver]) -> None:
        super().__init__(resolvers)
        self.robot = resolvers[0].robot
        self.law = BatchTaskLaw(resolvers)
        damped = [r for r in resolvers if isinstance(r, DampedPseudoinverseResolver)]
        self.damped = len(damped) == len(resolvers)
        if self.damped:
            self.epsilon = np.array([r.epsilon for r in damped])
            self.max_damping = np.array([r.max_damping for r in damped])

    def resolve(
        self, t: float, q: FloatArray, x: FloatArray, jac: FloatArray, x_d: FloatArray, xd_dot: FloatArray,
        qd: FloatArray, active: NDArray[np.int_],
    ) -> BatchStep:  # fmt: skip
        t0 = time.perf_counter()
        lam2 = (
            adaptive_damping(np.linalg.svd(jac, compute_uv=False)[:, -1], self.epsilon, self.max_damping)
            if self.damped
            else 0.0
        )
        try:
            j_pinv = damped_pseudoinverse(jac, lam2)
        except np.linalg.LinAlgError:
            return super().resolve(t, q, x, jac, x_d, xd_dot, qd, active)
        v = gradient_projection(j_pinv, jac, self.law.command(x_d, xd_dot, x), self.law.secondary_velocity(q))
        share = (time.perf_counter() - t0) / max(1, len(active))
        zeros = np.zeros(self.nsim)
        return BatchStep(v, np.zeros(self.nsim, dtype=bool), np.full(self.nsim, share), zeros, [None] * self.nsim)
