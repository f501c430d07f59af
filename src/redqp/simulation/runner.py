"""The closed loop: outer resolver → inner controller → plant, one control period at a time."""

from __future__ import annotations

import contextlib
import math
import operator
from collections.abc import Callable, Iterator
from typing import Any

import mujoco
import numpy as np
from numpy.typing import ArrayLike

from redqp.controllers.velocity import InnerLoop
from redqp.costs.base import Cost
from redqp.errors import InputError
from redqp.resolvers.base import Resolver
from redqp.robots.model import RobotModel
from redqp.simulation.loop import RECORDED, ApproachPhase, ControlLoop, StepFault, step_count
from redqp.simulation.plant import Plant
from redqp.simulation.sensors import JointSensor
from redqp.simulation.tally import TALLIED, Tally
from redqp.simulation.trace import Trace
from redqp.trajectories.base import Trajectory

__all__ = ["ApproachPhase", "mujoco_warnings", "simulate", "trace_meta"]


@contextlib.contextmanager
def mujoco_warnings(collected: list[str]) -> Iterator[None]:
    """Collect MuJoCo's warning texts instead of letting MuJoCo print them to stderr."""
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(lambda text: collected.append(" ".join(str(text).split())))
    try:
        yield
    finally:
        mujoco.set_mju_user_warning(previous)


def simulate(
    plant: Plant,
    robot: RobotModel,
    resolver: Resolver,
    inner: InnerLoop,
    trajectory: Trajectory,
    q0: ArrayLike,
    duration: float,
    control_period: float = 1e-3,
    approach: ApproachPhase | None = None,
    cost: Cost | None = None,
    progress: Callable[[int, int], None] | None = None,
    sensor: JointSensor | None = None,
    *,
    transient: float = 0.0,
    every: int = 1,
) -> Trace:
    """Run the two-loop controller on the plant and record a :class:`Trace`.

    Every control period ``T`` is one :meth:`~redqp.simulation.loop.ControlLoop.step`: read
    ``q, q̇`` from the plant; sample the reference at the tracking time ``t − t_track``; compute
    ``v_d`` with ``resolver`` on ``robot`` (the controller's model, never the plant's data);
    compute ``τ`` with ``inner``; hold the (saturated) torque for ``T/Δt`` plant steps. A run
    whose state becomes non-finite, whose joint speed exceeds
    :data:`~redqp.simulation.loop.DIVERGENCE_SPEED`, or that MuJoCo flags as unstable stops there
    with a status saying why (:attr:`Trace.detail`); its trace keeps every row up to the fault.
    MuJoCo's own warnings are not printed: their text ends up in the detail.

    The trace records every ``every``-th step (always the first; the approach phase counts);
    :attr:`Trace.summary` holds the exact statistics over every tracking step
    (:class:`~redqp.simulation.tally.Tally`), the errors counted from ``transient`` on.

    Args:
        plant: The simulated robot.
        robot: The controller's kinematic model (same joints as the plant).
        resolver: Outer loop.
        inner: Inner loop used while tracking.
        trajectory: Reference ``x_d(t)`` with ``t`` measured from the start of tracking.
        q0: Initial configuration [rad]: where the plant starts, or the approach's target.
        duration: Tracking time [s] after the approach.
        control_period: ``T`` [s]; a whole multiple of the plant timestep.
        approach: Optional approach phase run before tracking.
        cost: Secondary cost recorded in the trace (``H(q)`` each step).
        progress: Called as ``progress(step, total)`` every 100 steps.
        sensor: What the controllers measure (default: the exact plant state). The trace
            records the true state, and errors and limit violations are those of the plant.
        transient: Tracking time [s] the error statistics of the summary skip.
        every: Record every ``every``-th control step (≥ 1).
    """
    if every < 1:
        raise InputError(f"trace decimation must be a whole number >= 1, got {every}")
    loop = ControlLoop(plant, robot, resolver, inner, trajectory, q0, control_period, approach, cost, sensor)
    total = loop.approach_steps + step_count(duration, control_period, "duration")
    warnings: list[str] = []
    with mujoco_warnings(warnings):
        trace = _record(loop, total, progress, transient, every)
    if warnings:
        trace.detail = "; ".join(filter(None, [trace.detail, *(f"MuJoCo: {w}" for w in dict.fromkeys(warnings))]))
    return trace


def trace_meta(
    robot: RobotModel, timestep: float, resolver: Resolver, inner: InnerLoop, period: float, every: int
) -> dict[str, Any]:
    """The run facts a trace records: sizes, periods [s], decimation, and the smallest gains ``K``, ``K_v`` [1/s]."""
    gain = getattr(resolver, "gain", None)
    return {
        "n": robot.n,
        "m": robot.m,
        "control_period": period,
        "timestep": timestep,
        "every": every,
        "gain_min": math.nan if gain is None else float(np.min(gain)),
        "kv_min": float(np.min(getattr(inner, "kv", math.nan))),
    }


def _record(
    loop: ControlLoop, total: int, progress: Callable[[int, int], None] | None, transient: float, every: int
) -> Trace:
    """Run ``total`` periods of ``loop`` into a new :class:`Trace` (see :func:`simulate`)."""
    robot = loop.robot
    trace = Trace.allocate(-(-total // every), robot.n, robot.m, robot.task.coord_dim)
    trace.tracking_start = loop.tracking_start
    trace.meta = trace_meta(robot, loop.plant.timestep, loop.resolver, loop.inner, loop.control_period, every)
    oriented = robot.task.has_orientation
    tally = Tally(1, trace.tracking_start, transient, oriented)
    # every step recorded: the tally counts the trace's tracking rows at the end; else it buffers each tracking step
    buffered = every > 1
    if buffered:
        tally.buffer(robot.n, total - loop.approach_steps)
    put, tallied = tally.put, operator.attrgetter(*TALLIED)  # (the record's fields of TALLIED's names)
    loop.reset()
    rec = trace.data
    # the recorded fields, bound once: one row of each is written per recorded step
    recorded = [rec[name] for name in RECORDED]
    rec_applied, rec_sat, rec_dist = rec["tau_applied"], rec["saturated"], rec["min_distance"]
    audit = loop.plant.audit
    distances = audit is not None and bool(audit.pairs)
    step = loop.step
    r = -1  # the row of the last recorded step
    for k in range(total):
        s = step(k)
        if isinstance(s, StepFault):  # nothing of this period is kept
            trace.status, trace.detail = s
            break
        if k % every == 0:
            r += 1
            for field, value in zip(recorded, s, strict=False):  # (the record's first fields are RECORDED)
                field[r] = value
            if s.tau_applied is not None:  # the plant was stepped
                rec_applied[r] = s.tau_applied
                rec_sat[r] = s.saturated
                if distances:
                    rec_dist[r] = audit.period_min  # type: ignore[union-attr]
            trace.length = r + 1
        if buffered and s.tracking:
            put(True, tallied(s))
        if s.fault is not None:
            trace.status, trace.detail = s.fault
            break
        if progress is not None and k % 100 == 0:
            progress(k, total)
    if buffered:
        tally.flush()
    else:
        start = loop.approach_steps
        tally.count_rows(
            {name: rec[name][start : trace.length, None] for name in TALLIED}, [max(0, trace.length - start)]
        )
    trace.summary = tally.as_dict()
    if audit is not None:
        trace.meta["collision"] = audit.summary()
    return trace
