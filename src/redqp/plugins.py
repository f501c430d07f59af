"""Outer-loop methods, secondary costs and QP solvers named by import path in a config.

A config names a plugin as ``{python: "module:attribute", params: {...}}`` (``outer.method``,
``outer.cost``) or as the string ``"module:attribute"`` (``outer.solver``). The module is
imported from the config file's folder first (``path``, which the loader sets to it), then from
the environment. A name without a colon is an installed plugin: the entry point of that name in
the group :data:`ENTRY_POINT_GROUP`, declared by a package as::

    [project.entry-points."redqp.plugins"]
    transpose = "my_lab.resolvers:TransposeResolver"

What the attribute must be:

- **a cost** (``outer.cost``): a :class:`~redqp.costs.base.Cost` subclass, built as
  ``Class(**params)`` (it gets the robot in ``value(robot, q)`` and ``gradient(robot, q)``), or a
  factory ``factory(robot, **params) -> Cost``;
- **a method** (``outer.method``): a :class:`~redqp.resolvers.base.Resolver` subclass or a
  factory, called as ``Class(robot, outer, cost, dt, **params)`` with the controller's
  :class:`~redqp.robots.model.RobotModel`, the validated ``outer`` settings
  (:class:`~redqp.config.schema.OuterConfig`: ``K``, ``alpha``, …), the built secondary cost
  (``None``: none) and the control period ``dt`` [s] (the built-in methods' factories get the same);
- **a solver** (``outer.solver`` of a QP method): a callable ``f(problem, initvals) -> x | None``
  on a ``qpsolvers.Problem``, or an object with ``name`` and ``solve(problem, initvals)``, as
  :class:`~redqp.resolvers.qp.QPResolver` takes them (with ``params``: a factory returning one,
  called as ``factory(**params)``).

A plugin method runs on the batched engine through its own ``resolve`` per simulation; a
plugin cost is evaluated for its own runs (it declares no identity of parameters, see
:mod:`redqp.identity`). A module that cannot be imported, a missing attribute, an object of the
wrong kind or parameters it refuses are each one :class:`~redqp.errors.InputError` naming the key.
"""

from __future__ import annotations

import importlib
import sys
from importlib.metadata import entry_points
from pathlib import Path
from typing import TYPE_CHECKING, Any

from redqp.costs.base import Cost
from redqp.errors import InputError
from redqp.resolvers.base import Resolver

if TYPE_CHECKING:
    from redqp.config.schema import OuterConfig, PluginConfig
    from redqp.robots.model import RobotModel

#: The entry-point group of installed plugins.
ENTRY_POINT_GROUP = "redqp.plugins"


def installed() -> dict[str, str]:
    """The installed plugins: entry-point name → ``module:attribute``."""
    return {ep.name: ep.value for ep in entry_points(group=ENTRY_POINT_GROUP)}


def load_object(ref: str, folder: Path | None, key: str) -> Any:
    """The object ``ref`` names (``module:attribute``, or an installed plugin's name).

    Args:
        ref: ``module:attribute`` (the attribute may be dotted) or an entry-point name.
        folder: Imported from first (``None``: the environment only).
        key: The config key, for messages.

    Raises:
        InputError: No such plugin, module or attribute, or the module raised on import.
    """
    if ":" not in ref:
        plugins = installed()
        if ref not in plugins:
            allowed = ", ".join(sorted(plugins)) or "none installed"
            raise InputError(
                f"{key}: {ref!r} is not an installed plugin (entry-point group {ENTRY_POINT_GROUP}); "
                f"allowed: 'module:attribute' or an installed plugin ({allowed})"
            )
        ref = plugins[ref]
    module_name, _, attribute = ref.partition(":")
    where = f"{folder} or the environment" if folder is not None else "the environment"
    if folder is not None:
        _check_not_shadowed(module_name.split(".")[0], folder, key)
    added = folder is not None and str(folder) not in sys.path
    if added:
        sys.path.insert(0, str(folder))
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        raise InputError(f"{key}: cannot import {module_name!r} from {where}: {exc}") from None
    except Exception as exc:  # the user's module raised: say so in one line
        raise InputError(f"{key}: importing {module_name!r} raised {type(exc).__name__}: {exc}") from None
    finally:
        if added:
            sys.path.remove(str(folder))
    obj: Any = module
    for part in attribute.split("."):
        if not hasattr(obj, part):
            raise InputError(f"{key}: module {module_name!r} has no attribute {attribute!r}")
        obj = getattr(obj, part)
    return obj


def _check_not_shadowed(top: str, folder: Path, key: str) -> None:
    """Refuse a module of ``folder`` whose name is already imported from elsewhere in this process.

    Python keeps one module per name: importing it again would silently give the other folder's
    code (two configs in different folders, each with its own ``my_costs.py``).

    Raises:
        InputError: ``top`` is in ``folder`` and was imported from another file.
    """
    loaded = sys.modules.get(top)
    if loaded is None or not ((folder / f"{top}.py").is_file() or (folder / top / "__init__.py").is_file()):
        return
    source = getattr(loaded, "__file__", None)
    if source is None or not Path(source).resolve().is_relative_to(folder.resolve()):
        raise InputError(
            f"{key}: module {top!r} of {folder} has the name of a module already imported from "
            f"{source or 'elsewhere'}; allowed: one module per name in a process (rename one of them)"
        )


def _call(make: Any, key: str, what: str, *args: Any, **params: Any) -> Any:
    """``make(*args, **params)``; a ``TypeError`` of the call itself (bad parameters) names ``key.params``."""
    try:
        return make(*args, **params)
    except TypeError as exc:
        raise InputError(f"{key}.params: {what} refused its arguments: {exc}") from None


def build_cost(plugin: PluginConfig, robot: RobotModel, key: str = "outer.cost") -> Cost:
    """The cost a ``python:`` plugin names: ``Class(**params)`` or ``factory(robot, **params)``."""
    obj = load_object(plugin.python, plugin.path, key)
    allowed = "a Cost subclass (built as Class(**params)) or a factory (robot, **params) -> Cost"
    if isinstance(obj, type):
        if not issubclass(obj, Cost):
            raise InputError(f"{key}: {plugin.python!r} is the class {obj.__name__}, not a Cost; allowed: {allowed}")
        cost = _call(obj, key, plugin.python, **plugin.params)
    elif callable(obj):
        cost = _call(obj, key, plugin.python, robot, **plugin.params)
    else:
        raise InputError(f"{key}: {plugin.python!r} is a {type(obj).__name__}; allowed: {allowed}")
    if not isinstance(cost, Cost):
        raise InputError(f"{key}: {plugin.python!r} returned a {type(cost).__name__}, not a Cost; allowed: {allowed}")
    return cost


def build_resolver(
    plugin: PluginConfig, robot: RobotModel, outer: OuterConfig, cost: Cost | None, dt: float,
    key: str = "outer.method",
) -> Resolver:  # fmt: skip
    """The resolver a ``python:`` plugin names, called as ``(robot, outer, cost, dt, **params)``."""
    obj = load_object(plugin.python, plugin.path, key)
    allowed = "a Resolver subclass or a factory, called as (robot, outer, cost, dt, **params)"
    if isinstance(obj, type) and not issubclass(obj, Resolver):
        raise InputError(f"{key}: {plugin.python!r} is the class {obj.__name__}, not a Resolver; allowed: {allowed}")
    if not callable(obj):
        raise InputError(f"{key}: {plugin.python!r} is a {type(obj).__name__}; allowed: {allowed}")
    resolver = _call(obj, key, plugin.python, robot, outer, cost, dt, **plugin.params)
    if not isinstance(resolver, Resolver):
        raise InputError(
            f"{key}: {plugin.python!r} returned a {type(resolver).__name__}, not a Resolver; allowed: {allowed}"
        )
    return resolver


def load_solver(plugin: PluginConfig, key: str = "outer.solver") -> Any:
    """The solver a plugin names: a callable ``(problem, initvals) -> x`` or an object with ``solve``."""
    obj = load_object(plugin.python, plugin.path, key)
    if plugin.params:
        obj = _call(obj, key, plugin.python, **plugin.params)
    if not (callable(obj) or callable(getattr(obj, "solve", None))):
        raise InputError(
            f"{key}: {plugin.python!r} is a {type(obj).__name__}; allowed: a callable (problem, initvals) -> x "
            "or an object with solve(problem, initvals)"
        )
    return obj
