"""comparisons/arms: every run of the published-arm comparison builds; a representative few track.

The comparison (Menagerie's UR5e and Kinova Gen3 on their own physics, five outer loops, α = 0
and a manipulability α > 0) is preflighted as ``redqp run`` does. Three of its runs are then
simulated for 1.5 s (error metrics after 1 s): the UR5e under the strict QP with the
joint-position limit, the Gen3 pose task under eq. (10) with α > 0, and the Gen3 under mink
with its configuration limit. Each must track to ≤ 1e-4 m (pose: also ≤ 1e-4 rad), never
saturate a motor, and stay inside the joint ranges.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from redqp.compose.build import RunSetup, build
from redqp.config.comparison import load_plan
from redqp.config.plan import PlannedRun
from redqp.execution.execute import preflight
from redqp.robots.taskspace import Pose
from redqp.simulation.trace import Trace

COMPARISON = Path(__file__).resolve().parents[1] / "comparisons" / "arms" / "comparison.yaml"
METHODS = {"pseudoinverse", "damped_pseudoinverse", "qp", "qp_soft", "mink"}
DURATION = 1.5  # [s]
TRANSIENT = 1.0  # [s]
BOUND = 1e-4  # [m], and [rad] for the orientation of a pose


def _runs() -> dict[str, PlannedRun]:
    return {run.name: run for run in load_plan(COMPARISON).runs}


def test_every_run_of_the_arms_comparison_builds() -> None:
    """40 runs: 4 experiments x 5 outer loops x α ∈ {0, 100}, each built and its first QP step solved."""
    plan = load_plan(COMPARISON)
    preflight(plan, plan.runs)
    assert len(plan.runs) == 40
    assert {run.experiment for run in plan.runs} == {"ur5e_position", "gen3_position", "gen3_pose", "panda_position"}
    assert {run.config.outer.method for run in plan.runs} == METHODS
    assert {run.config.outer.alpha for run in plan.runs} == {0.0, 100.0}
    for run in plan.runs:
        limited = run.config.outer.method in ("qp", "qp_soft", "mink")
        assert [lc.type for lc in run.config.outer.limits] == (["position"] if limited else [])


def _simulate(run: PlannedRun) -> tuple[RunSetup, Trace]:
    setup = build(run.config)
    return setup, setup.simulate(DURATION)


def _errors(setup: RunSetup, trace: Trace) -> tuple[float, float]:
    """The largest position error [m] and orientation error [rad] (0 for a position task) after the transient."""
    steady = trace["t"] >= trace.tracking_start + TRANSIENT - 1e-9
    robot = setup.robot
    if not isinstance(robot.task, Pose):
        return float(trace["error_norm"][steady].max()), 0.0
    errors = np.array([robot.task.error(xd, x) for xd, x in zip(trace["x_d"][steady], trace["x"][steady], strict=True)])
    return float(np.linalg.norm(errors[:, :3], axis=1).max()), float(np.linalg.norm(errors[:, 3:], axis=1).max())


@pytest.mark.slow
@pytest.mark.parametrize(
    "name", ["ur5e_position/qp/alpha=100", "gen3_pose/pseudoinverse/alpha=100", "gen3_position/mink/alpha=100"]
)
def test_representative_runs_track_to_a_tenth_of_a_millimetre_unsaturated_inside_the_ranges(name: str) -> None:
    """The file's physics and torque limits, the exact model: ≤ 1e-4 m after 1 s, no saturation, no violation."""
    setup, trace = _simulate(_runs()[name])
    assert trace.status == "ok"
    position_error, orientation_error = _errors(setup, trace)
    assert position_error <= BOUND
    assert orientation_error <= BOUND
    assert not trace["saturated"].any()
    assert trace["limit_violation"].max() == 0.0
    assert all(setup.robot.within_limits(q) for q in trace["q"])


@pytest.mark.slow
def test_positive_alpha_raises_the_manipulability_without_costing_tracking() -> None:
    """Gen3 position task, eq. (10): after 1.5 s α = 100 has w over 5 % above α = 0, the error within 5 % of it.

    (Measured: +10.5 % at 1.5 s, errors 14.0 and 14.5 µm. The pose task has almost nothing to
    gain: at home ∇w is nearly orthogonal to its one-dimensional self-motion, ‖N∇w‖ = 0.3 % of ‖∇w‖.)
    """
    runs = _runs()
    results = {alpha: _simulate(runs[f"gen3_position/pseudoinverse/alpha={alpha}"]) for alpha in (0, 100)}
    final_w = {alpha: trace["cost"][trace.length - 1] for alpha, (_, trace) in results.items()}
    assert final_w[100] > 1.05 * final_w[0]
    error = {alpha: _errors(*result)[0] for alpha, result in results.items()}
    assert error[100] <= 1.05 * error[0]
