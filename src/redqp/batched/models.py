"""The two MuJoCo batches of a batch: the plants, and the controllers' models.

Both wrap :class:`mujoco.batch.Batch`, which steps or evaluates ``B`` simulations of one model
in C (on a thread pool) and exposes their fields as live ``(B, …)`` arrays. :class:`PlantBatch`
is ``B`` copies of one :class:`~redqp.simulation.plant.Plant` (same model, torque ranges and
saturation); :class:`ControllerBatch` evaluates what eq. (10) and eq. (11) read from the
controllers' models (task coordinates, task Jacobian, ``M``, ``C q̇ + g`` and the passive torques)
at ``B`` measured states in one pass, each simulation on its own model when the inner models
differ (perturbed masses, inertias, centres of mass).

A simulation whose sensor is ideal measures the plant's own state, and when its inner model is
the plant's model in everything the position and velocity stages read for those quantities
(:func:`same_forward`), the plant's ``mj_step`` has already computed them at that state: the
plants then finish each period with those stages (``mjSTAGE_VEL``, kept for the next step by a
persistent batch) and the controllers read the plant's fields, with no pass of their own.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence

import mujoco
import mujoco.batch
import numpy as np
from numpy.typing import NDArray

from redqp.collision.audit import BatchAudit
from redqp.errors import InputError
from redqp.robots.model import RobotModel
from redqp.simulation.plant import MAX_TORQUE, Plant, motor_torque, rejected_torque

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


#: The ``MjData`` outputs :class:`ControllerBatch` may read (bound outputs are copied after every call).
_FRAME_FIELDS = ("site_xpos", "site_xmat", "xaxis", "xanchor", "M", "qfrc_bias")

#: The model fields that decide a plant's dynamics, compared by :func:`plant_signature`.
_PHYSICS_FIELDS = (
    "body_mass", "body_inertia", "body_ipos", "body_iquat", "body_pos", "body_quat", "body_gravcomp", "jnt_axis",
    "jnt_pos", "jnt_stiffness", "jnt_limited", "dof_damping", "dof_frictionloss", "dof_armature", "geom_contype",
    "geom_conaffinity", "geom_size", "geom_pos",
)  # fmt: skip


#: What the position and velocity stages of :func:`same_forward` may differ in: joint ranges and
#: friction loss make constraint rows, joint damping passive forces, and the actuation flag
#: gates the actuator forces; none enters the frames, ``M`` or ``qfrc_bias``.
_FORWARD_IGNORED = frozenset({"jnt_range", "dof_frictionloss", "dof_damping"})
_ACTUATION = int(mujoco.mjtDisableBit.mjDSBL_ACTUATION)


def same_forward(plant: mujoco.MjModel, model: mujoco.MjModel) -> bool:
    """Whether ``model``'s position and velocity stages give the plant's frames, ``M`` and ``qfrc_bias``.

    Exact: every size, option and array of the two models is compared byte for byte, except
    :data:`_FORWARD_IGNORED` and the actuation flag (``mjDSBL_ACTUATION``, which a
    :class:`~redqp.simulation.plant.Plant` sets), which those stages do not read for the site
    and joint frames (``site_xpos``, ``site_xmat``, ``xaxis``, ``xanchor``), the joint-space
    inertia ``M`` and ``qfrc_bias``; they do for the passive torques, which this does not cover.
    """
    if plant is model:
        return True
    for name in dir(plant):
        if name.startswith("_") or name in _FORWARD_IGNORED or name in ("opt", "stat", "vis"):
            continue
        a, b = getattr(plant, name), getattr(model, name)
        if isinstance(a, np.ndarray):
            if a.shape != b.shape or a.dtype != b.dtype or a.tobytes() != b.tobytes():
                return False
        elif isinstance(a, int) and a != b:
            return False
    for name in dir(plant.opt):
        if name.startswith("_"):
            continue
        a, b = getattr(plant.opt, name), getattr(model.opt, name)
        if name == "disableflags":
            a, b = a & ~_ACTUATION, b & ~_ACTUATION
        if callable(a):
            continue
        if np.asarray(a).tobytes() != np.asarray(b).tobytes():
            return False
    return True


#: What :func:`without_contacts` disables.
_NO_CONTACT = int(mujoco.mjtDisableBit.mjDSBL_CONTACT) | int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)


def without_contacts(model: mujoco.MjModel) -> mujoco.MjModel:
    """``model``, or a copy of it that detects no contacts and makes no constraints, for a batch that reads neither.

    The position stage then skips the collision detection (the broad and narrow phases against a
    scene's obstacles) and the constraint rows; the frames, ``M``, ``C q̇ + g``, the passive
    torques, ``cdof`` and the subtree centres of mass are those of ``model``. A model that
    already disables both is returned as it is.
    """
    if model.opt.disableflags & _NO_CONTACT == _NO_CONTACT:
        return model
    copied = copy.copy(model)
    copied.opt.disableflags |= _NO_CONTACT
    return copied


def model_bytes(model: mujoco.MjModel) -> bytes:
    """The whole model as MuJoCo saves it (MJB): equal bytes, equal models."""
    buffer = np.zeros(mujoco.mj_sizeModel(model), dtype=np.uint8)
    mujoco.mj_saveModel(model, None, buffer)
    return buffer.tobytes()


def without_contacts_each(models: Sequence[mujoco.MjModel]) -> list[mujoco.MjModel]:
    """:func:`without_contacts` of each model, one copy for all the models of equal content (:func:`model_bytes`).

    (Runs built alone have models of their own, most often equal: one copy serves them all.)
    """
    by_object: dict[int, mujoco.MjModel] = {}
    by_content: dict[bytes, mujoco.MjModel] = {}
    out = []
    for model in models:
        copied = by_object.get(id(model))
        if copied is None:
            key = model_bytes(model)
            copied = by_content.get(key)
            if copied is None:
                copied = by_content[key] = without_contacts(model)
            by_object[id(model)] = copied
        out.append(copied)
    return out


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


def _coordinates(robot: RobotModel) -> tuple[slice | NDArray[np.int_], slice | NDArray[np.int_]]:
    """The joints' ``qpos`` and ``qvel`` addresses: slices (no copies) when they are the leading, ordered ones."""
    n = robot.n
    if np.all(robot.qpos_adr == np.arange(n)) and np.all(robot.dof_adr == np.arange(n)):
        return slice(0, n), slice(0, n)
    return robot.qpos_adr, robot.dof_adr


class PlantBatch:
    """``B`` copies of one plant, stepped together; the torque input of :class:`Plant`, vectorised.

    Each plant of ``plants`` must have the dynamics of the first (:func:`plant_signature`), its
    torque ranges and saturation (the batch simulates a copy of the first plant's model): a run's
    own :class:`Plant` stays the definition of what it simulates.

    With ``frames``, each :meth:`step` ends with the position and velocity stages at the new
    state (a persistent batch, whose next step continues from them: the same integration, bit
    for bit) and :attr:`fields` holds what :class:`ControllerBatch` reads of them.

    A plant that watches for collisions (:meth:`Plant.watch`) is audited as :meth:`Plant.step`
    audits it: the batch then steps one ``mj_step`` at a time, puts each simulation's moving
    obstacles at ``p₀ + v t`` of its own time before each, and after each runs the plant's own
    :class:`~redqp.collision.audit.CollisionAudit` on that simulation's state (the geom frames of
    the state the step started from, the batch's ``geom_xpos`` and ``geom_xmat``, on a scratch
    ``MjData``; its whole ``MjData``, contacts included, from the persistent batch when MuJoCo
    found contacts). When every audit watches the same pairs, the audits are checked together
    (:class:`~redqp.collision.audit.BatchAudit`): the same counts, with the pairs that cannot be
    a simulation's closest decided for all simulations at once and spared their distance calls.

    Args:
        plants: One plant per simulation (the runs' own, as built for the per-run engine).
        nthread: Threads of MuJoCo's pool (0: all CPUs).
        frames: The outputs of the stages the controllers read (:meth:`ControllerBatch.fields_read`), to
            compute and bind (none: the plain integration). Not with audited plants.

    Raises:
        InputError: The plants differ in their dynamics, torque ranges or saturation, or ``frames``
            are asked of audited plants.
    """

    def __init__(self, plants: Sequence[Plant], nthread: int = 1, frames: Sequence[str] = ()) -> None:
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
        # per joint, |τ| up to this is applied unclipped and accepted (negative: a range that excludes 0)
        ranges = np.minimum(-self.lower_torque, self.upper_torque) if self.saturate else np.inf
        self._unclipped = np.minimum(ranges, MAX_TORQUE)
        #: Each plant's audit and scene (``None``: not audited, no obstacles).
        self.audits = [plant.audit for plant in plants]
        self.scenes = [plant.scene for plant in plants]
        #: Whether some plant is audited (then every :meth:`step` steps one ``mj_step`` at a time).
        self.audited = any(audit is not None for audit in self.audits)
        if self.audited and frames:
            raise InputError("audited plants finish no period with the controllers' stages (frames)")
        persistent = bool(frames) or self.audited  # (an audited batch reads its contacts from each MjData)
        self.batch = mujoco.batch.Batch(self.model, self.nsim, nthread=nthread, persistent=persistent)
        self._stage = int(mujoco.mjtStage.mjSTAGE_VEL if frames else mujoco.mjtStage.mjSTAGE_NONE)
        #: The bound ``frames`` (empty without).
        self.fields = {name: self.batch.bind(name) for name in frames}
        self._qpos_adr, self._dof_adr = _coordinates(first.robot)
        self._qpos, self._qvel = self.batch.bind("qpos"), self.batch.bind("qvel")
        # the joints' positions and velocities as one slice of the state rows (the bound fields are
        # views of them), when they are the model's whole qpos and qvel, adjacent
        state, n = self.batch.state, first.robot.n
        qpos, qvel = ((f.ctypes.data - state.ctypes.data) // state.itemsize for f in (self._qpos, self._qvel))
        whole = isinstance(self._qpos_adr, slice) and self.model.nq == self.model.nv == n and qvel == qpos + n
        self._state = state[:, qpos : qpos + 2 * n] if whole else None
        self._bad_qacc = self.batch.warning[:, _BAD_QACC, 1]
        self._force = self.batch.bind("qfrc_applied")
        #: The audits checked together, when every audit watches the same pairs (else ``None``: one by one).
        self._audit = BatchAudit.of(self.audits, self.batch) if self.audited else None
        if self.audited:  # (bound outputs are copied after every call: only for an audit)
            self._time, self._mocap = self.batch.bind("time"), self.batch.bind("mocap_pos")
        if self.audited and self._audit is None:  # (the audits one by one: what each reads of its simulation)
            self._ncon = self.batch.bind("ncon")
            self._geom_xpos, self._geom_xmat = self.batch.bind("geom_xpos"), self.batch.bind("geom_xmat")
            self._frames = mujoco.MjData(self.model)  # the geom frames of one simulation (never a contact)
            self._whole = mujoco.MjData(self.model)  # one simulation's MjData, when it has contacts
        #: Per simulation: why its last :meth:`step` failed (``""``: it did not).
        self.faults = [""] * self.nsim
        self._faulted = False  # some entry of faults is set

    def reset(self, q: FloatArray) -> None:
        """Place simulation ``i`` at rest at ``q[i]`` [rad], time 0 (as :meth:`Plant.reset`)."""
        self.batch.reset(stage=mujoco.mjtStage.mjSTAGE_NONE)
        self._qpos[:, self._qpos_adr] = q
        self._qvel[:, self._dof_adr] = 0.0
        for i, scene in enumerate(self.scenes):
            if scene is not None and scene.moving:
                scene.write(self._mocap[i], 0.0)
        for audit in self.audits:
            if audit is not None:
                audit.reset()
        self.batch.forward()
        self.faults = [""] * self.nsim
        self._faulted = False

    def measure(self) -> FloatArray:
        """The true states ``(q, q̇)`` [rad, rad/s]: a (B, 2n) copy, the joint positions then the velocities."""
        if self._state is not None:
            return np.array(self._state)
        return np.concatenate([self._qpos[:, self._qpos_adr], self._qvel[:, self._dof_adr]], axis=1)

    def applied_torque(self, tau: FloatArray) -> FloatArray:
        """The torque [N m] the motors deliver for ``τ`` (B, n): :func:`~redqp.simulation.plant.motor_torque`."""
        return motor_torque(tau, self.lower_torque, self.upper_torque, self.saturate)

    def step(self, tau: FloatArray, substeps: int, stepping: BoolArray | None = None) -> FloatArray:
        """Hold ``τ[i]`` for ``substeps`` integration steps in each simulation ``i`` where ``stepping`` (all: ``None``).

        As :meth:`Plant.step`: a non-finite torque, or one above
        :data:`~redqp.simulation.plant.MAX_TORQUE` in magnitude, is not applied (zero instead,
        and :attr:`faults` says why); MuJoCo errors are faults too. Returns the applied torques
        (B, n) (zero where not ``stepping``): ``tau`` itself when every command is applied as it is.
        """
        if stepping is None and (np.abs(tau) <= self._unclipped).all():  # the usual period: every command as it is
            self._force[:, self._dof_adr] = tau
            self._advance(None, substeps)
            return tau
        applied = self.applied_torque(tau)
        every = np.ones(self.nsim, dtype=bool) if stepping is None else stepping
        with np.errstate(invalid="ignore"):
            rejected = ~(np.abs(applied) <= MAX_TORQUE).all(axis=1)
        blocked = rejected | ~every
        force = np.where(blocked[:, None], 0.0, applied) if blocked.any() else applied
        self._force[:, self._dof_adr] = force
        self._advance(None if every.all() else np.flatnonzero(every), substeps)
        for i in np.flatnonzero(rejected & every):
            if not self.faults[i]:
                self._faulted = True
                self.faults[i] = rejected_torque(float(self.batch.bind("time")[i]))
        return force

    def _advance(self, ids: NDArray[np.int_] | None, substeps: int) -> None:
        """``substeps`` integration steps of the simulations ``ids`` (all: ``None``); MuJoCo's errors are faults."""
        if self.audited:
            self._audited_steps(np.arange(self.nsim) if ids is None else ids, substeps)
            return
        try:
            self.batch.step(ids, nstep=substeps, stage=self._stage)
        except mujoco.batch.SimulationError as exc:
            self._fault(exc)

    def _fault(self, exc: mujoco.batch.SimulationError) -> NDArray[np.int_]:
        """Record MuJoCo's errors of a call as the faults of its simulations; their ids."""
        self._faulted = True
        for i in exc.ids:
            self.faults[int(i)] = f"MuJoCo: {self.batch.error(int(i))}"
        return np.asarray(exc.ids, dtype=int)

    def _audited_steps(self, ids: NDArray[np.int_], substeps: int) -> None:
        """``substeps`` single ``mj_step`` calls of ``ids``, as :meth:`Plant.step` takes them on an audited plant.

        Before each, every simulation's moving obstacles are placed at its own time; after each,
        its audit checks the state the step started from. A simulation MuJoCo fails on steps no
        further this period.
        """
        audits, scenes = self.audits, self.scenes
        sims = ids.tolist()
        for i in sims:
            audit = audits[i]
            if audit is not None:
                audit.start_period()
        every = len(sims) == self.nsim
        for _ in range(substeps):
            for i in sims:
                scene = scenes[i]
                if scene is not None and scene.moving:
                    scene.write(self._mocap[i], float(self._time[i]))
            try:
                self.batch.step(None if every else np.asarray(sims, dtype=int), nstep=1)
            except mujoco.batch.SimulationError as exc:
                failed = set(self._fault(exc).tolist())
                sims = [i for i in sims if i not in failed]
                every = False
            if self._audit is not None:
                self._audit.check(sims)
                continue
            for i in sims:  # (audits of different pairs: each on its own)
                audit = audits[i]
                if audit is not None:
                    audit.check(self._state_of(i, bool(audit.pairs)))

    def _state_of(self, sim: int, frames: bool) -> mujoco.MjData:
        """Simulation ``sim``'s last step as the audit reads it: its time, geom frames (with ``frames``) and contacts.

        Without contacts, a scratch ``MjData`` given the batch's ``time``, ``geom_xpos`` and
        ``geom_xmat`` of ``sim`` (what ``mj_geomDistance`` reads); with some, its whole ``MjData``.
        """
        if self._ncon[sim]:
            return self.batch.get_data(sim, self._whole)
        data = self._frames
        data.time = self._time[sim]
        if frames:
            data.geom_xpos[:] = self._geom_xpos[sim]
            data.geom_xmat[:] = self._geom_xmat[sim]
        return data

    def period_min(self) -> FloatArray:
        """(B,) Each audited plant's smallest monitored distance [m] of its last period (NaN: none watched)."""
        return np.array([
            audit.period_min if audit is not None and audit.pairs else np.nan for audit in self.audits
        ])  # fmt: skip

    def troubled(self) -> bool:
        """Whether some simulation has a fault or has reported unstable accelerations (see :meth:`unstable`)."""
        return self._faulted or bool(self._bad_qacc.any())

    def unstable(self) -> BoolArray:
        """Per simulation: MuJoCo has reported unstable accelerations (``mjWARN_BADQACC``)."""
        return np.asarray(self._bad_qacc > 0)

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
    The ``shared`` simulations read those fields from the plants' pass instead (their measured
    state is the plant's, their model the plant's: :func:`same_forward`), and only the others
    run a pass of their own.

    Args:
        robot: The controllers' kinematic model.
        dynamics: Each simulation's inner-loop model (``robot`` itself, or a perturbed copy of
            it with the same layout).
        nthread: Threads of MuJoCo's pool (0: all CPUs).
        plant: The plants' bound stages (:attr:`PlantBatch.fields`), read for ``shared``.
        shared: (B,) The simulations whose fields are the plant's (none: ``None``).
    """

    def __init__(
        self, robot: RobotModel, dynamics: Sequence[RobotModel], nthread: int = 1,
        plant: dict[str, FloatArray] | None = None, shared: BoolArray | None = None,
    ) -> None:  # fmt: skip
        self.robot = robot
        self.nsim = len(dynamics)
        # (on copies without contacts: nothing read here depends on them, :func:`without_contacts`)
        kinematic, *each = without_contacts_each([robot.mj_model, *(d.mj_model for d in dynamics)])
        #: Per simulation, the (contact-free) model it is evaluated on.
        self.models = each
        self.batch = mujoco.batch.Batch(kinematic, self.nsim, nthread=nthread)
        if any(model is not kinematic for model in each):
            self.batch.set_models(each)
        self._qpos_adr, self._dof_adr = _coordinates(robot)
        self._qpos, self._qvel = self.batch.bind("qpos"), self.batch.bind("qvel")
        self._site = robot.site_id
        # bound outputs are copied out after every call: bind only what is read
        self._own = {name: self.batch.bind(name) for name in self.fields_read(robot)}
        self._plant = plant or {}
        self.shared = np.zeros(self.nsim, dtype=bool) if shared is None or not plant else np.asarray(shared)
        self._all_shared = bool(self.shared.all())
        ids = robot.joint_ids
        contiguous = bool(np.all(ids == np.arange(ids[0], ids[0] + len(ids))))
        self._joints: slice | NDArray[np.int_] = slice(int(ids[0]), int(ids[0]) + len(ids)) if contiguous else ids
        self._frames = robot.derivatives()
        self.has_passive = any(d.has_passive_torque for d in dynamics)
        self._passive = self.batch.bind("qfrc_passive") if self.has_passive else None
        rows, cols, entries = dense_mass_map(robot.mj_model, robot.dof_adr)
        n = robot.n
        index = np.full((n, n), -1)
        index[rows, cols] = index[cols, rows] = entries
        #: ``M[..., dense]`` is the dense inertia, flattened, when every entry is stored (a chain)
        self._dense = index.ravel() if (index >= 0).all() else None
        self._rows, self._cols, self._entries = rows, cols, entries
        self._no_rotation = np.zeros((self.nsim, 9))
        self.task = robot.task

    @staticmethod
    def fields_read(robot: RobotModel) -> tuple[str, ...]:
        """The ``MjData`` outputs :meth:`evaluate` reads for the task of ``robot`` (the site's rotation for a pose)."""
        return tuple(name for name in _FRAME_FIELDS if name != "site_xmat" or robot.task.has_orientation)

    def evaluate(
        self, q: FloatArray, qd: FloatArray, alive: BoolArray | None = None
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """``(x (B, c), J (B, m, n), M (B, n, n), bias (B, n))`` at ``(q, q̇)`` (B, n) each.

        The ``shared`` simulations that are ``alive`` (``None``: all) read the plants' fields; the
        others (the stopped ones at their stand-in state) are evaluated here.
        """
        own = ~self.shared if alive is None else ~(self.shared & alive)
        if (alive is None and self._all_shared) or not own.any():
            fields = self._read(self._plant)
        else:
            self._qpos[:, self._qpos_adr] = q
            self._qvel[:, self._dof_adr] = qd
            every = own.all()
            self.batch.forward(None if every else np.flatnonzero(own), stage=mujoco.mjtStage.mjSTAGE_VEL)
            fields = self._read(self._own)
            if not every:
                plant = self._read(self._plant)
                fields = tuple(
                    np.where(own.reshape(-1, *([1] * (mine.ndim - 1))), mine, theirs)
                    for mine, theirs in zip(fields, plant, strict=True)
                )
        xpos, z, a, rot, values, bias = fields
        jacobian = self._frames.jacobian_of_frames(z, a, xpos, self.task)
        x = self.task.coordinates_stack(xpos, rot)
        n = self.robot.n
        if self._dense is not None:
            mass = values.reshape(self.nsim, n, n)
        else:
            mass = np.zeros((self.nsim, n, n))
            sparse = values[:, self._entries]
            mass[:, self._rows, self._cols] = sparse
            mass[:, self._cols, self._rows] = sparse
        return x, jacobian, mass, bias

    def _read(self, source: dict[str, FloatArray]) -> tuple[FloatArray, ...]:
        """Site position (B, 3), joint axes and anchors (B, n, 3), site rotation (B, 9), ``M`` and bias (B, n).

        The frames may be views of ``source`` (read before its next call); the bias is a copy.
        """
        rot = source["site_xmat"][:, self._site] if self.task.has_orientation else self._no_rotation
        mass = source["M"]
        return (
            source["site_xpos"][:, self._site], source["xaxis"][:, self._joints], source["xanchor"][:, self._joints],
            # (np.take: a C-ordered copy; fancy indexing along axis 1 would lay it out by columns,
            # and einsum's sums over M follow the layout)
            rot, mass if self._dense is None else np.take(mass, self._dense, axis=1),
            np.array(source["qfrc_bias"][:, self._dof_adr]),
        )  # fmt: skip

    def passive(self) -> FloatArray:
        """``τ_p`` (B, n) [N m] of the last :meth:`evaluate`: MuJoCo's ``qfrc_passive`` (0 without).

        Only the simulations :meth:`evaluate` evaluated itself have theirs (the shared ones read none).
        """
        if self._passive is None:
            return np.zeros((self.nsim, self.robot.n))
        return np.array(self._passive[:, self._dof_adr])

    def positions(self, q: FloatArray) -> FloatArray:
        """Task coordinates ``x = f(q)`` (B, c) of the kinematic model at ``q`` (B, n)."""
        self._qpos[:, self._qpos_adr] = q
        self.batch.forward(stage=mujoco.mjtStage.mjSTAGE_POS)
        rot = self._own["site_xmat"][:, self._site] if self.task.has_orientation else self._no_rotation
        return self.task.coordinates_stack(self._own["site_xpos"][:, self._site], rot)
