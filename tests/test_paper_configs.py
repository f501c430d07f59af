"""The paper's experiments are defined once, by the packaged YAML files, and their docs stay true."""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import numpy as np
import pytest

from redqp.compose.build import run
from redqp.config.comparison import load_plan
from redqp.config.loader import load_run_config
from redqp.config.schema import RunConfig
from redqp.errors import ConfigError, InputError
from redqp.experiments import PAPER_EXPERIMENTS, paper_alphas, paper_config_path, paper_run
from redqp.robots import PaperArmParameters

ROOT = Path(__file__).resolve().parents[1]

#: The tightened range of the comparison's `joint_limits_tight` experiment [deg].
TIGHT = {"q3": (-150.0, 130.0)}


def _unnamed(config: RunConfig) -> RunConfig:
    return config.model_copy(update={"name": "x"})


@pytest.mark.parametrize("experiment", PAPER_EXPERIMENTS)
def test_paper_run_is_the_packaged_yaml(experiment: str) -> None:
    """paper_run(e) is what loading src/redqp/experiments/paper_<e>.yaml gives (name aside)."""
    path = paper_config_path(experiment)
    assert path == ROOT / "src" / "redqp" / "experiments" / f"paper_{experiment}.yaml"
    from_file = load_run_config(path)
    assert from_file.experiment == experiment
    assert _unnamed(paper_run(experiment)) == _unnamed(from_file)
    (planned,) = load_plan(path).runs  # `redqp run <file>` sees the same run
    assert _unnamed(planned.config) == _unnamed(from_file)


def test_paper_run_arguments_replace_outer_settings_of_the_file() -> None:
    """α, the method and keyword outer settings replace those keys; everything else is the file's."""
    config = paper_run("joint_limits", -20.0, "qp", solver="osqp", limits=[{"type": "position"}])
    data = load_run_config(paper_config_path("joint_limits")).model_dump()
    data["outer"].update(alpha=-20.0, method="qp", solver="osqp", limits=[{"type": "position"}])
    assert _unnamed(config) == _unnamed(RunConfig.model_validate(data))
    assert config.name == "joint_limits-qp-alpha-20"
    assert paper_run("manipulability").name == "manipulability-pseudoinverse-alpha0"


def test_paper_run_rejects_bad_settings_with_the_key_path() -> None:
    """A bad outer setting is a one-line ConfigError naming `outer.<key>`; a bad name an InputError."""
    with pytest.raises(ConfigError) as info:
        paper_run("joint_limits", K=-1.0)
    assert str(info.value) == (
        "paper_run('joint_limits'): outer.K: -1.0 is out of range; allowed: a number > 0 or a list of numbers > 0"
    )
    with pytest.raises(InputError) as bad_name:
        paper_run("joint_limit")
    assert str(bad_name.value) == (
        "unknown paper experiment 'joint_limit'; allowed: ['joint_limits', 'manipulability', 'potential_energy']"
    )


def _documented_parameters() -> dict[str, str]:
    """``{name: value cell}`` of the rows ``| `name` | value | unit | ...`` of docs/reconstruction.md."""
    text = (ROOT / "docs" / "reconstruction.md").read_text(encoding="utf-8")
    return dict(re.findall(r"^\| `(\w+)` \| ([-0-9., ]+?|true|false) \|", text, flags=re.M))


def test_documented_parameters_are_the_defaults() -> None:
    """Every field of PaperArmParameters is in docs/reconstruction.md's table, with its default value."""
    rows = _documented_parameters()
    defaults = PaperArmParameters()
    assert sorted(rows) == sorted(f.name for f in dataclasses.fields(PaperArmParameters))
    for name, cell in rows.items():
        if cell in ("true", "false"):
            assert getattr(defaults, name) is (cell == "true"), name
            continue
        documented = [float(v) for v in cell.split(",")]
        value = getattr(defaults, name)
        values = list(value) if isinstance(value, tuple) else [value]
        if name in ("q_lower", "q_upper"):
            values = [math.degrees(v) for v in values]
        np.testing.assert_allclose(documented, values, rtol=0, atol=1e-9, err_msg=name)


def test_paper_comparison_covers_the_paper() -> None:
    """Every experiment (and the tightened case) × 4 methods × the paper's α; limits bind only in joint-limit runs."""
    plan = load_plan(ROOT / "comparisons" / "paper" / "comparison.yaml")
    methods = ("pseudoinverse", "qp", "qp_soft", "mink")
    experiments = {**{e: e for e in PAPER_EXPERIMENTS}, "joint_limits_tight": "joint_limits"}
    expected = {
        f"{name}/{method}/alpha={alpha:g}"
        for name, source in experiments.items()
        for method in methods
        for alpha in paper_alphas(source)
    }
    assert set(plan.names()) == expected
    for run_ in plan.runs:
        base = paper_run(experiments[run_.experiment], run_.config.outer.alpha, run_.config.outer.method)
        constrained = run_.config.outer.method != "pseudoinverse" and run_.experiment.startswith("joint_limits")
        assert [lc.type for lc in run_.config.outer.limits] == (["position"] if constrained else [])
        tight = TIGHT if run_.experiment == "joint_limits_tight" else None
        assert run_.config.robot.limits_deg == tight
        same = run_.config.model_copy(update={"name": base.name, "experiment": base.experiment, "robot": base.robot})
        assert same.model_copy(update={"outer": base.outer}) == base


@pytest.mark.slow
def test_the_tightened_joint_binds_under_the_qp() -> None:
    """joint_limits_tight, α = 0: eq. (10) takes q3 past 130°; under `qp` q3 sits at 130° in both turns."""
    data = paper_run("joint_limits", 0.0, "qp", limits=[{"type": "position"}]).model_dump()
    data["robot"]["limits_deg"] = TIGHT
    trace = run(RunConfig.model_validate(data))
    q3 = np.degrees(trace["q"][:, 2])
    at_bound = np.abs(q3 - TIGHT["q3"][1]) < 0.01
    assert q3.max() <= TIGHT["q3"][1] + 1e-3
    for first, last in ((0.0, 10.0), (10.0, 20.0)):  # each turn of the circle
        turn = (trace["t"] >= first) & (trace["t"] < last)
        assert at_bound[turn].sum() > 500  # more than 0.5 s at the bound
    pinv_data = {**data, "outer": {**data["outer"], "method": "pseudoinverse", "limits": []}}
    pinv = run(RunConfig.model_validate(pinv_data))
    assert np.degrees(pinv["q"][:, 2]).max() > TIGHT["q3"][1] + 20.0
