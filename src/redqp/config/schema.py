"""The run configuration: one validated, typed description of everything a run needs.

These pydantic models are both the YAML schema and the library's run specification. Every
default lives here, in one place; angles are in degrees in configs (``*_deg`` keys) and in
radians everywhere in the library.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    NonNegativeFloat,
    PositiveFloat,
    ValidationInfo,
    field_validator,
    model_validator,
)

from redqp import registry
from redqp.config import rules
from redqp.costs import factory as cost_factory
from redqp.resolvers import methods
from redqp.robots.paper_arm import PaperArmParameters

#: The outer-loop methods and secondary costs a config can name (see :mod:`redqp.registry`).
METHODS = tuple(methods.METHODS)
COSTS = tuple(cost_factory.COSTS)
LIMIT_TYPES = tuple(registry.LIMITS)

NonNegativeOrList = NonNegativeFloat | list[NonNegativeFloat]


class _Strict(BaseModel):
    # allow_inf_nan=False: every number of a config is finite (.inf or .nan is a typo, never a setting)
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


Vector3 = Annotated[list[float], Field(min_length=3, max_length=3)]
Quaternion = Annotated[list[float], Field(min_length=4, max_length=4)]
Positive3 = tuple[PositiveFloat, PositiveFloat, PositiveFloat]
_PAPER = PaperArmParameters()


def _unit_quaternion(value: list[float] | None) -> list[float] | None:
    """A quaternion [w, x, y, z] normalised, or an error when it is zero."""
    if value is None:
        return None
    norm = sum(v * v for v in value) ** 0.5
    if norm < 1e-9:
        raise ValueError(f"must be a nonzero quaternion [w, x, y, z], got {value}")
    return [v / norm for v in value]


def _one_of(model: BaseModel, keys: tuple[str, ...], prefix: str = "", required: bool = False) -> None:
    """Refuse a model that sets more than one of ``keys`` (with ``required``: not exactly one).

    Raises:
        ValueError: "give either a or b, not both", or "give exactly one of a, b or c"; each key
            named as ``prefix + key``.
    """
    given = sum(getattr(model, key) is not None for key in keys)
    names = [prefix + key for key in keys]
    listed = ", ".join(names[:-1]) + " or " + names[-1]
    if required and given != 1:
        raise ValueError(f"give exactly one of {listed}")
    if given > 1:
        raise ValueError(f"give either {listed}, not both")


#: An optional quaternion [w, x, y, z], normalised on validation (a zero one is refused).
UnitQuaternion = Annotated[Quaternion | None, AfterValidator(_unit_quaternion)]


class PaperArmParamsConfig(_Strict):
    """Parameters of the built-in paper arm (``robot.builtin: paper_arm``); defaults: the reconstruction."""

    lengths: Positive3 = Field(_PAPER.lengths, description="link lengths l1, l2, l3 [m]")
    masses: Positive3 = Field(_PAPER.masses, description="link masses m1, m2, m3 [kg]")
    coms: Positive3 = Field(
        _PAPER.coms, description="distances lc1, lc2, lc3 of the centres of mass from their joints [m]"
    )
    inertias: Positive3 = Field(
        _PAPER.inertias, description="moments of inertia I1, I2, I3 about the centres of mass [kg m²]"
    )
    torque_limits: Positive3 = Field(_PAPER.torque_limits, description="motor torque bounds [N m]")
    ranges: Literal["reconstructed", "none"] = Field(
        "reconstructed",
        description="joint ranges: the reconstructed ones of cost (4) (q1 180..360, q2 and q3 -150..150 deg), or "
        "none (joints without a range: no violation, no joint-limit term, no QP bound)",
    )

    def parameters(self) -> PaperArmParameters:
        """These values as :class:`~redqp.robots.paper_arm.PaperArmParameters` (other fields: defaults)."""
        values = self.model_dump()
        values["ranges"] = values["ranges"] == "reconstructed"
        return dataclasses.replace(_PAPER, **values)


class RobotConfig(_Strict):
    """Which arm: a built-in name, or an MJCF/URDF file with its tool frame, joints and task space."""

    builtin: str | None = Field("paper_arm", description="built-in robot: paper_arm, arm7, planar_N")
    mjcf: Path | None = Field(
        None, description="MJCF or URDF (.urdf) file (relative paths: to the config file); overrides builtin"
    )
    package_dirs: list[Path] | None = Field(
        None,
        description="folders holding the packages of a URDF's package:// mesh paths (relative paths: to the "
        "config file); searched before the file's folder and its parents",
    )
    site: str | None = Field(None, description="tool frame: a site (default 'ee'); exclusive with body")
    body: str | None = Field(None, description="tool frame: a body's origin (robot.mjcf only)")
    offset: Vector3 | None = Field(None, description="fixed tool offset [m] in the site or body frame")
    offset_quat: UnitQuaternion = Field(
        None, description="fixed tool rotation [w, x, y, z] in the site or body frame (normalised)"
    )
    params: PaperArmParamsConfig | None = Field(None, description="parameters of the built-in paper_arm")
    joints: list[str] | None = None
    task: Literal["planar", "position", "pose"] | None = Field(
        None, description="required with robot.mjcf; default for a built-in robot: its own"
    )
    plane: str = "xy"
    limits_deg: dict[str, tuple[float, float]] | None = Field(
        None, description="override joint ranges [deg] by joint name, e.g. {q2: [-150, 60]}"
    )

    @model_validator(mode="after")
    def _one_source(self) -> RobotConfig:
        if self.mjcf is not None and self.builtin not in (None, "paper_arm"):
            raise ValueError("give either robot.builtin or robot.mjcf, not both")
        if self.site is not None and self.body is not None:
            raise ValueError("give either robot.site or robot.body as the tool frame, not both")
        return self

    @field_validator("limits_deg")
    @classmethod
    def _ordered(cls, value: dict[str, tuple[float, float]] | None) -> dict[str, tuple[float, float]] | None:
        for name, (lo, hi) in (value or {}).items():
            if not lo < hi:
                raise ValueError(f"limits of joint {name!r} must satisfy lower < upper, got [{lo}, {hi}]")
        return value


class FrictionConfig(_Strict):
    """Joint friction added in the plant only, on top of the MJCF's (the controller's model never has it)."""

    viscous: NonNegativeOrList = Field(
        0.0, description="viscous coefficient [N m s/rad] added to the MJCF's damping, one or one per joint"
    )
    coulomb: NonNegativeOrList = Field(
        0.0, description="Coulomb (dry) friction torque [N m] added to the MJCF's frictionloss, one or one per joint"
    )


class SensorConfig(_Strict):
    """What the controllers measure of the plant (defaults: the exact state)."""

    resolution_deg: float = Field(0.0, ge=0, description="encoder quantisation step [deg]")
    position_noise_deg: float = Field(0.0, ge=0, description="standard deviation of position noise [deg]")
    velocity_noise_deg: float = Field(0.0, ge=0, description="standard deviation of velocity noise [deg/s]")
    delay_steps: int = Field(0, ge=0, le=100, description="transport delay [control periods]")


class PlantConfig(_Strict):
    """The simulated arm."""

    timestep: PositiveFloat | None = Field(None, description="integration step [s]; default: the MJCF's")
    saturate: bool = Field(True, description="clip torques to the joints' torque ranges")
    torque_limits: list[PositiveFloat] | None = Field(None, description="override [N m] per joint")
    friction: FrictionConfig = FrictionConfig()
    sensor: SensorConfig = SensorConfig()
    exclude_contacts: list[tuple[str, str]] = Field(
        [], description="body pairs [a, b] whose contacts the plant ignores (and the collision audit does not watch)"
    )


Fromto = Annotated[list[float], Field(min_length=6, max_length=6)]
_SHAPE_KEYS = {
    "sphere": ({"pos", "radius"}, {"size", "quat", "fromto"}),
    "box": ({"pos", "size"}, {"radius", "fromto"}),
    "capsule": ({"fromto", "radius"}, {"pos", "size", "quat"}),
    "cylinder": ({"fromto", "radius"}, {"pos", "size", "quat"}),
}


class ObstacleConfig(_Strict):
    """One obstacle of the scene, fixed or moving at a constant ``velocity``.

    A sphere takes pos and radius, a box pos, size (half-sizes) and quat, a capsule or a cylinder
    fromto and radius.
    """

    name: str = Field(min_length=1, description="name of the obstacle's body and geom (unique)")
    type: Literal["sphere", "box", "capsule", "cylinder"]
    pos: Vector3 | None = Field(None, description="sphere, box: centre [m] (at t = 0)")
    radius: PositiveFloat | None = Field(None, description="sphere, capsule, cylinder: radius [m]")
    size: Positive3 | None = Field(None, description="box: half-sizes [m], as MJCF")
    quat: UnitQuaternion = Field(None, description="box: orientation [w, x, y, z] (normalised; default identity)")
    fromto: Fromto | None = Field(None, description="capsule, cylinder: the segment's end points [m] (at t = 0)")
    velocity: Vector3 | None = Field(None, description="constant velocity [m/s]; the obstacle moves as pos + v t")

    @model_validator(mode="after")
    def _shape_keys(self) -> ObstacleConfig:
        needed, refused = _SHAPE_KEYS[self.type]
        missing = sorted(k for k in needed if getattr(self, k) is None)
        extra = sorted(k for k in refused if getattr(self, k) is not None)
        if missing or extra:
            what = f"needs {', '.join(missing)}" if missing else f"takes no {', '.join(extra)}"
            raise ValueError(f"a {self.type} obstacle {what}; allowed: {', '.join(sorted(needed))} (and velocity)")
        if self.fromto is not None and self.fromto[:3] == self.fromto[3:]:
            raise ValueError(f"fromto must name two distinct points, got {self.fromto}")
        return self


class SceneConfig(_Strict):
    """Obstacles added to the plant and to the controllers' model (contacts on; see redqp.collision)."""

    obstacles: list[ObstacleConfig] = Field([], description="the obstacles, each with a unique name")

    @field_validator("obstacles")
    @classmethod
    def _unique(cls, value: list[ObstacleConfig]) -> list[ObstacleConfig]:
        names = [o.name for o in value]
        for i, name in enumerate(names):
            if name in names[:i]:
                raise ValueError(
                    f"obstacle name {name!r} repeats (entries {names.index(name)} and {i}); allowed: unique names"
                )
        return value


class ConstantOrientationConfig(_Strict):
    """A constant tool orientation (pose tasks): a quaternion or roll-pitch-yaw; neither: the one at q0.

    ``rpy_deg`` are angles about the fixed world axes, ``R = R_z(yaw) R_y(pitch) R_x(roll)``.
    """

    type: Literal["constant"]
    quat: UnitQuaternion = Field(None, description="unit quaternion [w, x, y, z] (normalised)")
    rpy_deg: Vector3 | None = Field(None, description="roll, pitch, yaw about the world x, y, z axes [deg]")

    @model_validator(mode="after")
    def _at_most_one(self) -> ConstantOrientationConfig:
        _one_of(self, ("quat", "rpy_deg"))
        return self


class SlerpOrientationConfig(_Strict):
    """A rotation from a start to an end orientation (slerp) over ``duration``, then rest; start default: at q0."""

    type: Literal["slerp"]
    start_quat: UnitQuaternion = Field(None, description="start [w, x, y, z]; neither start key: the one at q0")
    start_rpy_deg: Vector3 | None = Field(None, description="start roll, pitch, yaw [deg]")
    end_quat: UnitQuaternion = Field(None, description="end [w, x, y, z] (this or end_rpy_deg)")
    end_rpy_deg: Vector3 | None = Field(None, description="end roll, pitch, yaw [deg]")
    duration: PositiveFloat = Field(description="time of the rotation [s]")
    time_law: Literal["constant", "smooth"] = "smooth"

    @model_validator(mode="after")
    def _ends(self) -> SlerpOrientationConfig:
        _one_of(self, ("start_quat", "start_rpy_deg"))
        _one_of(self, ("end_quat", "end_rpy_deg"), required=True)
        return self


OrientationConfig = Annotated[ConstantOrientationConfig | SlerpOrientationConfig, Field(discriminator="type")]
_ORIENTATION_HELP = "pose tasks: the tool orientation along the path (default: constant, the one at q0)"


class CircleConfig(_Strict):
    """A circle in the first two task coordinates (planar) or in a plane given by two axes."""

    type: Literal["circle"]
    center: list[float]
    radius: PositiveFloat
    period: PositiveFloat
    start_angle_deg: float = 0.0
    axes: tuple[list[float], list[float]] | None = None
    orientation: OrientationConfig | None = Field(None, description=_ORIENTATION_HELP)


class LineConfig(_Strict):
    """A segment; ``start: initial`` starts it where the arm's end effector is at ``q0``."""

    type: Literal["line"]
    start: list[float] | Literal["initial"] = "initial"
    end: list[float]
    duration: PositiveFloat
    time_law: Literal["constant", "smooth"] = "constant"
    orientation: OrientationConfig | None = Field(None, description=_ORIENTATION_HELP)


class FixedConfig(_Strict):
    """Regulation to a point (pose tasks: a position and ``orientation``)."""

    type: Literal["fixed"]
    point: list[float]
    orientation: OrientationConfig | None = Field(None, description=_ORIENTATION_HELP)


TrajectoryConfig = Annotated[CircleConfig | LineConfig | FixedConfig, Field(discriminator="type")]


class IKConfig(_Strict):
    """Initial configuration by inverse kinematics at the trajectory's start point.

    For the paper's arm with ``phi_deg`` this is the closed form (15) with end-effector angle
    ``phi_deg`` and the elbow sign; otherwise a damped least-squares iteration inside the joint
    ranges from ``seed_deg`` or the keyframe ``seed_keyframe`` (default: all joints at 0).
    """

    phi_deg: float | None = None
    elbow: Literal[1, -1] = 1
    seed_deg: list[float] | None = None
    seed_keyframe: str | None = Field(None, description="a keyframe of the robot's file as the IK seed")

    @model_validator(mode="after")
    def _one_seed(self) -> IKConfig:
        _one_of(self, ("seed_deg", "seed_keyframe"), prefix="initial.ik.")
        return self


class InitialConfig(_Strict):
    """Where tracking starts: joint angles, a keyframe of the robot's file, or IK from the trajectory's start."""

    q_deg: list[float] | None = None
    keyframe: str | None = Field(None, description="a keyframe of the robot's file (its qpos)")
    ik: IKConfig | None = None

    @model_validator(mode="after")
    def _exactly_one(self) -> InitialConfig:
        _one_of(self, ("q_deg", "keyframe", "ik"), prefix="initial.", required=True)
        return self


class ApproachConfig(_Strict):
    """The paper's joint-space approach before tracking (PD + gravity from ``start_deg``)."""

    enabled: bool = False
    duration: PositiveFloat = 10.0
    start_deg: list[float] | None = Field(None, description="default: the arm hanging, [270, 0, 0] for the paper arm")
    kp: PositiveFloat = 400.0
    kd: PositiveFloat = 40.0


#: A group of geoms in a collision pair: robot, obstacles, a body or geom name, or a list of them.
GeomGroup = str | list[str]


class LimitConfig(_Strict):
    """One limit constraint of the QP outer loops (and of mink: position, velocity, collision)."""

    type: Literal[LIMIT_TYPES]  # type: ignore[valid-type]
    gain: PositiveFloat | None = Field(
        None,
        description="position: fraction of the gap closed per horizon; collision: ξ [m/s] (damper, default 1), "
        "γ in (0, 1] (discrete_cbf) or γ [1/s] (cbf)",
    )
    horizon: PositiveFloat | None = Field(
        None, description="position, collision (discrete_cbf): horizon [s] (default: control period)"
    )
    pairs: list[tuple[GeomGroup, GeomGroup]] | None = Field(
        None, description="collision: geom groups [[A, B], ...] (default [[robot, obstacles]])"
    )
    distance: NonNegativeFloat | None = Field(
        None, description=f"collision: safety distance d_s [m] (default {registry.COLLISION_DISTANCE:g})"
    )
    influence: PositiveFloat | None = Field(
        None,
        description=f"collision: influence distance d_i [m], > distance (default {registry.COLLISION_INFLUENCE:.2f})",
    )
    form: Literal[registry.COLLISION_FORMS] | None = Field(  # type: ignore[valid-type]
        None, description="collision: damper (default), discrete_cbf or cbf"
    )
    influence_deg: PositiveFloat | None = Field(None, description="velocity_damper: influence distance [deg]")
    safety_deg: NonNegativeFloat | None = Field(None, description="velocity_damper: safety distance [deg]")
    max: PositiveFloat | list[PositiveFloat] | None = Field(
        None, description="velocity [rad/s] or acceleration [rad/s²]"
    )


class PluginConfig(_Strict):
    """An object named by import path (:mod:`redqp.plugins`): a method, a cost or a solver of your own."""

    python: str = Field(
        pattern=r"^[A-Za-z_][\w.]*(:[A-Za-z_][\w.]*)?$",
        description="'module:attribute', or the name of an installed plugin (entry-point group redqp.plugins)",
    )
    params: dict[str, Any] = Field({}, description="keyword arguments of the class or factory")
    path: Path | None = Field(None, description="folder the module is imported from first (default: the config's)")

    @property
    def label(self) -> str:
        """The name of the plugin in results and reports (its ``python`` reference)."""
        return self.python


class CostConfig(_Strict):
    """A built-in secondary cost with parameters (:func:`redqp.costs.cost_from_name`)."""

    name: Literal[COSTS]  # type: ignore[valid-type]
    params: dict[str, Any] = Field({}, description="the cost's parameters, e.g. link_lengths for manipulability")


def setting_name(value: str | PluginConfig | CostConfig | None) -> str:
    """The name a method, cost or solver setting goes by in results and reports (``''``: none)."""
    if value is None:
        return ""
    if isinstance(value, PluginConfig):
        return value.label
    if isinstance(value, CostConfig):
        return value.name
    return value


class OuterConfig(_Strict):
    """The outer kinematic loop: method, gains, secondary task, and the QP's settings."""

    method: Literal[METHODS] | PluginConfig = Field(  # type: ignore[valid-type]
        "pseudoinverse", description="a built-in method, or a plugin {python: 'module:attribute', params: {...}}"
    )
    K: PositiveFloat | list[PositiveFloat] = Field(35.0, description="task gain [1/s]")
    alpha: float = Field(0.0, allow_inf_nan=False, description="gradient-projection gain")
    cost: Literal[COSTS] | CostConfig | PluginConfig | None = Field(  # type: ignore[valid-type]
        None, description="a built-in cost (its name, or {name: ..., params: {...}}), or a plugin {python: ...}"
    )
    limits: list[LimitConfig] = Field([])
    solver: str | PluginConfig = Field(
        registry.DEFAULT_BACKEND, description="qpsolvers backend name, or 'module:attribute' of a solver function"
    )
    solver_settings: dict[str, Any] = Field({})
    weights: dict[str, float] = Field({}, description="formulation weights, e.g. Wt, rho")
    damping_epsilon: PositiveFloat = 0.02
    damping_max: PositiveFloat = 0.05

    @field_validator("solver", mode="before")
    @classmethod
    def _solver_function(cls, value: Any) -> Any:
        """``"module:attribute"`` is a solver plugin (imported from the environment unless the loader set its path)."""
        return {"python": value} if isinstance(value, str) and ":" in value else value

    @model_validator(mode="after")
    def _cost_for_alpha(self) -> OuterConfig:
        if self.alpha != 0.0 and self.cost is None:
            raise ValueError(f"outer.alpha = {self.alpha} needs outer.cost (one of {list(COSTS)})")
        return self


class PerturbationConfig(_Strict):
    """Relative errors of the inner loop's model (``inner.model: perturbed``).

    Each body's mass, principal inertia and centre-of-mass offset is scaled by ``1 + e``; with
    ``random: true`` by ``1 + e·u`` instead, ``u`` uniform in [−1, 1], drawn per body and parameter
    from the run's seed (Monte Carlo over seeds).
    """

    mass: float = Field(0.0, gt=-1.0, lt=1.0)
    inertia: float = Field(0.0, gt=-1.0, lt=1.0)
    com: float = Field(0.0, gt=-1.0, lt=1.0)
    random: bool = False


class InnerConfig(_Strict):
    """The model-based inner velocity loop (11)."""

    kv: PositiveFloat | list[PositiveFloat] = Field(20.0, description="velocity gain [1/s]")
    model: Literal["analytic", "mujoco", "perturbed"] = Field("mujoco", description="source of M, C q̇ + g")
    passive: bool = Field(
        True,
        description="compensate the model's passive joint torques (springs; damping, with the integrator's "
        "implicit part); false leaves them out",
    )
    perturbation: PerturbationConfig = PerturbationConfig()


class MetricsConfig(_Strict):
    """When a run stops being ``ok`` (see :class:`redqp.status.RunStatus`).

    The defaults: the paper's arm tracks to micrometres with the exact model, so 1 mm is three
    orders of magnitude above that and still below any error one would call tracking; a pose
    task's orientation error is held to 1e-3 rad (0.06°), about 70 times the 1.5e-5 rad the exact
    model leaves on the Gen3 pose circle of comparisons/arms (as 1 mm is against its 1.5e-5 m of
    position error) and below any orientation error one would call holding a pose; a joint-range
    violation of 1e-3 rad (0.06°) is far below a joint's range yet above the integration error of a plant held at its
    limit; 1 % of fallback steps is where a solver stops being an occasional hiccup. A study whose
    disturbances degrade tracking by design states its own tracking tolerance (the robustness and
    Monte Carlo studies: 1 cm, a tenth of their circle's radius, with the reason in their files).
    """

    tracking_tolerance: PositiveFloat = Field(
        1e-3, description="lost_tracking above this largest position error after the transient [m]"
    )
    orientation_tolerance: PositiveFloat = Field(
        1e-3,
        description="lost_tracking above this largest orientation error after the transient [rad] (pose "
        "tasks; 0.06°, ~70x the 1.5e-5 rad the exact model leaves on the Gen3 pose circle)",
    )
    limit_tolerance: NonNegativeFloat = Field(
        1e-3, description="limit_violated above this joint-range violation [rad] (methods that promise limits)"
    )
    fallback_fraction: float = Field(
        0.01, ge=0, le=1, description="solver_degraded above this fraction of tracking steps that fell back"
    )
    penetration_tolerance: NonNegativeFloat = Field(
        5e-4, description="collided when a monitored pair's signed distance goes below minus this [m]"
    )
    self_collision: bool = Field(
        False, description="audit the robot's own pairs [robot, robot] too (always when a collision limit names them)"
    )


class TraceConfig(_Strict):
    """What the trace file keeps (the run's metrics always use every step)."""

    every: int = Field(1, ge=1, description="record every N-th control step")


class RunConfig(_Strict):
    """Everything one run needs."""

    name: str = "run"
    experiment: str = Field("custom", description="label grouping runs in reports")
    robot: RobotConfig = RobotConfig()
    plant: PlantConfig = PlantConfig()
    scene: SceneConfig = SceneConfig()
    trajectory: TrajectoryConfig
    initial: InitialConfig
    approach: ApproachConfig = ApproachConfig()
    outer: OuterConfig = OuterConfig()
    inner: InnerConfig = InnerConfig()
    duration: PositiveFloat = Field(20.0, description="tracking time [s]")
    control_period: PositiveFloat = Field(1e-3, description="period of both loops [s]")
    transient: float = Field(1.0, ge=0, description="metrics skip this much tracking time [s]")
    seed: int = Field(0, ge=0, description="seed of every random draw of the run (sensor noise)")
    metrics: MetricsConfig = MetricsConfig()
    trace: TraceConfig = TraceConfig()

    def collision_limits(self) -> list[tuple[int, list[list[Any]]]]:
        """``(index, pairs)`` of every ``outer.limits`` entry of type ``collision``.

        ``pairs`` is the entry's own (default ``[[robot, obstacles]]``).
        """
        out = []
        for i, limit in enumerate(self.outer.limits):
            if limit.type == "collision":
                pairs = getattr(limit, "pairs", None)
                out.append((i, [list(p) for p in pairs] if pairs else [["robot", "obstacles"]]))
        return out

    @property
    def audited(self) -> bool:
        """Whether the plant is audited for collisions: the run has obstacles or a collision limit."""
        return bool(self.scene.obstacles) or any(limit.type == "collision" for limit in self.outer.limits)

    @model_validator(mode="after")
    def _rules(self, info: ValidationInfo) -> RunConfig:
        """The cross-field rules of :mod:`redqp.config.rules`, under its validation context."""
        errors = rules.broken(self) if info.context and info.context.get("rules") else []
        if errors:
            raise errors[0]  # the loader reports them all (redqp.config.loader.validate_run)
        return self
