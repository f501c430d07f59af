"""The YAML configs of the paper's experiments are the library's `paper_run` (they cannot drift)."""

from __future__ import annotations

from pathlib import Path

import pytest

from redqp.config.comparison import load_plan
from redqp.experiments.paper import PAPER_EXPERIMENTS, paper_alphas, paper_run

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("experiment", sorted(PAPER_EXPERIMENTS))
def test_yaml_equals_paper_run(experiment: str) -> None:
    """configs/paper_<experiment>.yaml loads to the same RunConfig as paper_run(experiment), name aside."""
    plan = load_plan(ROOT / "configs" / f"paper_{experiment}.yaml")
    (run,) = plan.runs
    assert run.experiment == experiment
    assert run.config.model_copy(update={"name": "x"}) == paper_run(experiment).model_copy(update={"name": "x"})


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
    for run in plan.runs:
        base = paper_run(experiments[run.experiment], run.config.outer.alpha, run.config.outer.method)
        constrained = run.config.outer.method != "pseudoinverse" and run.experiment.startswith("joint_limits")
        assert [lc.type for lc in run.config.outer.limits] == (["position"] if constrained else [])
        tight = {"q3": (-150.0, 140.0)} if run.experiment == "joint_limits_tight" else None
        assert run.config.robot.limits_deg == tight
        same = run.config.model_copy(update={"name": base.name, "experiment": base.experiment, "robot": base.robot})
        assert same.model_copy(update={"outer": base.outer}) == base
