"""Turn a validated :class:`RunConfig` into components, and run it."""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from numpy.typing import NDArray

from redqp.collision.audit import CollisionAudit, length_text
from redqp.collision.distance import PairDistances
from redqp.collision.pairs import GeomPair, chain_bodies, resolve_pairs
from redqp.compose.factories import resolver_factory
from redqp.config.schema import (
    ConstantOrientationConfig,
    CostConfig,
    LineConfig,
    ObstacleConfig,
    OuterConfig,
    RunConfig,
)
from redqp.controllers.dynamics import DynamicsSource, perturbed_model
from redqp.controllers.velocity import ModelBasedVelocityController
from redqp.costs import Cost, cost_from_name
from redqp.costs.factory import check_cost
from redqp.errors import InputError, ModelError
from redqp.plugins import build_cost
from redqp.registry import COLLISION_INFLUENCE
from redqp.resolvers.base import Resolver
from redqp.resolvers.gains import positive_gain
from redqp.robots.drive import frozen_record
from redqp.robots.inverse_kinematics import damped_least_squares_ik
from redqp.robots.model import RobotModel
from redqp.robots.paper_arm import AnalyticPaperArm, PaperArmParameters, paper_arm
from redqp.robots.registry import builtin_robot
from redqp.robots.scene import Obstacle, Scene, add_scene
from redqp.robots.taskspace import Pose, task_space_from_name
from redqp.robots.toolframe import ToolFrame, quat_from_rpy
from redqp.simulation.plant import Plant
from redqp.simulation.runner import ApproachPhase, simulate
from redqp.simulation.sensors import JointSensor
from redqp.simulation.trace import Trace
from redqp.trajectories import Circle, FixedPoint, Line, Trajectory
from redqp.trajectories.pose import ConstantOrientation, Orientation, PoseTrajectory, SlerpOrientation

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
    #: The scene's obstacles on the controllers' model (``robot``), placed at time t by
    #: ``scene.place(robot.data, t)``; ``None`` without obstacles.
    scene: Scene | None = None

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


def _paper_params(config: RunConfig) -> PaperArmParameters | None:
    """The built-in paper arm's parameters when the config names that arm, else ``None``.

    Only ``robot.builtin: paper_arm`` (and no ``robot.mjcf``) is the built-in arm: a file is never
    taken for it, whatever its name.
    """
    rc = config.robot
    if rc.mjcf is not None or (rc.builtin or "paper_arm") != "paper_arm":
        return None
    return PaperArmParameters() if rc.params is None else rc.params.parameters()


def tool_frame(config: RunConfig) -> ToolFrame:
    """The tool frame of ``robot.site`` / ``robot.body`` with ``robot.offset`` / ``robot.offset_quat``."""
    rc = config.robot
    offset = (0.0, 0.0, 0.0) if rc.offset is None else tuple(rc.offset)
    quat = (1.0, 0.0, 0.0, 0.0) if rc.offset_quat is None else tuple(rc.offset_quat)
    if rc.body is not None:
        return ToolFrame(body=rc.body, offset=offset, offset_quat=quat)  # type: ignore[arg-type]
    return ToolFrame(site=rc.site or "ee", offset=offset, offset_quat=quat)  # type: ignore[arg-type]


def _robot(config: RunConfig, base_dir: Path | None) -> RobotModel:
    rc = config.robot
    task = None if rc.task is None else task_space_from_name(rc.task, rc.plane)
    params = _paper_params(config)
    if rc.mjcf is not None:
        path = rc.mjcf if rc.mjcf.is_absolute() or base_dir is None else base_dir / rc.mjcf
        if task is None:
            raise InputError(
                "robot.task: required with robot.mjcf (a file has no task of its own; the built-in robots "
                "do); allowed: planar, position, pose"
            )
        try:
            folders = [d if d.is_absolute() or base_dir is None else base_dir / d for d in rc.package_dirs or ()]
            robot = RobotModel.from_xml(path, tool_frame(config), task, rc.joints, package_dirs=folders)
        except ModelError as exc:  # the file, its tool frame or its joints: say which keys led there
            raise ModelError(f"robot.mjcf {str(rc.mjcf)!r}: {exc}") from None
    elif params is not None:
        try:
            robot = paper_arm(params, task)
        except InputError as exc:
            raise InputError(f"robot.params: {exc}") from None
    else:
        if rc.params is not None:
            raise InputError(f"robot.params is only for the built-in paper_arm, not {rc.builtin!r}")
        try:
            robot = builtin_robot(rc.builtin or "paper_arm", task)
        except ModelError as exc:
            if task is None:
                raise
            raise ModelError(f"robot.task {rc.task!r}: {exc}") from None
    robot = _with_scene(config, robot)
    for name, (lo, hi) in (rc.limits_deg or {}).items():
        if name not in robot.joint_names:
            raise ModelError(f"robot.limits_deg names joint {name!r}; the robot's joints are {list(robot.joint_names)}")
        robot.mj_model.jnt_range[robot.joint_ids[robot.joint_names.index(name)]] = np.radians([lo, hi])
    if rc.limits_deg:
        frozen, source = robot.frozen_joints, robot.source
        robot = RobotModel(robot.mj_model, robot.site, robot.task, robot.joint_names, robot.name)
        robot.frozen_joints, robot.source = frozen, source
    return robot


def obstacle(oc: ObstacleConfig) -> Obstacle:
    """The :class:`~redqp.robots.scene.Obstacle` of one ``scene.obstacles`` entry."""
    velocity = tuple(oc.velocity or (0.0, 0.0, 0.0))
    if oc.type in ("capsule", "cylinder"):
        assert oc.fromto is not None  # ObstacleConfig's validator
        assert oc.radius is not None
        return Obstacle.segment(oc.name, oc.type, oc.fromto, oc.radius, velocity)
    assert oc.pos is not None
    size = (oc.radius,) if oc.type == "sphere" else tuple(oc.size or ())
    quat = tuple(oc.quat or (1.0, 0.0, 0.0, 0.0))
    return Obstacle(oc.name, oc.type, tuple(oc.pos), size, quat, velocity)  # type: ignore[arg-type]


def _with_scene(config: RunConfig, robot: RobotModel) -> RobotModel:
    """The robot compiled again with the scene's obstacles and ``plant.exclude_contacts`` (unchanged without).

    The built-in arms' link geoms are visual only; with obstacles they are made to collide.
    """
    obstacles = [obstacle(oc) for oc in config.scene.obstacles]
    exclude = config.plant.exclude_contacts
    if not obstacles and not exclude:
        return robot
    builtin = config.robot.mjcf is None
    return robot.rebuilt(lambda spec: add_scene(spec, obstacles, exclude, links_collide=builtin))


def monitored_pairs(config: RunConfig, robot: RobotModel) -> tuple[GeomPair, ...]:
    """The pairs the plant's audit watches.

    Robot–obstacles always, each collision limit's pairs, and the robot's own pairs with
    ``metrics.self_collision``; none of ``plant.exclude_contacts``.
    """
    model = robot.mj_model
    chain = chain_bodies(model, robot.joint_ids)
    exclude = config.plant.exclude_contacts
    found = dict.fromkeys(resolve_pairs(model, [["robot", "obstacles"]], chain, "scene", exclude))
    if config.metrics.self_collision:
        own = resolve_pairs(model, [["robot", "robot"]], chain, "metrics.self_collision", exclude)
        found.update(dict.fromkeys(own))
    for i, spec in config.collision_limits():
        found.update(dict.fromkeys(resolve_pairs(model, spec, chain, f"outer.limits[{i}].pairs", exclude)))
    return tuple(sorted(found, key=lambda p: (p.geom1, p.geom2)))


def influence_of(config: RunConfig) -> float:
    """The influence distance ``d_i`` [m] whose zone the audit times (``influence_time``).

    The largest ``influence`` of the run's collision limits; without one, the ``influence`` of an
    ``obstacle_distance`` cost given with parameters; else :data:`~redqp.registry.COLLISION_INFLUENCE`
    (so that the runs of one scene, constrained or not, are timed in the same zone).
    """
    limits = [limit.influence or COLLISION_INFLUENCE for limit in config.outer.limits if limit.type == "collision"]
    if limits:
        return float(max(limits))
    cost = config.outer.cost
    if isinstance(cost, CostConfig) and cost.name == "obstacle_distance" and "influence" in cost.params:
        return float(cost.params["influence"])
    return COLLISION_INFLUENCE


def _check_clear(config: RunConfig, robot: RobotModel, scene: Scene, starts: list[FloatArray]) -> None:
    """Refuse a scene obstacle that overlaps the robot where the plant starts.

    Raises:
        InputError: ``scene.obstacles[i]: ...`` naming the robot geom and the depth.
    """
    model = robot.mj_model
    data = mujoco.MjData(model)
    chain = chain_bodies(model, robot.joint_ids)
    for i, ob in enumerate(scene.obstacles):
        pairs = resolve_pairs(
            model, [["robot", ob.name]], chain, f"scene.obstacles[{i}]", config.plant.exclude_contacts
        )
        if not pairs:
            continue
        distances = PairDistances(model, pairs, robot.dof_adr, cutoff=1.0)
        for q in starts:
            data.qpos[robot.qpos_adr] = q
            scene.place(data, 0.0)
            mujoco.mj_kinematics(model, data)
            distances.evaluate(data, jacobian=False)
            k = distances.closest()
            if distances.distance[k] < 0:
                raise InputError(
                    f"scene.obstacles[{i}]: obstacle {ob.name!r} overlaps the robot at the start "
                    f"({pairs[k].label}: {length_text(-float(distances.distance[k]))} deep); allowed: an obstacle "
                    "clear of the robot where the run starts (move it, or start elsewhere)"
                )


def _audit(config: RunConfig, plant: Plant) -> Scene | None:
    """Make the plant audit every integration step when the run has obstacles or a collision limit.

    Returns the scene on the plant's model (``None`` without obstacles).
    """
    if not config.audited:
        return None
    robot = plant.robot
    scene = Scene(plant.model, [obstacle(oc) for oc in config.scene.obstacles]) if config.scene.obstacles else None
    chain = chain_bodies(plant.model, robot.joint_ids)
    audit = CollisionAudit(
        plant.model, chain, monitored_pairs(config, robot), config.metrics.penetration_tolerance, influence_of(config)
    )
    plant.watch(audit, scene)
    return scene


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


def _plant(config: RunConfig, robot: RobotModel) -> Plant:
    """The plant on a separate copy of the model: the file's physics plus ``plant.friction``.

    ``plant.friction`` adds to the file's joint ``damping`` and ``frictionloss``; the timestep is
    the file's unless ``plant.timestep`` is given (the controller's model then takes it too), and
    ``control_period`` must be a whole multiple of it.
    """
    model = copy.deepcopy(robot.mj_model)
    pc = config.plant
    dofs = robot.dof_adr
    model.dof_damping[dofs] += _per_joint(pc.friction.viscous, robot, "plant.friction.viscous")
    model.dof_frictionloss[dofs] += _per_joint(pc.friction.coulomb, robot, "plant.friction.coulomb")
    if pc.torque_limits is not None and len(pc.torque_limits) != robot.n:
        raise InputError(f"plant.torque_limits must have {robot.n} entries, got {len(pc.torque_limits)}")
    plant_robot = RobotModel(model, robot.site, robot.task, robot.joint_names, robot.name)
    plant = Plant(plant_robot, pc.timestep, pc.saturate, pc.torque_limits)
    # the controller's model integrates like the plant: its implicit damping term h D (see
    # RobotModel.implicit_damping) uses the plant's step
    robot.mj_model.opt.timestep = plant.timestep
    ratio = config.control_period / plant.timestep
    if pc.timestep is None and (abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1):
        # (a given plant.timestep is checked with the config, before anything is built)
        raise InputError(
            f"control_period: {config.control_period:g} s is not a whole multiple of the plant timestep "
            f"({plant.timestep:g} s, the MJCF's <option timestep>, since plant.timestep is not set); "
            "allowed: a whole multiple of it, or set plant.timestep"
        )
    return plant


def _dynamics(config: RunConfig, robot: RobotModel) -> DynamicsSource:
    ic = config.inner
    if ic.model == "analytic":
        params = _paper_params(config)
        if params is None:
            raise InputError(
                f"inner.model 'analytic' exists only for the built-in paper_arm (robot.builtin), not {robot.name!r}"
            )
        return AnalyticPaperArm(params)
    if ic.model == "perturbed":
        p = ic.perturbation
        errors = np.array([p.mass, p.inertia, p.com])[:, None] * np.ones((3, robot.mj_model.nbody - 1))
        if p.random:
            errors *= np.random.default_rng(config.seed).uniform(-1.0, 1.0, errors.shape)
        model = perturbed_model(robot.mj_model, *(1.0 + errors))
        return RobotModel(model, robot.site, robot.task, robot.joint_names, robot.name)
    # the controller's own MuJoCo model, shared with the outer loop: one kinematics pass per step
    return robot


def _keyframe(robot: RobotModel, name: str, key: str) -> FloatArray:
    """The joint angles [rad] of the robot file's keyframe ``name``, or an error naming ``key``."""
    try:
        return robot.keyframe(name)
    except ModelError as exc:
        raise InputError(f"{key}: {exc}") from None


def _given_start(config: RunConfig, robot: RobotModel) -> FloatArray | None:
    """``q0`` when the config gives it (``initial.q_deg`` or ``initial.keyframe``), else ``None`` (IK)."""
    init = config.initial
    if init.q_deg is not None:
        return robot.check_q(np.radians(init.q_deg), "initial.q_deg")
    if init.keyframe is not None:
        return _keyframe(robot, init.keyframe, "initial.keyframe")
    return None


def _ik_seed(config: RunConfig, robot: RobotModel) -> FloatArray:
    """The IK seed [rad]: ``initial.ik.seed_deg``, ``initial.ik.seed_keyframe`` or zeros."""
    ik = config.initial.ik
    if ik is not None and ik.seed_keyframe is not None:
        return _keyframe(robot, ik.seed_keyframe, "initial.ik.seed_keyframe")
    if ik is None or ik.seed_deg is None:
        return np.zeros(robot.n)
    return robot.check_q(np.radians(ik.seed_deg), "initial.ik.seed_deg")


def _quat(quat: list[float] | None, rpy_deg: list[float] | None, at_start: FloatArray) -> FloatArray:
    """A quaternion given as such, as roll-pitch-yaw [deg], or (neither) the start orientation."""
    if quat is not None:
        return np.asarray(quat, dtype=float)
    if rpy_deg is not None:
        return quat_from_rpy(np.radians(rpy_deg))
    return at_start


def _orientation(config: RunConfig, robot: RobotModel, q_start: FloatArray) -> Orientation:
    """The orientation reference of a pose task; default: constant, the orientation at ``q_start``."""
    oc = config.trajectory.orientation
    at_start = robot.position(q_start)[3:]
    if oc is None or isinstance(oc, ConstantOrientationConfig):
        return ConstantOrientation(at_start if oc is None else _quat(oc.quat, oc.rpy_deg, at_start))
    start = _quat(oc.start_quat, oc.start_rpy_deg, at_start)
    end = _quat(oc.end_quat, oc.end_rpy_deg, at_start)
    return SlerpOrientation(start, end, oc.duration, law=oc.time_law)


def _trajectory(config: RunConfig, robot: RobotModel, q_start: FloatArray) -> Trajectory:
    """The reference; for a pose task a 3-D position path with the orientation reference.

    ``q_start`` is where the tool starts: ``q0`` when the config gives it, else the IK seed (the
    IK then reaches the path's start with the seed's orientation).
    """
    tc = config.trajectory
    pose = isinstance(robot.task, Pose)
    _check_trajectory(config, robot)
    try:
        path = _path(config, robot, q_start, 3 if pose else robot.m)
    except InputError as exc:
        raise InputError(f"trajectory: {exc}") from None
    if not pose:
        if tc.orientation is not None:
            raise InputError(
                f"trajectory.orientation is set but the task {robot.task.describe()} has no orientation; "
                "it is only for robot.task: pose"
            )
        return path
    try:
        return PoseTrajectory(path, _orientation(config, robot, q_start))
    except InputError as exc:
        raise InputError(f"trajectory.orientation: {exc}") from None


def _path(config: RunConfig, robot: RobotModel, q_start: FloatArray, dim: int) -> Trajectory:
    """The position path of ``trajectory`` (``dim`` coordinates: the task's, 3 for a pose)."""
    tc = config.trajectory
    if isinstance(tc, LineConfig):
        if tc.start == "initial":
            if config.initial.ik is not None:
                raise InputError("start 'initial' needs initial.q_deg or initial.keyframe (the start is f(q0))")
            start = robot.position(q_start)[:dim]
        else:
            start = np.asarray(tc.start)
        return Line(start, tc.end, tc.duration, time_law=tc.time_law)
    if tc.type == "circle":
        axes = None if tc.axes is None else (np.asarray(tc.axes[0]), np.asarray(tc.axes[1]))
        return Circle(tc.center, tc.radius, tc.period, np.radians(tc.start_angle_deg), axes=axes)
    return FixedPoint(tc.point)


def _check_trajectory(config: RunConfig, robot: RobotModel) -> None:
    """The path's points must have the task's coordinates (2 for a planar task, 3 for the position of a pose).

    Checked on the config's lists before the path is built, so that the message names the key
    that is wrong (a circle's ``center``, not its ``axes``).
    """
    tc = config.trajectory
    want = 3 if isinstance(robot.task, Pose) else robot.task.coord_dim
    points = {"center": getattr(tc, "center", None), "end": getattr(tc, "end", None)}
    points.update(start=getattr(tc, "start", None), point=getattr(tc, "point", None))
    what = "the position of the task" if isinstance(robot.task, Pose) else "the task"
    for key, point in points.items():
        if isinstance(point, list) and len(point) != want:
            raise InputError(
                f"trajectory.{key} has {len(point)} coordinates but {what} {robot.task.describe()} of robot "
                f"{robot.name!r} has {want}"
            )
    for index, axis in enumerate(getattr(tc, "axes", None) or ()):
        if len(axis) != want:
            raise InputError(
                f"trajectory.axes[{index}] has {len(axis)} coordinates but {what} {robot.task.describe()} of "
                f"robot {robot.name!r} has {want}"
            )


def _initial(config: RunConfig, robot: RobotModel, trajectory: Trajectory) -> FloatArray:
    init = config.initial
    given = _given_start(config, robot)
    if given is not None:
        return given
    assert init.ik is not None  # guaranteed by InitialConfig's validator
    target = trajectory.sample(0.0).x_d
    if init.ik.phi_deg is not None:
        params = _paper_params(config)
        if params is None:
            raise InputError(
                "initial.ik.phi_deg (closed-form IK (15)) exists only for the built-in paper_arm (robot.builtin)"
            )
        try:
            return AnalyticPaperArm(params).inverse_kinematics(
                target[0], target[1], np.radians(init.ik.phi_deg), init.ik.elbow
            )
        except InputError as exc:
            raise InputError(f"initial.ik: {exc}") from None
    try:
        return damped_least_squares_ik(robot, target, _ik_seed(config, robot))
    except InputError as exc:
        raise InputError(f"initial.ik: {exc}") from None


def _cost(config: RunConfig, robot: RobotModel) -> Cost | None:
    """``outer.cost``: a built-in by name (with its ``params``), or a ``python:`` plugin.

    Either is evaluated once on ``robot`` (:func:`~redqp.costs.factory.check_cost`), so that a
    cost the robot cannot serve fails here rather than in the control loop.
    """
    spec = config.outer.cost
    if spec is None:
        return None
    if isinstance(spec, str):
        return cost_from_name(spec, robot)
    if isinstance(spec, CostConfig):
        try:
            return cost_from_name(spec.name, robot, **spec.params)
        except InputError as exc:
            raise InputError(f"outer.cost.params: {exc}") from None
    cost = build_cost(spec, robot)
    try:
        gradient = check_cost(cost, robot)
    except Exception as exc:  # the plugin's own code: whatever it raises is a one-line input error
        raise InputError(
            f"outer.cost: {spec.label}: ∇H at the middle of the joint ranges raised {type(exc).__name__}: {exc}"
        ) from None
    if np.shape(gradient) != (robot.n,) or not np.all(np.isfinite(gradient)):
        raise InputError(
            f"outer.cost: {spec.label}: ∇H at the middle of the joint ranges is {np.asarray(gradient).tolist()}; "
            f"allowed: {robot.n} finite numbers"
        )
    return cost


def _resolver(config: RunConfig, robot: RobotModel, cost: Cost | None) -> Resolver:
    oc = config.outer
    positive_gain(oc.K, robot.m, "outer.K")  # named by its key; the resolvers check it again
    return resolver_factory(oc.method)(robot, oc, cost, config.control_period)  # see redqp.compose.factories


def build(config: RunConfig, base_dir: Path | None = None) -> RunSetup:
    """Assemble plant, controller model, resolver, inner loop, trajectory and start state.

    Args:
        config: A validated run configuration (a cost of your own is an ``outer.cost`` plugin,
            ``{python: "module:attribute", params: {...}}``, see :mod:`redqp.plugins`).
        base_dir: Directory relative MJCF paths are resolved against (the config file's).
    """
    robot = _robot(config, base_dir)
    plant = _plant(config, robot)
    _audit(config, plant)
    scene = Scene(robot.mj_model, [obstacle(oc) for oc in config.scene.obstacles]) if config.scene.obstacles else None
    robot.scene = scene
    q_given = _given_start(config, robot)
    q_start = _ik_seed(config, robot) if q_given is None else q_given
    trajectory = _trajectory(config, robot, q_start)
    q0 = _initial(config, robot, trajectory)
    cost = _cost(config, robot)
    resolver = _resolver(config, robot, cost)
    kv = positive_gain(config.inner.kv, robot.n, "inner.kv")
    inner = ModelBasedVelocityController(
        _dynamics(config, robot), robot.n, kv, config.control_period, passive=config.inner.passive
    )
    approach = None
    if config.approach.enabled:
        ac = config.approach
        if ac.start_deg is not None:
            start = robot.check_q(np.radians(ac.start_deg), "approach.start_deg")
        elif _paper_params(config) is not None:
            start = np.radians(PAPER_ARM_HANGING_DEG)
        else:
            start = np.zeros(robot.n)
        approach = ApproachPhase(start, ac.duration, ac.kp, ac.kd)
    if scene is not None:
        _check_clear(config, robot, scene, [q0] if approach is None else [np.asarray(approach.start), q0])
    sc = config.plant.sensor
    sensor = JointSensor(
        np.radians(sc.resolution_deg),
        np.radians(sc.position_noise_deg),
        np.radians(sc.velocity_noise_deg),
        sc.delay_steps,
        config.seed,
    )
    return RunSetup(config, plant, robot, resolver, inner, trajectory, q0, approach, cost, sensor, scene)


def rebuild_robot(config: RunConfig) -> RobotModel:
    """The arm of a recorded run (its model is the plant's), rebuilt from the run's config.

    The outer loop is left at its default, so that nothing but the robot, its tool frame, the
    plant and the start is built; the report's stroboscopic figure and the rendered videos draw
    with it.
    """
    return build(config.model_copy(update={"outer": OuterConfig()})).robot


def describe_setup(trace: Trace, setup: RunSetup, engine: str = "serial") -> None:
    """Record in ``trace.meta`` the config, ranges, torque limits, drive and joints of the run, and its engine."""
    trace.meta.update(
        {
            "config": setup.config.model_dump(mode="json"),
            "lower": setup.robot.lower.tolist(),
            "upper": setup.robot.upper.tolist(),
            "torque_limits": setup.plant.torque_limits.tolist(),
            "drive": [drive.as_record() for drive in setup.plant.drive]
            + [frozen_record(j) for j in setup.robot.frozen_joints],
            "joint_names": list(setup.robot.joint_names),
            "cost_unit": "" if setup.cost is None else setup.cost.unit_for(setup.robot.task),
            "engine": engine,
        }
    )


def run(config: RunConfig, base_dir: Path | None = None, progress: Callable[[int, int], None] | None = None) -> Trace:
    """Build and simulate one run on the per-run engine; the trace's metadata records the config.

    ``progress(step, steps)`` is called every 100 control steps.
    """
    setup = build(config, base_dir)
    trace = setup.simulate(progress=progress)
    describe_setup(trace, setup)
    return trace
