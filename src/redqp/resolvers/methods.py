"""The outer-loop methods (``outer.method``), each one object: its facts and the resolver a run gets.

A :class:`MethodSpec` says what a method is (its family, whether it calls a qpsolvers backend,
the ``outer.limits`` types it accepts and those with which it promises to keep the joint ranges)
and which :class:`~redqp.resolvers.base.Resolver` class a run of it builds. The config schema's
allowed methods, the loader's cross-field rules, the composition root's factories, the metrics'
judgement, the batching, the reports, the benchmark and ``redqp list`` all read :data:`METHODS`.

Adding a closed-form method is one file and one line here: a :class:`Resolver` subclass with a
class attribute ``method`` (its name in configs) and the constructor
``(robot, gain, alpha, cost, **settings)`` (``K`` [1/s], ``α``, the secondary cost or ``None``,
and its own settings, each read from the ``outer`` key that :attr:`MethodSpec.settings` names),
registered with :func:`closed_form`. The schema, the factories, the benchmark's outer loops, the
batch ≡ per-run test and ``redqp list`` then include it; the batched engine steps it run by run
(its resolver on each simulation's arrays) unless it has a batched law there.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from redqp.registry import LIMITS, RANGE_LIMITS
from redqp.resolvers.base import Resolver
from redqp.resolvers.mink_peer import MinkResolver
from redqp.resolvers.pseudoinverse import DampedPseudoinverseResolver, PseudoinverseResolver
from redqp.resolvers.qp.resolver import QPResolver


@dataclass(frozen=True)
class MethodSpec:
    """An outer-loop method (``outer.method``).

    Attributes:
        name: Its name in a config.
        family: ``closed_form`` (no constraint, no backend), ``qp`` (a QP per step), ``peer``
            (another library's solver) or ``plugin`` (named by import path, :mod:`redqp.plugins`).
        takes_solver: Whether it calls a qpsolvers backend (``outer.solver``).
        accepted_limits: The ``outer.limits`` types it can express (empty: it takes none).
        promises_limits: Those of them with which it promises to keep the joint ranges.
        description: One line for humans.
        resolver: The class a run of it builds (``None``: a plugin, built by its own factory).
        settings: For a closed-form method, its constructor's own keyword arguments by the
            ``outer`` key each is read from (e.g. ``epsilon`` from ``damping_epsilon``).
    """

    name: str
    family: Literal["closed_form", "qp", "peer", "plugin"]
    takes_solver: bool
    accepted_limits: tuple[str, ...]
    promises_limits: tuple[str, ...]
    description: str
    resolver: type[Resolver] | None = None
    settings: Mapping[str, str] = field(default_factory=dict)


def closed_form(resolver: type[Resolver], description: str, settings: Mapping[str, str] | None = None) -> MethodSpec:
    """The spec of a closed-form method: ``resolver.method`` by name, no limits, no backend (module docstring)."""
    return MethodSpec(resolver.method, "closed_form", False, (), (), description, resolver, dict(settings or {}))


def _qp(name: str, description: str) -> MethodSpec:
    return MethodSpec(name, "qp", True, tuple(LIMITS), RANGE_LIMITS, description, QPResolver)


#: Every built-in method, in the order of configs, reports and ``redqp list``.
METHODS: dict[str, MethodSpec] = {
    spec.name: spec
    for spec in (
        closed_form(PseudoinverseResolver, "pseudoinverse with gradient projection, eq. (10)"),
        closed_form(
            DampedPseudoinverseResolver,
            "eq. (10), damped near singularities",
            {"epsilon": "damping_epsilon", "max_damping": "damping_max"},
        ),
        _qp("qp", "QP per step: the task as an equality, under the limits"),
        _qp("qp_soft", "QP per step: the task residual as a weighted cost, under the limits"),
        _qp("qp_slack", "QP per step: the task as an equality relaxed by a penalised slack"),
        _qp("qp_hierarchy", "two QPs per step: the task as well as the limits allow, then the secondary"),
        MethodSpec(
            name="mink",
            family="peer",
            takes_solver=True,
            accepted_limits=("position", "velocity", "collision"),
            promises_limits=("position",),
            description="mink's differential IK, as a peer",
            resolver=MinkResolver,
        ),
    )
}
#: The QP outer loops, in order.
QP_METHODS = tuple(name for name, spec in METHODS.items() if spec.family == "qp")
#: The closed-form outer loops (no constraint, no backend), in order.
CLOSED_FORM = tuple(name for name, spec in METHODS.items() if spec.family == "closed_form")
#: Methods that call a qpsolvers backend (``outer.solver``).
SOLVER_METHODS = tuple(name for name, spec in METHODS.items() if spec.takes_solver)


def method_spec(method: str | Any) -> MethodSpec:
    """The spec of ``outer.method``: a built-in's, or for a ``python:`` plugin its own.

    A plugin method is built by :func:`redqp.plugins.build_resolver`, takes no ``outer.limits``
    (its own parameters say what it keeps), no ``outer.solver``, and promises nothing.
    """
    if isinstance(method, str):
        return METHODS[method]
    return MethodSpec(method.label, "plugin", False, (), (), f"the plugin {method.label}")


__all__ = ["CLOSED_FORM", "METHODS", "QP_METHODS", "SOLVER_METHODS", "MethodSpec", "closed_form", "method_spec"]
