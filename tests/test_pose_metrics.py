"""Errors of a pose task in their own units: the position rows in metres, the orientation in radians."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from redqp.compose.build import run as run_config
from redqp.config.loader import load_run_config
from redqp.config.schema import RunConfig
from redqp.experiments import paper_config_path
from redqp.results.metrics import RunMetrics, compute_metrics, judge
from redqp.simulation.trace import Trace
from redqp.status import RunStatus

GEN3_POSE = Path(__file__).resolve().parents[1] / "configs" / "gen3_pose.yaml"


def _gen3_pose(**changes: Any) -> RunConfig:
    """The Gen3 pose circle of comparisons/arms (pseudoinverse, α = 0), shortened to 1 s."""
    data = load_run_config(GEN3_POSE).model_dump() | {"duration": 1.0, "transient": 0.5} | changes
    data["outer"] = data["outer"] | {"cost": None}
    return RunConfig.model_validate(data)


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (k, 4) quaternions ``(w, x, y, z)``."""
    aw, av, bw, bv = a[:, :1], a[:, 1:], b[:, :1], b[:, 1:]
    return np.hstack([aw * bw - np.sum(av * bv, axis=1, keepdims=True), aw * bv + bw * av + np.cross(av, bv)])


def _angles(q_d: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Rotation angle [rad] of ``q_d q⁻¹`` for unit quaternions: ``2 atan2(‖vec‖, |w|)``."""
    conj = q * np.array([1.0, -1.0, -1.0, -1.0])
    e = _quat_mul(q_d, conj)
    return np.asarray(2.0 * np.arctan2(np.linalg.norm(e[:, 1:], axis=1), np.abs(e[:, 0])))


@pytest.fixture(scope="module")
def pose_trace() -> Trace:
    return run_config(_gen3_pose())


def test_pose_trace_splits_the_error_into_metres_and_radians(pose_trace: Trace) -> None:
    """error_norm is ‖p_d − p‖ and orientation_error the angle of q_d q⁻¹, from quaternion arithmetic."""
    x, x_d = pose_trace["x"], pose_trace["x_d"]
    assert pose_trace.status == "ok"
    np.testing.assert_allclose(pose_trace["error_norm"], np.linalg.norm(x_d[:, :3] - x[:, :3], axis=1), rtol=1e-12)
    angles = _angles(x_d[:, 3:], x[:, 3:])
    np.testing.assert_allclose(pose_trace["orientation_error"], angles, rtol=1e-8, atol=1e-15)
    steady = pose_trace["t"] >= 0.5 - 1e-9
    m = compute_metrics(pose_trace, 0.5)
    assert m.max_error == pytest.approx(pose_trace["error_norm"][steady].max(), rel=1e-15)
    assert m.max_orientation_error == pytest.approx(angles[steady].max(), rel=1e-8)
    assert m.rms_orientation_error == pytest.approx(math.sqrt(np.mean(angles[steady] ** 2)), rel=1e-8)
    assert m.final_orientation_error == pytest.approx(angles[-1], rel=1e-8)
    assert 0.0 < m.max_orientation_error < 1e-3


def test_pose_lyapunov_takes_the_whole_task_error(pose_trace: Trace) -> None:
    """V = ½(‖x̃_p‖² + ‖ω‖²) + ½γ‖ṽ‖²: the mixed-unit ½‖x̃‖² of the analysed function."""
    m = compute_metrics(pose_trace, 0.5)
    gamma = 2.0 * m.gain_condition_gamma_min
    v_tilde = pose_trace["v_d"] - pose_trace["qd"]
    x, x_d = pose_trace["x"], pose_trace["x_d"]
    whole_sq = np.sum((x_d[:, :3] - x[:, :3]) ** 2, axis=1) + _angles(x_d[:, 3:], x[:, 3:]) ** 2
    v = 0.5 * whole_sq + 0.5 * gamma * np.sum(v_tilde**2, axis=1)
    assert (m.lyapunov_initial, m.lyapunov_final) == pytest.approx((v[0], v[-1]), rel=1e-8)


def test_decimated_pose_trace_keeps_exact_orientation_metrics() -> None:
    """trace.every = 7: the orientation metrics (and V's ends) are those of the undecimated run, exactly."""
    full = compute_metrics(run_config(_gen3_pose()), 0.5).as_dict()
    thin = compute_metrics(run_config(_gen3_pose(trace={"every": 7})), 0.5).as_dict()
    estimated = {"solve_time_median_us", "solve_time_p99_us", "lyapunov_rising_fraction"}
    # (NaN-aware: the metrics an unaudited run leaves undefined are NaN in both)
    np.testing.assert_equal(
        {k: v for k, v in full.items() if k not in estimated}, {k: v for k, v in thin.items() if k not in estimated}
    )
    assert full["max_orientation_error"] > 0.0


def test_a_large_orientation_offset_loses_tracking() -> None:
    """Holding 0.3 rad away from the start orientation, with no transient: lost on the orientation alone."""
    config = _gen3_pose(transient=0.0)
    half = 0.15  # half of a 0.3 rad turn about the world z axis, composed on the home orientation
    turn = np.array([[math.cos(half), 0.0, 0.0, math.sin(half)]])
    quat = _quat_mul(turn, np.array([[0.5, 0.5, 0.5, 0.5]]))[0]
    data = config.model_dump()
    data["trajectory"]["orientation"] = {"type": "constant", "quat": quat.tolist()}
    data["metrics"] = {"tracking_tolerance": 1.0}  # the position rows are not what is judged here
    config = RunConfig.model_validate(data)
    trace = run_config(config)
    m = compute_metrics(trace, config.transient)
    assert m.max_orientation_error == pytest.approx(0.3, rel=1e-6)  # the start: it only decays from there
    flags, detail = judge(m, config, trace.status, trace.detail)
    assert flags == {RunStatus.LOST_TRACKING}
    assert detail == "max orientation error 0.3 rad > tolerance 0.001 rad"


def test_pose_detail_names_the_position_error() -> None:
    """A pose run failing both rules names each, each in its own unit."""
    base = dict.fromkeys((f.name for f in RunMetrics.__dataclass_fields__.values()), 0.0)
    metrics = RunMetrics(**base | {"solver_failures": 0, "max_error": 2e-3, "max_orientation_error": 0.01})
    flags, detail = judge(metrics, _gen3_pose())
    assert flags == {RunStatus.LOST_TRACKING}
    assert detail == "max position error 2 mm > tolerance 1 mm; max orientation error 0.01 rad > tolerance 0.001 rad"


def test_paper_run_has_no_orientation_part() -> None:
    """A planar paper run: error_norm is ‖x_d − x‖ to the bit, the orientation trace and metrics NaN."""
    config = load_run_config(paper_config_path("joint_limits")).model_copy(update={"duration": 0.3})
    trace = run_config(config)
    diff = trace["x_d"] - trace["x"]
    assert np.array_equal(trace["error_norm"], [math.sqrt(d.dot(d)) for d in diff])
    assert np.isnan(trace["orientation_error"]).all()
    m = compute_metrics(trace, 0.1)
    assert math.isnan(m.rms_orientation_error)
    assert math.isnan(m.max_orientation_error)
    assert math.isnan(m.final_orientation_error)
    assert m.max_error > 0.0
