"""The closed loop: outer resolver → inner controller → plant, one control period at a time."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from redqp.controllers.velocity import InnerLoop, PDGravityController
from redqp.costs.base import Cost
from redqp.errors import InputError, RedqpError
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
    if trajectory.dim != robot.task.coord_dim or trajectory.velocity_dim != robot.m:
        raise InputError(
            f"the trajectory has {trajectory.dim} coordinates and {trajectory.velocity_dim} velocities but the task "
            f"{robot.task.describe()} has {robot.task.coord_dim} and {robot.m}"
        )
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
    # the per-step fields, bound once: one row of each is written per step
    rec_t, rec_q, rec_qd, rec_x, rec_xd = rec["t"], rec["q"], rec["qd"], rec["x"], rec["x_d"]
    rec_err, rec_cost, rec_v, rec_viol = rec["error_norm"], rec["cost"], rec["v_d"], rec["limit_violation"]
    rec_cmd, rec_applied, rec_sat = rec["tau_cmd"], rec["tau_applied"], rec["saturated"]
    rec_solve, rec_failed, rec_slack = rec["solve_time"], rec["failed"], rec["slack"]
    zero_v = np.zeros(robot.n)
    bad_qacc = plant.data.warning[int(mujoco.mjtWarning.mjWARN_BADQACC)]
    lower, upper = robot.lower, robot.upper
    task = robot.task
    ideal = sensor.ideal
    speed_limit_sq = DIVERGENCE_SPEED * DIVERGENCE_SPEED
    for k in range(total):
        t = k * control_period
        q_true, qd_true = plant.measure()
        # finite sums of squares prove the state finite; only then is the (rarer) exact test needed
        speed_sq = qd_true.dot(qd_true)
        if not (math.isfinite(q_true.dot(q_true)) and math.isfinite(speed_sq)) and not (
            np.isfinite(q_true).all() and np.isfinite(qd_true).all()
        ):
            trace.status = f"diverged: non-finite state at t = {t:.3f} s"
            break
        if speed_sq > speed_limit_sq and np.abs(qd_true).max() > DIVERGENCE_SPEED:  # ‖q̇‖∞ ≤ ‖q̇‖₂
            trace.status = f"diverged: joint speed above {DIVERGENCE_SPEED:g} rad/s at t = {t:.3f} s"
            break
        ref = trajectory.sample(t - trace.tracking_start)
        q, qd = sensor.measure(q_true, qd_true)
        try:
            state = robot.kinematics(q)
            if k < n_approach:
                v_d, tau = zero_v, pd.torque(q, qd, zero_v)
                rec_solve[k] = 0.0
            else:
                step = resolver.resolve(state, ref, qd)
                v_d = step.v
                tau = inner.torque(q, qd, v_d)
                rec_solve[k] = step.solve_time
                rec_failed[k] = step.failed
                rec_slack[k] = step.slack
        except (RedqpError, np.linalg.LinAlgError) as exc:
            # the controller could not produce a command: stop here, keeping every recorded row
            trace.status = f"error: {type(exc).__name__} at t = {t:.3f} s: {' '.join(str(exc).split())}"
            break
        x_true = state.x if ideal else robot.position(q_true)
        rec_t[k] = t
        rec_q[k] = q_true
        rec_qd[k] = qd_true
        rec_x[k] = x_true
        rec_xd[k] = ref.x_d
        err = task.error(ref.x_d, x_true)
        rec_err[k] = math.sqrt(err.dot(err))  # = np.linalg.norm(err), which computes sqrt(err·err)
        rec_cost[k] = np.nan if cost is None else cost.value(robot, q_true)
        rec_v[k] = v_d
        rec_viol[k] = max(0.0, (lower - q_true).max(), (q_true - upper).max())  # robot.limit_violation
        rec_cmd[k] = tau
        if not (math.isfinite(tau.dot(tau)) or np.isfinite(tau).all()):
            trace.length = k + 1
            trace.status = f"diverged: non-finite torque command at t = {t:.3f} s"
            break
        applied = plant.step(tau, substeps)
        rec_applied[k] = applied
        rec_sat[k] = (applied != tau).any()
        trace.length = k + 1
        if plant.fault is not None:
            trace.status = f"diverged: {plant.fault} at t = {t:.3f} s"
            break
        if bad_qacc.number > 0:
            trace.status = f"diverged: MuJoCo reported unstable accelerations at t = {t:.3f} s"
            break
        if progress is not None and k % 100 == 0:
            progress(k, total)
    return trace
