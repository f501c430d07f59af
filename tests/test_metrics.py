"""Run metrics of a trace: the transient, the tracking phase, and units."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from redqp.compose.build import run as run_config
from redqp.config.schema import RunConfig
from redqp.results.metrics import compute_metrics
from redqp.robots import paper_arm
from redqp.robots.paper_arm import AnalyticPaperArm, PaperArmParameters
from redqp.simulation.loop import spectral_norm
from redqp.simulation.trace import Trace

_PM = yaml.safe_load(
    (Path(__file__).resolve().parents[1] / "src" / "redqp" / "experiments" / "paper_manipulability.yaml").read_text()
)


def _trace() -> Trace:
    """1 s of approach then 2 s of tracking at 10 ms, with known signals."""
    steps = 300
    trace = Trace.allocate(steps, 3, 2, 2)
    trace.length = steps
    trace.tracking_start = 1.0
    trace.meta = {"control_period": 0.01}
    t = np.arange(steps) * 0.01
    d = trace.data
    d["t"][:] = t
    d["error_norm"][:] = np.where(t < 1.5, 1.0, 1e-3)  # big during the first 0.5 s of tracking
    d["error_norm"][-1] = 2e-3
    d["cost"][:] = t
    d["limit_violation"][:] = np.where(t < 1.0, 5.0, 0.0)  # only during the approach
    d["limit_violation"][250] = 0.02
    d["saturated"][150:200] = True
    d["failed"][[120, 130, 10]] = True
    d["solve_time"][100:] = 20e-6
    return trace


def test_metrics_skip_transient_and_approach() -> None:
    """Errors skip the transient; every other metric covers tracking only, in documented units."""
    m = compute_metrics(_trace(), transient=0.5)
    assert m.max_error == pytest.approx(2e-3)
    assert m.rms_error == pytest.approx(math.sqrt((149 * 1e-6 + 4e-6) / 150))
    assert m.final_error == pytest.approx(2e-3)
    assert (m.cost_initial, m.cost_final) == pytest.approx((1.0, 2.99))
    assert m.max_limit_violation == pytest.approx(0.02)
    assert m.saturation_fraction == pytest.approx(0.25)
    assert m.solver_failures == 2
    assert m.solve_time_median_us == pytest.approx(20.0)
    assert m.tracked_s == pytest.approx(2.0)


def test_zero_transient_counts_the_start() -> None:
    """With no transient the start-up error is in the metrics."""
    assert compute_metrics(_trace(), transient=0.0).max_error == pytest.approx(1.0)


def test_decimated_trace_keeps_exact_metrics() -> None:
    """trace.every = 7 keeps every 7th row; the metrics counted over every step are the undecimated ones, exactly."""
    path = Path(__file__).resolve().parents[1] / "src" / "redqp" / "experiments" / "paper_joint_limits.yaml"
    data = yaml.safe_load(path.read_text()) | {"duration": 0.5, "transient": 0.1, "outer": {"method": "qp", "K": 35.0}}
    full = run_config(RunConfig.model_validate(data))
    thin = run_config(RunConfig.model_validate(data | {"trace": {"every": 7}}))
    assert (full.length, thin.length) == (500, 72)  # rows 0, 7, ..., 497
    assert np.array_equal(thin["q"], full["q"][::7])
    a, b = compute_metrics(full, 0.1).as_dict(), compute_metrics(thin, 0.1).as_dict()
    estimated = {"solve_time_median_us", "solve_time_p99_us", "lyapunov_rising_fraction"}
    # (NaN-aware: the metrics a position task leaves undefined are NaN in both)
    np.testing.assert_equal(
        {k: v for k, v in a.items() if k not in estimated}, {k: v for k, v in b.items() if k not in estimated}
    )
    assert a["max_error"] > 0.0
    assert a["max_jacobian_norm"] > 0.0


@pytest.mark.parametrize(("m", "n"), [(1, 3), (2, 3), (3, 3), (3, 7), (6, 7)])
def test_spectral_norm_matches_the_svd(m: int, n: int) -> None:
    """The closed forms (2 and 3 rows) and the eigensolve give ‖J‖₂ to rounding, also for rank-deficient J."""
    rng = np.random.default_rng(m * 10 + n)
    for k in range(300):
        jac = rng.normal(size=(m, n)) * rng.uniform(1e-3, 10.0)
        if k % 5 == 0 and m > 1:
            jac[-1] = 2.0 * jac[0]  # lost rank
        assert spectral_norm(jac) == pytest.approx(np.linalg.norm(jac, 2), rel=1e-12)


def test_lyapunov_along_the_paper_run() -> None:
    """2 s of the joint-limit run: k_J is the largest ‖J(q)‖₂ met, γ_min = k_J²/(4·35·20), V falls from its start."""
    path = Path(__file__).resolve().parents[1] / "src" / "redqp" / "experiments" / "paper_joint_limits.yaml"
    config = RunConfig.model_validate(yaml.safe_load(path.read_text()) | {"duration": 2.0})
    trace = run_config(config)
    m = compute_metrics(trace, config.transient)
    arm = paper_arm()
    norms = [np.linalg.norm(arm.jacobian(q), 2) for q in trace["q"]]
    assert m.max_jacobian_norm == pytest.approx(max(norms), rel=1e-12)
    assert m.gain_condition_gamma_min == pytest.approx(m.max_jacobian_norm**2 / (4 * 35.0 * 20.0), rel=1e-15)
    gamma = 2 * m.gain_condition_gamma_min
    v_tilde = trace["v_d"] - trace["qd"]
    v = 0.5 * trace["error_norm"] ** 2 + 0.5 * gamma * np.sum(v_tilde**2, axis=1)
    assert (m.lyapunov_initial, m.lyapunov_final) == pytest.approx((v[0], v[-1]), rel=1e-12)
    assert m.lyapunov_final < m.lyapunov_initial
    steady = trace["t"] >= config.transient - 1e-9
    assert m.lyapunov_rising_fraction == pytest.approx(np.mean(np.diff(v[steady]) > 0))


@pytest.mark.parametrize(
    ("lower", "upper", "ranged"),
    [
        ([-math.inf] * 3, [math.inf] * 3, False),  # no joint has a range
        ([-math.inf, -2.6, -math.inf], [math.inf, 2.6, math.inf], True),  # one joint has one
    ],
)
def test_the_violation_is_nan_without_ranges(lower: list[float], upper: list[float], ranged: bool) -> None:
    """An arm whose joints have no range reports no violation (NaN), not 0; one range is enough for a number."""
    trace = _trace()
    trace.meta.update(lower=lower, upper=upper)
    violation = compute_metrics(trace, transient=0.5).max_limit_violation
    assert violation == pytest.approx(0.02) if ranged else math.isnan(violation)


def test_the_paper_arm_without_ranges() -> None:
    """`robot.params.ranges: none`: no joint has a range, the dynamics and the IK windows are unchanged."""
    with_ranges = paper_arm()
    without = paper_arm(PaperArmParameters(ranges=False))
    assert np.all(np.isneginf(without.lower))
    assert np.all(np.isposinf(without.upper))
    assert np.all(np.isfinite(with_ranges.lower))
    q = np.radians([270.0, 175.0, 0.0])
    np.testing.assert_array_equal(without.mass_matrix(q), with_ranges.mass_matrix(q))
    assert without.limit_violation(q) == 0.0 < with_ranges.limit_violation(q)
    ik = AnalyticPaperArm(PaperArmParameters(ranges=False)).inverse_kinematics(0.45, -0.30, -math.pi / 2)
    np.testing.assert_array_equal(ik, AnalyticPaperArm().inverse_kinematics(0.45, -0.30, -math.pi / 2))
    config = RunConfig.model_validate({**_PM, "duration": 0.05, "transient": 0.0})
    assert config.robot.params is not None
    assert config.robot.params.parameters().ranges is False
    assert math.isnan(compute_metrics(run_config(config), transient=0.0).max_limit_violation)
