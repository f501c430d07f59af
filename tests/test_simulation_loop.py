"""The control loop: one period per step, the approach as a mode of it, and simulate recording its steps."""

from __future__ import annotations

import math

import numpy as np
import pytest

from redqp.controllers.velocity import ModelBasedVelocityController
from redqp.errors import SolverError
from redqp.resolvers.base import OuterStep
from redqp.resolvers.pseudoinverse import PseudoinverseResolver
from redqp.robots import paper_arm
from redqp.robots.model import KinematicState
from redqp.robots.paper_arm import AnalyticPaperArm
from redqp.simulation.loop import RECORDED, STAGES, STEPPED, ApproachPhase, ControlLoop, StepFault, StepRecord
from redqp.simulation.plant import Plant
from redqp.simulation.runner import simulate
from redqp.simulation.tally import TALLIED, Tally
from redqp.simulation.trace import FIELDS
from redqp.status import RunStatus
from redqp.trajectories import Circle, TrajectorySample

Q0 = np.radians([355.7, 13.8, 125.5])
CIRCLE = Circle([0.30, 0.25], 0.10, 10.0)
START = np.radians([270.0, 0.0, 0.0])


def _loop(approach: ApproachPhase | None = None, torque_limits: list[float] | None = None) -> ControlLoop:
    arm = paper_arm()
    plant = Plant(paper_arm(), torque_limits=torque_limits)
    inner = ModelBasedVelocityController(arm, 3, [20.0, 25.0, 30.0])
    return ControlLoop(plant, arm, PseudoinverseResolver(arm, gain=35.0), inner, CIRCLE, Q0, 1e-3, approach)


def _records(loop: ControlLoop, steps: int) -> list[StepRecord]:
    loop.reset()
    out = []
    for k in range(steps):
        rec = loop.step(k)
        assert isinstance(rec, StepRecord)
        assert rec.fault is None
        out.append(rec)
    return out


def test_simulate_records_every_nth_step_of_the_loop_and_tallies_the_tracking_ones() -> None:
    """The trace holds exactly the loop's records at k = 0, 3, 6, …; the tally only its tracking steps."""
    approach = ApproachPhase(START, duration=0.05)
    records = _records(_loop(approach), 250)
    arm = paper_arm()
    trace = simulate(
        Plant(paper_arm()), arm, PseudoinverseResolver(arm, gain=35.0),
        ModelBasedVelocityController(arm, 3, [20.0, 25.0, 30.0]), CIRCLE, Q0, 0.2, 1e-3, approach,
        transient=0.05, every=3,
    )  # fmt: skip
    kept = records[::3]
    assert trace.length == len(kept) == 84
    for name in (*RECORDED, *STEPPED):  # the trace's fields, named as the record's (the wall time aside)
        if name == "solve_time":
            continue
        assert np.array_equal(trace[name], np.array([getattr(r, name) for r in kept]), equal_nan=True), name
    # the summary counts every tracking step, the 2 of each 3 the trace does not keep included
    tracked = [r for r in records if r.tracking]
    tally = Tally(1, 0.05, 0.05, False)
    tally.count_rows({name: np.array([getattr(r, name) for r in tracked])[:, None] for name in TALLIED}, [len(tracked)])
    np.testing.assert_equal(trace.summary, tally.as_dict())  # NaN equals NaN here (no orientation rows)
    assert trace.tracking_start == 0.05
    assert [r.tracking for r in records[49:51]] == [False, True]


def test_the_approach_mode_is_pd_plus_gravity_towards_q0() -> None:
    """While approaching: ``v_d = 0`` and ``τ = Kp (q0 − q) − Kd q̇ + g(q)`` (g of the analytic model)."""
    kp, kd = 400.0, 40.0
    records = _records(_loop(ApproachPhase(START, duration=0.3, kp=kp, kd=kd)), 300)
    analytic = AnalyticPaperArm()
    assert np.array_equal(records[0].q, START)
    assert np.array_equal(records[0].qd, np.zeros(3))
    for r in records:
        expected = kp * (Q0 - r.q) - kd * r.qd + analytic.gravity(r.q)
        assert r.tau_cmd == pytest.approx(expected, rel=1e-9, abs=1e-9)
        assert not r.tracking
        assert np.array_equal(r.v_d, np.zeros(3))
    # the trajectory's clock starts with tracking: the approach samples it at negative times
    assert np.array_equal(records[0].x_d, CIRCLE.sample(-0.3).x_d)
    assert records[-1].t == pytest.approx(0.299)


def test_the_stage_hook_names_each_part_of_a_period_in_order() -> None:
    """A tracking period reports every stage of STAGES; an approach period has no outer stage."""
    loop = _loop(ApproachPhase(START, duration=0.002))
    seen: list[str] = []
    loop.on_stage = seen.append
    loop.reset()
    loop.step(0)
    assert seen == [s for s in STAGES if s != "outer"]
    seen.clear()
    loop.step(2)
    assert tuple(seen) == STAGES


def test_saturation_is_the_clipped_command() -> None:
    """``applied = clip(τ, ±τ_max)`` and ``saturated`` says whether any joint was clipped."""
    limits = [38.0, 30.0, 10.0]  # joint 1 needs up to 40.6 N m at the start, 32.6 N m after 0.3 s
    records = _records(_loop(torque_limits=limits), 300)
    flags = [r.saturated for r in records]
    assert any(flags)
    assert not all(flags)
    for r in records:
        assert r.tau_applied is not None
        assert np.array_equal(r.tau_applied, np.clip(r.tau_cmd, -np.array(limits), limits))
        assert r.saturated == bool(np.any(r.tau_applied != r.tau_cmd))


def test_a_state_too_fast_ends_the_period_before_any_command() -> None:
    arm = paper_arm()
    plant = Plant(paper_arm())
    loop = ControlLoop(plant, arm, PseudoinverseResolver(arm), ModelBasedVelocityController(arm, 3, 20.0), CIRCLE, Q0)
    loop.reset()
    plant.data.qvel[1] = 1.5e3
    assert loop.step(7) == StepFault(RunStatus.DIVERGED, "joint speed above 1000 rad/s at t = 0.007 s")


class _FailingResolver(PseudoinverseResolver):
    def resolve(self, state: KinematicState, ref: TrajectorySample, qd: np.ndarray) -> OuterStep:
        raise SolverError("no solution\n  (the backend gave up)")


def test_a_controller_error_ends_the_period_with_its_message() -> None:
    arm = paper_arm()
    inner = ModelBasedVelocityController(arm, 3, 20.0)
    loop = ControlLoop(Plant(paper_arm()), arm, _FailingResolver(arm), inner, CIRCLE, Q0)
    loop.reset()
    assert loop.step(3) == StepFault(RunStatus.ERROR, "SolverError at t = 0.003 s: no solution (the backend gave up)")


def test_the_task_error_is_the_norm_of_the_task_error_vector() -> None:
    """A planar task: the position norm of the error vector, no orientation part (NaN)."""
    loop = _loop()
    ref = CIRCLE.sample(0.0)
    x = ref.x_d + np.array([0.003, -0.004])
    error, orientation = loop.task_error(ref, x)
    assert error == pytest.approx(0.005, rel=1e-12)
    assert math.isnan(orientation)
    assert loop.task_error(ref, ref.x_d)[0] == 0.0


def test_the_record_and_the_trace_share_one_field_list() -> None:
    """Every trace field but the audit's distance is a record field of the same name; the tally reads record fields."""
    assert set(RECORDED) | set(STEPPED) | {"min_distance"} == set(FIELDS)
    assert set(TALLIED) <= set(StepRecord._fields)
    assert StepRecord._fields[: len(RECORDED)] == RECORDED  # the runner writes the record's leading fields
