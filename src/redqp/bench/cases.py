"""What the benchmark measures: its models, their runs, and the outer loops built on them.

Every model tracks a circle with the paper's gains (``K = 35``, ``K_v = 20``), the joint-limit
distance (4) as secondary cost with ``α = −20``, and 1 ms control periods:

- ``paper_arm``: the paper's joint-limit experiment (:func:`redqp.experiments.paper.paper_run`);
- ``planar_N`` (N = 3, 7, 15, 30): a vertical planar chain of 1 m, circle of radius 0.1 m at
  (0.45, 0.3) m;
- ``arm7``: the 7-dof spatial arm, position task, a circle of radius 0.1 m in the plane x = 0.5 m.

The QP outer loops take the joint position limit (``PositionLimit``, γ = 0.95) as their
constraint; the closed-form ones have none; mink gets its configuration limit (γ = 0.95).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from redqp.compose.factories import resolver_factory
from redqp.config.schema import OuterConfig, RunConfig
from redqp.costs import Cost, cost_from_name
from redqp.experiments.paper import paper_run
from redqp.registry import DEFAULT_BACKEND
from redqp.resolvers.base import Resolver
from redqp.resolvers.methods import CLOSED_FORM, METHODS, QP_METHODS
from redqp.resolvers.mink_peer import MinkResolver
from redqp.resolvers.qp import PositionLimit, QPResolver
from redqp.robots.model import RobotModel

FloatArray = NDArray[np.float64]

#: The models, in report order.
MODELS = ("paper_arm", "planar_3", "planar_7", "planar_15", "planar_30", "arm7")

GAIN = 35.0
KV = 20.0
ALPHA = -20.0
COST = "joint_limits"
PERIOD = 1e-3
LIMIT_GAIN = 0.95
_ARM7_HOME_DEG = (0.0, 30.0, 0.0, 75.0, 0.0, 75.0, 0.0)


def planar_links(name: str) -> int | None:
    """``N`` for ``planar_N``, else ``None``."""
    return int(name.split("_")[1]) if name.startswith("planar_") else None


def run_config(
    model: str, method: str = "pseudoinverse", solver: str = DEFAULT_BACKEND, duration: float = 2.0
) -> RunConfig:
    """The run of ``model`` under ``method`` (and ``solver`` for the QP methods and mink)."""
    outer: dict[str, Any] = {"method": method, "solver": solver}
    if METHODS[method].accepted_limits:
        outer["limits"] = [{"type": "position", "gain": LIMIT_GAIN}]
    if model == "paper_arm":
        cfg = paper_run("joint_limits", alpha=ALPHA, **outer)
        return RunConfig.model_validate({**cfg.model_dump(), "name": f"bench-{model}-{method}", "duration": duration})
    outer.update({"K": GAIN, "alpha": ALPHA, "cost": COST})
    settings: dict[str, Any] = {
        "name": f"bench-{model}-{method}",
        "robot": {"builtin": model},
        "inner": {"kv": KV},
        "outer": outer,
        "duration": duration,
        "control_period": PERIOD,
    }
    links = planar_links(model)
    if links is not None:
        # a gently curled chain: the IK seed bends every joint by the same small angle
        settings["trajectory"] = {"type": "circle", "center": [0.45, 0.3], "radius": 0.1, "period": 5.0}
        settings["initial"] = {"ik": {"seed_deg": [90.0 / links] * links}}
    elif model == "arm7":
        settings["trajectory"] = {
            "type": "circle",
            "center": [0.5, 0.0, 0.45],
            "radius": 0.1,
            "period": 5.0,
            "axes": [[0, 1, 0], [0, 0, 1]],
        }
        settings["initial"] = {"ik": {"seed_deg": list(_ARM7_HOME_DEG)}}
    else:
        raise ValueError(f"unknown benchmark model {model!r}; allowed: {list(MODELS)}")
    return RunConfig.model_validate(settings)


@dataclass
class OuterCase:
    """One outer loop measured on a model: its label, method, backend and resolver."""

    label: str
    method: str
    backend: str | None
    resolver: Resolver


def outer_cases(
    robot: RobotModel, backends: Sequence[str], methods: Sequence[str] = CLOSED_FORM + QP_METHODS
) -> tuple[list[OuterCase], Cost]:
    """Every outer loop of the benchmark on one shared robot model, and the cost they use.

    Each method is built as a run config builds it (:func:`~redqp.compose.factories.resolver_factory`
    on the ``outer`` section of :func:`run_config`'s settings: ``K``, ``α``, the cost, a position
    limit for the methods that take limits), so a registered method needs nothing here. Labels
    are ``method`` for the methods without a backend and ``method/backend`` for the others.
    """
    cost = cost_from_name(COST, robot)
    cases: list[OuterCase] = []
    for method in methods:
        spec = METHODS[method]
        for backend in backends if spec.takes_solver else [None]:
            outer: dict[str, Any] = {"method": method, "K": GAIN, "alpha": ALPHA, "cost": COST}
            if backend is not None:
                outer["solver"] = backend
            if spec.accepted_limits:
                outer["limits"] = [{"type": "position", "gain": LIMIT_GAIN}]
            resolver = resolver_factory(method)(robot, OuterConfig.model_validate(outer), cost, PERIOD)
            cases.append(OuterCase(method if backend is None else f"{method}/{backend}", method, backend, resolver))
    return cases, cost


def mink_problem_resolvers(robot: RobotModel, backend: str) -> tuple[QPResolver, MinkResolver]:
    """Mink's IK problem (position task, configuration limit γ = 0.95, no secondary) both ways.

    Returns:
        ``(redqp's qp resolver, mink's MinkResolver)`` on the same robot and backend.
    """
    qp = QPResolver(
        robot, "qp", gain=GAIN, limits=[PositionLimit(gain=LIMIT_GAIN)], control_period=PERIOD, solver=backend
    )
    peer = MinkResolver(robot, gain=GAIN, control_period=PERIOD, solver=backend, configuration_limit_gain=LIMIT_GAIN)
    return qp, peer


def default_kv(n: int) -> FloatArray:
    """The benchmark's inner-loop gain vector."""
    return np.full(n, KV)


def degrees(values: Sequence[float]) -> list[float]:
    """Radians to degrees, as a list (for configs)."""
    return [math.degrees(v) for v in values]
