"""The QP outer loops on the plant: limits held on the robot, infeasible tasks survived."""

from __future__ import annotations

import numpy as np
import pytest

from redqp.compose.build import run
from redqp.config.schema import RunConfig
from redqp.experiments.paper import paper_run

pytestmark = pytest.mark.slow

#: Joint 3's tightened range in the paper comparison's tightened-limit case [deg].
TIGHT_Q3_DEG = (-150.0, 130.0)


def _tight(method: str, limits_deg: dict, duration: float = 20.0, **outer) -> RunConfig:
    data = paper_run("joint_limits", 0.0, method, **outer).model_dump()
    data["robot"]["limits_deg"] = limits_deg
    data["duration"] = duration
    return RunConfig.model_validate(data)


def test_constrained_qp_keeps_the_plant_inside_a_limit_the_pseudoinverse_crosses():
    """Tightened q3: eq. (10) exceeds the limit by > 0.1 rad; `qp` stays within 1e-3 rad and tracks (< 1e-4 m)."""
    limits = {"q3": TIGHT_Q3_DEG}
    pinv = run(_tight("pseudoinverse", limits))
    qp = run(_tight("qp", limits, limits=[{"type": "position"}]))
    assert pinv["limit_violation"].max() > 0.1
    assert qp["limit_violation"].max() < 1e-3
    tracking = qp["t"] >= 1.0
    assert qp["error_norm"][tracking].max() < 1e-4
    assert qp["failed"].sum() == 0


def test_infeasible_task_under_limits_runs_to_the_end_with_counted_fallbacks():
    """Ranges too tight for the circle: strict `qp` falls back, counts it, and never sends NaN."""
    limits = {"q1": (350.0, 360.0), "q2": (10.0, 20.0), "q3": (120.0, 130.0)}
    trace = run(_tight("qp", limits, duration=3.0, limits=[{"type": "position"}]))
    assert trace.status == "ok"
    assert trace.length == 3000
    assert trace["failed"].sum() > 100
    assert np.all(np.isfinite(trace["tau_cmd"]))
    assert trace["limit_violation"].max() < 0.05


def test_slack_qp_stays_feasible_and_records_the_slack_when_the_task_is_unreachable():
    """`qp_slack` on the same infeasible case needs no fallback; its slack norm is recorded (> 0)."""
    limits = {"q1": (350.0, 360.0), "q2": (10.0, 20.0), "q3": (120.0, 130.0)}
    trace = run(_tight("qp_slack", limits, duration=3.0, limits=[{"type": "position"}]))
    assert trace.status == "ok"
    assert trace["failed"].sum() == 0
    assert trace["slack"].max() > 1e-3
    assert trace["limit_violation"].max() < 1e-3
