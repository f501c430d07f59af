"""The closed loop: outer resolver → inner controller → plant, one control period at a time."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from redqp.controllers.velocity import InnerLoop, PDGravityController
from redqp.costs.base import Cost
from redqp.errors import InputError
from redqp.resolvers.base import Resolver
from redqp.robots.model import RobotModel
from redqp.simulation.plant import Plant
from redqp.simulation.sensors import JointSensor
from redqp.simulation.trace import Trace
from redqp.trajectories.base import Trajectory

FloatArray = NDArray[np.float64]

#: Joint speed [rad/s] above which a run is declared diverged.
DIVERGENCE_SPEED = 1e3


@dataclass(frozen=True)
class ApproachPhase:
    """The optional joint-space approach before tracking (the paper's first 10 s).

    The plant starts at rest at ``start`` [rad]; a PD + gravity controller drives it to the
    initial configuration for ``duration`` [s]; then the two-loop controller takes over and the
    trajectory's clock starts.
    """

    start: FloatArray
    duration: float = 10.0
    kp: float | FloatArray = 400.0
    kd: float | FloatArray = 40.0


def _step_count(duration: float, period: float, what: str) -> int:
    if not np.isfinite(duration) or duration < 0:
        raise InputError(f"{what} must be finite and >= 0 [s], got {duration}")
    return round(duration / period)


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
) -> Trace:
    """Run the two-loop controller on the plant and record a :class:`Trace`.

    Every control period ``T``: read ``q, q̇`` from the plant; sample the reference at the
    tracking time ``t − t_track``; compute ``v_d`` with ``resolver`` on ``robot`` (the
    controller's model, never the plant's data); compute ``τ`` with ``inner``; hold the
    (saturated) torque for ``T/Δt`` plant steps. A run whose state becomes non-finite, whose joint
    speed exceeds :data:`DIVERGENCE_SPEED`, or that MuJoCo flags as unstable stops there with a
    status saying why; its trace keeps every row up to the fault.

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
    """
    q0 = robot.check_q(np.asarray(q0, dtype=float), "initial configuration q0")
    ratio = control_period / plant.timestep
    substeps = round(ratio)
    if substeps < 1 or abs(ratio - substeps) > 1e-9:
        raise InputError(
            f"control period {control_period} s must be a whole multiple of the plant timestep {plant.timestep} s"
        )
    n_approach = 0 if approach is None else _step_count(approach.duration, control_period, "approach duration")
    n_track = _step_count(duration, control_period, "duration")
    total = n_approach + n_track
    trace = Trace.allocate(total, robot.n, robot.m, robot.task.coord_dim)
    trace.tracking_start = n_approach * control_period
    trace.meta = {"n": robot.n, "m": robot.m, "control_period": control_period, "timestep": plant.timestep}
    if approach is None:
        plant.reset(q0)
    else:
        plant.reset(robot.check_q(np.asarray(approach.start, dtype=float), "approach start"))
        pd = PDGravityController(inner.dynamics, q0, approach.kp, approach.kd)
    sensor = sensor or JointSensor()
    resolver.reset()
    inner.reset()
    sensor.reset()
    rec = trace.data
    zero_v = np.zeros(robot.n)
    bad_qacc = int(mujoco.mjtWarning.mjWARN_BADQACC)
    for k in range(total):
        t = k * control_period
        q_true, qd_true = plant.measure()
        if not (np.all(np.isfinite(q_true)) and np.all(np.isfinite(qd_true))):
            trace.status = f"diverged: non-finite state at t = {t:.3f} s"
            break
        if np.max(np.abs(qd_true)) > DIVERGENCE_SPEED:
            trace.status = f"diverged: joint speed above {DIVERGENCE_SPEED:g} rad/s at t = {t:.3f} s"
            break
        ref = trajectory.sample(t - trace.tracking_start)
        q, qd = sensor.measure(q_true, qd_true)
        state = robot.kinematics(q)
        if k < n_approach:
            v_d, tau = zero_v, pd.torque(q, qd, zero_v)
            rec["solve_time"][k] = 0.0
        else:
            step = resolver.resolve(state, ref, qd)
            v_d = step.v
            tau = inner.torque(q, qd, v_d)
            rec["solve_time"][k] = step.solve_time
            rec["failed"][k] = step.failed
            rec["slack"][k] = step.slack
        x_true = state.x if sensor.ideal else robot.position(q_true)
        rec["t"][k] = t
        rec["q"][k] = q_true
        rec["qd"][k] = qd_true
        rec["x"][k] = x_true
        rec["x_d"][k] = ref.x_d
        rec["error_norm"][k] = np.linalg.norm(robot.task.error(ref.x_d, x_true))
        rec["cost"][k] = np.nan if cost is None else cost.value(robot, q_true)
        rec["v_d"][k] = v_d
        rec["limit_violation"][k] = robot.limit_violation(q_true)
        rec["tau_cmd"][k] = tau
        if not np.all(np.isfinite(tau)):
            trace.length = k + 1
            trace.status = f"diverged: non-finite torque command at t = {t:.3f} s"
            break
        applied = plant.step(tau, substeps)
        rec["tau_applied"][k] = applied
        rec["saturated"][k] = bool(np.any(applied != tau))
        trace.length = k + 1
        if plant.data.warning[bad_qacc].number > 0:
            trace.status = f"diverged: MuJoCo reported unstable accelerations at t = {t:.3f} s"
            break
        if progress is not None and k % 100 == 0:
            progress(k, total)
    return trace
