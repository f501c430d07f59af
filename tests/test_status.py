"""Which statuses a run earns: tolerances of the `metrics:` section, methods that promise limits, MuJoCo warnings."""

from __future__ import annotations

import copy
import dataclasses
import math
from pathlib import Path
from typing import Any

import pytest
import yaml

from redqp.compose.build import run as run_config
from redqp.config.schema import RunConfig
from redqp.results.metrics import RunMetrics, compute_metrics, judge, promises_limits
from redqp.results.traces import load_trace, save_trace
from redqp.status import RunStatus, format_flags, primary

CONFIGS = Path(__file__).resolve().parents[1] / "src" / "redqp" / "experiments"
JOINT_LIMITS = yaml.safe_load((CONFIGS / "paper_joint_limits.yaml").read_text())
#: A run that tracked: micrometre errors, inside its ranges, no fallback, 20 s at 1 ms.
GOOD = RunMetrics(1e-6, 2e-6, 1e-6, 0.1, 0.1, 0.0, 0.0, 0, 5.0, 10.0, 20.0)


def _config(**settings: Any) -> RunConfig:
    data = copy.deepcopy(JOINT_LIMITS) | {"duration": 0.5, "transient": 0.1}
    for key, value in settings.items():
        if isinstance(value, dict) and isinstance(data.get(key), dict):
            data[key] = {**data[key], **value}
        else:
            data[key] = value
    return RunConfig.model_validate(data)


QP_LIMITED = _config(outer={"method": "qp", "limits": [{"type": "position"}]})


def test_a_good_run_is_ok_with_no_detail() -> None:
    """Nothing exceeded: no flag, empty detail, primary ok, flags column 'ok'."""
    flags, detail = judge(GOOD, QP_LIMITED)
    assert (flags, detail) == (frozenset(), "")
    assert (primary(flags), format_flags(flags)) == (RunStatus.OK, "ok")


def test_lost_tracking_above_the_tolerance() -> None:
    """A max error of 1.85 m against the default 1 mm: lost_tracking, with both lengths in words."""
    flags, detail = judge(dataclasses.replace(GOOD, max_error=1.85), _config())
    assert flags == {RunStatus.LOST_TRACKING}
    assert detail == "max error 1.85 m > tolerance 1 mm"
    looser = _config(metrics={"tracking_tolerance": 2.0})
    assert judge(dataclasses.replace(GOOD, max_error=1.85), looser) == (frozenset(), "")


def test_limits_count_only_for_methods_that_promise_them() -> None:
    """0.37 rad beyond a range: limit_violated for qp + position, not for the pseudoinverse or a velocity bound."""
    beyond = dataclasses.replace(GOOD, max_limit_violation=0.37)
    assert judge(beyond, QP_LIMITED) == (
        {RunStatus.LIMIT_VIOLATED},
        "joint range exceeded by 0.37 rad > tolerance 0.001 rad",
    )
    assert judge(beyond, _config()) == (frozenset(), "")
    speed_only = _config(outer={"method": "qp", "limits": [{"type": "velocity", "max": 3.0}]})
    assert not promises_limits(speed_only)
    assert promises_limits(_config(outer={"method": "qp_soft", "limits": [{"type": "velocity_damper"}]}))
    assert promises_limits(_config(outer={"method": "mink", "limits": [{"type": "position"}]}))
    assert not promises_limits(_config(outer={"method": "mink", "limits": [{"type": "velocity_damper"}]}))
    assert judge(dataclasses.replace(GOOD, max_limit_violation=1e-3), QP_LIMITED) == (frozenset(), "")


def test_solver_degraded_above_the_fallback_fraction() -> None:
    """Over 20 000 steps (20 s at 1 ms) 200 fallbacks are 1 % (ok), 201 are not."""
    assert judge(dataclasses.replace(GOOD, solver_failures=200), QP_LIMITED) == (frozenset(), "")
    flags, detail = judge(dataclasses.replace(GOOD, solver_failures=201), QP_LIMITED)
    assert flags == {RunStatus.SOLVER_DEGRADED}
    assert detail == "solver fell back on 201 of 20000 steps (1.0% > 1.0%)"


def test_every_status_that_applies_is_carried() -> None:
    """A diverged run that also lost tracking carries both; its primary status is diverged."""
    bad = dataclasses.replace(GOOD, max_error=0.01, solver_failures=5000)
    flags, detail = judge(bad, QP_LIMITED, RunStatus.DIVERGED, "non-finite state at t = 0.100 s")
    assert flags == {RunStatus.DIVERGED, RunStatus.LOST_TRACKING, RunStatus.SOLVER_DEGRADED}
    assert format_flags(flags) == "diverged;lost_tracking;solver_degraded"
    assert primary(flags) is RunStatus.DIVERGED
    assert detail.startswith("non-finite state at t = 0.100 s; max error 10 mm > tolerance 1 mm; solver fell back")


def test_empty_metrics_earn_no_threshold_status() -> None:
    """A run with no tracking step (NaN metrics) is judged only by how it ended."""
    assert judge(RunMetrics.empty(), _config(), RunStatus.ERROR, "boom") == ({RunStatus.ERROR}, "boom")


def test_mujoco_warning_becomes_the_detail_not_stderr(capfd: pytest.CaptureFixture[str]) -> None:
    """control_period 0.5 s (K·T = 17.5): diverged; MuJoCo's own QACC warning is in the detail, stderr stays empty."""
    trace = run_config(_config(control_period=0.5, duration=4.0))
    assert trace.status is RunStatus.DIVERGED
    assert trace.detail.startswith("MuJoCo reported unstable accelerations at t = 1.000 s; MuJoCo: Nan, Inf or huge")
    assert capfd.readouterr().err == ""
    flags, _ = judge(compute_metrics(trace, 0.1), _config(control_period=0.5, duration=4.0), trace.status)
    assert RunStatus.DIVERGED in flags


def test_old_trace_status_strings_load(tmp_path: Path) -> None:
    """A trace saved with the former one-string status ("diverged: why") loads as status + detail."""
    trace = run_config(_config(duration=0.05))
    save_trace(trace, tmp_path / "t.npz")
    import json

    import numpy as np

    with np.load(tmp_path / "t.npz") as npz:
        arrays = {k: npz[k] for k in npz.files}
    header = json.loads(str(arrays["__header__"]))
    header = {k: header[k] for k in ("tracking_start", "meta")} | {"status": "diverged: joint speed at t = 1 s"}
    arrays["__header__"] = np.array(json.dumps(header))
    del arrays["jacobian_norm"]
    np.savez(tmp_path / "old.npz", **arrays)
    old = load_trace(tmp_path / "old.npz")
    assert (old.status, old.detail, old.summary) == (RunStatus.DIVERGED, "joint speed at t = 1 s", {})
    assert math.isnan(compute_metrics(old, 0.01).max_jacobian_norm)
    assert compute_metrics(old, 0.01).max_error == compute_metrics(trace, 0.01).max_error
