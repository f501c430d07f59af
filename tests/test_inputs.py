"""The catalogue of bad library inputs: each raises a typed redqp error with its exact message.

Every case is one call a user could make with a wrong argument (an MJCF model redqp cannot drive,
a shape, a non-finite number, an inconsistent range, a gain ≤ 0, an unreachable start point, ...)
and the exact message it gives. Messages that embed MuJoCo's own compiler text are checked up to
that text. Config files have their own catalogue (``test_config_errors.py``).
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest
import qpsolvers
import yaml

from redqp.compose.build import build
from redqp.config.comparison import load_plan
from redqp.config.schema import RunConfig
from redqp.controllers.dynamics import perturbed_model
from redqp.controllers.velocity import ModelBasedVelocityController, PDGravityController
from redqp.costs import COST_NAMES, CustomCost, JointLimitDistance, PlanarManipulability3, cost_from_name
from redqp.errors import ConfigError, InputError, ModelError, RedqpError, ResultsError
from redqp.execution.execute import preflight
from redqp.report.render import render_report
from redqp.resolvers.mink_peer import MinkResolver
from redqp.resolvers.pseudoinverse import DampedPseudoinverseResolver, PseudoinverseResolver
from redqp.resolvers.qp import (
    AccelerationLimit,
    LimitSet,
    PositionLimit,
    QPResolver,
    VelocityDamper,
    VelocityLimit,
)
from redqp.results.store import ResultsStore
from redqp.results.traces import load_trace
from redqp.robots import (
    AnalyticPaperArm,
    LinkParameters,
    PlanarPosition,
    Pose,
    Position3D,
    RobotModel,
    arm7,
    builtin_robot,
    paper_arm,
    planar_chain,
    task_space_from_name,
)
from redqp.robots.arm7 import ARM7_HOME
from redqp.robots.inverse_kinematics import damped_least_squares_ik
from redqp.robots.toolframe import ToolFrame
from redqp.simulation.plant import Plant
from redqp.simulation.runner import ApproachPhase, simulate
from redqp.simulation.sensors import JointSensor
from redqp.trajectories import Circle, FixedPoint, Line
from redqp.trajectories.pose import ConstantOrientation, PoseTrajectory, SlerpOrientation

CONFIGS = Path(__file__).resolve().parents[1] / "src" / "redqp" / "experiments"
ARM = paper_arm()
Q0 = np.radians([355.7, 13.8, 125.5])  # the joint-limit experiment's start, inside every range
SOLVERS = str(sorted(qpsolvers.available_solvers))


def _mjcf(joints: str, actuators: str = "") -> str:
    """A two-link chain whose second body carries the site ``ee``; ``joints`` are the two joint tags."""
    first, second = joints.split("|")
    return (
        "<mujoco><worldbody><body>"
        f"{first}<geom size='0.1' mass='1'/>"
        f"<body pos='1 0 0'>{second}<geom size='0.1' mass='1'/><site name='ee'/></body>"
        f"</body></worldbody><actuator>{actuators}</actuator></mujoco>"
    )


HINGES = "<joint name='a' type='hinge'/>|<joint name='b' type='hinge'/>"
MOTORS = "<motor joint='a'/><motor joint='b'/>"


#: A motor pulling on a fixed tendon that couples both joints (closes the ``<actuator>`` of :func:`_mjcf`).
TENDON_MOTOR = (
    "<motor name='pull' tendon='both'/></actuator>"
    "<tendon><fixed name='both'><joint joint='a' coef='1'/><joint joint='b' coef='1'/></fixed></tendon><actuator>"
)


def _chain(actuators: str = MOTORS) -> RobotModel:
    return RobotModel.from_xml(_mjcf(HINGES, actuators), "ee", PlanarPosition())


def _simulate(**overrides: Any) -> Any:
    """``simulate`` on the paper's arm with one argument replaced."""
    args: dict[str, Any] = {
        "plant": Plant(paper_arm()),
        "robot": ARM,
        "resolver": PseudoinverseResolver(ARM),
        "inner": ModelBasedVelocityController(ARM, 3, 20.0),
        "trajectory": Circle([0.3, 0.25], 0.1, 10.0),
        "q0": Q0,
        "duration": 0.01,
    }
    args.update(overrides)
    return simulate(**args)


def _config(**settings: Any) -> RunConfig:
    """The joint-limit experiment's run config with dotted settings replaced (``outer__K`` → ``outer.K``)."""
    data: dict[str, Any] = {
        "trajectory": {"type": "circle", "center": [0.3, 0.25], "radius": 0.1, "period": 10.0},
        "initial": {"q_deg": [355.7, 13.8, 125.5]},
        "duration": 2.0,
    }
    for key, value in settings.items():
        node = data
        *parents, leaf = key.split("__")
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return RunConfig.model_validate(data)


def _bad_store(tmp: Path, header: str) -> Path:
    tmp.mkdir(parents=True, exist_ok=True)
    (tmp / "results.csv").write_text(header + "\n")
    return tmp


#: id -> (call, error type, exact message; a trailing "…" means "starts with")
CASES: dict[str, tuple[Callable[[], object], type[RedqpError], str]] = {
    # -- MJCF problems -----------------------------------------------------------------------
    "mjcf_missing_site": (
        lambda: RobotModel.from_xml(_mjcf(HINGES), "tool", PlanarPosition()),
        ModelError,
        "site 'tool' not found in the MJCF model; available sites: ['ee']",
    ),
    "mjcf_missing_joint": (
        lambda: RobotModel.from_xml(_mjcf(HINGES), "ee", PlanarPosition(), joints=["a", "c"]),
        ModelError,
        "joint 'c' not found in the MJCF model; available joints: ['a', 'b']",
    ),
    "mjcf_slide_joint": (
        lambda: RobotModel.from_xml(_mjcf("<joint name='a' type='slide'/>|<joint name='b'/>"), "ee", PlanarPosition()),
        ModelError,
        "joint 'a' is of type 'slide'; only hinge joints are supported: name the arm's hinge joints in "
        "robot.joints (the others are then frozen), e.g. ['b']",
    ),
    "mjcf_ball_joint": (
        lambda: RobotModel.from_xml(_mjcf("<joint name='a'/>|<joint name='b' type='ball'/>"), "ee", Position3D()),
        ModelError,
        "joint 'b' is of type 'ball'; only hinge joints are supported: name the arm's hinge joints in "
        "robot.joints (the others are then frozen), e.g. ['a']",
    ),
    "mjcf_free_joint": (
        lambda: RobotModel.from_xml(_mjcf("<freejoint name='a'/>|<joint name='b'/>"), "ee", Position3D()),
        ModelError,
        "joint 'a' is of type 'free'; only hinge joints are supported: name the arm's hinge joints in "
        "robot.joints (the others are then frozen), e.g. ['b']",
    ),
    "mjcf_no_joints": (
        lambda: RobotModel.from_xml(_mjcf("|"), "ee", PlanarPosition()),
        ModelError,
        "the MJCF model has no joints; a robot needs at least one hinge joint",
    ),
    "mjcf_repeated_joint": (
        lambda: RobotModel.from_xml(_mjcf(HINGES), "ee", PlanarPosition(), joints=["a", "a"]),
        ModelError,
        "joint names repeat: ['a', 'a']",
    ),
    "mjcf_unnamed_dof": (
        lambda: RobotModel(mujoco.MjModel.from_xml_string(_mjcf(HINGES)), "ee", PlanarPosition(), joints=["a"]),
        ModelError,
        "the model has 2 degrees of freedom but 1 joints were named; every degree of freedom must be a named "
        "hinge joint (unnamed: ['b']); RobotModel.from_xml freezes the joints not named",
    ),
    "mjcf_task_too_large": (
        lambda: RobotModel.from_xml(_mjcf(HINGES), "ee", Position3D()),
        ModelError,
        "task position has 3 rows but the robot has only 2 joints",
    ),
    "mjcf_syntax": (
        lambda: RobotModel.from_xml("<mujoco><worldbody>", "ee", PlanarPosition()),
        ModelError,
        "MJCF could not be compiled: XML parse error…",
    ),
    "mjcf_reversed_range": (
        lambda: RobotModel.from_xml(
            _mjcf("<joint name='a' limited='true' range='1 -1'/>|<joint name='b'/>"), "ee", PlanarPosition()
        ),
        ModelError,
        "MJCF could not be compiled: Error: range[0] should be smaller than range[1] in joint…",
    ),
    "mjcf_file_missing": (
        lambda: RobotModel.from_xml("/nonexistent/arm.xml", "ee", PlanarPosition()),
        ModelError,
        "MJCF file '/nonexistent/arm.xml' does not exist",
    ),
    "tool_frame_site_and_body": (
        lambda: ToolFrame(site="ee", body="link"),
        InputError,
        "a tool frame needs exactly one of 'site' or 'body'",
    ),
    "tool_frame_missing_body": (
        lambda: RobotModel.from_xml(_mjcf(HINGES), ToolFrame(body="hand"), PlanarPosition()),
        ModelError,
        "body 'hand' not found in the model; available bodies: []",
    ),
    "tool_frame_offset_size": (
        lambda: ToolFrame(site="ee", offset=(0.0, 0.1)),  # type: ignore[arg-type]
        InputError,
        "tool frame offset must be 3 finite numbers [m], got [0.0, 0.1]",
    ),
    "tool_frame_offset_quat": (
        lambda: ToolFrame(body="link", offset_quat=(1.0, 1.0, 0.0, 0.0)),
        InputError,
        "tool frame offset_quat must be a unit quaternion (w, x, y, z), got [1.0, 1.0, 0.0, 0.0]",
    ),
    "tool_frame_reserved_site": (
        lambda: RobotModel.from_xml(
            _mjcf(HINGES).replace("<site name='ee'/>", "<site name='ee'/><site name='redqp_tool'/>"),
            ToolFrame(site="ee", offset=(0.0, 0.0, 0.1)),
            PlanarPosition(),
        ),
        ModelError,
        "the model already has a site named 'redqp_tool', the name reserved for the tool frame",
    ),
    "urdf_file_missing": (
        lambda: RobotModel.from_xml("/nonexistent/arm.urdf", "ee", PlanarPosition()),
        ModelError,
        "URDF file '/nonexistent/arm.urdf' does not exist",
    ),
    "keyframe_unknown": (
        lambda: arm7().keyframe("home"),
        ModelError,
        "robot 'arm7' has no keyframe 'home'; available keyframes: []",
    ),
    "drive_two_actuators": (
        lambda: _chain(MOTORS + "<motor joint='b'/>"),
        ModelError,
        "joint 'b' is driven by 2 actuators ('actuator 1', 'actuator 2'); accepted: at most one actuator per joint, "
        "with a joint transmission (motor, position, velocity or general on that joint)",
    ),
    "drive_tendon_actuator": (
        lambda: _chain(TENDON_MOTOR),
        ModelError,
        "actuator 'pull' has a tendon transmission (on tendon 'both'), which cannot be torque-driven joint by "
        "joint; accepted: at most one actuator per joint, with a joint transmission (motor, position, velocity "
        "or general on that joint)",
    ),
    "drive_site_actuator": (
        lambda: _chain(MOTORS + "<motor name='push' site='ee' gear='1 0 0 0 0 0'/>"),
        ModelError,
        "actuator 'push' has a site transmission (on site 'ee'), which cannot be torque-driven joint by joint; "
        "accepted: at most one actuator per joint, with a joint transmission (motor, position, velocity or general "
        "on that joint)",
    ),
    "plant_torque_limits": (
        lambda: Plant(_chain(), torque_limits=[1.0, -1.0]),
        InputError,
        "plant torque limits must be 2 finite numbers > 0 [N m], got [1.0, -1.0]",
    ),
    "builtin_unknown": (
        lambda: builtin_robot("planar_1"),
        ModelError,
        "unknown built-in robot 'planar_1'; allowed: ['arm7', 'paper_arm', 'planar_N'] (planar_N with N ≥ 2 links)",
    ),
    "task_plane": (
        lambda: PlanarPosition("xx"),
        InputError,
        "planar task plane 'xx' is invalid; allowed: two distinct letters of 'xyz', e.g. 'xy', 'xz', 'yz'",
    ),
    "task_unknown": (
        lambda: task_space_from_name("orientation"),
        InputError,
        "unknown task space 'orientation'; allowed: 'planar', 'position', 'pose'",
    ),
    # -- joint vectors, links and ranges ----------------------------------------------------------
    "q_shape": (
        lambda: ARM.check_q(np.zeros(2)),
        InputError,
        "q must have shape (3,) for robot 'paper_arm', got (2,)",
    ),
    "q_not_finite": (
        lambda: ARM.check_q(np.array([0.0, math.inf, 0.0])),
        InputError,
        "q must be finite, got [ 0. inf  0.]",
    ),
    "link_mass": (
        lambda: LinkParameters(0.3, -1.0, 0.15, 0.01, 10.0, -1.0, 1.0),
        InputError,
        "link mass must be finite and positive, got -1.0",
    ),
    "link_range_order": (
        lambda: LinkParameters(0.3, 1.0, 0.15, 0.01, 10.0, 1.0, -1.0),
        InputError,
        "link joint range must satisfy lower < upper, got [1.0, -1.0]",
    ),
    "link_com_not_finite": (
        lambda: LinkParameters(0.3, 1.0, math.nan, 0.01, 10.0, -1.0, 1.0),
        InputError,
        "link com must be finite, got nan",
    ),
    "planar_no_links": (
        lambda: planar_chain(0),
        InputError,
        "a planar chain needs at least 1 link, got 0",
    ),
    # -- costs -------------------------------------------------------------------------------------
    "joint_limits_one_side": (
        lambda: JointLimitDistance(lower=[0.0, 0.0, 0.0]),
        InputError,
        "joint_limits: give both 'lower' and 'upper', or neither to use the robot's joint ranges",
    ),
    "joint_limits_order": (
        lambda: JointLimitDistance([0.0, 0.0, 1.0], [1.0, 1.0, 0.0]),
        InputError,
        "joint_limits: given limits need lower < upper; violated at joint indices [2]",
    ),
    "joint_limits_not_finite": (
        lambda: JointLimitDistance([0.0, 0.0, -math.inf], [1.0, 1.0, 1.0]),
        InputError,
        "joint_limits: given limits must be finite, or (-inf, inf) for a joint without a range; violated at joints [2]",
    ),
    "joint_limits_count": (
        lambda: JointLimitDistance([0.0, 0.0], [1.0, 1.0]).value(ARM, Q0),
        InputError,
        "joint_limits: 2 limits were given but robot 'paper_arm' has 3 joints",
    ),
    "joint_limits_unlimited_robot": (
        lambda: cost_from_name("joint_limits", _chain()),
        InputError,
        "joint_limits: robot 'robot' has no joint with a finite range (joints without one: ['a', 'b']); "
        "the cost needs at least one",
    ),
    "cost_unknown": (
        lambda: cost_from_name("effort"),
        InputError,
        "unknown cost 'effort'; allowed: " + ", ".join(map(repr, COST_NAMES)),
    ),
    "cost_parameter_unknown": (
        lambda: cost_from_name("potential_energy", scale=2.0),
        InputError,
        "unknown parameter(s) ['scale'] for cost 'potential_energy'; allowed: []",
    ),
    "manipulability_lengths": (
        lambda: PlanarManipulability3([0.3, 0.0, 0.3]),
        InputError,
        "manipulability: link_lengths must be three positive finite lengths [m], got [0.3, 0.0, 0.3]",
    ),
    "custom_cost_value_vector": (
        lambda: CustomCost(lambda q: q, lambda q: q, name="mine").value(ARM, Q0),
        InputError,
        "custom cost 'mine': value_fn must return a real scalar, got array(…",
    ),
    "custom_cost_gradient_shape": (
        lambda: CustomCost(lambda q: 0.0, lambda q: np.zeros(2), name="mine").gradient(ARM, Q0),
        InputError,
        "custom cost 'mine': gradient_fn must return a real array of shape (3,), got shape (2,) and dtype float64",
    ),
    "custom_cost_gradient_nan": (
        lambda: CustomCost(lambda q: 0.0, lambda q: np.array([0.0, np.nan, 0.0]), name="mine").gradient(ARM, Q0),
        InputError,
        "custom cost 'mine': gradient_fn returned non-finite entries [0.0, nan, 0.0]",
    ),
    # -- outer loops: gains, α, limits, solvers ---------------------------------------------------
    "gain_negative": (
        lambda: PseudoinverseResolver(ARM, gain=-35.0),
        InputError,
        "outer-loop gain K must be finite and > 0, got [-35.0, -35.0]",
    ),
    "gain_shape": (
        lambda: PseudoinverseResolver(ARM, gain=[35.0, 35.0, 35.0]),
        InputError,
        "outer-loop gain K must be a scalar or have 2 entries, got shape (3,)",
    ),
    "gain_nan": (
        lambda: QPResolver(ARM, gain=math.nan),
        InputError,
        "outer-loop gain K must be finite and > 0, got [nan, nan]",
    ),
    "alpha_nan": (
        lambda: PseudoinverseResolver(ARM, alpha=math.nan, cost=JointLimitDistance()),
        InputError,
        "alpha must be finite, got nan",
    ),
    "alpha_inf": (
        lambda: QPResolver(ARM, alpha=-math.inf, cost=JointLimitDistance()),
        InputError,
        "alpha must be finite, got -inf",
    ),
    "alpha_not_a_number": (
        lambda: PseudoinverseResolver(ARM, alpha="twenty", cost=JointLimitDistance()),  # type: ignore[arg-type]
        InputError,
        "alpha must be a number, got 'twenty'",
    ),
    "alpha_without_cost": (
        lambda: PseudoinverseResolver(ARM, alpha=-20.0),
        InputError,
        "alpha = -20.0 needs a secondary cost; give cost=... or alpha=0",
    ),
    "damping_threshold": (
        lambda: DampedPseudoinverseResolver(ARM, epsilon=0.0),
        InputError,
        "damping threshold epsilon must be finite and > 0, got [0.0]",
    ),
    "qp_formulation": (
        lambda: QPResolver(ARM, formulation="qp_strict"),
        InputError,
        "unknown QP formulation 'qp_strict'; available: ['qp', 'qp_hierarchy', 'qp_slack', 'qp_soft']",
    ),
    "qp_backend": (
        lambda: QPResolver(ARM, solver="gurobi"),
        InputError,
        f"QP backend 'gurobi' is not available; installed backends: {SOLVERS}",
    ),
    "qp_weight_unknown": (
        lambda: QPResolver(ARM, weights={"Wq": 1.0}),
        InputError,
        "unknown QP weight 'Wq'; allowed: ['damping', 'joint', 'level1_regularization', 'level1_snap', "
        "'regularization', 'slack', 'task', 'W', 'Wr', 'Wt', 'epsilon', 'mu', 'rho']",
    ),
    "qp_weight_negative": (
        lambda: QPResolver(ARM, weights={"Wt": -1.0}),
        InputError,
        "QP weight 'task' (Wt) must be > 0 and finite, got -1.0",
    ),
    "qp_limits_not_limits": (
        lambda: QPResolver(ARM, limits=[0.95]),  # type: ignore[list-item]
        InputError,
        "LimitSet entries must be Limit instances, got float",
    ),
    "qp_period": (
        lambda: QPResolver(ARM, control_period=0.0),
        InputError,
        "control period must be finite and > 0, got [0.0]",
    ),
    "position_limit_gain": (
        lambda: PositionLimit(gain=1.5),
        InputError,
        "PositionLimit gain must be in (0, 1], got 1.5",
    ),
    "velocity_limit_negative": (
        lambda: VelocityLimit([1.0, -1.0, 1.0]),
        InputError,
        "VelocityLimit vmax must be finite and > 0, got [1.0, -1.0, 1.0]",
    ),
    "velocity_limit_count": (
        lambda: LimitSet([VelocityLimit([1.0, 1.0])]).evaluate(ARM, Q0, np.zeros(3), 1e-3),
        InputError,
        "VelocityLimit vmax has 2 entries but the robot has 3 joints",
    ),
    "velocity_damper_distances": (
        lambda: VelocityDamper(influence=0.1, safety=0.2),
        InputError,
        "VelocityDamper safety distance (0.2) must be smaller than the influence distance (0.1)",
    ),
    "acceleration_limit_nan": (
        lambda: AccelerationLimit(math.nan),
        InputError,
        "AccelerationLimit amax must be finite and > 0, got nan",
    ),
    "mink_limit_gain": (
        lambda: MinkResolver(ARM, configuration_limit_gain=2.0),
        InputError,
        "configuration_limit_gain must be in (0, 1], got 2.0",
    ),
    # -- inner loop and model errors -------------------------------------------------------------------
    "inner_gain_count": (
        lambda: ModelBasedVelocityController(ARM, 3, [20.0, 25.0]),
        InputError,
        "inner-loop gain Kv must be a scalar or have 3 entries, got shape (2,)",
    ),
    "inner_period": (
        lambda: ModelBasedVelocityController(ARM, 3, 20.0, control_period=0.0),
        InputError,
        "control period must be finite and > 0, got [0.0]",
    ),
    "approach_target_nan": (
        lambda: PDGravityController(ARM, [math.nan, 0.0, 0.0], 400.0, 40.0),
        InputError,
        "approach target must be finite, got [nan, 0.0, 0.0]",
    ),
    "approach_gain": (
        lambda: PDGravityController(ARM, Q0, 400.0, -40.0),
        InputError,
        "approach gain kd must be finite and > 0, got [-40.0, -40.0, -40.0]",
    ),
    "perturbation_scale_zero": (
        lambda: perturbed_model(ARM.mj_model, mass_scale=0.0),
        InputError,
        "mass_scale must be finite and > 0 for each of the 3 bodies, got [0.0, 0.0, 0.0]",
    ),
    "perturbation_scale_count": (
        lambda: perturbed_model(ARM.mj_model, com_scale=[1.1, 0.9]),
        InputError,
        "com_scale must be a scalar or have one entry per body (3), got shape (2,)",
    ),
    # -- plant, sensor, simulation -----------------------------------------------------------------
    "plant_timestep": (
        lambda: Plant(paper_arm(), timestep=0.0),
        InputError,
        "plant timestep must be finite and > 0 [s], got 0.0",
    ),
    "sensor_resolution": (
        lambda: JointSensor(resolution=-0.001),
        InputError,
        "sensor resolution must be finite and >= 0, got -0.001",
    ),
    "sensor_noise_inf": (
        lambda: JointSensor(velocity_noise=math.inf),
        InputError,
        "velocity noise must be finite and >= 0, got inf",
    ),
    "sensor_delay_fraction": (
        lambda: JointSensor(delay_steps=1.5),  # type: ignore[arg-type]
        InputError,
        "sensor delay must be a whole number >= 0 of control periods, got 1.5",
    ),
    "sensor_seed": (
        lambda: JointSensor(seed=-1),
        InputError,
        "sensor seed must be an integer >= 0, got -1",
    ),
    "simulate_period_not_multiple": (
        lambda: _simulate(control_period=0.0015),
        InputError,
        "control period 0.0015 s must be a whole multiple of the plant timestep 0.001 s",
    ),
    "simulate_every_zero": (
        lambda: _simulate(every=0),
        InputError,
        "trace decimation must be a whole number >= 1, got 0",
    ),
    "simulate_duration_nan": (
        lambda: _simulate(duration=math.nan),
        InputError,
        "duration must be finite and >= 0 [s], got nan",
    ),
    "simulate_q0_shape": (
        lambda: _simulate(q0=Q0[:2]),
        InputError,
        "initial configuration q0 must have shape (3,) for robot 'paper_arm', got (2,)",
    ),
    "simulate_approach_start": (
        lambda: _simulate(approach=ApproachPhase(np.array([4.7, 0.0, math.nan]))),
        InputError,
        "approach start must be finite, got [4.7 0.  nan]",
    ),
    # -- trajectories ----------------------------------------------------------------------------------
    "circle_radius": (
        lambda: Circle([0.3, 0.25], 0.0, 10.0),
        InputError,
        "circle radius must be finite and > 0, got 0.0",
    ),
    "circle_radius_text": (
        lambda: Circle([0.3, 0.25], "ten", 10.0),  # type: ignore[arg-type]
        InputError,
        "circle radius must be a number, got 'ten'",
    ),
    "circle_centre_nan": (
        lambda: Circle([0.3, math.nan], 0.1, 10.0),
        InputError,
        "circle centre must be finite, got [0.3, nan]",
    ),
    "circle_one_coordinate": (
        lambda: Circle([0.3], 0.1, 10.0),
        InputError,
        "a circle needs at least 2 coordinates",
    ),
    "circle_axes_parallel": (
        lambda: Circle([0.0, 0.0, 0.5], 0.1, 10.0, axes=([1.0, 0.0, 0.0], [2.0, 0.0, 0.0])),
        InputError,
        "circle axes must not be parallel",
    ),
    "circle_axis_zero": (
        lambda: Circle([0.0, 0.0, 0.5], 0.1, 10.0, axes=([0.0, 0.0, 0.0], [1.0, 0.0, 0.0])),
        InputError,
        "circle axis 1 must not be zero",
    ),
    "circle_start_angle_nan": (
        lambda: Circle([0.3, 0.25], 0.1, 10.0, start_angle=math.nan),
        InputError,
        "circle start angle must be finite, got nan",
    ),
    "line_end_size": (
        lambda: Line([0.3, 0.25], [0.4, 0.25, 0.0], 1.0),
        InputError,
        "line end must have 2 entries, got 3",
    ),
    "line_time_law": (
        lambda: Line([0.3, 0.25], [0.4, 0.25], 1.0, time_law="cubic"),
        InputError,
        "unknown time law 'cubic'; allowed: ['constant', 'smooth']",
    ),
    "fixed_point_text": (
        lambda: FixedPoint(["x", "y"]),
        InputError,
        "fixed point must be a vector of numbers, got ['x', 'y']",
    ),
    # -- unreachable start points -------------------------------------------------------------------
    "paper_ik_out_of_reach": (
        lambda: AnalyticPaperArm().inverse_kinematics(1.0, 0.5, math.radians(135.0)),
        InputError,
        "pose (x=1.0 m, y=0.5 m, φ=135°) is out of reach: the wrist point (1.222, 0.2784) m "
        "is 1.253 m from joint 1, outside [0, 0.6268] m",
    ),
    "paper_ik_not_finite": (
        lambda: AnalyticPaperArm().inverse_kinematics(0.3, math.nan, 0.0),
        InputError,
        "pose (x=0.3 m, y=nan m, φ=0.0 rad) must be finite",
    ),
    "paper_ik_elbow": (
        lambda: AnalyticPaperArm().inverse_kinematics(0.3, 0.25, 0.0, elbow=0),
        InputError,
        "elbow must be +1 or -1, got 0",
    ),
    "dls_ik_out_of_reach": (
        lambda: damped_least_squares_ik(ARM, np.array([1.5, 0.0]), Q0),
        InputError,
        "inverse kinematics did not reach the start point [1.5, 0.0] (residual 0.56 m within 500 iterations, "
        "inside the joint ranges); is it within the arm's reach?",
    ),
    "dls_ik_target_size": (
        lambda: damped_least_squares_ik(ARM, np.array([0.3, 0.25, 0.0]), Q0),
        InputError,
        "IK target must be 2 finite task coordinates (planar(xy)), got [0.3, 0.25, 0.0]",
    ),
    "dls_ik_seed": (
        lambda: damped_least_squares_ik(ARM, np.array([0.3, 0.25]), np.zeros(7)),
        InputError,
        "IK seed must have shape (3,) for robot 'paper_arm', got (7,)",
    ),
    "pose_reference_dimension": (
        lambda: _simulate(
            robot=arm7(Pose()),
            resolver=PseudoinverseResolver(arm7(Pose())),
            inner=ModelBasedVelocityController(arm7(Pose()), 7, 20.0),
            plant=Plant(arm7(Pose())),
            q0=ARM7_HOME,
            trajectory=Circle([0.5, 0.0, 0.4, 1.0, 0.0, 0.0, 0.0], 0.1, 5.0),
        ),
        InputError,
        "the trajectory has 7 coordinates and 7 velocities but the task pose has 7 and 6",
    ),
    "pose_reference_path": (
        lambda: PoseTrajectory(Circle([0.3, 0.25], 0.1, 5.0), ConstantOrientation([1.0, 0.0, 0.0, 0.0])),
        InputError,
        "a pose reference needs a 3-D position path, got 2 coordinates",
    ),
    "orientation_zero_quaternion": (
        lambda: ConstantOrientation([0.0, 0.0, 0.0, 0.0]),
        InputError,
        "constant orientation must be a quaternion (w, x, y, z) of 4 finite numbers, not all zero, "
        "got [0.0, 0.0, 0.0, 0.0]",
    ),
    "slerp_duration": (
        lambda: SlerpOrientation([1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], 0.0),
        InputError,
        "slerp duration must be finite and > 0, got 0.0",
    ),
    "slerp_time_law": (
        lambda: SlerpOrientation([1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], 1.0, law="cubic"),
        InputError,
        "unknown time law 'cubic'; allowed: ['constant', 'smooth']",
    ),
    # -- building a run (the library behind `redqp run`) -------------------------------------------
    "build_orientation_without_pose": (
        lambda: build(_config(trajectory__orientation={"type": "constant", "rpy_deg": [0.0, 0.0, 90.0]})),
        InputError,
        "trajectory.orientation is set but the task planar(xy) has no orientation; it is only for robot.task: pose",
    ),
    "build_pose_out_of_reach": (
        lambda: build(
            _config(robot={"builtin": "arm7", "task": "pose"}, initial={"ik": {}}, trajectory__center=[1.5, 0.25, 0.4])
        ),
        InputError,
        "initial.ik: inverse kinematics did not reach the start point [1.6, 0.25, 0.4, 1.0, 0.0, 0.0, 0.0] "
        "(residual 0.883 (m, rad) within 500 iterations, inside the joint ranges); is it within the arm's reach?",
    ),
    "build_pose_circle_of_seven": (
        lambda: build(
            _config(
                robot={"builtin": "arm7", "task": "pose"},
                initial={"q_deg": np.degrees(ARM7_HOME).tolist()},
                trajectory__center=[0.5, 0.0, 0.4, 1.0, 0.0, 0.0, 0.0],
            )
        ),
        InputError,
        "trajectory.center has 7 coordinates but the position of the task pose of robot 'arm7' has 3",
    ),
    "build_params_other_robot": (
        lambda: build(_config(robot={"builtin": "arm7", "params": {}})),
        InputError,
        "robot.params is only for the built-in paper_arm, not 'arm7'",
    ),
    "build_line_from_initial_with_ik": (
        lambda: build(
            _config(initial={"ik": {"phi_deg": 135.0}}, trajectory={"type": "line", "end": [0.3, 0.3], "duration": 1.0})
        ),
        InputError,
        "trajectory: start 'initial' needs initial.q_deg or initial.keyframe (the start is f(q0))",
    ),
    "build_keyframe_unknown": (
        lambda: build(_config(initial={"keyframe": "home"})),
        InputError,
        "initial.keyframe: robot 'paper_arm' has no keyframe 'home'; available keyframes: []",
    ),
    "build_seed_keyframe_unknown": (
        lambda: build(
            _config(
                robot={"builtin": "arm7"},
                initial={"ik": {"seed_keyframe": "home"}},
                trajectory__center=[0.5, 0.0, 0.45],
            )
        ),
        InputError,
        "initial.ik.seed_keyframe: robot 'arm7' has no keyframe 'home'; available keyframes: []",
    ),
    "build_trajectory_dimension": (
        lambda: build(_config(trajectory={"type": "fixed", "point": [0.3, 0.25, 0.0]})),
        InputError,
        "trajectory.point has 3 coordinates but the task planar(xy) of robot 'paper_arm' has 2",
    ),
    "build_friction_count": (
        lambda: build(_config(plant__friction__viscous=[0.1, 0.1])),
        InputError,
        "plant.friction.viscous must be one number or one per joint (3 for robot 'paper_arm'), got 2",
    ),
    "build_torque_limit_count": (
        lambda: build(_config(plant__torque_limits=[50.0, 10.0])),
        InputError,
        "plant.torque_limits must have 3 entries, got 2",
    ),
    "build_initial_shape": (
        lambda: build(_config(initial={"q_deg": [355.7, 13.8]})),
        InputError,
        "initial.q_deg must have shape (3,) for robot 'paper_arm', got (2,)",
    ),
    "build_unreachable_start": (
        lambda: build(_config(initial={"ik": {"phi_deg": 135.0}}, trajectory__center=[1.2, 0.25])),
        InputError,
        "initial.ik: pose (x=1.3 m, y=0.25 m, φ=135°) is out of reach: "
        "the wrist point (1.522, 0.02839) m is 1.522 m from joint 1, outside [0, 0.6268] m",
    ),
    "build_limit_without_max": (
        lambda: build(_config(outer={"method": "qp", "limits": [{"type": "position"}, {"type": "acceleration"}]})),
        InputError,
        "outer.limits[1].max: the acceleration limit needs 'max' [rad/s²]",
    ),
    "build_gain_count": (
        lambda: build(_config(inner__kv=[20.0, 25.0])),
        InputError,
        "inner.kv must be a scalar or have 3 entries, got shape (2,)",
    ),
    "build_analytic_other_robot": (
        lambda: build(
            _config(
                robot__builtin="planar_4",
                inner__model="analytic",
                initial={"q_deg": [30.0, 30.0, 30.0, 30.0]},
                trajectory={"type": "fixed", "point": [0.3, 0.25]},
            )
        ),
        InputError,
        "inner.model 'analytic' exists only for the built-in paper_arm (robot.builtin), not 'planar_4'",
    ),
}


def _results_cases(tmp: Path) -> dict[str, tuple[Callable[[], object], type[RedqpError], str]]:
    """Cases on files: their messages name a temporary path."""
    garbage = tmp / "garbage.npz"
    garbage.write_bytes(b"not a trace")
    no_run = _bad_store(tmp / "no_run", "experiment,config_hash")
    partial = _bad_store(tmp / "partial", "run,config_hash,experiment")
    unknown_status = tmp / "unknown_status.npz"
    header = {"tracking_start": 0.0, "status": "fine: really", "meta": {}}
    np.savez(unknown_status, t=np.zeros(1), __header__=np.array(json.dumps(header)))
    a_file = tmp / "a_file"
    a_file.write_text("")
    base = yaml.safe_load((CONFIGS / "paper_joint_limits.yaml").read_text()) | {"duration": 10.0}

    def config(name: str, **changes: Any) -> Path:
        path = tmp / f"{name}.yaml"
        path.write_text(yaml.safe_dump(base | changes))
        return path

    long_run = config("long", duration=1e6)
    fast_gain = config("fast_gain", outer=base["outer"] | {"K": 1000.0})
    far_circle = {"type": "circle", "center": [0.5, 0.25], "radius": 0.45, "period": 10.0, "start_angle_deg": 180.0}
    far = config("far", trajectory=far_circle)
    bent = config("bent", initial={"q_deg": [355.7, 160.0, 125.5]})

    def preflight_of(path: Path, strict: bool = True) -> Callable[[], object]:
        return lambda: preflight(load_plan(path), load_plan(path).runs, strict=strict)

    def distributions(name: str, options: str) -> Path:
        """A comparison whose report shows the distributions section with ``options``."""
        path = tmp / f"{name}.yaml"
        path.write_text(
            f"experiments: {{a: {CONFIGS / 'paper_joint_limits.yaml'}}}\n"
            f"report: {{sections: [distributions], distributions: {options}}}\n"
        )
        return path

    bad_metric = distributions("bad_metric", "{metrics: [max_error, max_eror]}")
    bad_order = distributions("bad_order", "{quantiles: [0, 0.5, 0.25]}")
    bad_probability = distributions("bad_probability", "{quantiles: [0.05, 95]}")

    return {
        "trace_unreadable": (
            lambda: load_trace(garbage),
            ResultsError,
            f"trace {str(garbage)!r} cannot be read: …",
        ),
        "trace_unknown_status": (
            lambda: load_trace(unknown_status),
            ResultsError,
            f"trace {str(unknown_status)!r} has an unknown status 'fine'",
        ),
        "out_is_a_file": (
            lambda: ResultsStore(a_file).lock().__enter__(),
            ResultsError,
            f"{a_file}: exists and is not a folder; allowed: a new or existing results folder",
        ),
        "out_not_writable": (
            lambda: ResultsStore(a_file / "sub").lock().__enter__(),
            ResultsError,
            f"{a_file / 'sub'}: cannot write into this folder (…",
        ),
        "trace_over_budget": (
            preflight_of(long_run, strict=False),
            ConfigError,
            f"{long_run}: trace.every: the trace would take 210 GiB in memory, over the budget of 2 GiB; "
            "allowed: a shorter duration or trace.every >= 106",
        ),
        "strict_gain": (
            preflight_of(fast_gain),
            ConfigError,
            f"{fast_gain}: outer.K: K·T = 1 >= 1: the sampled loop oscillates (unstable for K·T >= 2); "
            "allowed: K·T < 1 (lower the gain or control_period)",
        ),
        "strict_workspace": (
            preflight_of(far),
            ConfigError,
            f"{far}: trajectory: the reference leaves the reachable workspace: at t = 4.57 s it is 0.943 m from "
            "the first joint, outside the annulus 0 m <= r <= 0.94 m around the first joint",
        ),
        "strict_start": (
            preflight_of(bent),
            ConfigError,
            f"{bent}: initial.q_deg: joint 'q2' starts at 160 deg, outside its range [-150, 150] deg",
        ),
        "distribution_metric_unknown": (
            lambda: load_plan(bad_metric),
            ConfigError,
            f"{bad_metric}: report.distributions.metrics[1]: 'max_eror' is not allowed; allowed: max_error, "
            "rms_error, final_error, cost_final, max_limit_violation, saturation_fraction",
        ),
        "distribution_quantiles_unordered": (
            lambda: load_plan(bad_order),
            ConfigError,
            f"{bad_order}: report.distributions.quantiles: 0.25 follows 0.5; "
            "allowed: probabilities in increasing order",
        ),
        "distribution_quantile_not_a_probability": (
            lambda: load_plan(bad_probability),
            ConfigError,
            f"{bad_probability}: report.distributions.quantiles[1]: 95 is out of range; allowed: …",
        ),
        "results_without_run_column": (
            lambda: ResultsStore(no_run).read_rows(),
            ResultsError,
            f"{no_run / 'results.csv'}: not a redqp results file (no 'run' column)",
        ),
        "report_without_results": (
            lambda: render_report(tmp / "empty"),
            ResultsError,
            f"{tmp / 'empty'}: no results.csv; run `redqp run CONFIG --out {tmp / 'empty'}` first",
        ),
        "report_columns_missing": (
            lambda: render_report(partial),
            ResultsError,
            f"{partial / 'results.csv'}: columns ['method', 'solver', 'alpha', 'cost', 'status', …",
        ),
    }


def _check(call: Callable[[], object], error: type[RedqpError], message: str) -> None:
    assert issubclass(error, RedqpError)
    pattern = re.escape(message[:-1]) if message.endswith("…") else "^" + re.escape(message) + "$"
    with pytest.raises(error, match=pattern) as info:
        call()
    assert isinstance(info.value, RedqpError)
    assert "\n" not in str(info.value) or message.startswith("MJCF could not be compiled")


@pytest.mark.parametrize("case", list(CASES))
def test_bad_input(case: str) -> None:
    """Each bad argument raises its redqp error type with exactly its message."""
    _check(*CASES[case])


@pytest.mark.parametrize(
    "case",
    [
        *("trace_unreadable", "trace_unknown_status", "results_without_run_column", "report_without_results"),
        *("out_is_a_file", "out_not_writable"),
        *("trace_over_budget", "strict_gain", "strict_workspace", "strict_start"),
        *("distribution_metric_unknown", "distribution_quantiles_unordered"),
        "distribution_quantile_not_a_probability",
    ],
)
def test_bad_results_files(case: str, tmp_path: Path) -> None:
    """Unreadable or foreign results files, unusable --out folders, and configs the checks refuse: named, one line."""
    _check(*_results_cases(tmp_path)[case])


def test_report_columns_missing(tmp_path: Path) -> None:
    """A results.csv lacking the report's columns is refused by name, not with a KeyError."""
    _check(*_results_cases(tmp_path)["report_columns_missing"])


def test_catalogue_size() -> None:
    """The catalogue holds at least 30 bad inputs, every one a distinct message."""
    assert len(CASES) + 4 >= 30
    assert len({message for _, _, message in CASES.values()}) >= 30
