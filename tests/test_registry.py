"""The registry of methods, limits and costs: every entry builds, and what it promises holds."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from redqp.config.build import build
from redqp.config.loader import Problem, schema_problem
from redqp.config.rules import RULES_CONTEXT
from redqp.config.schema import RunConfig
from redqp.costs import cost_from_name
from redqp.registry import COSTS, LIMITS, METHODS, RANGE_LIMITS, SOLVER_METHODS, cost_direction
from redqp.resolvers.pseudoinverse import DampedPseudoinverseResolver, PseudoinverseResolver
from redqp.resolvers.qp import QPResolver
from redqp.results.metrics import promises_limits
from redqp.robots.paper_arm import paper_arm

_LIMIT_SETTINGS = {
    "position": {"type": "position", "gain": 0.5},
    "velocity_damper": {"type": "velocity_damper", "influence_deg": 20.0},
    "velocity": {"type": "velocity", "max": 2.0},
    "acceleration": {"type": "acceleration", "max": 50.0},
    "collision": {"type": "collision", "distance": 0.01},
}


def _settings(method: str, limits: list[str]) -> dict[str, object]:
    return {
        "trajectory": {"type": "fixed", "point": [1.0, 1.0]},
        "initial": {"q_deg": [80.0, -40.0, -40.0]},
        "duration": 0.01,
        "transient": 0.0,
        "outer": {"method": method, "limits": [_LIMIT_SETTINGS[t] for t in limits]},
    }


def _config(method: str, limits: list[str]) -> RunConfig:
    return RunConfig.model_validate(_settings(method, limits), context=RULES_CONTEXT)


def _broken_rule(method: str, limits: list[str]) -> Problem:
    with pytest.raises(ValidationError) as caught:
        _config(method, limits)
    return schema_problem(RunConfig, caught.value)


@pytest.mark.parametrize("name", list(METHODS))
def test_every_method_builds_with_every_limit_it_accepts(name: str) -> None:
    spec = METHODS[name]
    config = _config(name, list(spec.accepted_limits))
    resolver = build(config).resolver
    expected = {"pseudoinverse": PseudoinverseResolver, "damped_pseudoinverse": DampedPseudoinverseResolver}
    if spec.family == "qp":
        assert isinstance(resolver, QPResolver)
        assert len(resolver.limits) == len(spec.accepted_limits)
    elif name in expected:
        assert type(resolver) is expected[name]
    assert spec.takes_solver == (name in SOLVER_METHODS)
    assert set(spec.promises_limits) <= set(spec.accepted_limits) & set(RANGE_LIMITS)


@pytest.mark.parametrize("name", [m for m in METHODS if set(METHODS[m].accepted_limits) != set(LIMITS)])
def test_a_limit_a_method_cannot_express_is_refused_where_it_is_written(name: str) -> None:
    spec = METHODS[name]
    refused = next(t for t in LIMITS if t not in spec.accepted_limits)
    problem = _broken_rule(name, [refused])
    if spec.accepted_limits:
        assert problem.loc == ("outer", "limits", 0, "type")
        assert problem.allowed == f"with {name}: {', '.join(spec.accepted_limits)}"
    else:
        assert problem.loc == ("outer", "limits")


@pytest.mark.parametrize("name", list(METHODS))
def test_promises_limits_follows_the_registry(name: str) -> None:
    spec = METHODS[name]
    for limit in spec.accepted_limits:
        assert promises_limits(_config(name, [limit])) == (limit in spec.promises_limits)
    assert not promises_limits(_config(name, []))


def test_limit_bounds_without_max_name_their_key() -> None:
    config = RunConfig.model_validate(
        {
            **_config("qp", []).model_dump(),
            "outer": {"method": "qp", "limits": [{"type": "position"}, {"type": "velocity"}]},
        }
    )
    with pytest.raises(Exception, match=r"^outer\.limits\[1\]\.max: the velocity limit needs 'max' \[rad/s\]$"):
        build(config)


@pytest.mark.parametrize("name", list(COSTS))
def test_every_cost_builds_with_its_unit(name: str) -> None:
    cost = cost_from_name(name, paper_arm())
    assert cost.unit == COSTS[name].unit
    assert np.isfinite(cost.value(paper_arm(), np.radians([80.0, -40.0, -40.0])))


def test_cost_directions_in_words() -> None:
    assert {name: cost_direction(name) for name in COSTS} == {
        "joint_limits": "lower is farther from the joint limits (better)",
        "potential_energy": "neither way is better: the sign of α chooses the direction",
        "manipulability": "higher is farther from singularities (better)",
        "obstacle_distance": "lower is farther from the obstacles (better)",
    }
    assert cost_direction(None) == ""
    assert cost_direction("custom") == ""
