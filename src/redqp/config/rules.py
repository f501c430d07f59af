"""The cross-field rules of a run config, raised by :class:`~redqp.config.schema.RunConfig`'s validator.

A broken rule is a :class:`pydantic_core.PydanticCustomError` of type :data:`RULE_ERROR` whose
context holds ``path`` (the key path below the model, e.g. ``("outer", "limits", 0, "type")``),
``what`` (what is wrong) and ``allowed`` (what is allowed), so that the loader renders it like any
other validation error: ``<file>: <key path>: <what>; allowed: <allowed>``.

The rules run only when the validation context asks for them (:data:`RULES_CONTEXT`, as the
loader does): a config built in code may name files relative to a later ``base_dir`` or a solver
only the machine that runs it has.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import TYPE_CHECKING, Any

from pydantic_core import PydanticCustomError

from redqp.registry import installed_solvers
from redqp.resolvers.methods import METHODS, method_spec

if TYPE_CHECKING:
    from redqp.config.schema import RunConfig

#: The error type of a broken rule.
RULE_ERROR = "run_rule"
#: The validation context under which :class:`RunConfig` checks these rules.
RULES_CONTEXT: Mapping[str, Any] = {"rules": True}


def rule_error(path: tuple[str | int, ...], what: str, allowed: str) -> PydanticCustomError:
    """The error of a broken rule at ``path`` (see the module docstring)."""
    return PydanticCustomError(RULE_ERROR, "{what}", {"path": path, "what": what, "allowed": allowed})


def _robot(config: RunConfig) -> Iterator[PydanticCustomError]:
    robot = config.robot
    if robot.mjcf is not None and not robot.mjcf.is_file():
        path = str(robot.mjcf)
        what = f"{path!r} is a directory, not a file" if robot.mjcf.is_dir() else f"file {path!r} does not exist"
        yield rule_error(
            ("robot", "mjcf"),
            what,
            "an MJCF or URDF file (relative paths are relative to the config file)",
        )
    for index, folder in enumerate(robot.package_dirs or ()):
        if not folder.is_dir():
            yield rule_error(
                ("robot", "package_dirs", index),
                f"{str(folder)!r} is not a folder",
                "existing folders (relative paths are relative to the config file)",
            )
    if robot.mjcf is None:
        if robot.site not in (None, "ee"):
            yield rule_error(
                ("robot", "site"),
                f"{robot.site!r} is set but the built-in robots have the fixed site 'ee'",
                "robot.site only with robot.mjcf",
            )
        for key in ("body", "offset", "offset_quat"):
            if getattr(robot, key) is not None:
                yield rule_error(
                    ("robot", key),
                    "is set but the built-in robots have the fixed tool frame, site 'ee'",
                    f"robot.{key} only with robot.mjcf",
                )
        if robot.package_dirs is not None:
            yield rule_error(
                ("robot", "package_dirs"),
                "is set but the built-in robots have no mesh files",
                "robot.package_dirs only with robot.mjcf",
            )
        if robot.joints is not None:
            yield rule_error(
                ("robot", "joints"),
                "is set but the built-in robots have fixed joints",
                "robot.joints only with robot.mjcf",
            )
    if robot.params is not None and (robot.mjcf is not None or robot.builtin != "paper_arm"):
        yield rule_error(
            ("robot", "params"),
            "is set but the robot is not the built-in paper_arm",
            "robot.params only with robot.builtin: paper_arm (and no robot.mjcf)",
        )


def _timing(config: RunConfig) -> Iterator[PydanticCustomError]:
    if config.transient >= config.duration:
        yield rule_error(
            ("transient",),
            f"{config.transient:g} s is not shorter than duration ({config.duration:g} s)",
            "0 <= transient < duration",
        )
    timestep = config.plant.timestep
    ratio = 1.0 if timestep is None else config.control_period / timestep
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:  # the MJCF's timestep is checked at build
        yield rule_error(
            ("control_period",),
            f"{config.control_period:g} s is not a whole multiple of plant.timestep ({timestep:g} s)",
            "a whole multiple of plant.timestep",
        )


def _outer(config: RunConfig) -> Iterator[PydanticCustomError]:
    outer = config.outer
    spec = method_spec(outer.method)
    if outer.limits and not spec.accepted_limits:
        qp = [name for name, m in METHODS.items() if m.accepted_limits and m.family == "qp"]
        peers = [name for name, m in METHODS.items() if m.accepted_limits and m.family != "qp"]
        yield rule_error(
            ("outer", "limits"),
            f"method {spec.name!r} does not use limits",
            f"limits only with the QP methods {', '.join(qp)} and {' and '.join(peers)}",
        )
    for index, limit in enumerate(outer.limits if spec.accepted_limits else ()):  # none: said above
        if limit.type not in spec.accepted_limits:
            yield rule_error(
                ("outer", "limits", index, "type"),
                f"{spec.name} has no {limit.type!r} limit",
                f"with {spec.name}: {', '.join(spec.accepted_limits)}",
            )
    if spec.takes_solver:
        installed = installed_solvers()
        if not isinstance(outer.solver, str):
            if spec.family != "qp":
                yield rule_error(
                    ("outer", "solver"), f"{spec.name} calls a qpsolvers backend, not a solver plugin",
                    ", ".join(installed),
                )  # fmt: skip
        elif outer.solver not in installed:
            yield rule_error(
                ("outer", "solver"), f"{outer.solver!r} is not installed",
                f"{', '.join(installed)}, or 'module:attribute' of a solver function (QP methods)",
            )  # fmt: skip


def broken(config: RunConfig) -> list[PydanticCustomError]:
    """Every broken rule, in the order robot, timing, outer loop; empty when all hold."""
    return [error for rules in (_robot, _timing, _outer) for error in rules(config)]


__all__ = ["RULES_CONTEXT", "RULE_ERROR", "broken", "rule_error"]
