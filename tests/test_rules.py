"""The cross-field rules of a run config: raised by the model under the loader's context only."""

from __future__ import annotations

from typing import Any

import pytest
from pydantic import ValidationError

from redqp.config.loader import dotted, schema_problem, validate_run
from redqp.config.rules import RULE_ERROR, RULES_CONTEXT
from redqp.config.schema import RunConfig
from redqp.errors import ConfigError

_BASE: dict[str, Any] = {"trajectory": {"type": "fixed", "point": [1.0, 1.0]}, "initial": {"q_deg": [80, -40, -40]}}


def _error(settings: dict[str, Any]) -> dict[str, Any]:
    with pytest.raises(ValidationError) as caught:
        RunConfig.model_validate(_BASE | settings, context=RULES_CONTEXT)
    (error,) = caught.value.errors(include_url=False)
    return dict(error)


def test_a_broken_rule_is_one_error_with_its_key_path_in_the_context() -> None:
    error = _error({"outer": {"method": "mink", "limits": [{"type": "position"}, {"type": "acceleration"}]}})
    assert error["type"] == RULE_ERROR
    assert error["loc"] == ()
    assert error["ctx"]["path"] == ("outer", "limits", 1, "type")
    assert error["msg"] == "mink has no 'acceleration' limit"
    assert error["ctx"]["allowed"] == "with mink: position, velocity, collision"


def test_rules_in_order_robot_then_timing_then_outer_loop() -> None:
    settings = {"robot": {"joints": ["a"]}, "transient": 30.0, "outer": {"limits": [{"type": "position"}]}}
    assert _error(settings)["ctx"]["path"] == ("robot", "joints")
    assert _error({k: v for k, v in settings.items() if k != "robot"})["ctx"]["path"] == ("transient",)


def test_rules_need_the_context_so_code_may_name_files_relative_to_build() -> None:
    settings = _BASE | {"robot": {"mjcf": "arm.xml", "task": "position"}, "transient": 30.0}
    config = RunConfig.model_validate(settings)
    assert str(config.robot.mjcf) == "arm.xml"
    with pytest.raises(ValidationError) as caught:
        RunConfig.model_validate(settings, context=RULES_CONTEXT)
    problem = schema_problem(RunConfig, caught.value)
    assert problem.message("run.yaml", dotted(problem.loc)) == (
        "run.yaml: robot.mjcf: file 'arm.xml' does not exist; "
        "allowed: an MJCF or URDF file (relative paths are relative to the config file)"
    )


def test_the_loader_applies_the_rules() -> None:
    with pytest.raises(ConfigError) as caught:
        validate_run(_BASE | {"duration": 2.0, "transient": 2.0}, lambda loc: ("run.yaml", dotted(loc)))
    assert (
        str(caught.value)
        == "run.yaml: transient: 2 s is not shorter than duration (2 s); allowed: 0 <= transient < duration"
    )
