"""The simulated robot: the only place that owns the plant's ``MjData`` and calls ``mj_step``."""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray

from redqp.errors import InputError, ModelError
from redqp.robots.model import RobotModel

FloatArray = NDArray[np.float64]

_BAD_CTRL = int(mujoco.mjtWarning.mjWARN_BADCTRL)


class Plant:
    """A MuJoCo arm driven by torque motors whose control range saturates.

    The plant is built from its own ``MjModel`` (possibly different from the controller's). Each
    joint of ``robot`` must be driven by exactly one joint-transmission motor; the commanded
    torque is clipped to the motors' ``ctrlrange`` (the applied torque is what MuJoCo receives).

    Args:
        robot: Robot whose ``mj_model`` is simulated; its joints define ``q``.
        timestep: Integration step [s]; overrides the model's ``opt.timestep``.
        saturate: Clip commands to the torque limits (``False`` lifts them, for ideal studies).
    """

    def __init__(self, robot: RobotModel, timestep: float = 1e-3, saturate: bool = True) -> None:
        if not np.isfinite(timestep) or timestep <= 0:
            raise InputError(f"plant timestep must be finite and > 0 [s], got {timestep}")
        self.model = robot.mj_model
        self.model.opt.timestep = timestep
        self.data = mujoco.MjData(self.model)
        self.robot = robot
        self.timestep = timestep
        self.saturate = saturate
        self.actuator_of_joint = joint_actuators(robot)
        self.lower_torque = -robot.torque_limits
        self.upper_torque = robot.torque_limits
        if not saturate:
            self.model.actuator_ctrllimited[self.actuator_of_joint] = 0
        self._qpos = robot.qpos_adr
        self._dof = robot.dof_adr
        # views of the MjData arrays, taken once (each attribute access builds a new view); the
        # joints' own slices when they are the leading, ordered coordinates (the usual case)
        n = robot.n
        leading = bool(np.all(self._qpos == np.arange(n)) and np.all(self._dof == np.arange(n)))
        self._qpos_view = self.data.qpos[:n] if leading else None
        self._qvel_view = self.data.qvel[:n] if leading else None
        ordered = bool(np.all(self.actuator_of_joint == np.arange(n)))
        self._ctrl_view = self.data.ctrl[:n] if ordered else None
        self._bad_ctrl = self.data.warning[_BAD_CTRL]  # a live view of MjData's warning counter
        #: Why the last :meth:`step` did not apply its torque, or ``None`` (see :meth:`step`).
        self.fault: str | None = None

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
        mujoco.mj_forward(self.model, self.data)

    def measure(self) -> tuple[FloatArray, FloatArray]:
        """The measured joint positions [rad] and velocities [rad/s] (copies)."""
        if self._qpos_view is not None and self._qvel_view is not None:
            return self._qpos_view.copy(), self._qvel_view.copy()
        return self.data.qpos[self._qpos], self.data.qvel[self._dof]  # fancy indexing copies

    def applied_torque(self, tau: FloatArray) -> FloatArray:
        """The torque the motors deliver for command ``τ`` [N m]: clipped when saturating."""
        if not self.saturate:
            return tau
        # = np.clip(tau, lower, upper), without its 1.5 µs of argument handling
        return np.minimum(np.maximum(tau, self.lower_torque), self.upper_torque)

    def step(self, tau: FloatArray, substeps: int) -> FloatArray:
        """Hold command ``τ`` for ``substeps`` integration steps; return the applied torque.

        MuJoCo refuses a control that is non-finite or above ``mjMAXVAL`` (1e10) in magnitude: it
        warns and applies no actuator force at all for that step. The returned torque is then
        zero (what the arm received) and :attr:`fault` says why; a saturating plant never gets
        there unless its torque limits exceed 1e10 N m.
        """
        applied = self.applied_torque(tau)
        if self._ctrl_view is not None:
            self._ctrl_view[:] = applied
        else:
            self.data.ctrl[self.actuator_of_joint] = applied
        warning = self._bad_ctrl
        rejected = warning.number
        if substeps == 1:
            mujoco.mj_step(self.model, self.data)
        else:
            mujoco.mj_step(self.model, self.data, nstep=substeps)
        if warning.number != rejected:
            self.fault = (
                f"MuJoCo rejected the torque command (non-finite or above 1e10 N m in magnitude) at "
                f"t = {self.data.time:.3f} s and applied none"
            )
            return np.zeros_like(applied)
        return applied


def joint_actuators(robot: RobotModel) -> NDArray[np.intp]:
    """Index of the torque motor driving each joint of ``robot``, in joint order.

    Raises:
        ModelError: when a joint has no motor, several, or one that is not a gear-1 torque motor.
    """
    m = robot.mj_model
    mapping = []
    for jid, jname in zip(robot.joint_ids, robot.joint_names, strict=True):
        acts = [
            a
            for a in range(m.nu)
            if m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT and m.actuator_trnid[a, 0] == jid
        ]
        if len(acts) != 1:
            raise ModelError(f"joint {jname!r} must be driven by exactly one motor, found {len(acts)}")
        if m.actuator_gear[acts[0], 0] != 1.0 or m.actuator_biastype[acts[0]] != 0:
            raise ModelError(f"the actuator of joint {jname!r} must be a torque motor with gear 1")
        mapping.append(acts[0])
    return np.array(mapping, dtype=np.intp)
