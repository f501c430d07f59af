"""The simulated robot: the only place that owns the plant's ``MjData`` and calls ``mj_step``."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from redqp.collision.audit import CollisionAudit
from redqp.errors import InputError
from redqp.robots.drive import JointDrive, joint_drives
from redqp.robots.model import RobotModel
from redqp.robots.scene import Scene

FloatArray = NDArray[np.float64]

#: MuJoCo's ``mjMAXVAL``: the largest force magnitude [N m] it accepts as a control or applied force.
MAX_TORQUE = 1e10


def motor_torque(tau: FloatArray, lower: FloatArray, upper: FloatArray, saturate: bool) -> FloatArray:
    """The torque [N m] (…, n) the motors deliver for commands ``τ`` (…, n): clipped to the range when saturating.

    ``np.clip(τ, lower, upper)`` written out (without its 1.5 µs of argument handling); any
    leading batch axes are kept.
    """
    if not saturate:
        return tau
    return np.minimum(np.maximum(tau, lower), upper)


def rejected_torque(t: float) -> str:
    """What a plant says when it refuses a torque command at time ``t`` [s] (applying none)."""
    return (
        "the plant rejected the torque command (non-finite or above 1e10 N m in magnitude) at "
        f"t = {t:.3f} s and applied none"
    )


class Plant:
    """A MuJoCo arm driven by one joint torque per joint, saturated to each joint's range.

    The plant simulates ``robot.mj_model`` (its own model, possibly different from the
    controller's; the plant modifies it) with the file's physics: damping, armature, friction
    loss, springs, integrator and, unless ``timestep`` is given, timestep. Whatever actuators the
    file declares, the arm is driven by joint torques: MuJoCo's actuation is disabled and the
    applied torque ``τ`` is written to ``qfrc_applied``. A gear-1 torque motor moves the arm as
    MuJoCo's motor would (its force is its clamped control); position, velocity and other servos
    are not simulated, and their torque input keeps the actuator's force range. :attr:`drive` records
    per joint what was kept, replaced or added and the torque range (see
    :mod:`redqp.robots.drive`, which also refuses what cannot be driven joint by joint).

    Args:
        robot: Robot whose ``mj_model`` is simulated; its joints define ``q``.
        timestep: Integration step [s]; ``None`` keeps the model's ``opt.timestep``.
        saturate: Clip commands to the torque ranges (``False`` lifts them, for ideal studies).
        torque_limits: Symmetric bounds ``|τ_i| ≤ τ_max,i`` [N m] (n,) replacing the file's ranges.

    Raises:
        ModelError: When a joint cannot be torque-driven (see :func:`~redqp.robots.drive.joint_drives`).
        InputError: For a timestep that is not finite and > 0, or torque limits of the wrong shape.
    """

    def __init__(
        self,
        robot: RobotModel,
        timestep: float | None = None,
        saturate: bool = True,
        torque_limits: ArrayLike | None = None,
    ) -> None:
        self.model = robot.mj_model
        if timestep is not None:
            if not np.isfinite(timestep) or timestep <= 0:
                raise InputError(f"plant timestep must be finite and > 0 [s], got {timestep}")
            self.model.opt.timestep = timestep
        drive = joint_drives(self.model, robot.joint_ids, robot.joint_names)
        if torque_limits is not None:
            limits = np.asarray(torque_limits, dtype=float)
            if limits.shape != (robot.n,) or not np.all(limits > 0) or not np.all(np.isfinite(limits)):
                raise InputError(
                    f"plant torque limits must be {robot.n} finite numbers > 0 [N m], got {limits.tolist()}"
                )
            drive = tuple(
                dataclasses.replace(d, lower=-float(lim), upper=float(lim), source="override")
                for d, lim in zip(drive, limits, strict=True)
            )
        #: How each joint is driven, in joint order.
        self.drive: tuple[JointDrive, ...] = drive
        self.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_ACTUATION)
        self.data = mujoco.MjData(self.model)
        self.robot = robot
        self.timestep = float(self.model.opt.timestep)
        self.saturate = saturate
        self.lower_torque = np.array([d.lower for d in drive])
        self.upper_torque = np.array([d.upper for d in drive])
        self._qpos = robot.qpos_adr
        self._dof = robot.dof_adr
        # views of the MjData arrays, taken once (each attribute access builds a new view); the
        # joints' own slices when they are the leading, ordered coordinates (the usual case)
        n = robot.n
        leading = bool(np.all(self._qpos == np.arange(n)) and np.all(self._dof == np.arange(n)))
        self._qpos_view = self.data.qpos[:n] if leading else None
        self._qvel_view = self.data.qvel[:n] if leading else None
        self._force_view = self.data.qfrc_applied[:n] if leading else None
        #: Why the last :meth:`step` did not apply its torque, or ``None`` (see :meth:`step`).
        self.fault: str | None = None
        #: The obstacles the plant moves, and the audit it runs after every integration step
        #: (see :meth:`watch`); both ``None`` for an unaudited plant.
        self.scene: Scene | None = None
        self.audit: CollisionAudit | None = None

    def watch(self, audit: CollisionAudit, scene: Scene | None = None) -> None:
        """Audit every integration step with ``audit``, moving ``scene``'s obstacles before each.

        The plant then steps one ``mj_step`` at a time: before each, the moving obstacles are put
        at ``p₀ + v t`` for the step's start time ``t``; after each, ``audit.check`` reads the
        distances and contacts of the state the step started from.
        """
        self.audit = audit
        self.scene = scene

    @property
    def torque_limits(self) -> FloatArray:
        """``max(|τ_lo|, |τ_hi|)`` [N m] of each joint's torque range (``inf``: unbounded)."""
        return np.maximum(-self.lower_torque, self.upper_torque)

    @property
    def time(self) -> float:
        """Simulated time [s]."""
        return float(self.data.time)

    def reset(self, q: FloatArray, qd: FloatArray | None = None) -> None:
        """Place the arm at ``q`` [rad] with velocity ``q̇`` [rad/s] (default rest), time 0."""
        mujoco.mj_resetData(self.model, self.data)
        self.fault = None
        self.data.qpos[self._qpos] = q
        self.data.qvel[self._dof] = 0.0 if qd is None else qd
        if self.scene is not None:
            self.scene.place(self.data, 0.0)
        if self.audit is not None:
            self.audit.reset()
        mujoco.mj_forward(self.model, self.data)

    def measure(self) -> tuple[FloatArray, FloatArray]:
        """The measured joint positions [rad] and velocities [rad/s] (copies)."""
        if self._qpos_view is not None and self._qvel_view is not None:
            return self._qpos_view.copy(), self._qvel_view.copy()
        return self.data.qpos[self._qpos], self.data.qvel[self._dof]  # fancy indexing copies

    def applied_torque(self, tau: FloatArray) -> FloatArray:
        """The torque the motors deliver for command ``τ`` [N m]: :func:`motor_torque`."""
        return motor_torque(tau, self.lower_torque, self.upper_torque, self.saturate)

    def step(self, tau: FloatArray, substeps: int) -> FloatArray:
        """Hold command ``τ`` for ``substeps`` integration steps; return the applied torque.

        Like MuJoCo with a control, the plant refuses a torque that is non-finite or above
        :data:`MAX_TORQUE` in magnitude: it applies none for that period (the integration goes
        on with zero torque), returns zero (what the arm received) and :attr:`fault` says why. A
        saturating plant never gets there unless its torque limits exceed 1e10 N m.
        """
        applied = self.applied_torque(tau)
        # a sum of squares ≤ MAX_TORQUE² proves every entry finite and within range; only a larger
        # (or NaN) sum needs the exact test
        rejected = not applied.dot(applied) <= MAX_TORQUE * MAX_TORQUE and not bool(
            np.all(np.abs(applied) <= MAX_TORQUE)
        )
        force = np.zeros_like(applied) if rejected else applied
        if self._force_view is not None:
            self._force_view[:] = force
        else:
            self.data.qfrc_applied[self._dof] = force
        if self.audit is not None:
            self._audited_steps(self.audit, substeps)
        elif substeps == 1:
            mujoco.mj_step(self.model, self.data)
        else:
            mujoco.mj_step(self.model, self.data, nstep=substeps)
        if rejected:
            self.fault = rejected_torque(float(self.data.time))
        return force

    def _audited_steps(self, audit: CollisionAudit, substeps: int) -> None:
        """``substeps`` single ``mj_step`` calls, the obstacles placed before and the audit run after each."""
        model, data, scene = self.model, self.data, self.scene
        audit.start_period()
        for _ in range(substeps):
            if scene is not None:
                scene.place(data, data.time)
            mujoco.mj_step(model, data)
            audit.check(data)
