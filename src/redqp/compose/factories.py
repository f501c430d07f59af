"""What builds each joint-limit constraint and outer-loop method from its config section.

The registry names every limit type once, and :data:`redqp.resolvers.methods.METHODS` every
method with the resolver it builds; this module holds what builds each from its config section:
:data:`LIMIT_FACTORIES` by limit type, and :func:`resolver_factory` for any ``outer.method``
(a closed-form method from its spec alone, the QP family and each peer by
:data:`FAMILY_FACTORIES`, a ``python:`` plugin by :func:`redqp.plugins.build_resolver`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from redqp.config.schema import LimitConfig, OuterConfig, PluginConfig
from redqp.costs.base import Cost
from redqp.errors import InputError
from redqp.plugins import build_resolver, load_solver
from redqp.resolvers.base import Resolver
from redqp.resolvers.methods import METHODS, MethodSpec
from redqp.resolvers.mink_peer import MinkResolver
from redqp.resolvers.qp import QPResolver
from redqp.resolvers.qp.collision import CollisionLimit
from redqp.resolvers.qp.limits import AccelerationLimit, Limit, PositionLimit, VelocityDamper, VelocityLimit
from redqp.robots.model import RobotModel

#: What a limit's factory is called with: its settings, the control period [s] and its key path
#: (for messages).
LimitFactory = Callable[[LimitConfig, float, str], Limit]
#: What a method's factory is called with: the robot, the outer-loop settings, the secondary
#: cost (``None``: none) and the control period [s].
MethodFactory = Callable[[RobotModel, OuterConfig, "Cost | None", float], Resolver]

# ---------------------------------------------------------------------------------------------
# Limits


def _given(**values: float | None) -> dict[str, float]:
    """The keyword arguments that were set (``None`` means: the class's documented default)."""
    return {key: value for key, value in values.items() if value is not None}


def _position(lc: LimitConfig, period: float, where: str) -> Limit:
    return PositionLimit(**_given(gain=lc.gain, horizon=lc.horizon))


def _velocity_damper(lc: LimitConfig, period: float, where: str) -> Limit:
    influence = None if lc.influence_deg is None else float(np.radians(lc.influence_deg))
    safety = None if lc.safety_deg is None else float(np.radians(lc.safety_deg))
    return VelocityDamper(**_given(influence=influence, safety=safety, gain=lc.gain))


def _bound_max(lc: LimitConfig, where: str, unit: str) -> float | list[float]:
    if lc.max is None:
        raise InputError(f"{where}.max: the {lc.type} limit needs 'max' {unit}")
    return lc.max


def _velocity(lc: LimitConfig, period: float, where: str) -> Limit:
    return VelocityLimit(_bound_max(lc, where, "[rad/s]"))


def _acceleration(lc: LimitConfig, period: float, where: str) -> Limit:
    return AccelerationLimit(_bound_max(lc, where, "[rad/s²]"), period)


def _collision(lc: LimitConfig, period: float, where: str) -> CollisionLimit:
    values = _given(distance=lc.distance, influence=lc.influence, gain=lc.gain)
    pairs = {} if lc.pairs is None else {"pairs": lc.pairs}
    form = {} if lc.form is None else {"form": lc.form}
    return CollisionLimit(**pairs, **values, **form, period=lc.horizon, where=where)  # type: ignore[arg-type]


#: The factory of each limit type of :data:`redqp.registry.LIMITS`.
LIMIT_FACTORIES: dict[str, LimitFactory] = {
    "position": _position,
    "velocity_damper": _velocity_damper,
    "velocity": _velocity,
    "acceleration": _acceleration,
    "collision": _collision,
}

# ---------------------------------------------------------------------------------------------
# Methods


def _closed_form(spec: MethodSpec) -> MethodFactory:
    """A closed-form method's factory: ``resolver(robot, K, α, cost, **settings)`` (:mod:`redqp.resolvers.methods`)."""
    resolver = spec.resolver
    assert resolver is not None, "a closed-form spec names its resolver"

    def factory(robot: RobotModel, oc: OuterConfig, cost: Cost | None, dt: float) -> Resolver:
        settings = {keyword: getattr(oc, key) for keyword, key in spec.settings.items()}
        return resolver(robot, oc.K, oc.alpha, cost, **settings)  # type: ignore[call-arg]

    return factory


def _qp(robot: RobotModel, oc: OuterConfig, cost: Cost | None, dt: float) -> Resolver:
    limits = [LIMIT_FACTORIES[lc.type](lc, dt, f"outer.limits[{i}]") for i, lc in enumerate(oc.limits)]
    return QPResolver(
        robot,
        formulation=str(oc.method),  # a built-in QP method: its formulation's name
        gain=oc.K,
        alpha=oc.alpha,
        cost=cost,
        limits=limits,
        control_period=dt,
        solver=oc.solver if isinstance(oc.solver, str) else load_solver(oc.solver),
        solver_settings=oc.solver_settings,
        weights=oc.weights,
    )


def _mink(robot: RobotModel, oc: OuterConfig, cost: Cost | None, dt: float) -> Resolver:
    position = [lc for lc in oc.limits if lc.type == "position"]
    velocity = [lc for lc in oc.limits if lc.type == "velocity"]
    collision = []
    for i, lc in enumerate(oc.limits):
        if lc.type != "collision":
            continue
        where = f"outer.limits[{i}]"
        if lc.form not in (None, "discrete_cbf"):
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
        control_period=dt,
        solver=str(oc.solver),  # the rules allow mink a backend name only
        configuration_limit_gain=(position[0].gain or 0.95) if position else None,
        velocity_limit=velocity[0].max if velocity else None,
        collision=collision,
    )


#: The factories of the methods that are not closed-form: the QP family's, and each peer's by name.
FAMILY_FACTORIES: dict[str, MethodFactory] = {"qp": _qp, "mink": _mink}


def resolver_factory(method: str | PluginConfig) -> MethodFactory:
    """What builds ``outer.method``: a built-in's factory, or for a ``python:`` plugin its own.

    A plugin is called as ``(robot, outer, cost, dt, **params)`` by
    :func:`redqp.plugins.build_resolver`.
    """
    if isinstance(method, str):
        spec = METHODS[method]
        if spec.family == "closed_form":
            return _closed_form(spec)
        return FAMILY_FACTORIES["qp" if spec.family == "qp" else spec.name]

    def factory(robot: RobotModel, oc: OuterConfig, cost: Cost | None, dt: float) -> Resolver:
        return build_resolver(method, robot, oc, cost, dt)

    return factory


__all__ = ["FAMILY_FACTORIES", "LIMIT_FACTORIES", "LimitFactory", "MethodFactory", "resolver_factory"]
