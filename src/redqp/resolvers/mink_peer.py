r"""mink, the MuJoCo differential-IK library, run as a peer outer loop with redqp's closed-loop law.

mink solves, per control period, the QP

.. math::
    \min_{\Delta q}\ \sum_i \big\| W_i\,(J_i(q)\,\Delta q + g_i\, e_i(q)) \big\|^2 + \varepsilon \|\Delta q\|^2
    \quad \text{s.t.} \quad G(q)\,\Delta q \le h(q), \qquad v = \Delta q / \Delta t,

where each task ``i`` has an error ``e_i``, Jacobian ``J_i = ∂e_i/∂q``, cost weights ``W_i`` and
gain ``g_i ∈ [0, 1]``. :class:`MinkResolver` chooses the frame task's target so that this QP asks
for the same task velocity as redqp's eq. (10), ``J v = ẋ_d + K x̃``; see the class docstring for
the derivation and for which secondary costs mink can and cannot express.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Mapping, Sequence
from typing import Any

import mink
import mujoco
import numpy as np
import qpsolvers
from numpy.typing import ArrayLike, NDArray

from redqp.costs.base import Cost
from redqp.costs.joint_limits import JointLimitDistance
from redqp.errors import InputError
from redqp.numerics import all_finite, finite_scalar
from redqp.registry import DEFAULT_BACKEND
from redqp.resolvers.base import OuterStep, Resolver
from redqp.resolvers.gains import positive_gain
from redqp.resolvers.pseudoinverse import task_velocity
from redqp.resolvers.qp.collision import CollisionLimit
from redqp.robots.model import KinematicState, RobotModel
from redqp.robots.taskspace import PlanarPosition, Pose
from redqp.trajectories.base import TrajectorySample

FloatArray = NDArray[np.float64]

#: Ways of expressing the secondary cost in mink (see :class:`MinkResolver`).
SECONDARY_MODES = ("gradient", "posture")
#: What :class:`MinkResolver` commands when mink fails.
FALLBACKS = ("zero", "hold")


class GradientStepTask(mink.Task):
    r"""A mink task that asks for a fixed joint displacement: the gradient step ``α ∇H(q) Δt``.

    Error and Jacobian are

    .. math::
        e = -\dot q_0\, \Delta t \ \ (\text{constant within a step}), \qquad J = I_{n_v},

    so the task adds ``w² ‖Δq − q̇₀ Δt‖²`` to mink's objective (``w`` the cost weight [m/rad],
    ``q̇₀ = α ∇H`` [rad/s]). Call :meth:`set_step` with ``q̇₀ Δt`` before every solve.

    Args:
        nv: Dimension of the model's tangent space.
        cost: Weight ``w``, scalar or (nv,), ≥ 0.
    """

    def __init__(self, nv: int, cost: ArrayLike) -> None:
        weights = np.broadcast_to(np.asarray(cost, dtype=float), (nv,)).copy()
        super().__init__(cost=weights, gain=1.0, lm_damping=0.0)
        self.k = nv
        self._eye = np.eye(nv)
        self._step = np.zeros(nv)

    def set_step(self, step: FloatArray) -> None:
        """Set the requested displacement ``q̇₀ Δt`` [rad], shape (nv,)."""
        self._step[:] = step

    def compute_error(self, configuration: mink.Configuration) -> FloatArray:
        return -self._step

    def compute_jacobian(self, configuration: mink.Configuration) -> FloatArray:
        return self._eye


class MinkResolver(Resolver):
    r"""mink's ``solve_ik`` as the outer loop, closed on the measured joints.

    **Primary task.** A :class:`mink.FrameTask` on the robot's site (gain 1; position cost 1;
    orientation cost 0 for the planar and 3-D position task spaces, 1 for the pose). mink's frame
    error is the body twist ``e = log(T_b⁻¹ T_t)`` from the site frame ``T_b = (R_b, p)`` to the
    target ``T_t`` and its Jacobian is ``−jlog(T_t⁻¹ T_b) J_b``, with ``J_b = diag(R_bᵀ, R_bᵀ)
    [J_p; J_r]`` the *body-frame* site Jacobian, so the QP asks ``J_b Δq ≈ e``. With the
    redqp command ``u = ẋ_d + K x̃`` (world frame) the target is the pose one step along ``u``:

    .. math::
        T_t = T_b \exp(\xi), \qquad
        \xi = \Delta t\,\big(R_b^T u_p,\ R_b^T u_\omega\big)

    (``u_ω = 0`` for position tasks; for the planar task ``u_p`` has ``u`` in the plane's two
    axes and 0 on the third, which for a planar arm is a zero row of ``J_p`` and for a spatial arm
    an extra request, absent from eq. (10), to hold the out-of-plane coordinate). Then ``e = ξ``
    exactly, and because ``jlog(exp(−ξ)) ξ = ξ``, the step ``Δq* = J† u Δt`` satisfies mink's
    linearised task exactly. For position tasks the target keeps the current rotation,
    ``T_t = (R_b, p + u_p Δt)``; mink's SE(3) ``jlog`` is then exactly the identity (its
    zero-rotation branch returns ``I``, dropping the ``½[ρ]×`` block of the exact SE(3)
    Jacobian), so the position rows are ``−R_bᵀ J_p`` and the cost is ``‖J_p Δq − u_p Δt‖²``:
    the same equations, the same null space, hence (with small damping ``ε``) the same
    minimum-norm step as eq. (10), ``v = J†(ẋ_d + K x̃)``, up to ``O(ε/σ_min²)``. For a full pose
    (6 rows, ``n ≥ 6``) ``jlog`` is invertible, so the null space is again that of ``J``. Feeding
    ``x_d`` itself as the target with a gain ``g`` would instead give ``J v = (g/Δt) x̃``, with no
    feed-forward and a gain capped at ``1/Δt``: that is why the target is shifted.

    **Secondary cost.** mink has no gradient projection. Two emulations, both soft costs added to
    the QP objective rather than a strict null-space projection:

    - ``"gradient"`` (any :class:`~redqp.costs.base.Cost`): a :class:`GradientStepTask` with
      weight ``w`` asks for ``Δq = s α ∇H Δt``, ``s = 1 + ε/w²``. Without binding limits the QP
      minimiser is ``v = (JᵀJ + λI)⁻¹ (Jᵀ u + w² s α∇H)`` with ``λ = w² + ε``: its null-space
      part is exactly ``N α∇H`` (``N = I − J†J``; ``s`` cancels the shrinking by the damping), and
      its task residual is ``J v − u ≈ −λ (JJᵀ)⁻¹ (u − J α∇H)``, i.e. of relative size
      ``λ/σ_min²``. So it is eq. (10) in the limit ``w → 0``, and an approximation otherwise.
      Unlike eq. (10), a binding joint limit trades task and secondary error by their weights
      instead of sacrificing the secondary task first.
    - ``"posture"`` (only :class:`~redqp.costs.joint_limits.JointLimitDistance`, ``α < 0``):
      mink's own :class:`mink.PostureTask` toward the mid-range ``q̄`` with weight ``w`` and gain
      ``g = −α Δt · mean(1/(n Δᵢ²))`` (``Δᵢ`` the ranges), i.e. the step ``−g (q − q̄)``. This
      equals ``α ∇H Δt`` of cost (4) only when all ranges are equal; otherwise it descends the
      unweighted ``‖q − q̄‖²`` rather than ``H`` (whose terms carry ``1/Δᵢ²``). Only the joints
      with a range take part (weight ``w``; ``n`` and the mean count those joints, as in cost
      (4)); a continuous joint has no mid-range and gets weight 0.

    What mink expresses natively: cost (4) approximately (posture task, above). Cost (5), the
    potential energy, only indirectly: ``∇U = −M J_cᵀ 𝐠`` (``J_c`` the CoM Jacobian), and a
    :class:`mink.ComTask` pulling the CoM along gravity would descend ``U`` with the null-space
    step ``(J_c N)† 𝐠``-like, not ``N ∇U``; it is not offered. Cost (6), manipulability, not at
    all. Both are expressed here only by the ``"gradient"`` emulation, which is not mink-native.

    **Limits.** A :class:`mink.ConfigurationLimit` with gain ``γ`` (mink's default 0.95) bounds the
    step to ``γ`` times the distance to each limit: ``q + v Δt`` stays within the robot's ranges.
    The ranges are the :class:`RobotModel`'s (the MJCF ``range`` whether or not the MJCF sets
    ``limited``); when the model leaves some ranged joint unlimited, mink is given a private copy
    of the ``MjModel`` with those joints marked limited (the plant is unaffected).

    **Collisions.** Each :class:`~redqp.resolvers.qp.collision.CollisionLimit` of ``collision``
    becomes mink's own :class:`mink.CollisionAvoidanceLimit` on the same geom pairs (as the limit
    resolved them on the robot's model, which holds the scene's obstacles), with
    ``minimum_distance_from_collisions`` = ``distance`` ``d_s``, ``collision_detection_distance`` =
    ``influence`` ``d_i`` and ``gain`` = ``gain`` ``γ``. mink (1.3) bounds the QP's displacement
    ``Δq = v T`` by ``−∂d/∂q Δq ≤ γ (d − d_s)/T`` (and ``≤ 0`` once ``d ≤ d_s``), i.e.
    ``ḋ ≥ −γ (d − d_s)/T²``: redqp's ``discrete_cbf`` with the fraction ``γ/T`` instead of ``γ``
    per period, so until the pair reaches ``d_s`` it hardly binds, and there it stops the approach
    rather than separate; moving obstacles' velocity does not enter it. mink filters the pairs
    again, and drops the first link against any obstacle welded to the world (it takes that
    obstacle for the link's parent, the world): those pairs are in :attr:`collision_pairs_dropped`
    and go unwatched by mink (the plant's audit still watches them).

    **Failures.** A mink or qpsolvers exception (``NoSolutionFound`` included), or a non-finite
    answer or input, returns the fallback velocity (zero, or the last good ``v`` with
    ``fallback="hold"``) with ``failed=True`` and ``status="fallback:<reason>"``; ``v`` is never
    NaN. Programming errors (wrong shapes) raise.

    Args:
        robot: Model used for the kinematics and the cost; its ``mj_model`` builds mink's
            :class:`mink.Configuration` (which owns a separate ``MjData``).
        gain: ``K``, scalar or (m,) [1/s].
        alpha: Gradient gain ``α``; ``α ∇H`` is a joint velocity [rad/s].
        cost: Secondary cost ``H``; ``None`` (or ``α = 0``) for none.
        control_period: ``T`` [s]; mink's step is ``Δq = v T``.
        solver: qpsolvers backend name.
        damping: mink's Levenberg-Marquardt damping ``ε`` [m²/rad²] on ``‖Δq‖²``. Default
            ``1e-10`` rather than mink's ``1e-12``: with ``1e-12`` the Hessian of a redundant arm's
            task is singular to ``1e-12`` and daqp's answer loses about 1e-4 (relative) of the task
            velocity; ``1e-10`` keeps daqp exact to ~1e-8 while biasing ``J v`` by ``~ε/σ_min²``.
        configuration_limit_gain: Gain ``γ ∈ (0, 1]`` of mink's configuration limit; ``None``
            disables joint-position limits.
        velocity_limit: Optional joint speed bounds [rad/s], scalar or (n,), as a
            :class:`mink.VelocityLimit`.
        secondary: ``"gradient"`` or ``"posture"``, see above.
        secondary_weight: Weight ``w`` [m/rad] of the secondary task. The task residual grows as
            ``w²/σ_min²``; ``w² ≥ 100 ε`` keeps the QP well conditioned for daqp. The default
            ``1e-4`` gives a residual of ~1e-6 m/s on the paper's arm.
        fallback: ``"zero"`` or ``"hold"`` (the last successful ``v``).
        solver_options: Keyword arguments forwarded to the backend.
        collision: Collision limits, each given to mink as its own limit (see **Collisions**).
    """

    method = "mink"

    def __init__(
        self,
        robot: RobotModel,
        gain: ArrayLike = 35.0,
        alpha: float = 0.0,
        cost: Cost | None = None,
        control_period: float = 1e-3,
        solver: str = DEFAULT_BACKEND,
        damping: float = 1e-10,
        configuration_limit_gain: float | None = 0.95,
        velocity_limit: ArrayLike | None = None,
        secondary: str = "gradient",
        secondary_weight: float = 1e-4,
        fallback: str = "zero",
        solver_options: Mapping[str, Any] | None = None,
        collision: Sequence[CollisionLimit] = (),
    ) -> None:
        super().__init__(robot)
        self._set_task_law(gain, alpha, cost)
        self.control_period = float(positive_gain(control_period, 1, "control period")[0])
        if solver not in qpsolvers.available_solvers:
            raise InputError(f"QP solver {solver!r} is not available; available: {qpsolvers.available_solvers}")
        self.solver = solver
        self.damping = finite_scalar(damping, "damping")
        if self.damping < 0.0:
            raise InputError(f"damping must be >= 0, got {self.damping}")
        if secondary not in SECONDARY_MODES:
            raise InputError(f"secondary mode {secondary!r} is unknown; allowed: {list(SECONDARY_MODES)}")
        self.secondary = secondary
        self.secondary_weight = float(positive_gain(secondary_weight, 1, "secondary_weight")[0])
        if fallback not in FALLBACKS:
            raise InputError(f"fallback {fallback!r} is unknown; allowed: {list(FALLBACKS)}")
        self.fallback = fallback
        self.solver_options = dict(solver_options or {})

        model = robot.mj_model
        self.configuration_limit_gain = configuration_limit_gain
        if configuration_limit_gain is not None:
            lim_gain = finite_scalar(configuration_limit_gain, "configuration_limit_gain")
            if not 0.0 < lim_gain <= 1.0:
                raise InputError(f"configuration_limit_gain must be in (0, 1], got {lim_gain}")
            model = _model_with_robot_limits(robot)
        self.configuration = mink.Configuration(model)
        self._qpos = model.qpos0.copy()
        self._mocap = bool(model.nmocap)
        self.limits: list[mink.Limit] = []
        if configuration_limit_gain is not None:
            self.limits.append(mink.ConfigurationLimit(model, gain=lim_gain))
        if velocity_limit is not None:
            vmax = positive_gain(velocity_limit, robot.n, "velocity_limit")
            self.limits.append(mink.VelocityLimit(model, dict(zip(robot.joint_names, vmax.tolist(), strict=True))))
        #: The collision limits' pairs mink's own filter left out (see **Collisions**), as labels.
        self.collision_pairs_dropped: tuple[str, ...] = ()
        for limit in collision:
            pairs = limit.geom_pairs(robot)
            if not pairs:  # mink's limit needs at least one pair
                continue
            mink_limit = mink_collision_limit(robot, model, limit)
            kept = set(mink_limit.geom_id_pairs)
            self.collision_pairs_dropped += tuple(p.label for p in pairs if (p.geom1, p.geom2) not in kept)
            self.limits.append(mink_limit)

        self._pose = isinstance(robot.task, Pose)
        self.frame_task = mink.FrameTask(
            robot.site, "site", position_cost=1.0, orientation_cost=1.0 if self._pose else 0.0, gain=1.0
        )
        self._plane_rows = robot.task.rows if isinstance(robot.task, PlanarPosition) else None
        self.tasks: list[mink.Task] = [self.frame_task]
        self._gradient_task: GradientStepTask | None = None
        self.expresses = "none"
        if cost is not None and self.alpha != 0.0:
            self._add_secondary(model, cost)
        self._last_v = np.zeros(robot.n)

    def _add_secondary(self, model: mujoco.MjModel, cost: Cost) -> None:
        robot = self.robot
        if self.secondary == "gradient":
            self._gradient_task = GradientStepTask(model.nv, self.secondary_weight)
            # mink's damping ε shrinks the null-space step by w²/(w² + ε); ask for that much more.
            self._step_scale = 1.0 + self.damping / self.secondary_weight**2
            self.tasks.append(self._gradient_task)
            self.expresses = f"gradient-step emulation of {cost.name}"
            return
        if not isinstance(cost, JointLimitDistance):
            raise InputError(
                f"secondary='posture' expresses only the joint-limit cost (4), got {cost.name!r}; "
                "use secondary='gradient' for other costs"
            )
        if self.alpha >= 0.0:
            raise InputError(f"secondary='posture' pulls toward mid-range, which needs alpha < 0, got {self.alpha}")
        lower, upper = cost.limits(robot)
        ranged = np.isfinite(lower) & np.isfinite(upper)  # a continuous joint has no mid-range
        span = upper[ranged] - lower[ranged]
        posture_gain = -self.alpha * self.control_period * float(np.mean(1.0 / (span.size * span * span)))
        if posture_gain > 1.0:
            raise InputError(
                f"secondary='posture' needs a posture gain -alpha*T*mean(1/(n*range²)) <= 1 (mink's bound), "
                f"got {posture_gain:.3g}; reduce |alpha| or control_period"
            )
        weights = np.zeros(model.nv)
        weights[robot.dof_adr[ranged]] = self.secondary_weight
        posture = mink.PostureTask(model, cost=weights, gain=posture_gain)
        target = model.qpos0.copy()
        target[robot.qpos_adr[ranged]] = 0.5 * (lower[ranged] + upper[ranged])
        posture.set_target(target)
        self.tasks.append(posture)
        self.expresses = f"posture task toward mid-range (gain {posture_gain:.3g}), approximating joint_limits"

    def frame_target(self, u: FloatArray) -> mink.SE3:
        """The frame-task target ``T_t`` for the world-frame command ``u`` (m,), at the current configuration."""
        current = self.configuration.get_transform_frame_to_world(self.robot.site, "site")
        if self._pose:
            rot_t = current.rotation().as_matrix().T
            xi = np.concatenate([rot_t @ u[:3], rot_t @ u[3:]]) * self.control_period
            return current @ mink.SE3.exp(xi)
        step = np.zeros(3)
        if self._plane_rows is not None:
            step[self._plane_rows] = u * self.control_period
        else:
            step[:] = u * self.control_period
        wxyz_xyz = current.wxyz_xyz.copy()
        wxyz_xyz[4:] += step
        return mink.SE3(wxyz_xyz=wxyz_xyz)

    def resolve(self, state: KinematicState, ref: TrajectorySample, qd: FloatArray) -> OuterStep:
        """``v_d`` from one mink solve at the measured ``q``, or the fallback with ``failed=True``.

        ``solve_time`` covers the whole step, as for the other outer loops: the command, mink's
        forward kinematics, the secondary gradient and the QP.
        """
        t0 = time.perf_counter()
        robot = self.robot
        q = np.asarray(state.q, dtype=float)
        if q.shape != (robot.n,):
            raise InputError(f"state.q must have shape ({robot.n},) for robot {robot.name!r}, got {q.shape}")
        u = task_velocity(robot.task, self.gain, ref.x_d, ref.xd_dot, state.x)
        if not (all_finite(q) and all_finite(u)):
            return self._fallback("nonfinite_input", time.perf_counter() - t0)
        self._qpos[robot.qpos_adr] = q
        if self._mocap:  # the scene's moving obstacles, where the control loop put them
            self.configuration.data.mocap_pos[:] = robot.data.mocap_pos
        self.configuration.update(self._qpos)
        self.frame_task.set_target(self.frame_target(u))
        if self._gradient_task is not None:
            step = np.zeros(self.configuration.nv)
            grad = self.cost.gradient(robot, q)  # type: ignore[union-attr]
            step[robot.dof_adr] = self._step_scale * self.alpha * self.control_period * grad
            if not all_finite(step):
                return self._fallback("nonfinite_gradient", time.perf_counter() - t0)
            self._gradient_task.set_step(step)
        try:
            v_full = mink.solve_ik(
                self.configuration,
                self.tasks,
                self.control_period,
                self.solver,
                damping=self.damping,
                limits=self.limits,
                **self.solver_options,
            )
        except mink.NoSolutionFound:
            return self._fallback("no_solution", time.perf_counter() - t0)
        except (mink.MinkError, qpsolvers.QPError, ValueError, ArithmeticError) as exc:
            return self._fallback(type(exc).__name__, time.perf_counter() - t0)
        solve_time = time.perf_counter() - t0
        v = np.asarray(v_full, dtype=float)[robot.dof_adr]
        if not all_finite(v):
            return self._fallback("nonfinite_solution", solve_time)
        self._last_v = v.copy()
        return OuterStep(v=v, solve_time=solve_time)

    def _fallback(self, reason: str, solve_time: float) -> OuterStep:
        v = self._last_v.copy() if self.fallback == "hold" else np.zeros(self.robot.n)
        return OuterStep(v=v, status=f"fallback:{reason}", solve_time=solve_time, failed=True)

    def reset(self) -> None:
        """Forget the last good velocity used by ``fallback="hold"``."""
        self._last_v = np.zeros(self.robot.n)

    def __repr__(self) -> str:
        parts = [f"robot={self.robot.name!r}", f"solver={self.solver!r}", f"control_period={self.control_period}"]
        if self.cost is not None and self.alpha != 0.0:
            parts += [f"alpha={self.alpha}", f"cost={self.cost.name!r}", f"secondary={self.secondary!r}"]
        if self.configuration_limit_gain is not None:
            parts.append(f"configuration_limit_gain={self.configuration_limit_gain}")
        return f"MinkResolver({', '.join(parts)})"


def mink_collision_limit(
    robot: RobotModel, model: mujoco.MjModel, limit: CollisionLimit
) -> mink.CollisionAvoidanceLimit:
    """The :class:`mink.CollisionAvoidanceLimit` of ``limit``: its pairs, distances and gain (see MinkResolver)."""
    pairs = [([pair.geom1], [pair.geom2]) for pair in limit.geom_pairs(robot)]
    return mink.CollisionAvoidanceLimit(
        model,
        pairs,
        gain=limit.gain,
        minimum_distance_from_collisions=limit.distance,
        collision_detection_distance=limit.influence,
    )


def _model_with_robot_limits(robot: RobotModel) -> mujoco.MjModel:
    """The robot's ``MjModel``, or a copy of it in which every ranged robot joint is ``limited``."""
    model = robot.mj_model
    ranged = robot.joint_ids[np.isfinite(robot.lower) & np.isfinite(robot.upper)]
    if np.all(model.jnt_limited[ranged]):
        return model
    limited = copy.deepcopy(model)
    limited.jnt_limited[ranged] = 1
    return limited
