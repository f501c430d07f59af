"""The run configuration: one validated, typed description of everything a run needs.

These pydantic models are both the YAML schema and the library's run specification. Every
default lives here, in one place; angles are in degrees in configs (``*_deg`` keys) and in
radians everywhere in the library.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, NonNegativeFloat, PositiveFloat, field_validator, model_validator

METHODS = ("pseudoinverse", "damped_pseudoinverse", "qp", "qp_soft", "qp_slack", "qp_hierarchy", "mink")
COSTS = ("joint_limits", "potential_energy", "manipulability")

NonNegativeOrList = NonNegativeFloat | list[NonNegativeFloat]


class _Strict(BaseModel):
    # allow_inf_nan=False: every number of a config is finite (.inf or .nan is a typo, never a setting)
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class RobotConfig(_Strict):
    """Which arm: a built-in name, or an MJCF file with its site, joints and task space."""

    builtin: str | None = Field("paper_arm", description="built-in robot: paper_arm, arm7, planar_N")
    mjcf: Path | None = Field(None, description="MJCF file (relative paths: to the config file)")
    site: str = "ee"
    joints: list[str] | None = None
    task: Literal["planar", "position", "pose"] | None = Field(None, description="default: the robot's own")
    plane: str = "xy"
    limits_deg: dict[str, tuple[float, float]] | None = Field(
        None, description="override joint ranges [deg] by joint name, e.g. {q2: [-150, 60]}"
    )

    @model_validator(mode="after")
    def _one_source(self) -> RobotConfig:
        if self.mjcf is not None and self.builtin not in (None, "paper_arm"):
            raise ValueError("give either robot.builtin or robot.mjcf, not both")
        return self

    @field_validator("limits_deg")
    @classmethod
    def _ordered(cls, value: dict[str, tuple[float, float]] | None) -> dict[str, tuple[float, float]] | None:
        for name, (lo, hi) in (value or {}).items():
            if not lo < hi:
                raise ValueError(f"limits of joint {name!r} must satisfy lower < upper, got [{lo}, {hi}]")
        return value


class FrictionConfig(_Strict):
    """Joint friction in the plant only (the controller's model never has it)."""

    viscous: NonNegativeOrList = Field(0.0, description="viscous coefficient [N m s/rad], one or one per joint")
    coulomb: NonNegativeOrList = Field(0.0, description="Coulomb (dry) friction torque [N m], one or one per joint")


class SensorConfig(_Strict):
    """What the controllers measure of the plant (defaults: the exact state)."""

    resolution_deg: float = Field(0.0, ge=0, description="encoder quantisation step [deg]")
    position_noise_deg: float = Field(0.0, ge=0, description="standard deviation of position noise [deg]")
    velocity_noise_deg: float = Field(0.0, ge=0, description="standard deviation of velocity noise [deg/s]")
    delay_steps: int = Field(0, ge=0, le=100, description="transport delay [control periods]")


class PlantConfig(_Strict):
    """The simulated arm."""

    timestep: PositiveFloat = Field(1e-3, description="integration step [s]")
    saturate: bool = Field(True, description="clip torques to the motors' ranges")
    torque_limits: list[PositiveFloat] | None = Field(None, description="override [N m] per joint")
    friction: FrictionConfig = FrictionConfig()
    sensor: SensorConfig = SensorConfig()


class CircleConfig(_Strict):
    """A circle in the first two task coordinates (planar) or in a plane given by two axes."""

    type: Literal["circle"]
    center: list[float]
    radius: PositiveFloat
    period: PositiveFloat
    start_angle_deg: float = 0.0
    axes: tuple[list[float], list[float]] | None = None


class LineConfig(_Strict):
    """A segment; ``start: initial`` starts it where the arm's end effector is at ``q0``."""

    type: Literal["line"]
    start: list[float] | Literal["initial"] = "initial"
    end: list[float]
    duration: PositiveFloat
    time_law: Literal["constant", "smooth"] = "constant"


class FixedConfig(_Strict):
    """Regulation to a point."""

    type: Literal["fixed"]
    point: list[float]


TrajectoryConfig = Annotated[CircleConfig | LineConfig | FixedConfig, Field(discriminator="type")]


class IKConfig(_Strict):
    """Initial configuration by inverse kinematics at the trajectory's start point.

    For the paper's arm this is the closed form (15) with end-effector angle ``phi_deg`` and the
    elbow sign; for other arms a damped least-squares iteration from ``seed_deg``.
    """

    phi_deg: float | None = None
    elbow: Literal[1, -1] = 1
    seed_deg: list[float] | None = None


class InitialConfig(_Strict):
    """Where tracking starts: joint angles, or IK from the trajectory's start point."""

    q_deg: list[float] | None = None
    ik: IKConfig | None = None

    @model_validator(mode="after")
    def _exactly_one(self) -> InitialConfig:
        if (self.q_deg is None) == (self.ik is None):
            raise ValueError("give exactly one of initial.q_deg or initial.ik")
        return self


class ApproachConfig(_Strict):
    """The paper's joint-space approach before tracking (PD + gravity from ``start_deg``)."""

    enabled: bool = False
    duration: PositiveFloat = 10.0
    start_deg: list[float] | None = Field(None, description="default: the arm hanging, [270, 0, 0] for the paper arm")
    kp: PositiveFloat = 400.0
    kd: PositiveFloat = 40.0


class LimitConfig(_Strict):
    """One limit constraint of the QP outer loops."""

    type: Literal["position", "velocity_damper", "velocity", "acceleration"]
    gain: PositiveFloat | None = Field(None, description="position: fraction of the gap closed per horizon")
    horizon: PositiveFloat | None = Field(None, description="position: horizon [s] (default: control period)")
    influence_deg: PositiveFloat | None = Field(None, description="velocity_damper: influence distance [deg]")
    safety_deg: NonNegativeFloat | None = Field(None, description="velocity_damper: safety distance [deg]")
    max: PositiveFloat | list[PositiveFloat] | None = Field(
        None, description="velocity [rad/s] or acceleration [rad/s²]"
    )


class OuterConfig(_Strict):
    """The outer kinematic loop: method, gains, secondary task, and the QP's settings."""

    method: Literal[METHODS] = "pseudoinverse"  # type: ignore[valid-type]
    K: PositiveFloat | list[PositiveFloat] = Field(35.0, description="task gain [1/s]")
    alpha: float = Field(0.0, allow_inf_nan=False, description="gradient-projection gain")
    cost: Literal[COSTS] | None = None  # type: ignore[valid-type]
    limits: list[LimitConfig] = Field(default_factory=list)
    solver: str = Field("daqp", description="qpsolvers backend name")
    solver_settings: dict[str, Any] = Field(default_factory=dict)
    weights: dict[str, float] = Field(default_factory=dict, description="formulation weights, e.g. Wt, rho")
    damping_epsilon: PositiveFloat = 0.02
    damping_max: PositiveFloat = 0.05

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
    perturbation: PerturbationConfig = PerturbationConfig()


class MetricsConfig(_Strict):
    """When a run stops being ``ok`` (see :class:`redqp.status.RunStatus`).

    The defaults: the paper's arm tracks to micrometres with the exact model, so 1 mm is three
    orders of magnitude above that and still below any error one would call tracking; 1e-3 rad
    (0.06°) is far below a joint's range yet above the integration error of a plant held at its
    limit; 1 % of fallback steps is where a solver stops being an occasional hiccup.
    """

    tracking_tolerance: PositiveFloat = Field(
        1e-3, description="lost_tracking above this largest task error after the transient [m]"
    )
    limit_tolerance: NonNegativeFloat = Field(
        1e-3, description="limit_violated above this joint-range violation [rad] (methods that promise limits)"
    )
    fallback_fraction: float = Field(
        0.01, ge=0, le=1, description="solver_degraded above this fraction of tracking steps that fell back"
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
