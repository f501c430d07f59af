"""Turn a validated :class:`RunConfig` into components, and run it."""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from redqp.config.schema import LimitConfig, LineConfig, RunConfig
from redqp.controllers.dynamics import DynamicsSource, perturbed_model
from redqp.controllers.velocity import ModelBasedVelocityController
from redqp.costs import Cost, cost_from_name
from redqp.errors import InputError, ModelError
from redqp.resolvers.base import Resolver
from redqp.resolvers.gains import positive_gain
from redqp.resolvers.pseudoinverse import DampedPseudoinverseResolver, PseudoinverseResolver
from redqp.resolvers.qp import (
    AccelerationLimit,
    Limit,
    PositionLimit,
    QPResolver,
    VelocityDamper,
    VelocityLimit,
)
from redqp.robots.inverse_kinematics import damped_least_squares_ik
from redqp.robots.model import RobotModel
from redqp.robots.paper_arm import AnalyticPaperArm, PaperArmParameters
from redqp.robots.registry import builtin_robot
from redqp.robots.taskspace import task_space_from_name
from redqp.simulation.plant import Plant, joint_actuators
from redqp.simulation.runner import ApproachPhase, simulate
from redqp.simulation.sensors import JointSensor
from redqp.simulation.trace import Trace
from redqp.trajectories import Circle, FixedPoint, Line, Trajectory

FloatArray = NDArray[np.float64]

#: Where the paper's arm hangs at rest before the approach phase [deg].
PAPER_ARM_HANGING_DEG = (270.0, 0.0, 0.0)


@dataclass
class RunSetup:
    """The components of one run, ready for :func:`redqp.simulation.simulate`."""

    config: RunConfig
    plant: Plant
    robot: RobotModel
    resolver: Resolver
    inner: ModelBasedVelocityController
    trajectory: Trajectory
    q0: FloatArray
    approach: ApproachPhase | None
    cost: Cost | None
    sensor: JointSensor

    def simulate(
        self,
        duration: float | None = None,
        with_approach: bool = True,
        progress: Callable[[int, int], None] | None = None,
    ) -> Trace:
        """Run the closed loop on these components for ``duration`` [s] (default: the config's)."""
        return simulate(
            self.plant,
            self.robot,
            self.resolver,
            self.inner,
            self.trajectory,
            self.q0,
            self.config.duration if duration is None else duration,
            self.config.control_period,
            self.approach if with_approach else None,
            self.cost,
            progress,
            sensor=self.sensor,
            transient=self.config.transient,
            every=self.config.trace.every,
        )


def _robot(config: RunConfig, base_dir: Path | None) -> RobotModel:
    rc = config.robot
    task = None if rc.task is None else task_space_from_name(rc.task, rc.plane)
    if rc.mjcf is not None:
        path = rc.mjcf if rc.mjcf.is_absolute() or base_dir is None else base_dir / rc.mjcf
        if task is None:
            raise InputError("robot.task is required with robot.mjcf: one of 'planar', 'position', 'pose'")
        robot = RobotModel.from_xml(path, rc.site, task, rc.joints)
    else:
        try:
            robot = builtin_robot(rc.builtin or "paper_arm", task)
        except ModelError as exc:
            if task is None:
                raise
            raise ModelError(f"robot.task {rc.task!r}: {exc}") from None
    for name, (lo, hi) in (rc.limits_deg or {}).items():
        if name not in robot.joint_names:
            raise ModelError(f"robot.limits_deg names joint {name!r}; the robot's joints are {list(robot.joint_names)}")
        robot.mj_model.jnt_range[robot.joint_ids[robot.joint_names.index(name)]] = np.radians([lo, hi])
    if rc.limits_deg:
        robot = RobotModel(robot.mj_model, robot.site, robot.task, robot.joint_names, robot.name)
    return robot


def _per_joint(value: float | list[float], robot: RobotModel, key: str) -> FloatArray:
    """A setting given once or once per joint, as an (n,) array."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        return np.full(robot.n, float(arr))
    if arr.shape != (robot.n,):
        raise InputError(
            f"{key} must be one number or one per joint ({robot.n} for robot {robot.name!r}), got {arr.size}"
        )
    return arr


def _plant_model(config: RunConfig, robot: RobotModel) -> RobotModel:
    """A separate copy of the model for the plant, with friction and torque limits applied."""
    model = copy.deepcopy(robot.mj_model)
    pc = config.plant
    dofs = robot.dof_adr
    model.dof_damping[dofs] = _per_joint(pc.friction.viscous, robot, "plant.friction.viscous")
    model.dof_frictionloss[dofs] = _per_joint(pc.friction.coulomb, robot, "plant.friction.coulomb")
    if pc.torque_limits is not None:
        if len(pc.torque_limits) != robot.n:
            raise InputError(f"plant.torque_limits must have {robot.n} entries, got {len(pc.torque_limits)}")
        limits = np.asarray(pc.torque_limits)
        model.actuator_ctrlrange[joint_actuators(robot)] = np.column_stack([-limits, limits])
        model.actuator_ctrllimited[joint_actuators(robot)] = 1
    return RobotModel(model, robot.site, robot.task, robot.joint_names, robot.name)


def _dynamics(config: RunConfig, robot: RobotModel) -> DynamicsSource:
    ic = config.inner
    if ic.model == "analytic":
        if robot.name != "paper_arm":
            raise InputError(f"inner.model 'analytic' exists only for the paper_arm, not {robot.name!r}")
        return AnalyticPaperArm(PaperArmParameters())
    if ic.model == "perturbed":
        p = ic.perturbation
        errors = np.array([p.mass, p.inertia, p.com])[:, None] * np.ones((3, robot.mj_model.nbody - 1))
        if p.random:
            errors *= np.random.default_rng(config.seed).uniform(-1.0, 1.0, errors.shape)
        model = perturbed_model(robot.mj_model, *(1.0 + errors))
        return RobotModel(model, robot.site, robot.task, robot.joint_names, robot.name)
    # the controller's own MuJoCo model, shared with the outer loop: one kinematics pass per step
    return robot


def _trajectory(config: RunConfig, robot: RobotModel, q_given: FloatArray | None) -> Trajectory:
    tc = config.trajectory
    if isinstance(tc, LineConfig):
        if tc.start == "initial":
            if q_given is None:
                raise InputError("start 'initial' needs initial.q_deg (the start is f(q0))")
            start = robot.position(q_given)
        else:
            start = np.asarray(tc.start)
        return Line(start, tc.end, tc.duration, time_law=tc.time_law)
    if tc.type == "circle":
        axes = None if tc.axes is None else (np.asarray(tc.axes[0]), np.asarray(tc.axes[1]))
        return Circle(tc.center, tc.radius, tc.period, np.radians(tc.start_angle_deg), axes=axes)
    return FixedPoint(tc.point, robot.m)


def _check_trajectory(config: RunConfig, robot: RobotModel, trajectory: Trajectory) -> None:
    """The reference must have the task's coordinates (e.g. 2 for a planar task)."""
    want = robot.task.coord_dim
    if trajectory.dim != want:
        key = {"circle": "center", "line": "end", "fixed": "point"}[config.trajectory.type]
        raise InputError(
            f"trajectory.{key} has {trajectory.dim} coordinates but the task {robot.task.describe()} of robot "
            f"{robot.name!r} has {want}"
        )


def _initial(config: RunConfig, robot: RobotModel, trajectory: Trajectory) -> FloatArray:
    init = config.initial
    if init.q_deg is not None:
        return robot.check_q(np.radians(init.q_deg), "initial.q_deg")
    assert init.ik is not None  # guaranteed by InitialConfig's validator
    target = trajectory.sample(0.0).x_d
    if init.ik.phi_deg is not None:
        if robot.name != "paper_arm":
            raise InputError("initial.ik.phi_deg (closed-form IK (15)) exists only for the paper_arm")
        arm = AnalyticPaperArm(PaperArmParameters())
        try:
            return arm.inverse_kinematics(target[0], target[1], np.radians(init.ik.phi_deg), init.ik.elbow)
        except InputError as exc:
            raise InputError(f"initial.ik: {exc}") from None
    seed = np.zeros(robot.n) if init.ik.seed_deg is None else np.radians(init.ik.seed_deg)
    seed = robot.check_q(seed, "initial.ik.seed_deg")
    try:
        return damped_least_squares_ik(robot, target, seed)
    except InputError as exc:
        raise InputError(f"initial.ik: {exc}") from None


def _given(**values: float | None) -> dict[str, float]:
    """The keyword arguments that were set (``None`` means: the class's documented default)."""
    return {key: value for key, value in values.items() if value is not None}


def _limits(limits: list[LimitConfig], period: float) -> list[Limit]:
    out: list[Limit] = []
    for index, lc in enumerate(limits):
        if lc.type == "position":
            out.append(PositionLimit(**_given(gain=lc.gain, horizon=lc.horizon)))
        elif lc.type == "velocity_damper":
            influence = None if lc.influence_deg is None else np.radians(lc.influence_deg)
            safety = None if lc.safety_deg is None else np.radians(lc.safety_deg)
            out.append(VelocityDamper(**_given(influence=influence, safety=safety, gain=lc.gain)))
        elif lc.max is None:
            unit = "[rad/s]" if lc.type == "velocity" else "[rad/s²]"
            raise InputError(f"outer.limits[{index}].max: the {lc.type} limit needs 'max' {unit}")
        elif lc.type == "velocity":
            out.append(VelocityLimit(lc.max))
        else:
            out.append(AccelerationLimit(lc.max, period))
    return out


def _resolver(config: RunConfig, robot: RobotModel, cost: Cost | None) -> Resolver:
    oc = config.outer
    positive_gain(oc.K, robot.m, "outer.K")  # named by its key; the resolvers check it again
    if oc.method == "pseudoinverse":
        return PseudoinverseResolver(robot, oc.K, oc.alpha, cost)
    if oc.method == "damped_pseudoinverse":
        return DampedPseudoinverseResolver(robot, oc.K, oc.alpha, cost, oc.damping_epsilon, oc.damping_max)
    if oc.method == "mink":
        from redqp.resolvers.mink_peer import MinkResolver

        position = [lc for lc in oc.limits if lc.type == "position"]
        velocity = [lc for lc in oc.limits if lc.type == "velocity"]
        return MinkResolver(
            robot,
            gain=oc.K,
            alpha=oc.alpha,
            cost=cost,
            dt=config.control_period,
            solver=oc.solver,
            configuration_limit_gain=(position[0].gain or 0.95) if position else None,
            velocity_limit=velocity[0].max if velocity else None,
        )
    return QPResolver(
        robot,
        formulation=oc.method,
        gain=oc.K,
        alpha=oc.alpha,
        cost=cost,
        limits=_limits(oc.limits, config.control_period),
        dt=config.control_period,
        solver=oc.solver,
        solver_settings=oc.solver_settings,
        weights=oc.weights,
    )


def build(config: RunConfig, base_dir: Path | None = None) -> RunSetup:
    """Assemble plant, controller model, resolver, inner loop, trajectory and start state.

    Args:
        config: A validated run configuration.
        base_dir: Directory relative MJCF paths are resolved against (the config file's).
    """
    robot = _robot(config, base_dir)
    plant = Plant(_plant_model(config, robot), config.plant.timestep, config.plant.saturate)
    q_given = None if config.initial.q_deg is None else robot.check_q(np.radians(config.initial.q_deg), "initial.q_deg")
    try:
        trajectory = _trajectory(config, robot, q_given)
    except InputError as exc:
        raise InputError(f"trajectory: {exc}") from None
    _check_trajectory(config, robot, trajectory)
    q0 = _initial(config, robot, trajectory)
    cost = None if config.outer.cost is None else cost_from_name(config.outer.cost, robot)
    resolver = _resolver(config, robot, cost)
    kv = positive_gain(config.inner.kv, robot.n, "inner.kv")
    inner = ModelBasedVelocityController(_dynamics(config, robot), robot.n, kv, config.control_period)
    approach = None
    if config.approach.enabled:
        ac = config.approach
        if ac.start_deg is not None:
            start = robot.check_q(np.radians(ac.start_deg), "approach.start_deg")
        elif robot.name == "paper_arm":
            start = np.radians(PAPER_ARM_HANGING_DEG)
        else:
            start = np.zeros(robot.n)
        approach = ApproachPhase(start, ac.duration, ac.kp, ac.kd)
    sc = config.plant.sensor
    sensor = JointSensor(
        np.radians(sc.resolution_deg),
        np.radians(sc.position_noise_deg),
        np.radians(sc.velocity_noise_deg),
        sc.delay_steps,
        config.seed,
    )
    return RunSetup(config, plant, robot, resolver, inner, trajectory, q0, approach, cost, sensor)


def run(config: RunConfig, base_dir: Path | None = None, progress: Callable[[int, int], None] | None = None) -> Trace:
    """Build and simulate one run; the trace's metadata records the config.

    ``progress(step, steps)`` is called every 100 control steps.
    """
    setup = build(config, base_dir)
    trace = setup.simulate(progress=progress)
    trace.meta.update(
        {
            "config": config.model_dump(mode="json"),
            "lower": setup.robot.lower.tolist(),
            "upper": setup.robot.upper.tolist(),
            "torque_limits": setup.plant.robot.torque_limits.tolist(),
            "joint_names": list(setup.robot.joint_names),
            "cost_unit": "" if setup.cost is None else setup.cost.unit,
        }
    )
    return trace
