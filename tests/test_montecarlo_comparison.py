"""comparisons/montecarlo: the study's config expands to its 1008 runs, each the intended setting.

The grid is 2 model-error levels × 4 outer loops × α ∈ {−20, 0} × 63 seeds of the paper's
joint-limit experiment (10 s) with sensor noise; a run per error level and outer loop is built
and preflighted as ``redqp run`` does.
"""

from __future__ import annotations

import itertools
from pathlib import Path

from redqp.config.comparison import load_plan
from redqp.execution.execute import preflight

COMPARISON = Path(__file__).resolve().parents[1] / "comparisons" / "montecarlo" / "comparison.yaml"
METHODS = ("pseudoinverse", "damped_pseudoinverse", "qp", "qp_soft")
LEVELS = {"model_10": 0.1, "model_20": 0.2}


def test_the_grid_has_1008_runs() -> None:
    """Every (error level, method, α, seed) once; the run name says which."""
    plan = load_plan(COMPARISON)
    assert len(plan.runs) == 1008
    points = [(r.experiment, r.config.outer.method, r.config.outer.alpha, r.config.seed) for r in plan.runs]
    assert sorted(points) == sorted(itertools.product(LEVELS, METHODS, (-20.0, 0.0), range(63)))
    run = plan.runs[-1]
    assert run.name == "model_20/qp_soft/alpha=0/seed=62"
    assert plan.swept == ("outer.method", "outer.alpha", "seed")


def test_every_run_is_the_intended_setting() -> None:
    """The joint-limit experiment for 10 s, the perturbed inner model at its level, noise, limits on the QP loops."""
    plan = load_plan(COMPARISON)
    for run in plan.runs:
        c = run.config
        level = LEVELS[run.experiment]
        assert (c.duration, c.control_period, c.outer.K, c.outer.cost) == (10.0, 0.001, 35.0, "joint_limits")
        assert c.trajectory.type == "circle"
        assert c.inner.model == "perturbed"
        p = c.inner.perturbation
        assert (p.mass, p.inertia, p.com, p.random) == (level, level, level, True)
        assert (c.plant.sensor.position_noise_deg, c.plant.sensor.velocity_noise_deg) == (0.01, 0.5)
        assert c.trace.every >= 10
        limits = [limit.type for limit in c.outer.limits]
        assert limits == (["position"] if c.outer.method in ("qp", "qp_soft") else [])
    assert plan.report.sections == ["summary", "status", "distributions", "montecarlo", "execution", "metadata"]
    assert plan.report.distributions.metrics == ["max_error", "rms_error", "cost_final", "max_limit_violation"]


def test_one_run_per_level_and_method_preflights() -> None:
    """A run per error level and outer loop (α = 0, seed 0) builds and takes its first outer-loop step."""
    plan = load_plan(COMPARISON)
    chosen = [r for r in plan.runs if r.config.seed == 0 and r.config.outer.alpha == 0.0]
    assert len(chosen) == 8
    assert preflight(plan, chosen, strict=True) == []
