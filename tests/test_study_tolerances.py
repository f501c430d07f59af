"""The robustness and Monte Carlo studies judge tracking by their own stated tolerance.

Both take the paper's joint-limit circle (radius 0.1 m) and set ``metrics.tracking_tolerance`` to
a tenth of it. Judged by it, the committed results of each study (whose error metrics do not
depend on the tolerance) say which runs really left the path: in the robustness study exactly the
runs of the tightest torque limits, in the Monte Carlo study a few brief excursions; the default
1 mm marks most of both studies lost.
"""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

import pytest

from redqp.config.comparison import load_plan
from redqp.results.metrics import RunMetrics, judge
from redqp.results.table import read_table
from redqp.status import RunStatus

ROOT = Path(__file__).resolve().parents[1] / "comparisons"
STUDIES = ("robustness", "montecarlo")


def _rejudged(study: str, tolerance: float | None = None) -> dict[str, frozenset[RunStatus]]:
    """Each committed run's flags, judged again from its metrics by its config (or by ``tolerance``)."""
    plan = load_plan(ROOT / study / "comparison.yaml")
    table = read_table(ROOT / study / "results.csv").set_index("run")
    names = [f.name for f in fields(RunMetrics)]
    out = {}
    for run in plan.runs:
        row = table.loc[run.name]
        config = run.config
        if tolerance is not None:
            config = config.model_copy(
                update={"metrics": config.metrics.model_copy(update={"tracking_tolerance": tolerance})}
            )
        metrics = RunMetrics(**{name: row[name] for name in names if name in row})
        out[run.name] = judge(metrics, config)[0]
    return out


@pytest.mark.parametrize("study", STUDIES)
def test_each_study_states_a_tenth_of_the_radius(study: str) -> None:
    """Every run of the study has tracking_tolerance = radius / 10 = 1 cm, the file says why."""
    path = ROOT / study / "comparison.yaml"
    plan = load_plan(path)
    assert {(r.config.metrics.tracking_tolerance, r.config.trajectory.radius) for r in plan.runs} == {(0.01, 0.1)}  # type: ignore[union-attr]
    assert "a tenth of the circle's 0.1 m radius" in path.read_text(encoding="utf-8")


def test_the_robustness_study_loses_only_the_tightest_torque_limits() -> None:
    """Model errors, friction and sensors degrade tracking below 1 cm; the tightest torque limits leave the path."""
    lost = {name for name, flags in _rejudged("robustness").items() if RunStatus.LOST_TRACKING in flags}
    assert lost == {name for name in _rejudged("robustness") if name.startswith("torque_limits_tight/")}
    assert len(lost) == 10
    at_default = _rejudged("robustness", tolerance=1e-3)
    assert sum(RunStatus.LOST_TRACKING in f for f in at_default.values()) > len(at_default) / 2  # the default: most


def test_the_monte_carlo_study_loses_a_few_brief_excursions() -> None:
    """At 1 cm under 1 % of the 1008 runs are lost, each with an RMS error far below the tolerance."""
    table = read_table(ROOT / "montecarlo" / "results.csv").set_index("run")
    judged = _rejudged("montecarlo")
    lost = [name for name, flags in judged.items() if RunStatus.LOST_TRACKING in flags]
    assert 0 < len(lost) < 0.01 * len(judged)
    assert all(table.loc[name, "rms_error"] < 0.3 * 0.01 for name in lost)
    limit_violated = [name for name, flags in judged.items() if flags == {RunStatus.LIMIT_VIOLATED}]
    assert limit_violated
    assert all("/qp" in name for name in limit_violated)
