"""The one list of outer-loop methods, joint-limit constraints and secondary costs.

Each method, limit type and cost is named here once, with what it is built from and what it
promises; the config schema's allowed values, the loader's cross-field rules, the builder, the
metrics, the benchmark and ``redqp list`` all read these tables. This module imports no other
part of redqp at load time (the factories import their classes when called), so any layer may
read it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

if TYPE_CHECKING:
    from redqp.config.schema import LimitConfig, OuterConfig
    from redqp.costs.base import Cost
    from redqp.resolvers.base import Resolver
    from redqp.resolvers.qp.limits import Limit
    from redqp.robots.model import RobotModel

#: What a method's factory is called with: the robot, the outer-loop settings, the secondary
#: cost (``None``: none) and the control period [s].
MethodFactory = Callable[["RobotModel", "OuterConfig", "Cost | None", float], "Resolver"]


@dataclass(frozen=True)
class LimitSpec:
    """A joint-limit constraint type of ``outer.limits``.

    Attributes:
        name: Its ``type`` in a config.
        factory: Builds the constraint from its settings, the control period [s] and its key
            path (for messages).
        keeps_ranges: Whether it keeps the joints inside their ranges (a velocity or
            acceleration bound alone does not).
        description: One line for humans.
    """

    name: str
    factory: Callable[[LimitConfig, float, str], Limit]
    keeps_ranges: bool
    description: str


@dataclass(frozen=True)
class MethodSpec:
    """An outer-loop method (``outer.method``).

    Attributes:
        name: Its name in a config.
        factory: Builds the resolver (see :data:`MethodFactory`).
        family: ``closed_form`` (no constraint, no backend), ``qp`` (a QP per step), ``peer``
            (another library's solver) or ``plugin`` (named by import path, :mod:`redqp.plugins`).
        takes_solver: Whether it calls a qpsolvers backend (``outer.solver``).
        accepted_limits: The ``outer.limits`` types it can express (empty: it takes none).
        promises_limits: Those of them with which it promises to keep the joint ranges.
        description: One line for humans.
    """

    name: str
    factory: MethodFactory
    family: Literal["closed_form", "qp", "peer", "plugin"]
    takes_solver: bool
    accepted_limits: tuple[str, ...]
    promises_limits: tuple[str, ...]
    description: str


@dataclass(frozen=True)
class CostSpec:
    """A secondary cost ``H(q)`` (``outer.cost``).

    Attributes:
        name: Its name in a config.
        factory: Builds the cost from its parameters (see :func:`redqp.costs.cost_from_name`).
        params: The parameter names the factory accepts.
        better: Which values of ``H`` are better (``None``: neither; the sign of ``α`` chooses).
        unit: The unit of ``H``.
        meaning: What a better ``H`` means, e.g. ``farther from the joint limits``.
        description: One line for humans.
    """

    name: str
    factory: Callable[..., Cost]
    params: tuple[str, ...]
    better: Literal["lower", "higher"] | None
    unit: str
    meaning: str
    description: str


# ---------------------------------------------------------------------------------------------
# Limits


def _given(**values: float | None) -> dict[str, float]:
    """The keyword arguments that were set (``None`` means: the class's documented default)."""
    return {key: value for key, value in values.items() if value is not None}


def _position(lc: LimitConfig, period: float, where: str) -> Limit:
    from redqp.resolvers.qp.limits import PositionLimit

    return PositionLimit(**_given(gain=lc.gain, horizon=lc.horizon))


def _velocity_damper(lc: LimitConfig, period: float, where: str) -> Limit:
    from redqp.resolvers.qp.limits import VelocityDamper

    influence = None if lc.influence_deg is None else float(np.radians(lc.influence_deg))
    safety = None if lc.safety_deg is None else float(np.radians(lc.safety_deg))
    return VelocityDamper(**_given(influence=influence, safety=safety, gain=lc.gain))


def _bound_max(lc: LimitConfig, where: str, unit: str) -> float | list[float]:
    from redqp.errors import InputError

    if lc.max is None:
        raise InputError(f"{where}.max: the {lc.type} limit needs 'max' {unit}")
    return lc.max


def _velocity(lc: LimitConfig, period: float, where: str) -> Limit:
    from redqp.resolvers.qp.limits import VelocityLimit

    return VelocityLimit(_bound_max(lc, where, "[rad/s]"))


def _acceleration(lc: LimitConfig, period: float, where: str) -> Limit:
    from redqp.resolvers.qp.limits import AccelerationLimit

    return AccelerationLimit(_bound_max(lc, where, "[rad/s²]"), period)


#: The forms of the collision limit (:mod:`redqp.resolvers.qp.collision`).
COLLISION_FORMS = ("damper", "discrete_cbf", "cbf")
#: The safety distance d_s [m] of a collision limit whose ``distance`` is not given.
COLLISION_DISTANCE = 0.02


def _collision(lc: LimitConfig, period: float, where: str) -> Limit:
    from redqp.resolvers.qp.collision import CollisionLimit

    values = _given(distance=lc.distance, influence=lc.influence, gain=lc.gain)
    pairs = {} if lc.pairs is None else {"pairs": lc.pairs}
    form = {} if lc.form is None else {"form": lc.form}
    return CollisionLimit(**pairs, **values, **form, period=lc.horizon, where=where)  # type: ignore[arg-type]


LIMITS: dict[str, LimitSpec] = {
    spec.name: spec
    for spec in (
        LimitSpec("position", _position, True, "keep q inside its range within a horizon"),
        LimitSpec("velocity_damper", _velocity_damper, True, "slow joints down near their range's ends"),
        LimitSpec("velocity", _velocity, False, "bound |q̇| [rad/s]"),
        LimitSpec("acceleration", _acceleration, False, "bound the change of q̇ per period [rad/s²]"),
        LimitSpec("collision", _collision, False, "keep geom pairs apart: bound how fast their distance closes"),
    )
}
RANGE_LIMITS = tuple(name for name, spec in LIMITS.items() if spec.keeps_ranges)

# ---------------------------------------------------------------------------------------------
# Methods


def _pseudoinverse(robot: RobotModel, oc: OuterConfig, cost: Cost | None, dt: float) -> Resolver:
    from redqp.resolvers.pseudoinverse import PseudoinverseResolver

    return PseudoinverseResolver(robot, oc.K, oc.alpha, cost)


def _damped(robot: RobotModel, oc: OuterConfig, cost: Cost | None, dt: float) -> Resolver:
    from redqp.resolvers.pseudoinverse import DampedPseudoinverseResolver

    return DampedPseudoinverseResolver(robot, oc.K, oc.alpha, cost, oc.damping_epsilon, oc.damping_max)


def _qp(robot: RobotModel, oc: OuterConfig, cost: Cost | None, dt: float) -> Resolver:
    from redqp.plugins import load_solver
    from redqp.resolvers.qp import QPResolver

    limits = [LIMITS[lc.type].factory(lc, dt, f"outer.limits[{i}]") for i, lc in enumerate(oc.limits)]
    return QPResolver(
        robot,
        formulation=str(oc.method),  # a built-in QP method: its formulation's name
        gain=oc.K,
        alpha=oc.alpha,
        cost=cost,
        limits=limits,
        dt=dt,
        solver=oc.solver if isinstance(oc.solver, str) else load_solver(oc.solver),
        solver_settings=oc.solver_settings,
        weights=oc.weights,
    )


def _mink(robot: RobotModel, oc: OuterConfig, cost: Cost | None, dt: float) -> Resolver:
    from redqp.resolvers.mink_peer import MinkResolver

    position = [lc for lc in oc.limits if lc.type == "position"]
    velocity = [lc for lc in oc.limits if lc.type == "velocity"]
    collision = []
    for i, lc in enumerate(oc.limits):
        if lc.type != "collision":
            continue
        where = f"outer.limits[{i}]"
        if lc.form not in (None, "discrete_cbf"):
            from redqp.errors import InputError

            raise InputError(
                f"{where}.form: mink's CollisionAvoidanceLimit has its own form, not {lc.form!r}; "
                "allowed: discrete_cbf or no form with mink"
            )
        collision.append(_collision(lc.model_copy(update={"form": "discrete_cbf"}), dt, where))
    return MinkResolver(
        robot,
        gain=oc.K,
        alpha=oc.alpha,
        cost=cost,
        dt=dt,
        solver=str(oc.solver),  # the rules allow mink a backend name only
        configuration_limit_gain=(position[0].gain or 0.95) if position else None,
        velocity_limit=velocity[0].max if velocity else None,
        collision=collision,  # type: ignore[arg-type]
    )


def _qp_method(name: str, description: str) -> MethodSpec:
    return MethodSpec(name, _qp, "qp", True, tuple(LIMITS), RANGE_LIMITS, description)


def _closed_form(name: str, factory: MethodFactory, description: str) -> MethodSpec:
    return MethodSpec(name, factory, "closed_form", False, (), (), description)


METHODS: dict[str, MethodSpec] = {
    spec.name: spec
    for spec in (
        _closed_form("pseudoinverse", _pseudoinverse, "pseudoinverse with gradient projection, eq. (10)"),
        _closed_form("damped_pseudoinverse", _damped, "eq. (10), damped near singularities"),
        _qp_method("qp", "QP per step: the task as an equality, under the limits"),
        _qp_method("qp_soft", "QP per step: the task residual as a weighted cost, under the limits"),
        _qp_method("qp_slack", "QP per step: the task as an equality relaxed by a penalised slack"),
        _qp_method("qp_hierarchy", "two QPs per step: the task as well as the limits allow, then the secondary"),
        MethodSpec(
            name="mink",
            factory=_mink,
            family="peer",
            takes_solver=True,
            accepted_limits=("position", "velocity", "collision"),
            promises_limits=("position",),
            description="mink's differential IK, as a peer",
        ),
    )
}
#: The QP outer loops, in order.
QP_METHODS = tuple(name for name, spec in METHODS.items() if spec.family == "qp")
#: The closed-form outer loops (no constraint, no backend), in order.
CLOSED_FORM = tuple(name for name, spec in METHODS.items() if spec.family == "closed_form")
#: Methods that call a qpsolvers backend (``outer.solver``).
SOLVER_METHODS = tuple(name for name, spec in METHODS.items() if spec.takes_solver)
#: Backends with a persistent, warm-started workspace in redqp (the rest go through qpsolvers).
PERSISTENT_BACKENDS = ("daqp", "osqp", "proxqp")


def method_spec(method: str | Any) -> MethodSpec:
    """The spec of ``outer.method``: a built-in's, or for a ``python:`` plugin its own.

    A plugin method is built by :func:`redqp.plugins.build_resolver`, takes no ``outer.limits``
    (its own parameters say what it keeps), no ``outer.solver``, and promises nothing.
    """
    if isinstance(method, str):
        return METHODS[method]
    from redqp.plugins import build_resolver

    def factory(robot: RobotModel, oc: OuterConfig, cost: Cost | None, dt: float) -> Resolver:
        return build_resolver(method, robot, oc, cost, dt)

    return MethodSpec(method.label, factory, "plugin", False, (), (), f"the plugin {method.label}")


def installed_solvers() -> list[str]:
    """The qpsolvers backends importable here (empty when qpsolvers is missing)."""
    try:
        import qpsolvers
    except ImportError:
        return []
    return sorted(qpsolvers.available_solvers)


# ---------------------------------------------------------------------------------------------
# Costs


def _joint_limits(**params: Any) -> Cost:
    from redqp.costs.joint_limits import JointLimitDistance

    return JointLimitDistance(params.get("lower"), params.get("upper"))


def _potential_energy(**params: Any) -> Cost:
    from redqp.costs.potential_energy import PotentialEnergy

    return PotentialEnergy()


def _manipulability(**params: Any) -> Cost:
    from redqp.costs.manipulability import Manipulability, PlanarManipulability3

    return PlanarManipulability3(params["link_lengths"]) if "link_lengths" in params else Manipulability()


def _obstacle_distance(**params: Any) -> Cost:
    from redqp.costs.obstacle_distance import ObstacleDistance

    return ObstacleDistance(**params)


#: In the paper's order (4), (5), (6), then the obstacle barrier.
COSTS: dict[str, CostSpec] = {
    spec.name: spec
    for spec in (
        # name, factory, params, better, unit, meaning (of a better H), description
        CostSpec("joint_limits", _joint_limits, ("lower", "upper"), "lower", "1", "farther from the joint limits",
                 "distance from the joint limits (4)"),
        CostSpec("potential_energy", _potential_energy, (), None, "J", "the sign of α chooses the direction",
                 "gravitational potential energy (5)"),
        CostSpec("manipulability", _manipulability, ("link_lengths",), "higher", "m^k", "farther from singularities",
                 "Yoshikawa's manipulability sqrt(det(J Jᵀ)) (6)"),
        CostSpec("obstacle_distance", _obstacle_distance, ("pairs", "influence"), "lower", "1",
                 "farther from the obstacles", "smooth barrier of the monitored pairs' distances"),
    )
}  # fmt: skip


def cost_direction(name: str | None) -> str:
    """Which way ``H`` is better, in words (``''`` for no or an unknown cost).

    ``joint_limits`` → ``lower is farther from the joint limits (better)``; a cost without a
    better direction → ``neither way is better: the sign of α chooses the direction``.
    """
    spec = COSTS.get(name or "")
    if spec is None:
        return ""
    if spec.better is None:
        return f"neither way is better: {spec.meaning}"
    return f"{spec.better} is {spec.meaning} (better)"


__all__ = [
    "CLOSED_FORM",
    "COLLISION_FORMS",
    "COSTS",
    "LIMITS",
    "METHODS",
    "PERSISTENT_BACKENDS",
    "QP_METHODS",
    "RANGE_LIMITS",
    "SOLVER_METHODS",
    "CostSpec",
    "LimitSpec",
    "MethodFactory",
    "MethodSpec",
    "cost_direction",
    "installed_solvers",
    "method_spec",
]
