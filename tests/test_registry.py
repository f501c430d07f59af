"""The registry of methods, limits and costs: every entry builds, and what it promises holds."""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
import pytest
from pydantic import ValidationError

from redqp.compose.build import build, run
from redqp.compose.factories import LIMIT_FACTORIES, resolver_factory
from redqp.config.loader import Problem, schema_problem
from redqp.config.rules import RULES_CONTEXT
from redqp.config.schema import OuterConfig, RunConfig
from redqp.costs import cost_from_name
from redqp.costs.factory import COSTS, cost_direction
from redqp.experiments import paper_run
from redqp.registry import LIMITS, RANGE_LIMITS
from redqp.resolvers.methods import METHODS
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


def test_what_builds_the_entries_names_exactly_the_registry_s_entries() -> None:
    """The factories are keyed by the registry's names: none missing, none the registry does not name."""
    assert list(LIMIT_FACTORIES) == list(LIMITS)


@pytest.mark.parametrize("name", list(METHODS))
def test_every_method_builds_the_resolver_its_spec_names(name: str) -> None:
    """A run of each registered method gets an instance of its spec's resolver class, named as the method."""
    from redqp.robots import paper_arm

    spec = METHODS[name]
    outer: dict[str, Any] = {"method": name, "K": 12.0}
    if spec.accepted_limits:
        outer["limits"] = [{"type": "position"}]
    # a closed-form method's own settings, each given a value other than its default
    given = {key: 1.5 * OuterConfig.model_fields[key].default for key in spec.settings.values()}
    resolver = resolver_factory(name)(paper_arm(), OuterConfig.model_validate(outer | given), None, 1e-3)
    assert type(resolver) is spec.resolver
    assert resolver.method == name
    assert np.all(resolver.gain == 12.0)
    for keyword, key in spec.settings.items():
        assert getattr(resolver, keyword) == given[key]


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
    assert set(spec.promises_limits) <= set(spec.accepted_limits) & set(RANGE_LIMITS)


@pytest.mark.parametrize("name", list(METHODS))
def test_a_method_that_takes_a_solver_calls_the_one_named(name: str) -> None:
    """``outer.solver`` reaches the resolver of a method that takes one and is checked; the others never read it."""
    settings = _settings(name, [])
    settings["outer"]["solver"] = "no_such_backend"  # type: ignore[index]
    if not METHODS[name].takes_solver:
        RunConfig.model_validate(settings, context=RULES_CONTEXT)
        return
    with pytest.raises(ValidationError) as caught:
        RunConfig.model_validate(settings, context=RULES_CONTEXT)
    assert schema_problem(RunConfig, caught.value).loc == ("outer", "solver")
    settings["outer"]["solver"] = "osqp"  # type: ignore[index]
    solver = build(RunConfig.model_validate(settings, context=RULES_CONTEXT)).resolver.solver  # type: ignore[attr-defined]
    assert getattr(solver, "name", solver) == "osqp"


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


def _tightened(method: str, limit: str | None) -> RunConfig:
    """The paper's joint-limit circle at α = 0 with q3's upper limit at 130°: eq. (10) takes q3 to 135°."""
    data = paper_run("joint_limits", alpha=0.0).model_dump()
    data["duration"] = 1.5
    data["robot"]["limits_deg"] = {"q3": [-150.0, 130.0]}
    data["outer"].update(method=method, limits=[] if limit is None else [_LIMIT_SETTINGS[limit]])
    return RunConfig.model_validate(data, context=RULES_CONTEXT)


@functools.cache
def _unlimited_violation() -> float:
    return float(run(_tightened("pseudoinverse", None))["limit_violation"].max())


@pytest.mark.slow
@pytest.mark.parametrize(
    ("method", "limit"), [(m, limit) for m, spec in METHODS.items() for limit in spec.accepted_limits]
)
def test_a_method_keeps_the_joint_ranges_exactly_where_it_promises_to(method: str, limit: str) -> None:
    """On a case where the range binds, a promised limit keeps q inside it, and an unpromised one does not.

    The status follows the promise: a run that promises the ranges and left them would be
    ``limit_violated``; a run that never promised them is not judged by them.
    """
    unlimited = _unlimited_violation()
    assert unlimited > 0.05  # the case binds: eq. (10) leaves the range by ~5°
    config = _tightened(method, limit)
    violation = run(config)["limit_violation"].max()
    promised = limit in METHODS[method].promises_limits
    assert promises_limits(config) == promised
    if promised:
        assert violation <= config.metrics.limit_tolerance
    else:
        assert violation > 0.5 * unlimited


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


_NEW_METHOD = """
import sys
from redqp.resolvers import methods
from redqp.resolvers.pseudoinverse import PseudoinverseResolver


class Copy(PseudoinverseResolver):
    '''Eq. (10) under another name: a closed-form method added from outside.'''

    method = "pinv_copy"


# the one registration line (in redqp/resolvers/methods.py for a built-in), before anything reads the table
methods.METHODS["pinv_copy"] = methods.closed_form(Copy, "eq. (10) again")

from redqp.api import load_config, run_config
from redqp.results.metrics import compute_metrics

config = load_config(sys.argv[1])
copy = config.model_copy(update={"outer": config.outer.model_copy(update={"method": "pinv_copy"})})
copy = type(config).model_validate(copy.model_dump())  # validated by the schema, as a YAML file would be
a, b = compute_metrics(run_config(config), 0.0), compute_metrics(run_config(copy), 0.0)
print(type(config).model_fields["outer"].annotation.model_fields["method"].annotation)
print(a.max_error == b.max_error and a.cost_final == b.cost_final)
"""


def test_a_closed_form_method_is_one_class_and_one_registration_line(tmp_path) -> None:
    """Registered with closed_form, a new Resolver class runs from a config: the schema, factory and run take it."""
    import subprocess
    import sys

    import yaml

    from redqp.experiments import paper_run

    data = paper_run("joint_limits", -20.0, "pseudoinverse").model_dump(mode="json")
    data |= {"duration": 0.3, "transient": 0.0}
    config = tmp_path / "run.yaml"
    config.write_text(yaml.safe_dump(data))
    script = tmp_path / "new_method.py"
    script.write_text(_NEW_METHOD)
    done = subprocess.run([sys.executable, str(script), str(config)], capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr
    allowed, same = done.stdout.strip().splitlines()[-2:]
    assert "'pinv_copy'" in allowed  # the schema's allowed methods include it
    assert same == "True"  # and it runs eq. (10): the pseudoinverse's metrics
