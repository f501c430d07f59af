"""The closed loop: outer resolver → inner controller → plant, one control period at a time."""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Iterator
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
from redqp.simulation.trace import StepTally, Trace
from redqp.status import RunStatus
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


def spectral_norm(jacobian: FloatArray) -> float:
    """``‖J‖₂ = √λmax(J Jᵀ)``: closed forms for two and three task rows, an eigensolve otherwise.

    For three rows the largest eigenvalue of the symmetric ``A = J Jᵀ`` is the trigonometric
    solution of its characteristic cubic: ``λmax = tr A / 3 + 2 √(p/6) cos(θ/3)`` with
    ``p = ‖A − (tr A / 3) I‖_F²`` and ``cos θ = det(B) / 2``, ``B = (A − (tr A/3) I) / √(p/6)``.
    """
    m = jacobian.shape[0]
    if m == 2:
        a, b, _, c = (jacobian @ jacobian.T).ravel().tolist()
        half = 0.5 * (a - c)
        return math.sqrt(0.5 * (a + c) + math.sqrt(half * half + b * b))
    if m == 3:
        a, d, e, _, b, f, _, _, c = (jacobian @ jacobian.T).ravel().tolist()
        mean = (a + b + c) / 3.0
        off = d * d + e * e + f * f
        p = (a - mean) ** 2 + (b - mean) ** 2 + (c - mean) ** 2 + 2.0 * off
        if p <= 1e-30 * max(1.0, mean * mean):  # A is a multiple of the identity
            return math.sqrt(max(0.0, mean))
        r = math.sqrt(p / 6.0)
        a, b, c = (a - mean) / r, (b - mean) / r, (c - mean) / r
        d, e, f = d / r, e / r, f / r
        half_det = 0.5 * (a * (b * c - f * f) - d * (d * c - f * e) + e * (d * f - b * e))
        theta = math.acos(min(1.0, max(-1.0, half_det)))
        return math.sqrt(max(0.0, mean + 2.0 * r * math.cos(theta / 3.0)))
    return math.sqrt(max(0.0, float(np.linalg.eigvalsh(jacobian @ jacobian.T)[-1])))


@contextlib.contextmanager
def _mujoco_warnings(collected: list[str]) -> Iterator[None]:
    """Collect MuJoCo's warning texts instead of letting MuJoCo print them to stderr."""
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(lambda text: collected.append(" ".join(str(text).split())))
    try:
        yield
    finally:
        mujoco.set_mju_user_warning(previous)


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
    *,
    transient: float = 0.0,
    every: int = 1,
) -> Trace:
    """Run the two-loop controller on the plant and record a :class:`Trace`.

    Every control period ``T``: read ``q, q̇`` from the plant; sample the reference at the
    tracking time ``t − t_track``; compute ``v_d`` with ``resolver`` on ``robot`` (the
    controller's model, never the plant's data); compute ``τ`` with ``inner``; hold the
    (saturated) torque for ``T/Δt`` plant steps. A run whose state becomes non-finite, whose joint
    speed exceeds :data:`DIVERGENCE_SPEED`, or that MuJoCo flags as unstable stops there with a
    status saying why (:attr:`Trace.detail`); its trace keeps every row up to the fault.
    MuJoCo's own warnings are not printed: their text ends up in the detail.

    The trace records every ``every``-th step (always the first; the approach phase counts);
    :attr:`Trace.summary` holds the exact statistics over every tracking step
    (:class:`~redqp.simulation.trace.StepTally`), the errors counted from ``transient`` on.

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
    warnings: list[str] = []
    with _mujoco_warnings(warnings):
        trace = _simulate(
            plant, robot, resolver, inner, trajectory, q0, duration, control_period, approach, cost,
            progress, sensor, transient, every,
        )  # fmt: skip
    if warnings:
        trace.detail = "; ".join(filter(None, [trace.detail, *(f"MuJoCo: {w}" for w in dict.fromkeys(warnings))]))
    return trace


def _simulate(
    plant: Plant,
    robot: RobotModel,
    resolver: Resolver,
    inner: InnerLoop,
    trajectory: Trajectory,
    q0: ArrayLike,
    duration: float,
    control_period: float,
    approach: ApproachPhase | None,
    cost: Cost | None,
    progress: Callable[[int, int], None] | None,
    sensor: JointSensor | None,
    transient: float,
    every: int,
) -> Trace:
    """:func:`simulate` without the warning capture (same arguments)."""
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
    trace = Trace.allocate(-(-total // every), robot.n, robot.m, robot.task.coord_dim)
    trace.tracking_start = n_approach * control_period
    gain = getattr(resolver, "gain", None)
    trace.meta = {
        "n": robot.n,
        "m": robot.m,
        "control_period": control_period,
        "timestep": plant.timestep,
        "every": every,
        "gain_min": math.nan if gain is None else float(np.min(gain)),
        "kv_min": float(np.min(getattr(inner, "kv", math.nan))),
    }
    task = robot.task
    oriented = task.has_orientation
    tally = StepTally(trace.tracking_start, transient, oriented)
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
    rec_jnorm, rec_orient = rec["jacobian_norm"], rec["orientation_error"]
    zero_v = np.zeros(robot.n)
    bad_qacc = plant.data.warning[int(mujoco.mjtWarning.mjWARN_BADQACC)]
    lower, upper = robot.lower, robot.upper
    error_norms = task.error_norms
    ideal = sensor.ideal
    speed_limit_sq = DIVERGENCE_SPEED * DIVERGENCE_SPEED
    r = -1  # the row of the last recorded step
    for k in range(total):
        t = k * control_period
        q_true, qd_true = plant.measure()
        # finite sums of squares prove the state finite; only then is the (rarer) exact test needed
        speed_sq = qd_true.dot(qd_true)
        if not (math.isfinite(q_true.dot(q_true)) and math.isfinite(speed_sq)) and not (
            np.isfinite(q_true).all() and np.isfinite(qd_true).all()
        ):
            trace.status, trace.detail = RunStatus.DIVERGED, f"non-finite state at t = {t:.3f} s"
            break
        if speed_sq > speed_limit_sq and np.abs(qd_true).max() > DIVERGENCE_SPEED:  # ‖q̇‖∞ ≤ ‖q̇‖₂
            trace.status = RunStatus.DIVERGED
            trace.detail = f"joint speed above {DIVERGENCE_SPEED:g} rad/s at t = {t:.3f} s"
            break
        ref = trajectory.sample(t - trace.tracking_start)
        q, qd = sensor.measure(q_true, qd_true)
        failed, solve_time, slack = False, 0.0, 0.0
        try:
            state = robot.kinematics(q)
            if k < n_approach:
                v_d, tau = zero_v, pd.torque(q, qd, zero_v)
            else:
                step = resolver.resolve(state, ref, qd)
                v_d = step.v
                tau = inner.torque(q, qd, v_d)
                failed, solve_time, slack = step.failed, step.solve_time, step.slack
        except (RedqpError, np.linalg.LinAlgError) as exc:
            # the controller could not produce a command: stop here, keeping every recorded row
            trace.status = RunStatus.ERROR
            trace.detail = f"{type(exc).__name__} at t = {t:.3f} s: {' '.join(str(exc).split())}"
            break
        x_true = state.x if ideal else robot.position(q_true)
        err = task.error(ref.x_d, x_true)
        error, orientation = error_norms(err)  # [m], [rad] (NaN without orientation rows)
        h = np.nan if cost is None else cost.value(robot, q_true)
        violation = max(0.0, (lower - q_true).max(), (q_true - upper).max())  # robot.limit_violation
        jnorm = spectral_norm(state.jacobian)
        dv = v_d - qd_true
        dv_sq = dv.dot(dv)
        if k % every == 0:
            r += 1
            rec_t[r] = t
            rec_q[r] = q_true
            rec_qd[r] = qd_true
            rec_x[r] = x_true
            rec_xd[r] = ref.x_d
            rec_err[r] = error
            if oriented:  # the field is NaN already otherwise
                rec_orient[r] = orientation
            rec_cost[r] = h
            rec_v[r] = v_d
            rec_viol[r] = violation
            rec_cmd[r] = tau
            rec_solve[r] = solve_time
            rec_failed[r] = failed
            rec_slack[r] = slack
            rec_jnorm[r] = jnorm
            trace.length = r + 1
        if not (math.isfinite(tau.dot(tau)) or np.isfinite(tau).all()):
            if k >= n_approach:
                tally.add(t, error, h, violation, False, failed, jnorm, dv_sq, orientation)  # its row is kept
            trace.status, trace.detail = RunStatus.DIVERGED, f"non-finite torque command at t = {t:.3f} s"
            break
        applied = plant.step(tau, substeps)
        saturated = bool((applied != tau).any())
        if k % every == 0:
            rec_applied[r] = applied
            rec_sat[r] = saturated
        if k >= n_approach:
            tally.add(t, error, h, violation, saturated, failed, jnorm, dv_sq, orientation)
        if plant.fault is not None:
            trace.status, trace.detail = RunStatus.DIVERGED, f"{plant.fault} at t = {t:.3f} s"
            break
        if bad_qacc.number > 0:
            trace.status = RunStatus.DIVERGED
            trace.detail = f"MuJoCo reported unstable accelerations at t = {t:.3f} s"
            break
        if progress is not None and k % 100 == 0:
            progress(k, total)
    trace.summary = tally.as_dict()
    return trace
