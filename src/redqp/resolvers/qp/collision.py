r"""Collision avoidance as rows ``G v ≤ h`` of the QP outer loops: one row per geom pair near contact.

For a monitored pair of geoms (:func:`redqp.collision.pairs.resolve_pairs`) with signed distance
``d`` [m] (negative: penetration depth), witness points ``p₁``, ``p₂`` on the two geoms and unit
normal ``n̂`` (along which ``d`` grows when geom 2 moves relative to geom 1), the distance changes
at the rate

.. math::
    \dot d = \underbrace{\hat n^T (J_2 - J_1)}_{\partial d / \partial q}\, \dot q
             + \underbrace{\hat n^T (v_{o,2} - v_{o,1})}_{\dot d_o}

[m/s], ``J_k`` the translational Jacobians [m/rad] of the witness points on their bodies
(:class:`redqp.collision.distance.PairDistances`) and ``v_{o,k}`` the velocity [m/s] a moving
obstacle gives its geom (zero for the arm's own geoms and for fixed obstacles). Every form
bounds the rate at which the gap ``d − d_s`` above the safety distance ``d_s`` may close,

.. math::
    \dot d \ge -r(d) \quad\Longleftrightarrow\quad
    -\frac{\partial d}{\partial q}\, v \;\le\; r(d) + \dot d_o ,

with ``v`` the commanded joint velocity [rad/s] (the QP's variable), and differs in ``r``:

- ``damper`` (velocity damper, Faverjon and Tournassoud; NEO): ``r = ξ (d − d_s)/(d_i − d_s)``,
  ``ξ`` = ``gain`` [m/s] the approach speed allowed at the influence distance ``d_i``;
- ``discrete_cbf`` (the discrete barrier mink's limit is written after): ``r = γ (d − d_s)/T``,
  ``T`` the control period [s] and ``γ`` = ``gain`` in (0, 1] (dimensionless): over one period
  ``T`` the gap may shrink by at most the fraction ``γ`` of itself, ``∂d/∂q · v T ≥ −γ (d − d_s)``;
- ``cbf`` (continuous control-barrier function): ``ḣ ≥ −γ h`` with ``h = d − d_s``, i.e.
  ``r = γ (d − d_s)``, ``γ`` = ``gain`` [1/s].

A row exists only for pairs closer than ``d_i`` (``influence``); farther pairs leave ``v`` free.
Inside ``d_s`` (or penetrating, ``d < 0``) ``r < 0``: the row *requires* the distance to grow at
least at ``−r``, so a start inside the safety distance separates. A row whose gradient
``∂d/∂q`` vanishes (a witness point on the axis of every joint that moves it) cannot be met when it
asks for separation; its right-hand side is raised to ``max(h, 0)`` (the pair must not close)
so that one such pair does not make every step infeasible. Conflicting rows, or rows that
conflict with the task, are the formulations' business: ``qp_soft`` and ``qp_slack`` relax the
task, ``qp_hierarchy`` tracks as well as the rows allow, and ``qp`` falls back
(:class:`~redqp.resolvers.qp.resolver.QPResolver`: first the task in least squares under the
rows, counted as a fallback). The rows are the linearisation at the measured state, once per
control period: a pair that crosses the whole band ``d_i − d_s`` within one period is not caught,
so bound the joint speed (a velocity limit) where the arm may move that fast.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from redqp.collision.pairs import GeomPair
from redqp.collision.robot_pairs import DEFAULT_PAIRS, RobotPairs
from redqp.errors import InputError
from redqp.registry import COLLISION_DISTANCE, COLLISION_FORMS, COLLISION_INFLUENCE
from redqp.resolvers.qp.limits import Bounds, FloatArray, Limit, positive_scalar
from redqp.robots.model import RobotModel

#: The forms of :class:`CollisionLimit` (module docstring).
FORMS = COLLISION_FORMS
#: Below this norm [m/rad] a row's gradient counts as zero (module docstring).
ZERO_GRADIENT = 1e-9


def rate_gain(form: str, span: float, gain: float, period: float) -> float:
    """``k`` [1/s] with ``r(d) = k (d − d_s)`` (module docstring): every form is linear in the gap.

    Args:
        form: One of :data:`FORMS`.
        span: ``d_i − d_s`` [m] (``damper``: ``k = ξ/(d_i − d_s)``).
        gain: ``ξ`` [m/s] (``damper``), ``γ`` [1] (``discrete_cbf``: ``k = γ/T``), ``γ`` [1/s] (``cbf``: ``k = γ``).
        period: ``T`` [s] (``discrete_cbf``).
    """
    if form == "damper":
        return gain / span
    if form == "discrete_cbf":
        return gain / period
    return gain


class CollisionLimit(Limit):
    r"""Rows ``−∂d/∂q v ≤ r(d) + ḋ_o`` for the monitored pairs closer than ``influence`` (module docstring).

    The pairs are resolved against the robot (:meth:`bind`), on the controllers' model, which holds
    the scene's obstacles; distances are evaluated on a private ``MjData`` of that model at the
    measured ``q`` (so a run gives the same rows whichever engine steps it).

    Args:
        pairs: Groups ``[[A, B], ...]`` as :func:`redqp.collision.pairs.resolve_pairs` takes them.
        distance: Safety distance ``d_s`` [m], ≥ 0.
        influence: Influence distance ``d_i`` [m], > ``distance``.
        form: One of :data:`FORMS`.
        gain: ``ξ`` [m/s] (``damper``), ``γ`` in (0, 1] (``discrete_cbf``) or ``γ`` [1/s] (``cbf``).
        period: ``T`` [s] of ``discrete_cbf``; ``None``: the control period of each step.
        where: The key path naming this limit in messages (e.g. ``outer.limits[1]``).
    """

    never_empty = True  # no box: lb = −inf, ub = +inf
    rows_only = True
    #: Equal limits: equal pairs, distances, form, gain and period (``where`` only names it).
    identity_fields = ("pairs", "distance", "influence", "form", "gain", "period")

    def __init__(
        self,
        pairs: Sequence[Sequence[Any]] = DEFAULT_PAIRS,
        distance: float = COLLISION_DISTANCE,
        influence: float = COLLISION_INFLUENCE,
        form: str = "damper",
        gain: float = 1.0,
        period: float | None = None,
        where: str = "CollisionLimit",
    ) -> None:
        self.where = where
        self.pairs = [list(pair) for pair in pairs]
        self.distance = positive_scalar(distance, f"{where}.distance", allow_zero=True)
        self.influence = positive_scalar(influence, f"{where}.influence")
        if self.influence <= self.distance:
            raise InputError(
                f"{where}.influence: {self.influence:g} m is not larger than distance ({self.distance:g} m); "
                "allowed: influence > distance >= 0"
            )
        if form not in FORMS:
            raise InputError(f"{where}.form: unknown form {form!r}; allowed: {', '.join(FORMS)}")
        self.form = form
        self.gain = positive_scalar(gain, f"{where}.gain")
        if form == "discrete_cbf" and self.gain > 1.0:
            raise InputError(f"{where}.gain: {self.gain:g} is above 1 for form discrete_cbf; allowed: (0, 1]")
        self.period = None if period is None else positive_scalar(period, f"{where}.period")
        self._pairs: RobotPairs | None = None
        #: Signed distances [m] of the pairs at the last evaluation (p,); overwritten by the next one.
        self.last_distance: FloatArray = np.zeros(0)

    def bind(self, robot: RobotModel) -> None:
        """Resolve the pairs on ``robot``'s model (once per robot).

        Raises:
            InputError: A group names nothing of the model (the message names :attr:`where`).
        """
        self._state(robot)

    def _state(self, robot: RobotModel) -> RobotPairs:
        pairs = self._pairs
        if pairs is None or pairs.robot is not robot:
            pairs = self._pairs = RobotPairs(robot, self.pairs, self.influence, f"{self.where}.pairs")
        return pairs

    def robot_pairs(self, robot: RobotModel) -> RobotPairs:
        """The resolved pairs on ``robot`` with their distances (what :meth:`rows` evaluates)."""
        return self._state(robot)

    def geom_pairs(self, robot: RobotModel) -> tuple[GeomPair, ...]:
        """The resolved pairs on ``robot``."""
        return self._state(robot).pairs

    def rows(self, robot: RobotModel, q: FloatArray, dt: float) -> tuple[FloatArray, FloatArray] | None:
        """``(G, h)`` of the pairs within ``influence`` at ``q`` [rad], control period ``dt`` [s]; ``None``: none."""
        pairs = self._state(robot)
        if not len(pairs):
            return None
        distances = pairs.at(q)
        d = self.last_distance = distances.distance
        near = np.flatnonzero(d < self.influence)
        if not near.size:
            return None
        grad = distances.jacobian[near]
        h = self.bound(d[near], grad, pairs.drift(near) if pairs.moving else None, dt)
        np.negative(grad, out=grad)
        return grad, h

    def bound(self, d: FloatArray, grad: FloatArray, drift: FloatArray | None, dt: float) -> FloatArray:
        r"""``h`` (…, p) [m/s] of the rows ``−(∂d/∂q) v ≤ h`` of pairs at ``d`` (…, p) [m], over leading axes.

        ``h = k (d − d_s) + ḋ_o`` (:func:`rate_gain`'s ``k`` for control period ``dt`` [s];
        ``drift``: ``ḋ_o`` [m/s] of the moving obstacles, ``None`` for none); where ``h < 0``
        (separation required) of a pair whose gradient ``grad`` (…, p, n) [m/rad] is flat
        (``‖∂d/∂q‖ <`` :data:`ZERO_GRADIENT`, no joint can move it apart), ``h = 0``: the pair
        must not close instead. The per-run rows (:meth:`rows`) and the batched engine's
        (:class:`~redqp.batched.collision.BatchCollisionRows`) are this one expression.
        """
        k = rate_gain(self.form, self.influence - self.distance, self.gain, self.period or dt)
        h = d - self.distance
        h *= k
        if drift is not None:
            h += drift
        if h.min() < 0.0:
            flat = np.einsum("...n,...n->...", grad, grad) < ZERO_GRADIENT * ZERO_GRADIENT
            h[flat & (h < 0.0)] = 0.0
        return h

    def box_into(
        self, robot: RobotModel, q: FloatArray, qd: FloatArray, dt: float, lb: FloatArray, ub: FloatArray
    ) -> tuple[FloatArray, FloatArray] | None:
        lb[:] = -np.inf
        ub[:] = np.inf
        if not math.isfinite(float(np.dot(q, q))):  # the bounds of a non-finite state: NaN (see LimitSet)
            lb[:] = np.nan
            return None
        return self.rows(robot, q, dt)

    def evaluate(self, robot: RobotModel, q: FloatArray, qd: FloatArray, dt: float) -> Bounds:
        lb, ub = np.empty(robot.n), np.empty(robot.n)
        rows = self.box_into(robot, q, qd, dt, lb, ub)
        return Bounds(lb, ub) if rows is None else Bounds(lb, ub, rows[0], rows[1])

    def __repr__(self) -> str:
        return (
            f"CollisionLimit(pairs={self.pairs}, distance={self.distance}, influence={self.influence}, "
            f"form={self.form!r}, gain={self.gain}, period={self.period})"
        )
