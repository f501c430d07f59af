"""Built-in robots by name: ``paper_arm``, ``arm7`` and ``planar_N`` (N ≥ 2 links)."""

from __future__ import annotations

import re
from collections.abc import Mapping
from types import MappingProxyType
from typing import Protocol

from redqp.errors import ModelError
from redqp.robots.arm7 import arm7
from redqp.robots.model import RobotModel
from redqp.robots.paper_arm import paper_arm
from redqp.robots.planar import planar_chain
from redqp.robots.taskspace import TaskSpace

_PLANAR_NAME = re.compile(r"planar_([1-9][0-9]*)")
_PLANAR_PATTERN = "planar_N"
_PLANAR_MIN_LINKS = 2


class RobotBuilder(Protocol):
    """Builds a robot model for an optional task space (``None``: the robot's default task)."""

    def __call__(self, *, task: TaskSpace | None = None) -> RobotModel: ...


#: The robots with a fixed name; ``planar_N`` is resolved by :func:`builtin_robot`.
BUILTIN_ROBOTS: Mapping[str, RobotBuilder] = MappingProxyType({"arm7": arm7, "paper_arm": paper_arm})


def builtin_robot_names() -> list[str]:
    """Names accepted by :func:`builtin_robot`; ``planar_N`` stands for any N ≥ 2."""
    return [*sorted(BUILTIN_ROBOTS), _PLANAR_PATTERN]


def builtin_robot(name: str, task: TaskSpace | None = None) -> RobotModel:
    """Build a built-in robot by name.

    Args:
        name: ``paper_arm``, ``arm7``, or ``planar_N`` for an N-link planar chain (N ≥ 2) with
            the default links of :func:`~redqp.robots.planar.default_planar_links`.
        task: Task space; ``None`` for the robot's default.

    Raises:
        ModelError: When the name is not one of the above.
    """
    if name in BUILTIN_ROBOTS:
        return BUILTIN_ROBOTS[name](task=task)
    match = _PLANAR_NAME.fullmatch(name)
    if match and int(match.group(1)) >= _PLANAR_MIN_LINKS:
        return planar_chain(int(match.group(1)), task=task)
    raise ModelError(
        f"unknown built-in robot {name!r}; allowed: {builtin_robot_names()} "
        f"({_PLANAR_PATTERN} with N ≥ {_PLANAR_MIN_LINKS} links)"
    )
