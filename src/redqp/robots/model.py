"""A serial arm described by MJCF: kinematics and dynamics queried from MuJoCo.

A :class:`RobotModel` owns its own ``MjData`` and is never the simulated plant: the
controller's model and the plant may differ (see :mod:`redqp.simulation.plant`).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import mujoco
import numpy as np
from numpy.typing import NDArray

from redqp.errors import InputError, ModelError
from redqp.numerics import all_finite
from redqp.robots.drive import joint_drives
from redqp.robots.jacobian_derivatives import JacobianDerivatives
from redqp.robots.stacked import StackedQueries
from redqp.robots.taskspace import TaskSpace
from redqp.robots.toolframe import ToolFrame, compile_model

if TYPE_CHECKING:
    from redqp.robots.scene import Scene

FloatArray = NDArray[np.float64]

#: Model arrays whose nonzero entries make passive springs (``_SPRING_FIELDS``) or dampers act.
_SPRING_FIELDS = ("jnt_stiffness", "jnt_stiffnesspoly", "tendon_stiffness", "tendon_stiffnesspoly", "flex_stiffness")
_DAMPER_FIELDS = (
    "dof_damping",
    "dof_dampingpoly",
    "tendon_damping",
    "tendon_dampingpoly",
    "actuator_damping",
    "actuator_dampingpoly",
    "flex_damping",
)


@dataclass(frozen=True)
class KinematicState:
    """Kinematic quantities at one configuration.

    Attributes:
        q: Joint positions [rad], shape (n,).
        x: Task coordinates, shape (coord_dim,).
        jacobian: Task Jacobian ``J = ∂x/∂q``, shape (m, n).
    """

    q: FloatArray
    x: FloatArray
    jacobian: FloatArray


def range_violation(q: FloatArray, lower: FloatArray, upper: FloatArray) -> FloatArray:
    """Largest distance [rad] by which ``q`` (…, n) lies outside ``[lower, upper]`` (…, n), over any leading axes (…).

    ``max(0, maxᵢ(lowerᵢ − qᵢ), maxᵢ(qᵢ − upperᵢ))``: 0 inside the ranges (infinite bounds: no range).
    """
    return np.maximum(lower - q, q - upper).max(axis=-1, initial=0.0)


class RobotModel:
    """A fixed-base serial arm of hinge joints, its end-effector site and a task space.

    Every degree of freedom of the MJCF model must be one of the named hinge joints, so that
    ``q`` (n,) is the whole configuration. Joint limits are read from the MJCF ``range``
    attributes (whether or not the plant enforces them), torque limits from the joints' actuators
    by the rules of :mod:`redqp.robots.drive` (infinite when a joint's input is unbounded).

    Args:
        model: Compiled MuJoCo model.
        site: Name of the end-effector site.
        task: Task space (which coordinates of the site are controlled).
        joints: Names of the joints in the order of ``q``; default: all joints of the model.
        name: Label used in reports.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        site: str,
        task: TaskSpace,
        joints: Sequence[str] | None = None,
        name: str = "robot",
    ) -> None:
        self.mj_model = model
        self.data = mujoco.MjData(model)
        self.task = task
        self.name = name
        all_joints = [model.joint(i).name for i in range(model.njnt)]
        self.site_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
        if self.site_id < 0:
            sites = [model.site(i).name for i in range(model.nsite)]
            raise ModelError(f"site {site!r} not found in the MJCF model; available sites: {sites}")
        self.site = site
        names = list(joints) if joints is not None else all_joints
        if not names:
            raise ModelError("the MJCF model has no joints; a robot needs at least one hinge joint")
        ids = []
        for jname in names:
            jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, jname)
            if jid < 0:
                raise ModelError(f"joint {jname!r} not found in the MJCF model; available joints: {all_joints}")
            if model.jnt_type[jid] != mujoco.mjtJoint.mjJNT_HINGE:
                kind = mujoco.mjtJoint(model.jnt_type[jid]).name.removeprefix("mjJNT_").lower()
                hinges = [j for j in all_joints if model.jnt_type[model.joint(j).id] == mujoco.mjtJoint.mjJNT_HINGE]
                raise ModelError(
                    f"joint {jname!r} is of type {kind!r}; only hinge joints are supported: name the arm's "
                    f"hinge joints in robot.joints (the others are then frozen), e.g. {hinges}"
                )
            ids.append(jid)
        if len(set(ids)) != len(ids):
            raise ModelError(f"joint names repeat: {names}")
        if model.nv != len(ids):
            missing = [j for j in all_joints if j not in names]
            raise ModelError(
                f"the model has {model.nv} degrees of freedom but {len(ids)} joints were named; "
                f"every degree of freedom must be a named hinge joint (unnamed: {missing}); "
                "RobotModel.from_xml freezes the joints not named"
            )
        self.joint_names = tuple(names)
        #: What :meth:`from_xml` compiled (file or text, tool frame, joints, package folders), for :meth:`rebuilt`.
        self.source: tuple[str | Path, ToolFrame, tuple[str, ...] | None, tuple[str | Path, ...]] | None = None
        #: The obstacles compiled into this model (moved by ``scene.place(self.data, t)``), or
        #: ``None``; set by :func:`redqp.compose.build.build`.
        self.scene: Scene | None = None
        #: Joints of the file frozen by :meth:`from_xml` (see :mod:`redqp.robots.freeze`).
        self.frozen_joints: tuple[str, ...] = ()
        self.joint_ids = np.array(ids)
        self.qpos_adr = model.jnt_qposadr[self.joint_ids].copy()
        self.dof_adr = model.jnt_dofadr[self.joint_ids].copy()
        self.n = len(ids)
        self.m = task.dim
        if self.m > self.n:
            raise ModelError(f"task {task.describe()} has {self.m} rows but the robot has only {self.n} joints")
        # a joint has a limit when its range is an interval (lower < upper), whether or not the
        # plant enforces it (jnt_limited: the built-in arms carry ranges with limited="false");
        # a joint without a range (a continuous joint: jnt_range [0, 0]) has no limit at all
        rng = model.jnt_range[self.joint_ids]
        has_range = rng[:, 1] > rng[:, 0]
        self.lower = np.where(has_range, rng[:, 0], -np.inf)
        self.upper = np.where(has_range, rng[:, 1], np.inf)
        self.torque_limits = self._torque_limits()
        self._identity_order = bool(
            np.all(self.qpos_adr == np.arange(self.n)) and np.all(self.dof_adr == np.arange(self.n))
        )
        self._jac_p = np.zeros((3, model.nv))
        self._jac_r = np.zeros((3, model.nv))
        self._mass = np.zeros((model.nv, model.nv))
        self._q_key: bytes | None = None
        self._crb_done = False
        # views of the scratch MjData's arrays, taken once (each attribute access builds a new view)
        self._qpos = self.data.qpos
        self._qvel = self.data.qvel
        self._qacc = self.data.qacc
        self._site_xpos = self.data.site_xpos[self.site_id]
        self._site_xmat = self.data.site_xmat[self.site_id].reshape(3, 3)
        self._rne_out = np.zeros(model.nv)
        self._armature = model.dof_armature.copy()
        self._has_armature = bool(np.any(self._armature))
        # M q̈ by recursive Newton-Euler leaves out only the dofs' armature (added back below); a
        # tendon's armature would also enter M, so such models take the M(q) q̈ + bias route
        tendon_armature = getattr(model, "tendon_armature", np.zeros(0))
        self._rne_exact = model.ntendon == 0 or not np.any(tendon_armature)
        self._derivatives: JacobianDerivatives | None = None

    @classmethod
    def from_xml(
        cls,
        xml: str | Path,
        site: str | ToolFrame,
        task: TaskSpace,
        joints: Sequence[str] | None = None,
        name: str | None = None,
        package_dirs: Sequence[str | Path] = (),
    ) -> RobotModel:
        """Build a robot from an MJCF or URDF file path, or an MJCF string (anything starting with ``<``).

        Args:
            xml: The file (``.urdf``: URDF, else MJCF) or MJCF text.
            site: The tool frame: a site name, or a :class:`~redqp.robots.toolframe.ToolFrame`
                (a site or a body's origin with an optional fixed offset, compiled in as a site).
            task: Task space of the tool frame.
            joints: Names of the joints in the order of ``q``; default: all joints of the model.
                Every other joint of the file is frozen (:mod:`redqp.robots.freeze`).
            name: Label used in reports; default: the file's stem (``robot`` for text).
            package_dirs: Folders searched first for ``package://`` mesh paths (then the file's
                folder and its parents; see :func:`~redqp.robots.toolframe.load_spec`).
        """
        tool = ToolFrame.of(site)
        model, site_name, label, frozen = compile_model(xml, tool, joints, package_dirs)
        robot = cls(model, site_name, task, joints, name or label)
        robot.frozen_joints = frozen
        robot.source = (xml, tool, None if joints is None else tuple(joints), tuple(package_dirs))
        return robot

    def rebuilt(self, edit: Callable[[mujoco.MjSpec], None]) -> RobotModel:
        """The same robot compiled again from its source with ``edit`` applied to the spec last.

        Raises:
            ModelError: The robot was not built by :meth:`from_xml`, or the edited spec does not compile.
        """
        if self.source is None:
            raise ModelError(f"robot {self.name!r} was not built from a file or MJCF text and cannot be rebuilt")
        xml, tool, joints, package_dirs = self.source
        model, site_name, _, frozen = compile_model(xml, tool, joints, package_dirs, edit)
        robot = RobotModel(model, site_name, self.task, self.joint_names, self.name)
        robot.frozen_joints = frozen
        robot.source = self.source
        return robot

    def _torque_limits(self) -> FloatArray:
        """``max(|τ_lo|, |τ_hi|)`` [N m] of each joint's torque input (see :mod:`redqp.robots.drive`)."""
        drives = joint_drives(self.mj_model, self.joint_ids, self.joint_names)
        return np.array([drive.limit for drive in drives])

    def copy(self) -> RobotModel:
        """An independent model (own ``MjData``) sharing the same ``MjModel`` (and scene)."""
        robot = RobotModel(self.mj_model, self.site, self.task, self.joint_names, self.name)
        robot.scene, robot.source, robot.frozen_joints = self.scene, self.source, self.frozen_joints
        return robot

    def keyframe(self, name: str) -> FloatArray:
        """The joint angles [rad] (n,) of the model's keyframe ``name`` (its ``qpos``).

        Raises:
            ModelError: The model has no keyframe of that name; the message lists the available ones.
        """
        model = self.mj_model
        names = [model.key(k).name for k in range(model.nkey)]
        if name not in names:
            raise ModelError(f"robot {self.name!r} has no keyframe {name!r}; available keyframes: {names}")
        return model.key_qpos[names.index(name)][self.qpos_adr].copy()

    # -- state ------------------------------------------------------------------------------------
    def check_q(self, q: FloatArray, what: str = "q") -> FloatArray:
        """Return ``q`` as a float array of shape (n,), or raise :class:`InputError`."""
        arr = q if type(q) is np.ndarray and q.dtype == np.float64 else np.asarray(q, dtype=float)
        if arr.shape != (self.n,):
            raise InputError(f"{what} must have shape ({self.n},) for robot {self.name!r}, got {arr.shape}")
        if not all_finite(arr):
            raise InputError(f"{what} must be finite, got {arr}")
        return arr

    def _at(self, q: FloatArray) -> None:
        """Bring the scratch ``MjData`` to configuration ``q``: position stage computed once per q.

        ``mj_kinematics`` and ``mj_comPos`` run only when ``q`` differs from the last one seen, so
        the outer loop's kinematics and the inner loop's ``M`` and bias share one pass.
        """
        key = q.tobytes()
        if key == self._q_key:
            return
        if q.shape != (self.n,) or not np.isfinite(q).all():
            self.check_q(q)  # raises InputError with the shape or the non-finite values
        if self._identity_order:
            self._qpos[:] = q
        else:
            self._qpos[self.qpos_adr] = q
        mujoco.mj_kinematics(self.mj_model, self.data)
        mujoco.mj_comPos(self.mj_model, self.data)
        self._q_key = key
        self._crb_done = False

    def _site_jacobians(self) -> tuple[FloatArray, FloatArray]:
        mujoco.mj_jacSite(self.mj_model, self.data, self._jac_p, self._jac_r, self.site_id)
        if self._identity_order:
            return self._jac_p, self._jac_r
        return self._jac_p[:, self.dof_adr], self._jac_r[:, self.dof_adr]

    def kinematics(self, q: FloatArray) -> KinematicState:
        """Task coordinates and task Jacobian at ``q`` [rad]."""
        q = np.asarray(q, dtype=float)
        self._at(q)
        return self._read_kinematics(q)

    def _read_kinematics(self, q: FloatArray) -> KinematicState:
        jp, jr = self._site_jacobians()
        return KinematicState(
            q=np.array(q, dtype=float),
            x=self.task.coordinates(self._site_xpos, self._site_xmat),
            jacobian=np.array(self.task.jacobian(jp, jr)),
        )

    def position(self, q: FloatArray) -> FloatArray:
        """Forward kinematics ``x = f(q)``."""
        return self.kinematics(q).x

    def jacobian(self, q: FloatArray) -> FloatArray:
        """Task Jacobian ``J(q)`` (m, n)."""
        return self.kinematics(q).jacobian

    def mass_matrix(self, q: FloatArray) -> FloatArray:
        """Joint-space inertia ``M(q)`` [kg m²] (n, n), from ``mj_crb`` and ``mj_fullM``."""
        self._at(np.asarray(q, dtype=float))
        if not self._crb_done:
            mujoco.mj_crb(self.mj_model, self.data)
            self._crb_done = True
        return self._read_mass()

    def _read_mass(self) -> FloatArray:
        mujoco.mj_fullM(self.mj_model, self.data, self._mass)
        if self._identity_order:
            return self._mass.copy()
        return self._mass[np.ix_(self.dof_adr, self.dof_adr)]

    def bias(self, q: FloatArray, qd: FloatArray) -> FloatArray:
        """Bias torques ``C(q, q̇) q̇ + g(q)`` [N m] (n,), MuJoCo's ``qfrc_bias``."""
        self._at(np.asarray(q, dtype=float))
        if self._identity_order:
            self._qvel[:] = qd
        else:
            self._qvel[self.dof_adr] = qd
        mujoco.mj_comVel(self.mj_model, self.data)
        mujoco.mj_rne(self.mj_model, self.data, 0, self.data.qfrc_bias)
        return self._read_dofs(self.data.qfrc_bias)

    def inverse_dynamics(self, q: FloatArray, qd: FloatArray, qdd: FloatArray) -> FloatArray:
        r"""Joint torques ``τ = M(q) q̈ + C(q, q̇) q̇ + g(q)`` [N m] (n,) for accelerations ``q̈`` [rad/s²].

        One recursive Newton-Euler pass (``mj_rne`` with the acceleration term) instead of
        building ``M`` (``mj_crb``, ``mj_fullM``) and multiplying: the same torque up to round-off
        (``M``'s armature, absent from the recursion, is added as ``diag(armature) q̈``). Models
        whose tendons carry armature use ``mass_matrix(q) @ q̈ + bias(q, q̇)``.
        """
        if not self._rne_exact:
            return self.mass_matrix(q) @ qdd + self.bias(q, qd)
        self._at(np.asarray(q, dtype=float))
        if self._identity_order:
            self._qvel[:] = qd
            self._qacc[:] = qdd
        else:
            self._qvel[self.dof_adr] = qd
            self._qacc[self.dof_adr] = qdd
        mujoco.mj_comVel(self.mj_model, self.data)
        out = self._rne_out
        mujoco.mj_rne(self.mj_model, self.data, 1, out)
        if self._has_armature:
            out += self._armature * self._qacc
        return out.copy() if self._identity_order else out[self.dof_adr]

    def _read_dofs(self, vec: FloatArray) -> FloatArray:
        return vec.copy() if self._identity_order else vec[self.dof_adr]

    def gravity(self, q: FloatArray) -> FloatArray:
        """Gravity torques ``g(q) = ∇U(q)`` [N m] (n,): the bias at zero velocity."""
        return self.bias(q, np.zeros(self.n))

    @functools.cached_property
    def has_passive_torque(self) -> bool:
        """Whether MuJoCo's passive forces can be nonzero on this model (read once, at first use).

        True when the model has joint or tendon damping or stiffness (linear or polynomial),
        actuator damping, flex elasticity, gravity compensation or a fluid (density or viscosity),
        unless springs and dampers are disabled and nothing else remains.
        """
        m = self.mj_model
        flags = m.opt.disableflags
        springs = () if flags & mujoco.mjtDisableBit.mjDSBL_SPRING else _SPRING_FIELDS
        dampers = () if flags & mujoco.mjtDisableBit.mjDSBL_DAMPER else _DAMPER_FIELDS
        fields = (*springs, *dampers, "body_gravcomp")
        arrays = [np.asarray(getattr(m, name)) for name in fields if hasattr(m, name)]
        return bool(m.opt.density or m.opt.viscosity or any(arr.size and np.any(arr) for arr in arrays))

    def passive_torque(self, q: FloatArray, qd: FloatArray) -> FloatArray:
        r"""Passive joint torques ``τ_p(q, q̇)`` [N m] (n,), MuJoCo's ``qfrc_passive``.

        For joint springs and dampers ``τ_p = −D q̇ − K (q − q_ref)`` (``D`` the joints'
        ``damping``, ``K`` their ``stiffness``, ``q_ref`` their ``springref``); tendon and flex
        spring-dampers, gravity compensation and fluid forces are included when the model has them.
        Dry friction (``frictionloss``) is not a passive force in MuJoCo but a constraint, and is
        not part of ``τ_p``. Returns zeros without calling MuJoCo when :attr:`has_passive_torque`
        is False; otherwise ``mj_passive`` runs after the position stage (shared with the other
        queries at this ``q``) and ``mj_comVel`` (``mj_fwdPosition`` and ``mj_fwdVelocity``
        instead when the model has tendons, whose lengths and velocities the passive forces read).
        """
        if not self.has_passive_torque:
            return np.zeros(self.n)
        self._at(np.asarray(q, dtype=float))
        if self._identity_order:
            self._qvel[:] = qd
        else:
            self._qvel[self.dof_adr] = qd
        m, d = self.mj_model, self.data
        if m.ntendon:
            mujoco.mj_fwdPosition(m, d)
            mujoco.mj_fwdVelocity(m, d)  # computes qfrc_passive (mj_passive) and the bias
        else:
            mujoco.mj_comVel(m, d)
            mujoco.mj_passive(m, d)
        return self._read_dofs(d.qfrc_passive)

    def implicit_damping(self) -> FloatArray | None:
        r"""``h D`` [kg m²] (n,): the inertia MuJoCo's integrator adds to the joints through their damping.

        MuJoCo's ``Euler`` (unless ``eulerdamp`` is disabled), ``implicit`` and ``implicitfast``
        integrators treat the joints' damping ``D`` implicitly, solving ``(M + h D) q̈ = τ + …`` with
        the step ``h`` = ``opt.timestep``: the damping torque the arm receives over a step is
        ``−D (q̇ + h q̈)``, not ``−D q̇``. ``None`` when that term is absent (no damping, dampers
        disabled, ``RK4``, or ``Euler`` with ``eulerdamp`` disabled). Tendon damping, which the
        implicit integrators also treat implicitly, is not included.
        """
        m = self.mj_model
        damping = m.dof_damping[self.dof_adr]
        flags = m.opt.disableflags
        euler = m.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
        implicit = m.opt.integrator in (mujoco.mjtIntegrator.mjINT_IMPLICIT, mujoco.mjtIntegrator.mjINT_IMPLICITFAST)
        if not np.any(damping) or flags & mujoco.mjtDisableBit.mjDSBL_DAMPER:
            return None
        if implicit or (euler and not flags & mujoco.mjtDisableBit.mjDSBL_EULERDAMP):
            return m.opt.timestep * damping
        return None

    def potential_energy(self, q: FloatArray) -> float:
        """Gravitational potential energy ``U(q) = −Σ mᵢ gᵀ cᵢ`` [J], zero at the world origin."""
        m = self.mj_model
        if m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_GRAVITY:
            return 0.0
        self._at(np.asarray(q, dtype=float))
        return float(-np.sum(m.body_mass[:, None] * self.data.xipos * m.opt.gravity))

    def jacobian_derivatives(self, q: FloatArray) -> FloatArray:
        """Exact partial derivatives ``∂J/∂q_k`` of the task Jacobian, shape (n, m, n).

        See :class:`~redqp.robots.jacobian_derivatives.JacobianDerivatives` for the formulas (its
        constant masks are built on first use).
        """
        self._at(np.asarray(q, dtype=float))
        return self.derivatives()(self.data, self.task)

    def derivatives(self) -> JacobianDerivatives:
        """The ``∂J/∂q`` formulas of this chain and site (built once)."""
        if self._derivatives is None:
            self._derivatives = JacobianDerivatives(self.mj_model, self.joint_ids, self.dof_adr, self.site_id)
        return self._derivatives

    @functools.cached_property
    def stacked(self) -> StackedQueries:
        """The queries of this model at a stack of configurations (:mod:`redqp.robots.stacked`)."""
        return StackedQueries(self)

    def within_limits(self, q: FloatArray) -> bool:
        """True when every joint is inside its MJCF range."""
        return bool(np.all(q >= self.lower) and np.all(q <= self.upper))

    def limit_violation(self, q: FloatArray) -> float:
        """Largest distance [rad] by which ``q`` lies outside the joint ranges (0 inside): :func:`range_violation`."""
        return float(range_violation(q, self.lower, self.upper))

    def __repr__(self) -> str:
        return f"RobotModel(name={self.name!r}, n={self.n}, task={self.task.describe()}, site={self.site!r})"
