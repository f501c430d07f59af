"""The two MuJoCo batches of a lockstep batch: the plants, and the controllers' models.

Both wrap :class:`mujoco.batch.Batch`, which steps or evaluates ``B`` simulations of one model
in C (on a thread pool) and exposes their fields as live ``(B, …)`` arrays. :class:`PlantBatch`
is ``B`` copies of one :class:`~redqp.simulation.plant.Plant` (same model, torque ranges and
saturation); :class:`ControllerBatch` evaluates what eq. (10) and eq. (11) read from the
controllers' models (task coordinates, task Jacobian, ``M``, ``C q̇ + g`` and the passive torques)
at ``B`` measured states in one pass, each simulation on its own model when the inner models
differ (perturbed masses, inertias, centres of mass).
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import mujoco.batch
import numpy as np
from numpy.typing import NDArray

from redqp.errors import InputError
from redqp.robots.model import RobotModel
from redqp.simulation.plant import MAX_TORQUE, Plant

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

_BAD_QACC = int(mujoco.mjtWarning.mjWARN_BADQACC)
_WARNING_NAMES = [mujoco.mjtWarning(k).name.removeprefix("mjWARN_") for k in range(int(mujoco.mjtWarning.mjNWARNING))]


def dense_mass_map(model: mujoco.MjModel, dofs: NDArray[np.int_]) -> tuple[NDArray[np.int_], ...]:
    """Index arrays ``(rows, cols, entries)`` that scatter MuJoCo's sparse ``M`` into ``M[dofs][:, dofs]``.

    ``MjData.M`` holds the lower triangle of the joint-space inertia row by row (``M_rowadr``,
    ``M_rownnz``, ``M_colind``); ``dense[..., rows, cols] = M[..., entries]`` (and the transpose)
    gives the full symmetric matrix, in the order of ``dofs`` (the joints' order in ``q``).
    """
    position = np.full(model.nv, -1)
    position[dofs] = np.arange(len(dofs))
    rows, cols, entries = [], [], []
    for i in range(model.nv):
        start = int(model.M_rowadr[i])
        for k in range(start, start + int(model.M_rownnz[i])):
            j = int(model.M_colind[k])
            if position[i] >= 0 and position[j] >= 0:
                rows.append(position[i])
                cols.append(position[j])
                entries.append(k)
    return np.array(rows), np.array(cols), np.array(entries)


#: The model fields that decide a plant's dynamics, compared by :func:`plant_signature`.
_PHYSICS_FIELDS = (
    "body_mass", "body_inertia", "body_ipos", "body_iquat", "body_pos", "body_quat", "body_gravcomp", "jnt_axis",
    "jnt_pos", "jnt_stiffness", "jnt_limited", "dof_damping", "dof_frictionloss", "dof_armature", "geom_contype",
    "geom_conaffinity", "geom_size", "geom_pos",
)  # fmt: skip


def plant_signature(model: mujoco.MjModel) -> bytes:
    """The bytes of what decides the dynamics of a plant model: sizes, options and :data:`_PHYSICS_FIELDS`.

    Joint ranges count only for joints whose limits MuJoCo enforces (``jnt_limited``): the
    ranges of the others are read by the controllers alone.
    """
    opt = model.opt
    parts = [np.array([model.nq, model.nv, model.nbody, model.ngeom], dtype=float).tobytes()]
    parts += [np.array([opt.timestep, opt.integrator, opt.disableflags, opt.enableflags, *opt.gravity]).tobytes()]
    parts += [np.asarray(getattr(model, name)).tobytes() for name in _PHYSICS_FIELDS]
    parts.append(np.asarray(model.jnt_range)[np.asarray(model.jnt_limited, dtype=bool)].tobytes())
    return b"".join(parts)


class PlantBatch:
    """``B`` copies of one plant, stepped together; the torque input of :class:`Plant`, vectorised.

    Each plant of ``plants`` must have the dynamics of the first (:func:`plant_signature`), its
    torque ranges and saturation (the batch simulates a copy of the first plant's model): a run's
    own :class:`Plant` stays the definition of what it simulates.

    Args:
        plants: One plant per simulation (the runs' own, as built for the per-run engine).
        nthread: Threads of MuJoCo's pool (0: all CPUs).

    Raises:
        InputError: The plants differ in their dynamics, torque ranges or saturation.
    """

    def __init__(self, plants: Sequence[Plant], nthread: int = 1) -> None:
        first = plants[0]
        signature = plant_signature(first.model)
        for plant in plants[1:]:
            same = (
                plant_signature(plant.model) == signature
                and plant.saturate == first.saturate
                and np.array_equal(plant.lower_torque, first.lower_torque)
                and np.array_equal(plant.upper_torque, first.upper_torque)
            )
            if not same:
                raise InputError("the plants of a batch must share their dynamics, torque ranges and saturation")
        self.model = first.model
        self.nsim = len(plants)
        self.timestep = first.timestep
        self.saturate = first.saturate
        self.lower_torque, self.upper_torque = first.lower_torque, first.upper_torque
        self.batch = mujoco.batch.Batch(self.model, self.nsim, nthread=nthread)
        self._qpos_adr, self._dof_adr = first.robot.qpos_adr, first.robot.dof_adr
        self._qpos, self._qvel = self.batch.bind("qpos"), self.batch.bind("qvel")
        self._force = self.batch.bind("qfrc_applied")
        #: Per simulation: why its last :meth:`step` failed (``""``: it did not).
        self.faults = [""] * self.nsim

    def reset(self, q: FloatArray) -> None:
        """Place simulation ``i`` at rest at ``q[i]`` [rad], time 0 (as :meth:`Plant.reset`)."""
        self.batch.reset(stage=mujoco.mjtStage.mjSTAGE_NONE)
        self._qpos[:, self._qpos_adr] = q
        self._qvel[:, self._dof_adr] = 0.0
        self.batch.forward()
        self.faults = [""] * self.nsim

    def measure(self) -> tuple[FloatArray, FloatArray]:
        """True joint positions [rad] and velocities [rad/s], ``(B, n)`` copies."""
        return self._qpos[:, self._qpos_adr], self._qvel[:, self._dof_adr]

    def applied_torque(self, tau: FloatArray) -> FloatArray:
        """The torque the motors deliver for commands ``τ`` (B, n) [N m]: clipped when saturating."""
        if not self.saturate:
            return tau
        return np.minimum(np.maximum(tau, self.lower_torque), self.upper_torque)

    def step(self, tau: FloatArray, substeps: int, stepping: BoolArray) -> FloatArray:
        """Hold ``τ[i]`` for ``substeps`` integration steps in each simulation ``i`` where ``stepping``.

        As :meth:`Plant.step`: a non-finite torque, or one above
        :data:`~redqp.simulation.plant.MAX_TORQUE` in magnitude, is not applied (zero instead,
        and :attr:`faults` says why); MuJoCo errors are faults too. Returns the applied torques
        (B, n) (zero where not ``stepping``).
        """
        applied = self.applied_torque(tau)
        # a sum of squares ≤ MAX_TORQUE² proves every entry finite and within range
        rejected = ~(np.einsum("ij,ij->i", applied, applied) <= MAX_TORQUE * MAX_TORQUE)
        if rejected.any():
            with np.errstate(invalid="ignore"):
                rejected &= ~(np.abs(applied) <= MAX_TORQUE).all(axis=1)
        blocked = rejected | ~stepping
        force = np.where(blocked[:, None], 0.0, applied) if blocked.any() else applied
        self._force[:, self._dof_adr] = force
        ids = None if stepping.all() else np.flatnonzero(stepping)
        try:
            self.batch.step(ids, nstep=substeps)
        except mujoco.batch.SimulationError as exc:
            for i in exc.ids:
                self.faults[int(i)] = f"MuJoCo: {self.batch.error(int(i))}"
        for i in np.flatnonzero(rejected & stepping):
            if not self.faults[i]:
                self.faults[i] = (
                    "the plant rejected the torque command (non-finite or above 1e10 N m in magnitude) at "
                    f"t = {self.batch.bind('time')[i]:.3f} s and applied none"
                )
        return force

    def unstable(self) -> BoolArray:
        """Per simulation: MuJoCo has reported unstable accelerations (``mjWARN_BADQACC``)."""
        return np.asarray(self.batch.warning[:, _BAD_QACC, 1] > 0)

    def warnings(self, sim: int) -> list[str]:
        """MuJoCo's warnings of simulation ``sim`` by name, with their counts."""
        counts = self.batch.warning[sim, :, 1]
        return [f"MuJoCo: {_WARNING_NAMES[k]} ({int(c)}x)" for k, c in enumerate(counts) if c > 0]


class ControllerBatch:
    """The controllers' MuJoCo models at ``B`` measured states, evaluated in one pass.

    :meth:`evaluate` runs the position and velocity stages (``mj_fwdPosition``,
    ``mj_fwdVelocity``) of every simulation at its ``(q_m, q̇_m)`` and reads the task
    coordinates ``x`` and Jacobian ``J`` of the kinematic model ``robot`` (hinge columns
    ``(z_i × (p − a_i); z_i)`` from the joints' world axes ``z`` and anchors ``a``, zero for joints
    that do not move the site: what ``mj_jac`` gives), and ``M(q)`` [kg m²], ``C(q, q̇) q̇ + g(q)`` and the passive
    torques ``τ_p`` [N m] (from each simulation's inner-loop model). The kinematics of a
    perturbed model equal the nominal one's (only inertial parameters change), so one pass serves
    both loops, as :class:`RobotModel` serves both when the inner model is the controller's own.

    Args:
        robot: The controllers' kinematic model.
        dynamics: Each simulation's inner-loop model (``robot`` itself, or a perturbed copy of
            it with the same layout).
        nthread: Threads of MuJoCo's pool (0: all CPUs).
    """

    def __init__(self, robot: RobotModel, dynamics: Sequence[RobotModel], nthread: int = 1) -> None:
        self.robot = robot
        self.nsim = len(dynamics)
        self.batch = mujoco.batch.Batch(robot.mj_model, self.nsim, nthread=nthread)
        if any(d.mj_model is not robot.mj_model for d in dynamics):
            self.batch.set_models([d.mj_model for d in dynamics])
        n = robot.n
        leading = bool(np.all(robot.qpos_adr == np.arange(n)) and np.all(robot.dof_adr == np.arange(n)))
        # the joints' own slices when they are the leading, ordered coordinates (no copies)
        self._qpos_adr: slice | NDArray[np.int_] = slice(0, n) if leading else robot.qpos_adr
        self._dof_adr: slice | NDArray[np.int_] = slice(0, n) if leading else robot.dof_adr
        self._qpos, self._qvel = self.batch.bind("qpos"), self.batch.bind("qvel")
        self._site = robot.site_id
        # bound outputs are copied out after every call: bind only what is read
        self._xpos = self.batch.bind("site_xpos")
        self._xmat = self.batch.bind("site_xmat") if robot.task.has_orientation else None
        self._mass, self._bias = self.batch.bind("M"), self.batch.bind("qfrc_bias")
        self._axis, self._anchor = self.batch.bind("xaxis"), self.batch.bind("xanchor")
        self._joints = robot.joint_ids
        self._frames = robot.derivatives()
        self.has_passive = any(d.has_passive_torque for d in dynamics)
        self._passive = self.batch.bind("qfrc_passive") if self.has_passive else None
        self._rows, self._cols, self._entries = dense_mass_map(robot.mj_model, robot.dof_adr)
        self._no_rotation = np.zeros((self.nsim, 9))
        self.task = robot.task

    def evaluate(self, q: FloatArray, qd: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """``(x (B, c), J (B, m, n), M (B, n, n), bias (B, n))`` at ``(q, q̇)`` (B, n) each."""
        self._qpos[:, self._qpos_adr] = q
        self._qvel[:, self._dof_adr] = qd
        self.batch.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)
        xpos = self._xpos[:, self._site]
        z, a = self._axis[:, self._joints], self._anchor[:, self._joints]
        jacobian = self._frames.jacobian_of_frames(z, a, xpos, self.task)
        x = self.task.coordinates_stack(xpos, self._rotations())
        mass = np.empty((self.nsim, self.robot.n, self.robot.n))
        values = self._mass[:, self._entries]
        mass[:, self._rows, self._cols] = values
        mass[:, self._cols, self._rows] = values
        return x, jacobian, mass, np.array(self._bias[:, self._dof_adr])

    def _rotations(self) -> FloatArray:
        """The site's rotation matrices (B, 9) (zeros for tasks that read none)."""
        return self._no_rotation if self._xmat is None else self._xmat[:, self._site]

    def passive(self) -> FloatArray:
        """``τ_p`` (B, n) [N m] of the last :meth:`evaluate`: MuJoCo's ``qfrc_passive`` (0 without)."""
        if self._passive is None:
            return np.zeros((self.nsim, self.robot.n))
        return np.array(self._passive[:, self._dof_adr])

    def positions(self, q: FloatArray) -> FloatArray:
        """Task coordinates ``x = f(q)`` (B, c) of the kinematic model at ``q`` (B, n)."""
        self._qpos[:, self._qpos_adr] = q
        self.batch.forward(stage=mujoco.mjtStage.mjSTAGE_POS)
        return self.task.coordinates_stack(self._xpos[:, self._site], self._rotations())
