"""Runtime faults: divergence, non-finite numbers, infeasible QPs, failing solvers, singularities, saturation.

A run that goes wrong ends with a status saying what happened and keeps its trace up to the
fault; the other runs of a comparison go on; a QP that cannot be solved follows the documented
fallback and never sends a NaN to the plant.
"""

from __future__ import annotations

import copy
import csv
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from redqp.cli import main
from redqp.compose.build import run as run_config
from redqp.config.schema import RunConfig
from redqp.controllers.velocity import ModelBasedVelocityController
from redqp.errors import SolverError
from redqp.resolvers.base import OuterStep
from redqp.resolvers.pseudoinverse import DampedPseudoinverseResolver, PseudoinverseResolver
from redqp.resolvers.qp import PositionLimit, QPResolver
from redqp.results.metrics import compute_metrics
from redqp.results.traces import load_trace, save_trace
from redqp.robots import paper_arm
from redqp.robots.model import KinematicState
from redqp.simulation.plant import Plant
from redqp.simulation.runner import simulate
from redqp.simulation.trace import Trace
from redqp.trajectories import Circle, Line, TrajectorySample

CONFIGS = Path(__file__).resolve().parents[1] / "src" / "redqp" / "experiments"
JOINT_LIMITS = yaml.safe_load((CONFIGS / "paper_joint_limits.yaml").read_text())
Q0 = np.radians([355.7, 13.8, 125.5])
CIRCLE = Circle([0.30, 0.25], 0.10, 10.0)


def _config(**settings: Any) -> RunConfig:
    """The paper's joint-limit run, shortened to 0.5 s, with nested settings merged in."""
    data = copy.deepcopy(JOINT_LIMITS) | {"duration": 0.5, "transient": 0.1}
    for key, value in settings.items():
        if isinstance(value, dict) and isinstance(data.get(key), dict):
            data[key] = {**data[key], **value}
        else:
            data[key] = value
    return RunConfig.model_validate(data)


def _finite_rows(trace: Trace, name: str) -> bool:
    return bool(np.all(np.isfinite(trace[name])))


# -- divergence and non-finite numbers ------------------------------------------------------------


def test_diverging_plant_stops_and_keeps_its_trace(tmp_path: Path) -> None:
    """An unstable inner loop (Kv T = 5 > 2, no saturation) stops at the speed bound; the rows up to it are kept."""
    trace = run_config(_config(inner={"kv": 5000.0}, plant={"saturate": False}))
    assert (trace.status, trace.detail) == ("diverged", "joint speed above 1000 rad/s at t = 0.007 s")
    assert trace.length == 7
    assert _finite_rows(trace, "q")
    assert _finite_rows(trace, "tau_cmd")
    assert np.max(np.abs(trace["qd"][-1])) > 10.0  # the last row kept already shows the blow-up
    save_trace(trace, tmp_path / "t.npz")
    again = load_trace(tmp_path / "t.npz")
    assert (again.status, again.detail, again.length) == (trace.status, trace.detail, 7)
    metrics = compute_metrics(again, 0.1)
    assert metrics.tracked_s == pytest.approx(0.007)
    assert math.isnan(metrics.rms_error)  # nothing left after the transient: no error metric, not a fake one


class _NaNAfter(PseudoinverseResolver):
    """A resolver that breaks the ``OuterStep`` contract: NaN velocities from its 50th call."""

    def resolve(self, state: KinematicState, ref: TrajectorySample, qd: np.ndarray) -> OuterStep:
        self.calls = getattr(self, "calls", 0) + 1
        step = super().resolve(state, ref, qd)
        return OuterStep(v=np.full(3, np.nan)) if self.calls >= 50 else step


def test_nan_command_never_reaches_the_plant() -> None:
    """A NaN from the outer loop ends the run at that step, before the plant is stepped with it."""
    arm = paper_arm()
    trace = simulate(
        Plant(paper_arm()), arm, _NaNAfter(arm), ModelBasedVelocityController(arm, 3, 20.0), CIRCLE, Q0, 0.5
    )
    assert (trace.status, trace.detail) == ("diverged", "non-finite torque command at t = 0.049 s")
    assert trace.length == 50
    assert np.all(np.isnan(trace["tau_cmd"][-1]))
    assert np.all(np.isfinite(trace["tau_cmd"][:-1]))
    assert np.all(trace["tau_applied"][-1] == 0.0)  # never applied: the row stops at the command
    assert _finite_rows(trace, "q")


class _BrokenEncoder(Plant):
    """A plant whose joint readings become NaN after 0.1 s (a failed encoder)."""

    def measure(self) -> tuple[np.ndarray, np.ndarray]:
        q, qd = super().measure()
        if self.time >= 0.1 - 1e-9:
            q[1] = np.nan
        return q, qd


def test_non_finite_state_stops_the_run() -> None:
    """A non-finite measured state ends the run with its time; every earlier row is finite."""
    arm = paper_arm()
    plant = _BrokenEncoder(paper_arm())
    trace = simulate(
        plant, arm, PseudoinverseResolver(arm), ModelBasedVelocityController(arm, 3, 20.0), CIRCLE, Q0, 0.5
    )
    assert (trace.status, trace.detail) == ("diverged", "non-finite state at t = 0.100 s")
    assert trace.length == 100
    assert _finite_rows(trace, "q")
    assert _finite_rows(trace, "tau_applied")


def test_rejected_torque_is_reported_by_the_plant() -> None:
    """A command MuJoCo would refuse (|τ| > 1e10 N m, no saturation) is applied as zero and named in ``plant.fault``."""
    plant = Plant(paper_arm(), saturate=False)
    plant.reset(Q0)
    assert np.array_equal(plant.step(np.array([1.0, 0.5, 0.1]), 1), [1.0, 0.5, 0.1])
    assert plant.fault is None
    applied = plant.step(np.array([1e12, 0.5, 0.1]), 1)
    assert np.array_equal(applied, np.zeros(3))
    assert plant.fault == (
        "the plant rejected the torque command (non-finite or above 1e10 N m in magnitude) at t = 0.002 s "
        "and applied none"
    )
    plant.reset(Q0)
    assert plant.fault is None


def _rows(path: Path) -> dict[str, dict[str, str]]:
    with path.open(newline="") as fh:
        return {row["run"]: row for row in csv.DictReader(fh)}


@pytest.mark.slow
def test_a_diverging_run_does_not_stop_the_others(tmp_path: Path) -> None:
    """`redqp run --jobs 2`: the unstable run is a `diverged` row with its partial trace, the stable one completes."""
    config = tmp_path / "faults.yaml"
    config.write_text(
        "name: faults\n"
        "experiments:\n"
        "  joint_limits:\n"
        f"    config: {CONFIGS / 'paper_joint_limits.yaml'}\n"
        "    set: {duration: 0.3, transient: 0.1, plant.saturate: false}\n"
        "grid:\n"
        "  inner.kv: {stable: [20, 25, 30], unstable: 5000}\n"
    )
    out = tmp_path / "out"
    assert main(["run", str(config), "--out", str(out), "--jobs", "2"]) == 3  # a run is not ok
    rows = _rows(out / "results.csv")
    good, bad = rows["joint_limits/kv=stable"], rows["joint_limits/kv=unstable"]
    assert good["status"] == "ok"
    assert float(good["tracked_s"]) == pytest.approx(0.3)
    assert (bad["status"], bad["flags"]) == ("diverged", "diverged")
    assert bad["detail"] == "joint speed above 1000 rad/s at t = 0.007 s"
    assert float(bad["tracked_s"]) == pytest.approx(0.007)
    assert load_trace(out / bad["trace"]).length == 7
    assert "2 runs in 1 experiment: 1 ok, 1 diverged, 0 failed." in (out / "report.md").read_text()


# -- infeasible QPs and failing solvers ---------------------------------------------------------------


def test_infeasible_qp_falls_back_at_every_step() -> None:
    """A hard task equality the speed limit cannot meet: each step falls back, the torque stays finite and bounded."""
    trace = run_config(_config(outer={"method": "qp", "limits": [{"type": "velocity", "max": 1e-3}]}))
    metrics = compute_metrics(trace, 0.1)
    assert trace.status == "ok"
    assert metrics.solver_failures == trace.length == 500
    assert _finite_rows(trace, "tau_cmd")
    assert np.max(np.abs(trace["v_d"])) <= 1e-3 + 1e-12  # the fallback is clipped to the limit's box
    soft = compute_metrics(
        run_config(_config(outer={"method": "qp_soft", "limits": [{"type": "velocity", "max": 1e-3}]})), 0.1
    )
    assert soft.solver_failures == 0  # the soft formulation is feasible by construction


def _raise_solver_error(problem: Any, initvals: Any) -> None:
    raise SolverError("licence server unreachable")


@pytest.mark.parametrize(
    ("solver", "status", "last_error"),
    [
        (lambda problem, initvals: None, "fallback:no_solution", "backend '<lambda>' found no solution"),
        (
            lambda problem, initvals: np.full(3, np.nan),
            "fallback:bad_solution",
            "backend '<lambda>': the solution is not finite at indices [0, 1, 2]",
        ),
        (
            lambda problem, initvals: np.zeros(2),
            "fallback:bad_solution",
            "backend '<lambda>': the solution has shape (2,), expected (3,)",
        ),
        (_raise_solver_error, "fallback:solver_error", "licence server unreachable"),
    ],
    ids=["no_solution", "nan_solution", "wrong_shape", "raises"],
)
def test_failing_solver_follows_the_fallback(solver: Any, status: str, last_error: str) -> None:
    """Whatever the backend does wrong, the step is the damped least-squares fallback; the torques stay finite."""
    arm = paper_arm()
    resolver = QPResolver(arm, solver=solver, limits=[PositionLimit()])
    step = resolver.resolve(arm.kinematics(Q0), CIRCLE.sample(0.0), np.zeros(3))
    assert (step.status, step.failed, resolver.last_error) == (status, True, last_error)
    state, ref = arm.kinematics(Q0), CIRCLE.sample(0.0)
    u = ref.xd_dot + 35.0 * (ref.x_d - state.x)
    jac = state.jacobian
    dls = jac.T @ np.linalg.solve(jac @ jac.T + 0.05**2 * np.eye(2), u)  # λ = fallback_damping; the box is slack
    assert np.allclose(step.v, dls, rtol=0.0, atol=1e-12)
    trace = simulate(Plant(paper_arm()), arm, resolver, ModelBasedVelocityController(arm, 3, 20.0), CIRCLE, Q0, 0.2)
    assert trace.status == "ok"
    assert np.all(trace["failed"])
    assert _finite_rows(trace, "tau_cmd")


# -- singular configurations ------------------------------------------------------------------------


def _singular_run(resolver_class: type[PseudoinverseResolver], q_deg: list[float]) -> Trace:
    """0.3 s from a singular configuration of the paper's arm toward a point 1 cm off along the inner normal."""
    arm = paper_arm()
    q0 = np.radians(q_deg)
    x0 = arm.position(q0)
    target = x0 - 0.01 * x0 / np.linalg.norm(x0) if np.linalg.norm(x0) > 0.5 else x0 + np.array([0.0, 0.01])
    return simulate(
        Plant(paper_arm()),
        arm,
        resolver_class(arm, 35.0),
        ModelBasedVelocityController(arm, 3, [20.0, 25.0, 30.0]),
        Line(x0, target, 0.2),
        q0,
        0.3,
    )


@pytest.mark.parametrize("q_deg", [[300.0, 0.0, 0.0], [300.0, 180.0, 0.0], [300.0, 0.0, 180.0]], ids=str)
def test_damped_variant_is_bounded_at_singularities(q_deg: list[float]) -> None:
    """At q2, q3 ∈ {0, π} the damped pseudoinverse keeps v_d and the torque bounded; eq. (10) does not.

    Measured over 0.3 s (damped / undamped): stretched [300°, 0, 0]: |v_d| ≈ 0; the undamped
    solve of ``J Jᵀ v = u`` fails (``J Jᵀ`` exactly singular): the run stops with an ``error:`` status,
    and the damped one does not move either: the target is along the arm, where ``Jᵀ x̃ = 0``, so
    no first-order motion reduces the error (a bounded, honest stall). Folded [300°, 180°, 0] and
    [300°, 0, 180°]: |v_d| up to 11 and 1.1 rad/s, |τ_cmd| up to 1.4e3 and 49 N m, against 7.6e4
    and 3.2e3 rad/s, 4e7 and 6e6 N m undamped (which the motors saturate: reported as saturation).
    """
    damped = _singular_run(DampedPseudoinverseResolver, q_deg)
    assert damped.status == "ok"
    assert np.max(np.abs(damped["v_d"])) < 20.0  # [rad/s]
    assert np.max(np.abs(damped["tau_cmd"])) < 2000.0  # [N m], commanded; the motors apply at most 200
    if q_deg[1:] == [0.0, 0.0]:
        undamped = _singular_run(PseudoinverseResolver, q_deg)
        assert undamped.status == "error"
        assert undamped.detail == (
            "SolverError at t = 0.000 s: J Jᵀ is singular (the Jacobian lost rank at a singular "
            "configuration); eq. (10) is undefined there: use damped_pseudoinverse"
        )
        assert undamped.length == 0
        assert np.max(np.abs(damped["v_d"])) < 1e-12
        return
    undamped = _singular_run(PseudoinverseResolver, q_deg)
    assert undamped.status == "ok"
    assert np.max(np.abs(undamped["tau_cmd"])) > 1000 * np.max(np.abs(damped["tau_cmd"]))
    assert compute_metrics(undamped, 0.0).saturation_fraction > 0.1
    assert np.all(np.abs(undamped["tau_applied"]) <= np.array([200.0, 30.0, 4.0]))


# -- torque saturation ----------------------------------------------------------------------------------


def test_torque_saturation_is_reported() -> None:
    """Torque limits below what the circle needs: the saturated fraction is measured and the applied torque bounded."""
    limits = [36.0, 8.5, 0.53]  # about 90 % of the peaks the nominal run needs (40.4, 9.5, 0.59 N m)
    trace = run_config(_config(duration=2.0, plant={"torque_limits": limits}))
    metrics = compute_metrics(trace, 0.1)
    assert trace.status == "ok"
    assert 0.0 < metrics.saturation_fraction < 1.0
    assert np.all(np.abs(trace["tau_applied"]) <= np.array(limits) + 1e-12)
    assert np.any(np.abs(trace["tau_cmd"]) > np.array(limits))
    nominal = compute_metrics(run_config(_config(duration=2.0)), 0.1)
    assert nominal.saturation_fraction == 0.0
    assert metrics.max_error > nominal.max_error
