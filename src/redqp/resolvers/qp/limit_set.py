r"""An ordered set of joint limits, intersected into one :class:`~.limits.Bounds` per control step.

.. math::
    lb = \max_k lb_k, \qquad ub = \min_k ub_k, \qquad G = [G_1; G_2; \dots],\ h = [h_1; h_2; \dots]

Conflict rule (documented, deterministic): limits are intersected in the order given, and the
earlier ones have priority. When limit ``k``'s interval for joint ``i`` does not meet the interval
accumulated so far, joint ``i`` is pinned (``lb_i = ub_i``) to the point of the accumulated
interval nearest to limit ``k``'s: the earlier limits hold exactly and the later one is met as
closely as they allow. A limit whose own interval is empty for a joint (``lb_i > ub_i``, e.g. a
:class:`~.limits.VelocityDamper` on a joint range narrower than twice its safety distance) contributes the
midpoint ``(lb_i + ub_i)/2`` there. Hence a :class:`LimitSet` never emits ``lb > ub``; list the
limits that must never be violated first (e.g. ``[AccelerationLimit, PositionLimit]`` keeps the
acceleration bound and returns from beyond a position limit as fast as it allows;
``[PositionLimit, AccelerationLimit]`` returns in one horizon whatever the acceleration).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator

import numpy as np
from numpy.typing import ArrayLike

from redqp.errors import InputError
from redqp.identity import Identified
from redqp.resolvers.qp.limits import Bounds, FloatArray, Limit, positive_scalar
from redqp.robots.model import RobotModel


def _checked_state(n: int, q: ArrayLike, qd: ArrayLike, dt: float) -> tuple[FloatArray, FloatArray, float]:
    """``q``, ``q̇`` as float arrays of shape (n,) and a positive finite ``dt``, or InputError.

    The common case (float64 arrays, a float period) costs three type tests.
    """
    if type(q) is not np.ndarray or q.dtype != np.float64:
        q = np.asarray(q, dtype=float)
    if type(qd) is not np.ndarray or qd.dtype != np.float64:
        qd = np.asarray(qd, dtype=float)
    if q.shape != (n,) or qd.shape != (n,):
        raise InputError(f"q and qd must have shape ({n},), got {q.shape} and {qd.shape}")
    if not (type(dt) is float and 0.0 < dt < math.inf):
        dt = positive_scalar(dt, "control period dt")
    return q, qd, dt


class LimitSet(Identified):
    """An ordered collection of limits, intersected into one :class:`Bounds` (module docstring).

    Args:
        limits: The limits, highest priority first; empty for no constraint.
    """

    #: Equal sets: equal limits (each by its own identity) in the same order.
    identity_fields = ("limits",)

    def __init__(self, limits: Iterable[Limit] = ()) -> None:
        self.limits: tuple[Limit, ...] = tuple(limits)
        #: The rows ``(G, h)`` of each limit that had some, in order, at the last :meth:`evaluate_into`.
        self.rows: list[tuple[FloatArray, FloatArray]] = []
        for limit in self.limits:
            if not isinstance(limit, Limit):
                raise InputError(f"LimitSet entries must be Limit instances, got {type(limit).__name__}")

    def __iter__(self) -> Iterator[Limit]:
        return iter(self.limits)

    def __len__(self) -> int:
        return len(self.limits)

    def evaluate(self, robot: RobotModel, q: FloatArray, qd: FloatArray, dt: float) -> Bounds:
        """Intersect every limit at ``(q, q̇)`` for control period ``dt`` [s] (:meth:`evaluate_into`).

        Non-finite ``q`` or ``q̇`` propagate as NaN bounds (which the solver layer rejects); wrong
        shapes and a non-positive ``dt`` raise :class:`InputError`.
        """
        lb, ub = np.empty(robot.n), np.empty(robot.n)
        if self.evaluate_into(robot, q, qd, dt, lb, ub):
            return Bounds(lb, ub)
        rows = self.rows
        return Bounds(lb, ub, np.vstack([g for g, _ in rows]), np.concatenate([h for _, h in rows]))

    def evaluate_into(
        self, robot: RobotModel, q: FloatArray, qd: FloatArray, dt: float, lb: FloatArray, ub: FloatArray
    ) -> bool:
        """The intersection's box written into ``lb``, ``ub`` (n,), without allocating in the usual case.

        Returns ``True`` when no limit has rows ``G v ≤ h``; otherwise they are in :attr:`rows`.

        Raises:
            InputError: Wrong shapes of ``q``, ``q̇`` or of a limit's bounds or rows, or a
                non-positive ``dt``.
        """
        q, qd, dt = _checked_state(robot.n, q, qd, dt)
        self.rows.clear()
        return self._intersect(lambda limit, lo, hi: limit.box_into(robot, q, qd, dt, lo, hi), lb, ub)

    @property
    def stackable(self) -> bool:
        """Whether every limit is :attr:`Limit.stackable` or :attr:`Limit.rows_only` (:meth:`evaluate_stack` runs)."""
        return all(limit.stackable or limit.rows_only for limit in self.limits)

    @property
    def has_box(self) -> bool:
        """Whether some limit can bound ``v`` by its box (one not :attr:`Limit.rows_only`)."""
        return any(not limit.rows_only for limit in self.limits)

    def evaluate_stack(
        self, lower: FloatArray, upper: FloatArray, q: FloatArray, qd: FloatArray, dt: float, lb: FloatArray,
        ub: FloatArray,
    ) -> None:  # fmt: skip
        """:meth:`evaluate_into` for ``B`` states at once: rows of (B, n) arrays, each with its own ranges.

        ``lower``, ``upper`` [rad], ``q`` [rad] and ``q̇`` [rad/s] are (B, n); the intersection of
        every row is written into ``lb``, ``ub`` (B, n) by the arithmetic of :meth:`evaluate_into`
        (row ``i`` equals what a robot with ranges ``lower[i]``, ``upper[i]`` gives at ``q[i]``).
        The :attr:`~.limits.Limit.rows_only` limits are left out: their box ``(−∞, +∞)`` changes
        no intersection (``max(lb, −∞) = lb``), and their rows are the stacked QP's to evaluate
        (:class:`~redqp.batched.collision.BatchCollisionRows`); ``q`` must be finite (a run's
        collision limit makes the box of a non-finite ``q`` NaN).

        Raises:
            InputError: A limit is not stackable, or the shapes differ.
        """
        if not (lower.shape == upper.shape == q.shape == qd.shape == lb.shape == ub.shape and lb.ndim == 2):
            shapes = [a.shape for a in (lower, upper, q, qd, lb, ub)]
            raise InputError(f"stacked limits need (B, n) arrays of one shape, got {shapes}")
        boxes = tuple(limit for limit in self.limits if not limit.rows_only)
        self._intersect(lambda limit, lo, hi: limit.box_stack(lower, upper, q, qd, dt, lo, hi), lb, ub, boxes)

    def _intersect(
        self, box: Callable[[Limit, FloatArray, FloatArray], tuple[FloatArray, FloatArray] | None], lb: FloatArray,
        ub: FloatArray, limits: tuple[Limit, ...] | None = None,
    ) -> bool:  # fmt: skip
        """Intersect the boxes of ``limits`` (default all; ``box(limit, lo, hi)`` writes one) into ``lb``, ``ub``.

        By the module's rule, element-wise, so for any leading axes; the limits' rows are
        appended to :attr:`rows`. Returns ``True`` when no limit has rows.
        """
        if limits is None:
            limits = self.limits
        if not limits:
            lb[...] = -np.inf
            ub[...] = np.inf
            return True
        rows = self.rows
        first = True
        for limit in limits:
            lo, hi = (lb, ub) if first else (np.empty_like(lb), np.empty_like(ub))
            part = box(limit, lo, hi)
            if part is not None:
                rows.append(part)
            if not limit.never_empty:
                empty = lo > hi
                if empty.any():
                    mid = 0.5 * (lo + hi)
                    lo[empty] = mid[empty]
                    hi[empty] = mid[empty]
            if first:
                first = False
                continue
            new_lb = np.maximum(lb, lo)
            new_ub = np.minimum(ub, hi)
            conflict = new_lb > new_ub
            if conflict.any():
                pinned = np.where(hi < lb, lb, ub)
                new_lb = np.where(conflict, pinned, new_lb)
                new_ub = np.where(conflict, pinned, new_ub)
            lb[...] = new_lb
            ub[...] = new_ub
        return not rows

    def __repr__(self) -> str:
        return f"LimitSet([{', '.join(repr(limit) for limit in self.limits)}])"


def as_limit_set(limits: LimitSet | Limit | Iterable[Limit] | None) -> LimitSet:
    """A :class:`LimitSet` from a set, one limit, a list of limits, or ``None`` (no limits)."""
    if limits is None:
        return LimitSet()
    if isinstance(limits, LimitSet):
        return limits
    if isinstance(limits, Limit):
        return LimitSet([limits])
    return LimitSet(limits)
