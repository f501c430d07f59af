"""One control period of the two-loop controller: measure → reference → kinematics → outer → inner → plant.

:class:`ControlLoop` holds the parts of one closed loop and runs one period per
:meth:`ControlLoop.step` call; :func:`~redqp.simulation.runner.simulate` records what each period
returns (:class:`StepRecord`) into the trace and its tally, and the benchmark times the same call.
The optional approach phase is a mode of the same loop: during its periods the PD + gravity
controller replaces the outer and inner loops.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from redqp.controllers.velocity import InnerLoop, PDGravityController
from redqp.costs.base import Cost
from redqp.errors import InputError, RedqpError
from redqp.resolvers.base import Resolver
from redqp.robots.model import RobotModel, range_violation
from redqp.simulation.plant import Plant
from redqp.simulation.sensors import JointSensor
from redqp.status import RunStatus
from redqp.trajectories.base import Trajectory, TrajectorySample

FloatArray = NDArray[np.float64]

#: Joint speed [rad/s] above which a run is declared diverged.
DIVERGENCE_SPEED = 1e3
_SPEED_SQ = DIVERGENCE_SPEED * DIVERGENCE_SPEED

#: The parts of :meth:`ControlLoop.step` reported to :attr:`ControlLoop.on_stage`, in order:
#: the plant read, its checks and the sensor; the trajectory sample; the controller model's
#: ``x, J``; the resolver (not during the approach); the torque; the true state's task error,
#: cost, limit violation and ``‖J‖₂``; saturation and the plant's integration steps.
STAGES = ("measure", "reference", "kinematics", "outer", "inner", "evaluation", "plant (saturation + mj_step)")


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


class StepFault(NamedTuple):
    """Why the run stops (``status``: :class:`~redqp.status.RunStatus`, ``detail``: one line).

    Each way a control period can stop a run has its constructor here, the one place its words
    are spelled (both engines stop runs through them); ``t`` is the period's time [s].
    """

    status: RunStatus
    detail: str

    @classmethod
    def at(cls, status: RunStatus, what: str, t: float) -> StepFault:
        """``what`` happened in the period at time ``t`` [s]: the detail ``"<what> at t = <t> s"``."""
        return cls(status, f"{what} at t = {t:.3f} s")

    @classmethod
    def non_finite_state(cls, t: float) -> StepFault:
        """The plant's ``q`` or ``q̇`` is not finite."""
        return cls.at(RunStatus.DIVERGED, "non-finite state", t)

    @classmethod
    def too_fast(cls, t: float) -> StepFault:
        """Some joint is faster than :data:`DIVERGENCE_SPEED`."""
        return cls.at(RunStatus.DIVERGED, f"joint speed above {DIVERGENCE_SPEED:g} rad/s", t)

    @classmethod
    def controller_error(cls, exc: BaseException, t: float) -> StepFault:
        """A controller raised ``exc`` (its message on one line): the period has no command."""
        return cls(RunStatus.ERROR, f"{type(exc).__name__} at t = {t:.3f} s: {' '.join(str(exc).split())}")

    @classmethod
    def non_finite_torque(cls, t: float) -> StepFault:
        """The inner loop commanded a non-finite torque (the plant was not stepped)."""
        return cls.at(RunStatus.DIVERGED, "non-finite torque command", t)

    @classmethod
    def plant_fault(cls, fault: str, t: float) -> StepFault:
        """The plant reported ``fault`` (a refused torque, a MuJoCo error)."""
        return cls.at(RunStatus.DIVERGED, fault, t)

    @classmethod
    def unstable(cls, t: float) -> StepFault:
        """MuJoCo reported unstable accelerations (``mjWARN_BADQACC``)."""
        return cls.at(RunStatus.DIVERGED, "MuJoCo reported unstable accelerations", t)


class StepRecord(NamedTuple):
    """What one control period measured, commanded and applied (read it before the next step).

    The fields are named as the trace's (:data:`~redqp.simulation.trace.FIELDS`): the first
    :data:`RECORDED` are written to every recorded row, :data:`STEPPED` only when the plant was
    stepped. The plant readings are copies; the other arrays may be buffers the controllers reuse.

    Attributes:
        t: Time since the start of the run [s] (the approach counts).
        q: True joint positions at the start of the period [rad].
        qd: True joint velocities [rad/s].
        x: True task coordinates.
        x_d: Reference task coordinates.
        error_norm: Position error norm of the true state [m] (the whole task error for tasks
            without orientation rows).
        orientation_error: Orientation error norm ‖ω‖ of the true state [rad] (``nan`` for tasks
            without orientation rows).
        cost: Secondary cost ``H(q)`` of the true state (``nan``: none).
        v_d: Joint velocity command of the outer loop [rad/s] (zero while approaching).
        limit_violation: Largest joint-limit violation of the true state [rad] (0 within limits).
        jacobian_norm: ``‖J(q_m)‖₂`` of the controller's kinematics.
        tau_cmd: Commanded torque [N m].
        solve_time: Outer-loop solve time [s].
        failed: The outer loop fell back.
        slack: The outer loop's slack.
        tau_applied: Torque the plant applied [N m]; ``None``: the command was non-finite and the
            plant was not stepped.
        saturated: Some joint's torque was clipped.
        tracking: The two-loop controller ran (``False``: an approach period, PD + gravity).
        fault: Why the run stops after this period (``None``: it goes on).
    """

    t: float
    q: FloatArray
    qd: FloatArray
    x: FloatArray
    x_d: FloatArray
    error_norm: float
    orientation_error: float
    cost: float
    v_d: FloatArray
    limit_violation: float
    jacobian_norm: float
    tau_cmd: FloatArray
    solve_time: float
    failed: bool
    slack: float
    tau_applied: FloatArray | None
    saturated: bool
    tracking: bool
    fault: StepFault | None


#: The :class:`StepRecord` fields every recorded trace row gets, in the record's order.
RECORDED = StepRecord._fields[:15]
#: The fields a row gets when the plant was stepped (``tau_applied`` not ``None``).
STEPPED = ("tau_applied", "saturated")


#: Builds a :class:`StepRecord` from the tuple of its fields without the Python-level
#: ``NamedTuple.__new__`` (0.2 µs less per step); ``StepRecord._make`` does the same.
_record = tuple.__new__


# Kept twin (1 of 3): spectral_norm and spectral_norms are one closed form, for one Jacobian in
# scalar arithmetic and for a stack in numpy. A run's control period calls it on one Jacobian,
# where the stack version costs 8 µs (m = 2) to 41 µs (m = 3) against 2-4 µs: the per-run step
# keeps its own. tests/test_batch.py holds them equal (1e-12) and to np.linalg.norm(J, 2).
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


def spectral_norms(jacobians: FloatArray) -> FloatArray:
    """:func:`spectral_norm` of a stack ``(k, m, n)`` → (k,): the same closed forms, vectorised over the stack."""
    m = jacobians.shape[1]
    gram = jacobians @ jacobians.transpose(0, 2, 1)
    if m == 2:
        a, b, c = gram[:, 0, 0], gram[:, 0, 1], gram[:, 1, 1]
        half = 0.5 * (a - c)
        return np.sqrt(0.5 * (a + c) + np.sqrt(half * half + b * b))
    if m == 3:
        a, b, c = gram[:, 0, 0], gram[:, 1, 1], gram[:, 2, 2]
        d, e, f = gram[:, 0, 1], gram[:, 0, 2], gram[:, 1, 2]
        mean = (a + b + c) / 3.0
        p = (a - mean) ** 2 + (b - mean) ** 2 + (c - mean) ** 2 + 2.0 * (d * d + e * e + f * f)
        scalar = p <= 1e-30 * np.maximum(1.0, mean * mean)  # A is a multiple of the identity
        r = np.sqrt(np.where(scalar, 1.0, p) / 6.0)
        a, b, c, d, e, f = (a - mean) / r, (b - mean) / r, (c - mean) / r, d / r, e / r, f / r
        half_det = 0.5 * (a * (b * c - f * f) - d * (d * c - f * e) + e * (d * f - b * e))
        theta = np.arccos(np.clip(half_det, -1.0, 1.0))
        largest = np.where(scalar, mean, mean + 2.0 * r * np.cos(theta / 3.0))
        return np.sqrt(np.maximum(0.0, largest))
    return np.sqrt(np.maximum(0.0, np.linalg.eigvalsh(gram)[:, -1]))


def step_count(duration: float, control_period: float, what: str) -> int:
    """Whole control periods in ``duration`` [s] (``what`` names it in the error)."""
    if not np.isfinite(duration) or duration < 0:
        raise InputError(f"{what} must be finite and >= 0 [s], got {duration}")
    return round(duration / control_period)


class ControlLoop:
    """The closed loop on one plant: its parts, bound once, and one control period per :meth:`step`.

    Period ``k`` starts at ``t = k T``: read the true ``q, q̇`` from the plant and stop if they are
    non-finite or faster than :data:`DIVERGENCE_SPEED`; measure ``q_m, q̇_m`` through the sensor;
    sample the reference at the tracking time ``t − t_track``; evaluate the controller model's
    kinematics at ``q_m``; compute ``v_d`` with the resolver and ``τ`` with the inner loop (during
    the approach's periods ``v_d = 0`` and ``τ`` is PD + gravity towards ``q0``); evaluate the true
    state (task error, cost, limit violation, ``‖J‖₂``); hold the (saturated) torque for ``T/Δt``
    plant steps, and report the plant's faults and MuJoCo's unstable accelerations.

    Attributes:
        plant: The simulated robot.
        robot: The controller's kinematic model.
        resolver: The outer loop.
        inner: The inner loop used while tracking.
        q0: The initial configuration [rad] (the approach's target).
        control_period: The control period ``T`` [s].
        substeps: Plant integration steps per period, ``T/Δt``.
        approach: The approach phase, or ``None``.
        approach_steps: Periods of the approach (0 without one).
        tracking_start: Time [s] at which tracking starts, ``approach_steps · T``.
        task: The controller model's task space (its error ``e(x_d, x)``).
        on_stage: Called with each name of :data:`STAGES` as that part of a step ends (``None``:
            not); the benchmark's stage clock.
    """

    __slots__ = (
        "_bad_qacc", "_cost", "_ideal", "_kinematics", "_lower", "_measure", "_pd", "_plant_step", "_position",
        "_resolve", "_sample", "_scene", "_sense", "_sensor", "_torque", "_upper", "_zero_v", "approach",
        "approach_steps", "control_period", "inner", "on_stage", "plant", "q0", "resolver", "robot", "substeps", "task",
        "tracking_start",
    )  # fmt: skip

    def __init__(
        self,
        plant: Plant,
        robot: RobotModel,
        resolver: Resolver,
        inner: InnerLoop,
        trajectory: Trajectory,
        q0: ArrayLike,
        control_period: float = 1e-3,
        approach: ApproachPhase | None = None,
        cost: Cost | None = None,
        sensor: JointSensor | None = None,
    ) -> None:
        """Check and bind the parts of the loop.

        Args:
            plant: The simulated robot.
            robot: The controller's kinematic model (same joints as the plant).
            resolver: Outer loop.
            inner: Inner loop used while tracking.
            trajectory: Reference ``x_d(t)`` with ``t`` measured from the start of tracking.
            q0: Initial configuration [rad]: where the plant starts, or the approach's target.
            control_period: ``T`` [s]; a whole multiple of the plant timestep.
            approach: Optional approach phase run before tracking.
            cost: Secondary cost evaluated each step (``H(q)``).
            sensor: What the controllers measure (default: the exact plant state).

        Raises:
            InputError: ``q0``, the trajectory's dimensions, the period or the approach duration
                do not fit the robot and plant.
        """
        self.q0 = robot.check_q(np.asarray(q0, dtype=float), "initial configuration q0")
        if trajectory.dim != robot.task.coord_dim or trajectory.velocity_dim != robot.m:
            raise InputError(
                f"the trajectory has {trajectory.dim} coordinates and {trajectory.velocity_dim} velocities but the "
                f"task {robot.task.describe()} has {robot.task.coord_dim} and {robot.m}"
            )
        ratio = control_period / plant.timestep
        substeps = round(ratio)
        if substeps < 1 or abs(ratio - substeps) > 1e-9:
            raise InputError(
                f"control period {control_period} s must be a whole multiple of the plant timestep {plant.timestep} s"
            )
        self.control_period = control_period
        self.substeps = substeps
        self.approach = approach
        self.approach_steps = (
            0 if approach is None else step_count(approach.duration, control_period, "approach duration")
        )
        self.tracking_start = self.approach_steps * control_period
        self.plant, self.robot, self.resolver, self.inner = plant, robot, resolver, inner
        self._cost = cost
        self._sensor = sensor = sensor or JointSensor()
        self._pd: PDGravityController | None = None
        self._zero_v = np.zeros(robot.n)
        self._bad_qacc = plant.data.warning[int(mujoco.mjtWarning.mjWARN_BADQACC)]
        self._lower, self._upper, self.task = robot.lower, robot.upper, robot.task
        self._ideal = sensor.ideal
        # the per-period calls, bound once
        self._measure, self._plant_step, self._sense = plant.measure, plant.step, sensor.measure
        self._sample, self._kinematics, self._position = trajectory.sample, robot.kinematics, robot.position
        self._resolve, self._torque = resolver.resolve, inner.torque
        # moving obstacles of a scene: on the controllers' model, where they are at each period
        self._scene = robot.scene if robot.scene is not None and robot.scene.moving else None
        self.on_stage: Callable[[str], object] | None = None

    def reset(self, plant: bool = True) -> None:
        """Put the plant at rest at its start (the approach's start, else ``q0``); reset the controllers.

        Args:
            plant: Reset the plant too (``False``: the controllers alone, for a loop whose plant is
                simulated elsewhere, as the batched engine's).
        """
        robot, approach = self.robot, self.approach
        if approach is None:
            if plant:
                self.plant.reset(self.q0)
        else:
            self.plant.reset(robot.check_q(np.asarray(approach.start, dtype=float), "approach start"))
            self._pd = PDGravityController(self.inner.dynamics, self.q0, approach.kp, approach.kd)
        self.resolver.reset()
        self.inner.reset()
        self._sensor.reset()

    def task_error(self, ref: TrajectorySample, x: FloatArray) -> tuple[float, float]:
        """Position [m] and orientation [rad] error norms of task coordinates ``x`` (see ``TaskSpace.error_norms``)."""
        position, orientation = self.task.error_norms(self.task.error(ref.x_d, x))
        return float(position), float(orientation)

    def step(self, k: int) -> StepRecord | StepFault:
        """Run control period ``k``; a :class:`StepFault` when it could not produce a command.

        A :class:`StepFault` (non-finite or too fast state, a controller error) leaves nothing of
        the period to record; a fault after the command (non-finite torque, a plant fault,
        unstable accelerations) is the record's :attr:`StepRecord.fault`.
        """
        mark = self.on_stage
        t = k * self.control_period
        q_true, qd_true = self._measure()
        # finite sums of squares prove the state finite; only then is the (rarer) exact test needed
        speed_sq = qd_true.dot(qd_true)
        if not (math.isfinite(q_true.dot(q_true)) and math.isfinite(speed_sq)) and not (
            np.isfinite(q_true).all() and np.isfinite(qd_true).all()
        ):
            return StepFault.non_finite_state(t)
        if speed_sq > _SPEED_SQ and np.abs(qd_true).max() > DIVERGENCE_SPEED:  # ‖q̇‖∞ ≤ ‖q̇‖₂
            return StepFault.too_fast(t)
        q, qd = self._sense(q_true, qd_true)
        if mark is not None:
            mark("measure")
        ref = self._sample(t - self.tracking_start)
        if mark is not None:
            mark("reference")
        tracking = k >= self.approach_steps
        failed, solve_time, slack = False, 0.0, 0.0
        if self._scene is not None:
            self._scene.place(self.robot.data, t)
        try:
            state = self._kinematics(q)
            if mark is not None:
                mark("kinematics")
            if tracking:
                outer = self._resolve(state, ref, qd)
                v_d = outer.v
                if mark is not None:
                    mark("outer")
                tau = self._torque(q, qd, v_d)
                failed, solve_time, slack = outer.failed, outer.solve_time, outer.slack
            else:
                pd = self._pd
                assert pd is not None, "reset() builds the approach controller"
                v_d = self._zero_v
                tau = pd.torque(q, qd, v_d)
            if mark is not None:
                mark("inner")
        except (RedqpError, np.linalg.LinAlgError) as exc:
            # the controller could not produce a command: stop here, keeping every recorded row
            return StepFault.controller_error(exc, t)
        x_true = state.x if self._ideal else self._position(q_true)
        error, orientation = self.task_error(ref, x_true)
        cost = self._cost
        h = np.nan if cost is None else cost.value(self.robot, q_true)
        violation = float(range_violation(q_true, self._lower, self._upper))
        jnorm = spectral_norm(state.jacobian)
        if mark is not None:
            mark("evaluation")
        if not (math.isfinite(tau.dot(tau)) or np.isfinite(tau).all()):
            stop = StepFault.non_finite_torque(t)
            return _record(
                StepRecord,
                (t, q_true, qd_true, x_true, ref.x_d, error, orientation, h, v_d, violation, jnorm, tau, solve_time,
                 failed, slack, None, False, tracking, stop),
            )  # fmt: skip
        applied = self._plant_step(tau, self.substeps)
        saturated = applied.tolist() != tau.tolist()  # = (applied != tau).any(), a microsecond less
        if mark is not None:
            mark("plant (saturation + mj_step)")
        fault: StepFault | None = None
        plant_fault = self.plant.fault
        if plant_fault is not None:
            fault = StepFault.plant_fault(plant_fault, t)
        elif self._bad_qacc.number > 0:
            fault = StepFault.unstable(t)
        return _record(
            StepRecord,
            (t, q_true, qd_true, x_true, ref.x_d, error, orientation, h, v_d, violation, jnorm, tau, solve_time, failed,
             slack, applied, saturated, tracking, fault),
        )  # fmt: skip
